"""The baselines of METHOD.md: PD + gravity, first-order sliding mode, Slotine–Li adaptive.

Each law against a hand computation of one step, then closed loop on the paper circle on
planar2 and planar2_vertical from a 0.3 rad offset: the error converges and τ stays finite.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from nsmc.controllers.pd_gravity import PDGravity
from nsmc.controllers.sliding_mode import SlidingMode
from nsmc.controllers.slotine_li import SlotineLi, dynamic_parameters

import nsmc
from nsmc.control.controller import RefSample
from nsmc.errors import BadParameter
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.reference import PAPER_CIRCLE

ROBOTS = ("planar2", "planar2_vertical")
BASELINES = {
    "pd_gravity": PDGravity,
    "sliding_mode": SlidingMode,
    "sliding_mode_model_term": lambda: SlidingMode(model_term=True),
    "slotine_li": SlotineLi,
}


@pytest.fixture(scope="module")
def robots():
    return {name: nsmc.load_robot(name) for name in ROBOTS}


def _circle(robot):
    kwargs = PAPER_CIRCLE if robot.name == "planar2" else {**PAPER_CIRCLE, "plane": "xz"}
    return nsmc.circle(robot, duration=6.0, dt=1e-3, posture=[-0.5, 1.5], **kwargs)


def _run(robot, controller, controller_robot=None):
    ref = _circle(robot)
    return nsmc.simulate(robot, controller, ref, ref.q[0] + 0.3, controller_robot=controller_robot)


def _assert_converges(result):
    assert np.isfinite(result.tau).all()
    e0 = np.abs(result.e_q[0]).max()
    last = np.abs(result.e_q[result.t >= result.t[-1] - 1.0 - 1e-12]).max()
    assert last < 0.1 * e0, f"max |e_q| over the last second {last:.3g} vs initial {e0:.3g}"


def _sample(q, v, a):
    return RefSample(np.asarray(q, float), np.asarray(v, float), np.asarray(a, float))


STATE = (np.array([0.3, 1.2]), np.array([0.1, -0.2]))
REF = _sample([0.1, 1.0], [0.5, -0.4], [1.0, 2.0])


def test_pd_gravity_one_step_by_hand(robots):
    robot = robots["planar2_vertical"]
    c = PDGravity(kp=[100.0, 10.0], kv=[5.0, 1.0])
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    expected = -np.array([100.0, 10.0]) * (q - REF.q) - np.array([5.0, 1.0]) * (v - REF.v) + g
    np.testing.assert_allclose(c.compute(0.0, q, v, REF), expected, rtol=1e-14)


@pytest.mark.parametrize("phi", [0.0, 0.5, 10.0])
def test_sliding_mode_one_step_by_hand(robots, phi):
    robot = robots["planar2_vertical"]
    lam, kd, k = 3.0, np.array([4.0, 2.0]), np.array([6.0, 1.0])
    q, v = STATE
    for model_term in (False, True):
        c = SlidingMode(lam=lam, kd=list(kd), k=list(k), phi=phi, model_term=model_term)
        c.reset(robot, 0.0, q, v, REF)
        dq, dv = q - REF.q, v - REF.v
        s = dv + lam * dq
        switch = np.sign(s) if phi == 0 else np.clip(s / phi, -1, 1)
        expected = -kd * s - k * switch
        if model_term:
            data = robot.model.createData()
            H = pin.crba(robot.model, data, q)
            H = np.triu(H) + np.triu(H, 1).T
            expected += H @ (REF.a - lam * dv) + pin.nonLinearEffects(robot.model, data, q, v)
        np.testing.assert_allclose(c.compute(0.0, q, v, REF), expected, rtol=1e-12)


def test_sliding_mode_rejects_negative_phi(robots):
    c = SlidingMode(phi=-0.1)
    with pytest.raises(BadParameter, match="phi"):
        c.reset(robots["planar2"], 0.0, *STATE, REF)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_regressor_columns_match_dynamic_parameters(robots, robot_name):
    model = robots[robot_name].model
    data = model.createData()
    pi = dynamic_parameters(model)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, a = pin.randomConfiguration(model), rng.normal(size=model.nv), rng.normal(size=model.nv)
        Y = pin.computeJointTorqueRegressor(model, data, q, v, a)
        np.testing.assert_allclose(Y @ pi, pin.rnea(model, data, q, v, a), atol=1e-10)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_slotine_li_starts_at_the_exact_inverse_dynamics(robots, robot_name):
    robot = robots[robot_name]
    c = SlotineLi()
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    Y_r, S_r = c.regressor(q, v, REF)
    lam = c.gains["lam"]
    a_r = REF.a - lam * (v - REF.v)
    rnea = pin.rnea(robot.model, robot.model.createData(), q, v, a_r)
    np.testing.assert_allclose(Y_r @ c.pi_hat, rnea, atol=1e-10)
    np.testing.assert_allclose(c.compute(0.0, q, v, REF), rnea - c.gains["kd"] * S_r, atol=1e-10)


def test_slotine_li_adaptation_step_by_hand(robots):
    robot = robots["planar2"]
    c = SlotineLi(gamma=0.5)
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    Y_r, S_r = c.regressor(q, v, REF)
    c.compute(0.0, q, v, REF)
    pi0 = c.pi_hat.copy()
    c.compute(2e-3, q, v, REF)
    np.testing.assert_allclose(c.pi_hat, pi0 - 2e-3 * 0.5 * Y_r.T @ S_r, rtol=1e-12)


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("baseline", BASELINES)
def test_baseline_tracks_the_paper_circle(robots, robot_name, baseline):
    _assert_converges(_run(robots[robot_name], BASELINES[baseline]()))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_slotine_li_tracks_with_masses_30_percent_off(robots, robot_name):
    robot = robots[robot_name]
    wrong = nominal_robot(robot, {"mass_scale": 1.3})
    c = SlotineLi()
    _assert_converges(_run(robot, c, controller_robot=wrong))
    assert not np.allclose(c.pi_hat, c.pi0)  # it did adapt


def test_sign_law_chatters_and_the_boundary_layer_does_not(robots):
    robot = robots["planar2"]
    hf = {}
    for phi in (0.0, 0.1):
        result = _run(robot, SlidingMode(phi=phi))
        _assert_converges(result)
        hf[phi] = np.array(nsmc.compute_metrics(result)["torque_hf_fraction"])
    # Observed: ≈ 0.999 with φ = 0 against ≈ 1e-12 with φ = 0.1 (no power above 25 Hz).
    assert (hf[0.0] > 0.5).all()
    assert (hf[0.0] > 1e6 * hf[0.1]).all(), hf
