"""The simulator's loop on a plant with its own clock (``simulate(..., loop_plant=...)``).

Driven by a plant that integrates the robot's exact dynamics the way the simulator does, the
loop must give the simulator's own run; with a clock that skips ticks, the law's integrators
must use the skipped time and the reference must be sampled at the plant's time.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from nsmc.control.gain_rule import joint_inertia
from nsmc.control.registry import make_controller
from nsmc.drivers.drive import motion_clock_ratio
from nsmc.errors import BadParameter, DriveStopped
from nsmc.experiment.drive_experiment import prepare_model
from nsmc.robots.robot import load_robot
from nsmc.sim.plant import SimOptions, make_plant
from nsmc.sim.reference import PAPER_CIRCLE, circle
from nsmc.sim.scenario import Scenario
from nsmc.sim.simulator import simulate


class IntegratingPlant:
    """A LoopPlant that integrates the robot (RK4, one step per period); ``skip`` lists the
    ticks after which the plant's clock jumps a period (the robot answered late)."""

    def __init__(self, robot, q0, dt, skip=(), stop_at=None):
        self.plant = make_plant(robot, Scenario(), SimOptions())
        self.q, self.v = np.array(q0, dtype=float), np.zeros(robot.n)
        self.period, self.t, self.k = dt, 0.0, 0
        self.skip, self.stop_at, self.stopped = set(skip), stop_at, False

    def read(self):
        if self.stop_at is not None and self.k >= self.stop_at:
            raise DriveStopped("test trip")
        return self.t, self.q, self.v

    def write(self, tau):
        steps = 2 if self.k in self.skip else 1
        for _ in range(steps):
            self.q, self.v = self.plant.step(self.q, self.v, np.asarray(tau), self.period, "rk4")
        self.t += steps * self.period
        self.k += 1

    def stop(self):
        self.stopped = True


@pytest.fixture(scope="module")
def setup():
    robot = load_robot("planar2")
    ref = circle(robot, duration=1.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    return robot, ref, ref.q[0] + 0.05


def test_the_driven_loop_is_the_simulators_loop(setup):
    robot, ref, q0 = setup
    options = SimOptions(integrator="rk4", engine="python", saturate=False)
    simulated = simulate(robot, make_controller("neuro_sliding_mode"), ref, q0, options=options)
    driven = simulate(robot, make_controller("neuro_sliding_mode"), ref, q0, loop_plant=IntegratingPlant(robot, q0, ref.dt))
    assert driven.t.shape == simulated.t.shape
    np.testing.assert_allclose(driven.t, simulated.t, atol=1e-12)
    np.testing.assert_allclose(driven.q, simulated.q, atol=1e-9)
    np.testing.assert_allclose(driven.tau_cmd, simulated.tau_cmd, atol=1e-7)
    assert driven.meta["simulation"]["plant"] == "IntegratingPlant" and not driven.partial


def test_a_late_tick_advances_the_integrators_by_the_time_that_passed(setup):
    robot, ref, q0 = setup
    law = make_controller("neuro_sliding_mode")
    plant = IntegratingPlant(robot, q0, ref.dt, skip=(100, 200))
    driven = simulate(robot, law, ref, q0, loop_plant=plant)
    steps = np.diff(driven.t)
    assert np.isclose(steps, 2e-3).sum() == 2 and driven.t.size == ref.t.size - 2
    k = int(np.argmax(steps > 1.5e-3)) + 1  # the tick after the first late one
    np.testing.assert_allclose(driven.q_d[k], ref.q[k + 1])  # the reference at the plant's time
    # σ integrated sign(S_q) over every tick's own period: |σ_j| ≤ the run's span, and the
    # span includes the two skipped periods
    assert np.all(np.abs(law.sigma) <= driven.t[-1] + 1e-12)


def test_a_stop_keeps_every_sample_and_stops_the_plant(setup):
    robot, ref, q0 = setup
    plant = IntegratingPlant(robot, q0, ref.dt, stop_at=300)
    with pytest.raises(DriveStopped) as stop:
        simulate(robot, make_controller("computed_torque"), ref, q0, loop_plant=plant)
    result = stop.value.result
    assert plant.stopped and stop.value.reason == "test trip"
    assert result.t.size == 300 and result.partial and result.meta["stopped"] == "test trip"


def test_a_stop_at_the_first_state_has_no_sample_to_keep(setup):
    robot, ref, q0 = setup
    plant = IntegratingPlant(robot, q0, ref.dt, stop_at=0)
    with pytest.raises(DriveStopped) as stop:
        simulate(robot, make_controller("computed_torque"), ref, q0, loop_plant=plant)
    assert plant.stopped and stop.value.result is None


class FastPhysicsPlant(IntegratingPlant):
    """Its physics runs ``ratio`` periods per tick while its clock counts one (franka-sim on a
    loaded machine: states published slower than its physics runs)."""

    def __init__(self, robot, q0, dt, ratio):
        super().__init__(robot, q0, dt)
        self.ratio = ratio

    def write(self, tau):
        for _ in range(self.ratio):
            self.q, self.v = self.plant.step(self.q, self.v, np.asarray(tau), self.period, "rk4")
        self.t += self.period
        self.k += 1


@pytest.mark.parametrize("ratio", [1, 2])
def test_the_motion_clock_ratio_sees_physics_that_outruns_the_robots_clock(setup, ratio):
    robot, ref, q0 = setup
    plant = FastPhysicsPlant(robot, q0, ref.dt, ratio)
    result = simulate(robot, make_controller("pd_gravity", kp=(100.0, 100.0), kv=(20.0, 20.0)), ref, q0, loop_plant=plant)
    assert motion_clock_ratio(result) == pytest.approx(ratio, rel=2e-3)


def test_the_drivers_model_gets_the_armature_it_is_told():
    robot = load_robot("planar2")
    experiment, driver = SimpleNamespace(robot=robot), SimpleNamespace(gravity_compensated=True)
    q = np.array([0.3, 0.7])
    before = np.diag(joint_inertia(robot, q)).copy()
    prepare_model(experiment, driver, [0.1, 0.2])
    np.testing.assert_allclose(np.diag(joint_inertia(robot, q)), before + [0.1, 0.2])
    assert not robot.model.gravity.linear.any()
    for bad in ([0.1, 0.2, 0.3], -0.1, float("nan")):
        with pytest.raises(BadParameter, match="key 'armature' must be one value or 2 values >= 0"):
            prepare_model(experiment, driver, bad)
