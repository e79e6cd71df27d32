"""Every registered controller on planar2, ur5 and panda, at the gains of nsmc.control.gain_rule.

The rule gives each law the same nominal poles; each must then track a smooth joint-space
reference from an offset start, with finite torque that stays inside the robot's effort
limits once the start offset is closed.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.control.gain_rule import matched_gains, velocity_loop_rate
from nsmc.control.registry import controller_class, controller_names
from nsmc.errors import BadParameter
from nsmc.robots.chain import chain_robot

#: robot -> (alpha, omega) poles [1/s] and extra NSMC parameters, as in the shipped compare files.
POLES = {
    "planar2": (20.0, [360.0, 690.0], {"ki": 0.1, "gamma": [10.0, 3.0]}),
    "ur5": (5.0, 35.0, {"ki": 0.1}),
    "panda": (5.0, 35.0, {"ki": 0.1}),
}
#: laws that cannot hold gravity without their optional model term
MODEL_TERM = {"sliding_mode": {"model_term": True}}


@pytest.fixture(scope="module")
def setups():
    out = {}
    for name in POLES:
        robot = nsmc.load_robot(name)
        if name == "planar2":
            centre = np.array([-0.5, 1.5])
        elif name == "ur5":
            centre = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])
        else:
            centre = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
        ref = nsmc.multisine(robot, centre, 0.2, [0.2, 0.45], duration=4.0, dt=1e-3, seed=3)
        out[name] = (robot, ref)
    return out


@pytest.mark.parametrize("robot_name", list(POLES))
@pytest.mark.parametrize("controller_name", controller_names())
def test_every_controller_tracks_the_nominal_reference(setups, robot_name, controller_name):
    robot, ref = setups[robot_name]
    alpha, omega, nsmc_extra = POLES[robot_name]
    params = matched_gains(robot, ref.q[0], alpha, omega, [controller_name])[controller_name]
    if controller_name == "neuro_sliding_mode":
        params.update(nsmc_extra)
    params.update(MODEL_TERM.get(controller_name, {}))
    controller = controller_class(controller_name)(**params)
    q0 = pin.integrate(robot.model, ref.q[0], np.full(robot.n, 0.05))
    result = nsmc.simulate(robot, controller, ref, q0)  # the plant saturates at the effort limits

    assert np.isfinite(result.tau_cmd).all()
    # high-gain laws may saturate while the start offset closes; after that they must not
    peak = np.abs(result.tau_cmd[result.t >= 0.5]).max(axis=0)
    assert np.all(peak <= robot.effort_limit), f"peak commanded torque after 0.5 s {peak} over the limits {robot.effort_limit}"
    late = result.t >= 2.0
    rms = np.sqrt(np.mean(result.e_q[late] ** 2, axis=0))
    assert rms.max() <= 0.02, f"RMS joint error over [2, 4] s: {rms}"
    assert np.abs(result.e_q[late]).max() < 0.05  # below the 0.05 rad start offset


def test_every_registered_controller_has_a_gain_rule():
    robot = nsmc.load_robot("planar2")
    gains = matched_gains(robot, np.array([-0.5, 1.5]), 20.0, 300.0)
    assert sorted(gains) == controller_names()
    for name, params in gains.items():
        controller_class(name)(**params)  # valid parameters for the law


def test_matched_gains_place_the_poles():
    robot = nsmc.load_robot("planar2")
    q = np.array([-0.5, 1.5])
    h = np.diag(pin.crba(robot.model, robot.model.createData(), q))
    alpha, omega = 20.0, np.array([300.0, 600.0])
    g = matched_gains(robot, q, alpha, omega)
    for j in range(2):
        ct = np.roots([1.0, g["computed_torque"]["kv"][j], g["computed_torque"]["kp"][j]])
        np.testing.assert_allclose(sorted(-ct), [alpha, omega[j]], rtol=1e-12)
        pd = np.roots([h[j], g["pd_gravity"]["kv"][j], g["pd_gravity"]["kp"][j]])
        np.testing.assert_allclose(sorted(-pd), [alpha, omega[j]], rtol=1e-12)
        cti = g["computed_torque_integral"]
        roots = np.roots([1.0, cti["kv"][j], cti["kp"][j], cti["ki"][j]])  # (s + α)²(s + ω)
        np.testing.assert_allclose(sorted(-roots.real), [alpha, alpha, omega[j]], rtol=1e-6)
        assert np.abs(roots.imag).max() < 1e-3 * alpha  # the double root splits by rounding only
        for law in ("neuro_sliding_mode", "slotine_li", "slotine_li_simplified", "sliding_mode"):
            assert g[law]["kd"][j] / h[j] == pytest.approx(omega[j])
    assert g["neuro_sliding_mode"]["alpha"] == [alpha, alpha]
    assert g["slotine_li"]["surface_rate"] == g["slotine_li_simplified"]["surface_rate"] == [alpha, alpha]
    assert g["sliding_mode"]["switching_gain"] == pytest.approx([0.05 * kd for kd in g["sliding_mode"]["kd"]])


def test_velocity_loop_rate_is_the_fastest_mode_of_the_coupled_loop():
    robot = nsmc.load_robot("planar2")
    q = np.array([-0.5, 1.5])
    H = pin.crba(robot.model, robot.model.createData(), q)
    H = np.triu(H) + np.triu(H, 1).T
    omega = np.array([360.0, 690.0])
    rho = velocity_loop_rate(robot, q, omega)
    expected = np.max(np.linalg.eigvals(np.linalg.solve(H, np.diag(omega * np.diag(H)))).real)
    assert rho == pytest.approx(expected, rel=1e-12)
    assert rho > omega.max()  # the coupling makes the loop faster than any joint's own ω
    single = chain_robot(1)  # one joint: no coupling, ρ is ω
    assert velocity_loop_rate(single, single.neutral(), 50.0) == pytest.approx(50.0, rel=1e-12)


def test_a_law_without_a_rule_says_so():
    from laws import ZeroTorque

    with pytest.raises(BadParameter, match="no pole-matching gain rule"):
        ZeroTorque.matched_gains(np.ones(2), np.ones(2), np.ones(2))
