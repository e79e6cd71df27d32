"""The plant's integrators and their choice: ROS2's order and stiff stability, RK4's substeps
from its real-axis limit, and what "auto" picks (nsmc.sim.plant).

The Python step against the native one is tests/test_native_plant.py; the closed loop with
each integrator (meta.json, divergence, saturation, payload) is tests/test_simulator.py.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.errors import BadParameter
from nsmc.sim.joint_losses import FRICTION_SMOOTHING
from nsmc.sim.plant import (
    RK4_AUTO_MAX_SUBSTEPS,
    RK4_REAL_LIMIT,
    ROSENBROCK_SUBSTEPS,
    Plant,
    SimOptions,
    auto_substeps,
    choose_integration,
)
from nsmc.sim.scenario import Scenario


@pytest.fixture(scope="module")
def xarm7() -> nsmc.Robot:
    return nsmc.load_robot("xarm7")


def _open_loop(plant: Plant, q0, v0, integrator: str, substeps: int, periods: int = 50, seed: int = 4):
    """(q, v) after ``periods`` periods of 1 ms under gravity compensation plus a random torque
    held per period."""
    rng = np.random.default_rng(seed)
    model, data = plant.robot.model, plant.robot.model.createData()
    q, v = q0, v0
    for _ in range(periods):
        tau = pin.computeGeneralizedGravity(model, data, q) + rng.uniform(-1.0, 1.0, v.size)
        for _ in range(substeps):
            q, v = plant.step(q, v, tau, 1e-3 / substeps, integrator)
    return q, v


def test_rosenbrock_is_second_order_on_a_lossless_arm():
    robot = nsmc.load_robot("ur5")
    assert not np.any(robot.damping) and not np.any(robot.friction)
    plant = Plant(robot, Scenario(), SimOptions())
    q0, v0 = robot.neutral() + 0.4, np.full(robot.n, 0.3)
    exact, _ = _open_loop(plant, q0, v0, "rk4", 64)
    errors = [np.abs(_open_loop(plant, q0, v0, "rosenbrock", s)[0] - exact).max() for s in (2, 4, 8)]
    assert errors[0] > 1e-9  # a real error to halve, not rounding
    for coarse, fine in zip(errors, errors[1:]):
        assert 3.5 < coarse / fine < 4.5, errors  # halving h quarters the error


def _without_friction(robot: nsmc.Robot) -> nsmc.Robot:
    model = robot.model.copy()
    model.upperDryFrictionLimit[:] = 0.0
    model.lowerDryFrictionLimit[:] = 0.0
    return robot.copy_with_model(model)


def test_rosenbrock_damps_a_stiff_wrist_in_one_step_where_rk4_blows_up(xarm7):
    """xArm7's wrist, URDF damping only: 2 N m s/rad on H_77 ≈ 1.4e-4 kg m² decays at some
    10⁴ 1/s, h·ρ ≫ 1 at h = 1 ms. ROS2 (L-stable) follows the exact decay without ringing; one
    RK4 step per period diverges."""
    damped = _without_friction(xarm7)
    assert not np.any(damped.friction) and damped.damping[6] == 2.0
    plant = Plant(damped, Scenario(), SimOptions())
    q = damped.neutral()
    g = pin.computeGeneralizedGravity(damped.model, damped.model.createData(), q)
    v0 = np.zeros(damped.n)
    v0[6] = 0.5
    q_r, v_r, q_ref, v_ref = q, v0, q, v0
    speeds = []
    for _ in range(5):
        q_r, v_r = plant.step(q_r, v_r, g, 1e-3, "rosenbrock")
        for _ in range(2000):
            q_ref, v_ref = plant.step(q_ref, v_ref, g, 1e-3 / 2000, "rk4")
        speeds.append(v_r[6])
    assert abs(v_ref[6]) < 1e-3 and abs(speeds[-1]) < 1e-3  # the wrist has stopped, in both
    assert np.all(np.diff(np.abs(speeds)) < 0) and np.all(np.abs(speeds) < 0.5)  # decay, no growth
    assert abs(q_r[6] - q_ref[6]) < 0.05 * abs(q_ref[6] - q[6])  # and it went as far as the exact one
    q_e, v_e = q, v0
    with np.errstate(all="ignore"):
        for _ in range(5):
            q_e, v_e = plant.step(q_e, v_e, g, 1e-3, "rk4")
    assert not np.abs(v_e[6]) < 10.0  # RK4 at one step: unstable (or NaN)


def test_rosenbrock_brings_a_light_wrist_to_rest_in_its_friction_band(xarm7):
    """With dry friction (1 N m, tanh over 0.02 rad/s) the wrist set moving at 0.5 rad/s stops in
    the exact solution. One whole ROS2 step per 1 ms jumped across the band and left it in a
    period-2 cycle of about ±0.18 rad/s (the loss Jacobian at the step's start does not see the
    band); the step now halves where its first stage would jump (BAND_TOL), and the wrist rests
    from the first period on, within 0.1 mrad of the exact position."""
    plant = Plant(xarm7, Scenario(), SimOptions())
    q = xarm7.neutral()
    g = pin.computeGeneralizedGravity(xarm7.model, xarm7.model.createData(), q)
    v0 = np.zeros(xarm7.n)
    v0[6] = 0.5
    q_r, v_r, q_ref, v_ref = q, v0, q, v0
    speeds = []
    for _ in range(8):
        q_r, v_r = plant.step(q_r, v_r, g, 1e-3, "rosenbrock")
        for _ in range(2000):
            q_ref, v_ref = plant.step(q_ref, v_ref, g, 1e-3 / 2000, "rk4")
        speeds.append(v_r[6])
    assert abs(v_ref[6]) < 1e-3
    assert max(np.abs(speeds)) < 1e-3
    assert abs(q_r[6] - q_ref[6]) < 1e-4


LIGHT_ROLL = """<?xml version="1.0"?>
<robot name="light_roll">
  <link name="base"/>
  <link name="forearm">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="roll" type="revolute">
    <parent link="base"/><child link="forearm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="30"/>
    <dynamics damping="0" friction="30"/>
  </joint>
</robot>
"""


def test_rosenbrock_does_not_jump_across_the_band_of_a_large_dry_friction(tmp_path):
    """A light link (1e-4 kg m²) with 30 N m of dry friction, pushed by 29.7 N m against its motion
    at -0.125 rad/s: the friction wins, and the exact solution settles at the tanh model's creep
    speed, v_s atanh(29.7/30) = -0.053 rad/s, within a period. One whole ROS2 step of 1 ms takes its
    loss Jacobian at -0.125 rad/s, where the tanh is flat (J about 0): its first stage overshoots the
    band by 3 rad/s, the second sees the friction reversed, and it ended near -214 rad/s (gym-aloha's
    MJCF files, 30-60 N m of frictionloss, diverged so). The step now halves there (BAND_TOL) and
    lands on the creep speed; from inside the band it is one step, as before."""
    urdf = tmp_path / "light_roll.urdf"
    urdf.write_text(LIGHT_ROLL)
    robot = nsmc.load_robot(urdf)
    plant = Plant(robot, Scenario(), SimOptions())
    tau, q, v = np.array([-29.7]), robot.neutral(), np.array([-0.125])
    q_ref, v_ref = q, v
    for _ in range(4000):
        q_ref, v_ref = plant.step(q_ref, v_ref, tau, 1e-3 / 4000, "rk4")
    assert v_ref[0] == pytest.approx(FRICTION_SMOOTHING * np.arctanh(-29.7 / 30.0), rel=1e-3)
    _, v_ros2 = plant.step(q, v, tau, 1e-3, "rosenbrock")
    assert abs(v_ros2[0]) <= 0.125  # the friction outweighs the torque: the joint can only slow
    assert v_ros2[0] == pytest.approx(v_ref[0], rel=1e-3)
    # at the creep speed the first stage stays on the linearisation: one step, no halving
    calls = []
    step = plant.rosenbrock_step

    def counted(*args, **kwargs):
        calls.append(args[3])
        return step(*args, **kwargs)

    plant.rosenbrock_step = counted
    plant.step(q, v_ref, tau, 1e-3, "rosenbrock")
    assert calls == [1e-3]


def test_rk4_real_axis_limit_is_its_stability_boundary():
    def amplification(z):
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)

    assert amplification(-RK4_REAL_LIMIT) <= 1.0 < amplification(-2.79)
    assert all(amplification(z) <= 1.0 for z in np.linspace(-RK4_REAL_LIMIT, 0.0, 200))


def test_rk4_substeps_keep_the_fastest_loss_rate_within_its_limit(xarm7):
    q = xarm7.neutral()
    substeps = auto_substeps(xarm7, q, 1e-3, FRICTION_SMOOTHING, "rk4")
    rates = xarm7.damping + xarm7.friction / FRICTION_SMOOTHING
    Minv = pin.computeMinverse(xarm7.model, xarm7.model.createData(), q)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    rho = np.max(np.linalg.eigvals(Minv @ np.diag(rates)).real)  # q̈ = −H⁻¹J q̇'s fastest decay
    assert 1e-3 / substeps * rho <= RK4_REAL_LIMIT < 1e-3 / (substeps - 1) * rho
    # Euler keeps its old rule h·max_i J_i (H⁻¹)_ii ≤ 1
    assert auto_substeps(xarm7, q, 1e-3, FRICTION_SMOOTHING, "euler") == int(np.ceil(1e-3 * np.max(rates * np.diag(Minv))))
    assert substeps > RK4_AUTO_MAX_SUBSTEPS  # the xArm7's losses are stiff for RK4


def test_auto_picks_rk4_for_lossless_arms_and_rosenbrock_for_stiff_losses(xarm7):
    planar2 = nsmc.load_robot("planar2")
    assert choose_integration(planar2, planar2.neutral(), 1e-3, SimOptions()) == ("rk4", 1)
    q = xarm7.neutral()
    assert choose_integration(xarm7, q, 1e-3, SimOptions()) == ("rosenbrock", ROSENBROCK_SUBSTEPS)
    assert choose_integration(xarm7, q, 1e-3, SimOptions(substeps=3)) == ("rosenbrock", 3)
    rk4 = auto_substeps(xarm7, q, 1e-3, FRICTION_SMOOTHING, "rk4")
    assert choose_integration(xarm7, q, 1e-3, SimOptions(integrator="rk4")) == ("rk4", rk4)
    assert choose_integration(xarm7, q, 1e-3, SimOptions(integrator="rk4", substeps=7)) == ("rk4", 7)
    assert choose_integration(xarm7, q, 1e-3, SimOptions(integrator="rosenbrock")) == ("rosenbrock", ROSENBROCK_SUBSTEPS)


def test_an_unknown_integrator_names_the_choices():
    with pytest.raises(BadParameter, match="unknown integrator 'midpoint'; choose from auto, rk4, euler, rosenbrock"):
        SimOptions(integrator="midpoint")


def test_rosenbrock_leaves_the_robot_model_as_it_was(xarm7):
    before = xarm7.model.armature.copy()
    plant = Plant(xarm7, Scenario(), SimOptions())
    plant.step(xarm7.neutral(), np.full(xarm7.n, 0.01), np.zeros(xarm7.n), 1e-3, "rosenbrock")
    np.testing.assert_array_equal(xarm7.model.armature, before)
    assert plant.implicit_model is not xarm7.model
