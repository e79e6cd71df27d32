"""The plant against MuJoCo: the same URDF, the same torque profile, open loop for 1 s.

Both integrate with RK4 at h = 0.1 ms under a zero-order hold at T = 1 ms (MuJoCo as the
plant of ``simulate``), and the joint trajectories must agree to 1e-6 rad. The models agree
on H(q) and C q̇ + g to machine precision, so what is left is rounding, about 1e-13 rad.
"""

from __future__ import annotations

import mujoco  # not skipped when missing: the test extra installs it, and this check runs in CI
import numpy as np
import pinocchio as pin
import pytest
from laws import NoParams

import nsmc
from nsmc.control.controller import Controller
from nsmc.sim.peers.mujoco_plant import MujocoPlant, mujoco_model
from nsmc.sim.simulator import SimOptions


class TorqueProfile(Controller):
    """Open loop: τ(t) = g(q0) + A sin(2π f t + φ) per joint, whatever the state."""

    name = "torque_profile"
    Params = NoParams

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        n = robot.n
        self.hold = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q0)
        self.amplitude = 0.2 * np.maximum(np.abs(self.hold), 1.0) * np.linspace(1.0, 0.5, n)
        self.frequency = np.linspace(0.7, 1.9, n)
        self.phase = np.linspace(0.0, 1.0, n)

    def compute(self, t, q, v, ref) -> np.ndarray:
        return self.hold + self.amplitude * np.sin(2 * np.pi * self.frequency * t + self.phase)


def open_loop(robot: nsmc.Robot, plant=None) -> nsmc.Result:
    q0 = robot.neutral() + np.linspace(0.2, -0.3, robot.n)
    ref = nsmc.quintic(robot, q0, q0, 0.5, duration=1.0, dt=1e-3)  # the law ignores it
    options = SimOptions(integrator="rk4", substeps=10, saturate=False)
    return nsmc.simulate(robot, TorqueProfile(), ref, q0, options=options, plant=plant)


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_open_loop_trajectories_agree_with_mujoco(name):
    robot = nsmc.load_robot(name)
    ours, theirs = open_loop(robot), open_loop(robot, MujocoPlant(robot))
    assert np.ptp(ours.q, axis=0).max() > 0.1  # it really moves
    np.testing.assert_array_equal(ours.tau, theirs.tau)  # the same profile reached both plants
    deviation = np.abs(ours.q - theirs.q).max()
    assert deviation < 1e-6, f"{name}: max |q - q_mujoco| = {deviation:.2e} rad"
    assert np.abs(ours.v - theirs.v).max() < 1e-5


@pytest.mark.parametrize("name", ["planar2", "ur5", "panda"])
def test_mass_matrix_and_bias_agree_with_mujoco(name):
    robot = nsmc.load_robot(name)
    model = mujoco_model(robot)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-1, 1, robot.n), rng.uniform(-1, 1, robot.n)
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_forward(model, data)
        M = np.zeros((robot.n, robot.n))
        mujoco.mj_fullM(model, data, M)
        H = pin.crba(robot.model, robot.data, q)
        np.testing.assert_allclose(M, np.triu(H) + np.triu(H, 1).T, atol=1e-12)
        np.testing.assert_allclose(data.qfrc_bias, pin.nonLinearEffects(robot.model, robot.data, q, v), atol=1e-12)
        np.testing.assert_allclose(model.dof_damping, robot.damping)


def test_auto_on_mujoco_takes_implicitfast_where_the_damping_is_stiff():
    """xArm7 without its dry friction: the damping alone is stiff for RK4 (6 substeps), so "auto"
    takes nsmc's ROS2 and, on the MuJoCo plant, its counterpart implicitfast, one step each per
    1 ms period. Against RK4 at 4× its substeps, ROS2 (second order) is the closer of the two."""
    xarm7 = nsmc.load_robot("xarm7")
    model = xarm7.model.copy()
    model.upperDryFrictionLimit[:] = 0.0
    model.lowerDryFrictionLimit[:] = 0.0
    damped = xarm7.copy_with_model(model)
    q0 = damped.neutral() + 0.2
    ref = nsmc.quintic(damped, q0, q0 + 0.1, 0.2, 0.3, 1e-3)
    law = nsmc.make_controller("computed_torque", kp=100.0, kv=20.0)
    ours = nsmc.simulate(damped, law, ref, q0)
    theirs = nsmc.simulate(damped, nsmc.make_controller("computed_torque", kp=100.0, kv=20.0), ref, q0, plant=MujocoPlant(damped))
    for run in (ours, theirs):
        assert (run.meta["simulation"]["integrator_used"], run.meta["simulation"]["substeps_used"]) == ("rosenbrock", 1)
    assert MujocoPlant(damped).integrators["rosenbrock"] == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    fine = nsmc.simulate(
        damped,
        nsmc.make_controller("computed_torque", kp=100.0, kv=20.0),
        ref,
        q0,
        options=SimOptions(integrator="rk4", substeps=24),
    )
    error_ours, error_theirs = np.abs(ours.q - fine.q).max(), np.abs(theirs.q - fine.q).max()
    assert error_ours < error_theirs < 1e-2, (error_ours, error_theirs)
