"""The simulator's loop on a plant with its own clock (``simulate(..., loop_plant=...)``).

Driven by a plant that integrates the robot's exact dynamics the way the simulator does, the
loop must give the simulator's own run; with a clock that skips ticks, the law's integrators
must use the skipped time and the reference must be sampled at the plant's time. The law's
ticks go to its compiled twin (nsmc.sim.compiled_step) when it has one: every such law, every
NSMC option and a robot with continuous joints must give the Python law's run.
"""

from __future__ import annotations

import gc
import signal
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from nsmc.control.auto_gains import resolve
from nsmc.control.controller import RefSample
from nsmc.control.gain_rule import joint_inertia
from nsmc.control.registry import controller_class, make_controller
from nsmc.drivers.drive import drive, motion_clock_ratio, ramped
from nsmc.drivers.driver import Driver
from nsmc.drivers.safety import SafetyLayer, SafetySettings
from nsmc.errors import BadParameter, DriveStopped, sticky_interrupts
from nsmc.experiment.drive_experiment import prepare_model
from nsmc.experiment.experiment import load_experiment
from nsmc.robots.robot import load_robot
from nsmc.sim import compiled_step, native_build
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


# --- the compiled law step ------------------------------------------------------------------------
#: (label, registry name, parameters beyond the law's defaults on planar2 / matched poles on Panda)
STEP_LAWS = [
    ("neuro_sliding_mode", "neuro_sliding_mode", {}),
    ("computed_torque", "computed_torque", {}),
    ("computed_torque_integral", "computed_torque_integral", {}),
    ("pd_gravity", "pd_gravity", {}),
    ("sliding_mode", "sliding_mode", {}),
    ("sliding_mode_sign", "sliding_mode", {"phi": 0.0}),
    ("slotine_li", "slotine_li", {}),
]
#: where every sign decision came out the same, the two runs agree to the last bits of numpy's
#: exp, tanh and dot (as the compiled loop does, tests/test_compiled_loop.py); a sign law flips
#: a decision an ulp either side of zero now and then, and is held to 1e-8 rad
STEP_Q_TOL, FLIPPED_STEP_Q_TOL = 1e-12, 1e-8


def _step_case(robot_name: str):
    if robot_name == "planar2":
        robot = load_robot("planar2")
        ref = circle(robot, duration=1.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
        return robot, ref, ref.q[0] + 0.05
    experiment = load_experiment("panda_circle")
    full = experiment.reference()
    k = 1001  # its first second
    ref = type(full)(full.t[:k], full.q[:k], full.v[:k], full.a[:k], full.p[:k], full.kind)
    return experiment.robot, ref, full.q[0] + 0.02


def _both_ticks(robot, make_law, ref, q0, skip=(400, 401, 700)):
    """The driven run with the Python law's ticks and with the compiled step's, on the same plant."""
    runs = {}
    for engine in ("python", "auto"):
        plant = IntegratingPlant(robot, q0, ref.dt, skip=skip)
        runs[engine] = simulate(robot, make_law(), ref, q0, loop_plant=plant, options=SimOptions(engine=engine))
    return runs["python"], runs["auto"]


def _agree(a, b, tol=STEP_Q_TOL):
    assert a.meta["simulation"]["law_step"] == "python" and b.meta["simulation"]["law_step"] == "compiled"
    np.testing.assert_array_equal(a.t, b.t)
    dq = float(np.max(np.abs(a.q - b.q)))
    assert dq <= tol, f"max |Δq| = {dq:.3g} rad > {tol:g}"
    return dq


@pytest.mark.parametrize("robot_name", ["planar2", "panda"])
@pytest.mark.parametrize("label, name, extra", STEP_LAWS, ids=[law[0] for law in STEP_LAWS])
def test_the_compiled_step_gives_the_python_laws_ticks(label, name, extra, robot_name):
    assert native_build.prepare() is not None, "the native build failed here"
    robot, ref, q0 = _step_case(robot_name)

    def make_law():
        if robot_name == "planar2":  # the laws' defaults were tuned there
            return controller_class(name)(**extra)
        params = resolve(name, robot, ref.q, ref.v, ref.a, q0, np.zeros(robot.n), ref.dt, given=extra)
        return controller_class(name)(**params)

    a, b = _both_ticks(robot, make_law, ref, q0)
    assert np.abs(a.e_q).max() > 1e-3  # the law has an error to act on
    dq = _agree(a, b, FLIPPED_STEP_Q_TOL if name == "sliding_mode" and extra else STEP_Q_TOL)
    print(f"{label} on {robot_name}: max |Δq| {dq:.2g} rad over {a.t.size} ticks (three late)")


@pytest.mark.parametrize(
    "params",
    [
        {"inputs": "eq24", "bias": False},
        {"friction_inputs": True, "friction_gamma": [40.0, 0.0]},
        {"tbg_time": 0.6, "tbg_delta": 1e-3, "alpha_floor": 2.0},
        {"inertia_scaling": True, "leakage": 0.5},
        {"anti_windup": True, "tau_max": [5.0, 1.0], "inputs": "reference"},
        {"velocity_filter": [30.0, 0.0]},
    ],
    ids=["eq24", "friction_gamma", "tbg", "inertia_scaling_leakage", "anti_windup", "velocity_filter"],
)
def test_the_compiled_nsmc_step_follows_every_option(setup, params):
    robot, ref, q0 = setup
    a, b = _both_ticks(robot, lambda: make_controller("neuro_sliding_mode", **params), ref, q0)
    _agree(a, b)


def test_the_compiled_step_on_continuous_joints_and_the_laws_state_it_leaves():
    robot = load_robot("double_pendulum_continuous")  # nq = 4 > nv = 2: ⊖ is more than −
    ref = circle(load_robot("planar2"), duration=1.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    q_d = np.array([pin.integrate(robot.model, robot.neutral(), x) for x in ref.q])
    ref = type(ref)(ref.t, q_d, ref.v, ref.a, ref.p, ref.kind)
    q0 = pin.integrate(robot.model, q_d[0], np.array([0.05, -0.05]))
    laws = []

    def make_law():
        laws.append(make_controller("neuro_sliding_mode", kd=[0.3, 0.1], gamma=1.0, inputs="eq24"))
        return laws[-1]

    a, b = _both_ticks(robot, make_law, ref, q0)
    assert a.q.shape[1] == 4
    _agree(a, b)
    python, compiled = laws
    np.testing.assert_allclose(compiled.sigma, python.sigma, atol=1e-12)  # σ and Ŵ advanced in place
    np.testing.assert_allclose(compiled.adaline.weights, python.adaline.weights, atol=1e-9)


def test_a_failed_bind_leaves_no_law_to_step(setup):
    robot, ref, q0 = setup
    step = compiled_step.CompiledStep(robot)
    law = make_controller("neuro_sliding_mode")
    law.reset(robot, 0.0, q0, np.zeros(2), RefSample(ref.q[0], ref.v[0], ref.a[0]))
    compute = step.bind(law)
    assert np.all(np.isfinite(compute(0.0, q0, np.zeros(2), RefSample(ref.q[0], ref.v[0], ref.a[0]))))
    with pytest.raises(RuntimeError, match="missing 'neg_k'"):
        step._native.bind("neuro_sliding_mode", {})  # parameters with none of the law's state
    with pytest.raises(RuntimeError, match="no law bound"):  # not the law before it, whose sigma it would advance
        compute(1e-3, q0, np.zeros(2), RefSample(ref.q[1], ref.v[1], ref.a[1]))
    with pytest.raises(ValueError, match="q needs 2 values, got 1"):  # the first bad argument is the one named
        step._native.compute(0.0, [1.0], [0.0], [0.0], [0.0], [0.0])


def test_engine_compiled_refuses_a_driven_law_it_cannot_step(setup):
    robot, ref, q0 = setup
    law = make_controller("pd_gravity")
    law.compute = law.compute  # replaced on the instance: only Python can run it
    with pytest.raises(
        BadParameter, match="engine 'compiled' cannot run this law's ticks: 'pd_gravity' has its compute replaced"
    ):
        simulate(robot, law, ref, q0, loop_plant=IntegratingPlant(robot, q0, ref.dt), options=SimOptions(engine="compiled"))
    result = simulate(robot, law, ref, q0, loop_plant=IntegratingPlant(robot, q0, ref.dt))
    assert result.meta["simulation"]["law_step"] == "python"


class PacelessDriver(Driver):
    """A Driver on IntegratingPlant's dynamics (gravity off: a robot that compensates it), which
    records at each tick whether Python's garbage collector could run; ``swallow_at``: at that
    tick a Ctrl-C arrives and some library swallows its KeyboardInterrupt."""

    name = "paceless"
    gravity_compensated = True

    def __init__(self, robot, q0, dt, stop_at=None, swallow_at=None):
        self.loop = IntegratingPlant(robot, q0, dt, stop_at=stop_at)
        self.period = dt
        self.torque_rate_limit = np.full(robot.n, 1e4)
        self.hold_stiffness, self.hold_damping = np.full(robot.n, 200.0), np.full(robot.n, 30.0)
        self.collector_on: list[bool] = []
        self.swallow_at = swallow_at

    def prepare(self):
        pass

    def state(self):
        return self.loop.q, self.loop.v

    def start(self):
        pass

    def read(self):
        self.collector_on.append(gc.isenabled())
        if self.loop.k == self.swallow_at:
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass  # swallowed
        return self.loop.read()

    def write(self, tau):
        self.loop.write(tau)

    def stop(self):
        self.loop.stop()


def _weightless_planar2():
    robot = load_robot("planar2")
    robot.model.gravity.setZero()
    ref = circle(robot, duration=2.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    return robot, ramped(ref, robot)


def test_a_drive_runs_the_compiled_step_with_the_collector_paused():
    robot, ref = _weightless_planar2()
    driver = PacelessDriver(robot, ref.q[0] + 0.1, ref.dt)
    layer = SafetyLayer(robot, driver, SafetySettings(workspace=((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))))
    assert gc.isenabled()
    between: list[bool] = []  # at each phase's start, after the last one's simulate restored it
    result = drive(
        driver, layer, robot, make_controller("neuro_sliding_mode"), ref, started=lambda _: between.append(gc.isenabled())
    )
    assert result.meta["simulation"]["law_step"] == "compiled" and not result.partial
    assert np.abs(result.e_q[-500:]).max() < 5e-3  # it tracked (the paper's gains, weightless: 1.8 mrad)
    assert len(driver.collector_on) > ref.t.size and not any(driver.collector_on)  # move, run and hold
    assert between == [False, False, False]  # the robot waits in torque control between phases too
    assert gc.isenabled()  # as it was before


def test_a_stopped_drive_turns_the_collector_back_on():
    robot, ref = _weightless_planar2()
    driver = PacelessDriver(robot, ref.q[0], ref.dt, stop_at=2500)  # in the law's run
    layer = SafetyLayer(robot, driver, SafetySettings(workspace=((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))))
    with pytest.raises(DriveStopped, match="test trip"):
        drive(driver, layer, robot, make_controller("neuro_sliding_mode"), ref)
    assert driver.loop.stopped and gc.isenabled()


def test_a_stop_during_the_hold_keeps_the_laws_whole_run():
    robot, ref = _weightless_planar2()
    driver = PacelessDriver(robot, ref.q[0], ref.dt)
    layer = SafetyLayer(robot, driver, SafetySettings(workspace=((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))))
    phases: list[str] = []

    def started(phase):
        phases.append(phase)
        if phase == "hold":
            driver.loop.stop_at = driver.loop.k + 100  # 0.1 s into the hold

    with pytest.raises(DriveStopped) as stop:
        drive(driver, layer, robot, make_controller("neuro_sliding_mode"), ref, started=started)
    assert stop.value.reason == "test trip (holding after the run)"
    result = stop.value.result
    assert phases == ["move", "run", "hold"] and result.t.size == ref.t.size and not result.partial  # the run's, whole
    assert result.meta["stopped"] == "test trip (holding after the run)"


def test_a_ctrl_c_a_library_swallows_stops_a_drive_at_the_next_tick_with_the_samples_kept():
    robot, ref = _weightless_planar2()
    with sticky_interrupts():
        driver = PacelessDriver(robot, ref.q[0], ref.dt, swallow_at=2500)  # in the law's run
        layer = SafetyLayer(robot, driver, SafetySettings(workspace=((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))))
        with pytest.raises(DriveStopped) as stop:
            drive(driver, layer, robot, make_controller("neuro_sliding_mode"), ref)
    assert stop.value.interrupted and driver.loop.stopped
    result = stop.value.result
    assert result is not None and result.partial and 0 < result.t.size < ref.t.size
