"""The closed loop: a sampled controller (zero-order hold on τ) driving the exact plant.

The simulator owns time and the plant. At each control instant t_k it measures the state
(through the scenario's sensor), asks the controller for τ_k, saturates it at the effort
limit, and integrates the plant over [t_k, t_k + T] with τ_k held, using ``pin.aba`` on
the configuration manifold (RK4, ROS2 implicit in the joint losses, or semi-implicit Euler,
with optional substeps). The plant adds what ``aba`` leaves out: the URDF's viscous damping
and smoothed dry friction, the payload and the disturbances of the scenario. The step itself
is ``nsmc.sim.plant``'s: in C++ when it can be built there, else in Python, with the same
numbers either way. For the built-in laws the whole loop, law included, runs in C++ instead
(``nsmc.sim.compiled_loop``, ``SimOptions.engine``): the same preparation, the same Result, the
same numbers to about 1e-15 rad.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import sys
import time
import weakref
from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample
from nsmc.errors import BadParameter, DriveStopped, RobotLost, SimulationDiverged, raise_if_interrupted
from nsmc.results.provenance import versions
from nsmc.results.result import Result
from nsmc.robots.robot import Robot
from nsmc.sim import compiled_loop, compiled_step
from nsmc.sim.loop_plant import LoopPlant, SimulatedPlant
from nsmc.sim.manifold import is_vector_space
from nsmc.sim.plant import INTEGRATORS, MANY_SUBSTEPS, POSTURES_CHECKED, Plant, SimOptions, choose_integration, make_plant
from nsmc.sim.reference import Reference
from nsmc.sim.scenario import CurrentLoop, Scenario, Sensor, TorqueNoise

#: The RefSamples of each reference, cut once (views into its arrays): a study runs the
#: same reference hundreds of times, and cutting 12 000 samples costs 0.7 µs per step.
_SAMPLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


#: The most a run's arrays may take [bytes]: a 600 s run at 1 kHz of a 7-DOF arm is about 0.3 GB.
MAX_LOG_BYTES = 4 * 2**30
#: Plant steps per control period; more is a typo (or a run that would never end).
MAX_SUBSTEPS = 10_000


def log_bytes(rows: int, nq: int, nv: int) -> int:
    """Bytes of a run's Result arrays (t, q, v, tau, tau_cmd, q_d, v_d, a_d, e_q, e_v, p, p_d, ctrl_time)."""
    return 8 * rows * (2 * nq + 7 * nv + 8)


def check_log_size(rows: float, nq: int, nv: int) -> None:
    """Refuse a run whose arrays would pass MAX_LOG_BYTES, before anything is allocated."""
    need = log_bytes(int(min(rows, 2**62)), nq, nv)
    if need > MAX_LOG_BYTES:
        raise BadParameter(
            f"the run would log {need / 2**30:.3g} GiB ({rows:.3g} samples), over the {MAX_LOG_BYTES / 2**30:.0f} GiB limit;"
            " shorten duration or lengthen dt"
        )


def _samples(reference: Reference) -> list[RefSample]:
    samples = _SAMPLES.get(reference)
    if samples is None:
        samples = _SAMPLES[reference] = list(map(RefSample, reference.q, reference.v, reference.a))
    return samples


@contextlib.contextmanager
def cyclic_gc_paused() -> Iterator[None]:
    """Python's cyclic garbage collector paused within the block (and restored after).

    The loop makes no reference cycles (its arrays and tuples are freed by reference
    counting as they go), but the 12 000 reference samples of a 12 s run can trigger a full
    collection of the whole heap mid-run: measured at about 90 ms, 8 µs per step, once
    MuJoCo and the Robotics Toolbox are imported (170 000 tracked objects). A batch of runs
    on threads and a drive's phases hold it around all of theirs.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


@cyclic_gc_paused()  # a contextlib context manager decorates too: each call in its own block
def simulate(
    robot: Robot | pin.Model | pin.RobotWrapper,
    controller: Controller,
    reference: Reference,
    q0: np.ndarray,
    *,
    v0: np.ndarray | None = None,
    scenario: Scenario | None = None,
    options: SimOptions | None = None,
    controller_robot: Robot | pin.Model | None = None,
    progress: Callable[[int, int], None] | None = None,
    plant: Plant | None = None,
    observer: Callable[[int, float, np.ndarray], None] | None = None,
    loop_plant: LoopPlant | None = None,
) -> Result:
    """Run the closed loop over the reference's time grid.

    Args:
        robot: the plant (its model is the exact dynamics): a Robot, or a ``pin.Model`` or
            ``pin.RobotWrapper`` taken as it is (``Robot.from_model``).
        controller: the law; reset here with ``controller_robot`` (default: ``robot``, i.e.
            model-based laws get the exact model unless a nominal one is given).
        reference: samples on the control grid; its spacing is the control period T.
        q0, v0: initial state (nq, nv); v0 defaults to rest. Every argument after q0 is
            keyword-only.
        progress: called as progress(k, N) now and then.
        plant: another plant with ``Plant``'s ``step`` and ``switch_payload`` (default:
            ``make_plant``, the Pinocchio plant of ``robot`` under ``scenario``, native when it
            can be built); used to compare simulators.
        observer: called as observer(k, t_k, q_k) at every step (the live viewer's hook,
            ``nsmc run --view``); None, the default, costs one test per step.
        loop_plant: what the loop drives in place of the simulated plant (``LoopPlant``: read
            the state, write τ, the period, stop), e.g. a robot's driver; the run then takes the
            Python loop, and ``plant``, the payload, disturbances and actuator faults are not used.

    Raises:
        SimulationDiverged: with the time and joint, carrying the partial Result.
    """
    raise_if_interrupted()  # a Ctrl-C that a library swallowed while the run was being prepared
    if not isinstance(robot, Robot):
        robot = Robot.from_model(robot)
    if controller_robot is not None and not isinstance(controller_robot, Robot):
        controller_robot = Robot.from_model(controller_robot)
    scenario = scenario or Scenario()
    options = options or SimOptions()
    n, dt, steps = robot.n, reference.dt, reference.t.size - 1
    q = np.array(q0, dtype=float)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    if q.shape != (robot.nq,) or v.shape != (n,):
        raise BadParameter(f"initial state needs q of size {robot.nq} and v of size {n}, got {q.size} and {v.size}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise BadParameter(f"initial state is not finite: q = {q.tolist()}, v = {v.tolist()}")
    check_log_size(steps + 1, robot.nq, n)

    controller_robot = controller_robot or robot
    if scenario.friction is not None:  # the plant's own extra friction, unknown to the controller
        robot = scenario.friction.add_to(robot)
    compiled = loop_plant is None and compiled_loop.choose(options, controller, plant)
    given_plant = plant
    plant = plant if plant is not None else (None if compiled or loop_plant is not None else make_plant(robot, scenario, options))
    sensor = Sensor(robot, scenario.sensing, dt)
    ideal = scenario.sensing.ideal
    disturbance = scenario.disturbance_torque(reference.t, n) if scenario.disturbances else None
    limit = scenario.torque_limits(robot, options.saturate)
    saturating = bool(np.any(np.isfinite(limit)))
    actuator = scenario.actuator_gains(reference.t, robot)  # None unless an actuator fails
    v_max = np.where(np.isfinite(robot.velocity_limit), options.divergence_factor * robot.velocity_limit, 1000.0)
    path = list(reference.q[:: max(1, len(reference.t) // POSTURES_CHECKED)])  # where the run goes, not only its start
    stribeck = scenario.friction.stribeck if scenario.friction else 0.0
    integrator, substeps = choose_integration(robot, q, dt, options, stribeck, path)
    if options.integrator == "auto" and integrator not in getattr(given_plant, "integrators", INTEGRATORS):
        rk4 = dataclasses.replace(options, integrator="rk4")  # a peer
        integrator, substeps = choose_integration(robot, q, dt, rk4, stribeck, path)
    if substeps > MAX_SUBSTEPS:
        raise BadParameter(
            f"{substeps} {integrator} substeps per period, over the limit of {MAX_SUBSTEPS}; lower dt, the damping, or use integrator 'auto'"
        )
    if substeps > MANY_SUBSTEPS:  # said before the run: it may take minutes
        why = "as set" if options.substeps else "stiff joint losses; integrator 'auto' or 'rosenbrock' treats them implicitly"
        print(
            f"nsmc: {robot.name}: {substeps} {integrator} substeps per {dt * 1e3:g} ms period, a slow run ({why})",
            file=sys.stderr,
        )
    # for meta["simulation"]: what "auto" chose, the substeps, and the plant that stepped
    integration = {
        "integrator_used": integrator,
        "substeps_used": substeps,
        # the compiled loop steps the native plant's C++; a LoopPlant given is named itself
        "plant": "NativePlant" if compiled else type(plant if loop_plant is None else loop_plant).__name__,
        "engine": "compiled" if compiled else "python",
    }

    # The loop logs what changes each step; e_q, e_v, p and the saturated τ are computed
    # from the logs after it (same formulas, one pass), and the reference samples are cut
    # into RefSamples once per reference: a 12 s run is 12 000 steps of a few µs each.
    log = Log(steps + 1, robot.nq, n)
    samples = _samples(reference)
    q_meas, v_meas = sensor.measure(q, v)
    controller.reset(controller_robot, 0.0, q_meas, v_meas, samples[0])
    if compiled:
        return _compiled(
            robot, controller, reference, q, v, q_meas, v_meas, scenario, options, controller_robot, sensor, limit, actuator,
            disturbance, v_max, integrator, substeps, log, integration, progress, observer,
        )  # fmt: skip
    times = reference.t.tolist()  # Python floats: cheaper scalar arithmetic in the laws
    # A plant with a clock of its own (a robot behind a driver): each tick's time is the
    # plant's, the law starts at its first state and is handed every tick's own time (its
    # integrators then use the period the robot reports), the reference is sampled at the
    # grid point of that time (a late tick skips samples), and a stop keeps every sample.
    own_clock = loop_plant is not None
    ticks = np.zeros(steps + 1) if own_clock else None
    used = np.zeros(steps + 1, dtype=int)  # the reference sample of each tick (a plant with its own clock)
    if loop_plant is None:
        assert plant is not None
        act = scenario.actuation
        loop_plant = SimulatedPlant(
            plant, times, dt, q, v, integrator, substeps, actuator, disturbance, payload=scenario.payload is not None,
            current_loop=CurrentLoop(act.current_lag, dt / substeps, n) if act.current_lag else None,
            torque_noise=TorqueNoise(robot, act.torque_noise, act.seed) if act.torque_noise else None,
        )  # fmt: skip
    clip_low, clip_high = -limit, limit
    read, write = loop_plant.read, loop_plant.write
    # a plant with its own clock waits on the torque: the law's ticks go to C++ when they can,
    # bound after the reset on the first state (the model is parsed here, before the first read)
    step = compiled_step.for_loop(options, controller, controller_robot) if own_clock else None
    compute: compiled_step.Compute = controller.compute
    if own_clock:
        integration["law_step"] = "compiled" if step is not None else "python"
    log_q, log_v, log_tau_cmd, ctrl_time = log.q, log.v, log.tau_cmd, log.ctrl_time  # locals: no attribute look-ups

    clock = time.perf_counter
    wall_start = clock()
    plant_time = 0.0
    rows = steps + 1
    k = logged = 0
    try:
        for k in range(steps + 1):
            t, q, v = read()
            if ticks is not None:
                raise_if_interrupted()  # a swallowed Ctrl-C stops a robot at its next tick, samples kept
            j = k if ticks is None else min(int(round(t / dt)), steps)  # the reference sample of this tick
            # One cheap test per step, the detailed mask only when it fails: NaN fails <=, and
            # q·q is finite iff every q_i is (a |q| past 1e154 counts as divergence too).
            if k > 0 and not ((np.abs(v) <= v_max).all() and math.isfinite(np.dot(q, q))):
                bad = ~np.isfinite(v) | (np.abs(v) > v_max) | ~np.all(np.isfinite(q))
                joint = robot.dof_names[int(np.argmax(bad))]
                rows = k
                message = (
                    f"simulation diverged at t = {reference.t[k]:.4f} s: joint '{joint}' speed {v[int(np.argmax(bad))]:.3g} rad/s"
                )
                result = _result(
                    robot, controller, reference, log, limit, actuator, scenario, options, integration, wall_start, plant_time, rows
                )  # fmt: skip
                raise SimulationDiverged(message, result)
            if ticks is not None:
                ticks[k], used[k] = t, j
                if k == 0:  # the robot's own first state, not the q0 given
                    q_meas, v_meas = q, v
                    controller.reset(controller_robot, t, q, v, samples[0])
                    if step is not None:
                        compute = step.bind(controller)
            if k > 0 and not ideal:
                q_meas, v_meas = sensor.measure(q, v)
            elif k > 0:
                q_meas, v_meas = q, v
            tic = clock()
            tau_cmd = compute(t, q_meas, v_meas, samples[j])
            tic_plant = clock()
            ctrl_time[k] = tic_plant - tic
            log_q[k] = q
            log_v[k] = v
            log_tau_cmd[k] = tau_cmd
            logged = k + 1
            if observer is not None:  # nsmc run --view
                observer(k, t, q)
            if progress is not None and k % 500 == 0 and k < steps:
                progress(k, steps)
            if j == steps:
                break
            # np.minimum/np.maximum give np.clip's values at a third of its call overhead
            write(np.minimum(np.maximum(tau_cmd, clip_low), clip_high) if saturating else tau_cmd)
            plant_time += clock() - tic_plant
    except (DriveStopped, RobotLost, KeyboardInterrupt) as stop:
        if ticks is None:
            raise  # the simulated plant: the caller's business
        _stop_quietly(loop_plant)
        reason, interrupted = _stop_reason(stop)
        if logged == 0:  # stopped at its first state: no sample to keep
            raise DriveStopped(reason, None, interrupted) from None
        result = _result(robot, controller, _sampled(reference, ticks, used, logged), log, limit, actuator, scenario, options,
                         integration, wall_start, plant_time, logged)  # fmt: skip
        result.meta.update(stopped=reason, partial=True)
        raise DriveStopped(reason, result, interrupted) from None
    loop_plant.stop()
    if ticks is not None:
        rows = k + 1
        reference = _sampled(reference, ticks, used, rows)
    result = _result(
        robot, controller, reference, log, limit, actuator, scenario, options, integration, wall_start, plant_time, rows
    )
    if ticks is not None:
        result.meta["partial"] = False
    if progress is not None:  # after the Result is built: "simulated" means the run is complete
        progress(steps, steps)
    return result


def _sampled(reference: Reference, ticks: np.ndarray, used: np.ndarray, rows: int) -> Reference:
    """The reference at the first ``rows`` ticks of a plant with its own clock (times and
    samples as the ticks had them), and one grid step past the last, so that even a run
    stopped on its first tick has a period."""
    rows = max(rows, 1)
    last = reference.t.size - 1
    index = np.append(used[:rows], min(int(used[rows - 1]) + 1, last))
    t = np.append(ticks[:rows], ticks[rows - 1] + reference.dt)
    return dataclasses.replace(
        reference, t=t, q=reference.q[index], v=reference.v[index], a=reference.a[index], p=reference.p[index]
    )


def _stop_quietly(loop_plant: LoopPlant) -> None:
    """Stop the plant after a stop of the run; a robot already gone has nothing left to stop."""
    try:
        loop_plant.stop()
    except RobotLost:
        pass


def _stop_reason(stop: BaseException) -> tuple[str, bool]:
    """(the run's ``stopped: <reason>``, whether it was Ctrl-C)."""
    if isinstance(stop, DriveStopped):
        return stop.reason, stop.interrupted
    if isinstance(stop, RobotLost):
        return f"robot lost ({stop})", False
    return "interrupted (Ctrl-C)", True


def _compiled(
    robot, controller, reference, q, v, q_meas, v_meas, scenario, options, controller_robot, sensor, limit, actuator,
    disturbance, v_max, integrator, substeps, log, integration, progress, observer,
) -> Result:  # fmt: skip
    """The run in the compiled loop (nsmc.sim.compiled_loop), after the same preparation as the
    Python loop's; the same Result, the same divergence error."""
    steps = reference.t.size - 1
    wall_start = time.perf_counter()
    out = compiled_loop.run(
        robot, controller, reference, q, v, q_meas, v_meas, scenario=scenario, options=options,
        controller_robot=controller_robot, sensor=sensor, limit=limit, actuator=actuator, disturbance=disturbance,
        v_max=v_max, integrator=integrator, substeps=substeps, log=log, observer=observer, progress=progress,
    )  # fmt: skip
    args = (robot, controller, reference, log, limit, actuator, scenario, options, integration, wall_start, out.plant_time)
    result = _result(*args, out.rows, p=out.p, e_q=out.e_q)
    if out.diverged:
        bad = ~np.isfinite(out.v) | (np.abs(out.v) > v_max) | ~np.all(np.isfinite(out.q))
        joint = int(np.argmax(bad))
        message = f"simulation diverged at t = {reference.t[out.rows]:.4f} s: joint '{robot.dof_names[joint]}' speed {out.v[joint]:.3g} rad/s"
        raise SimulationDiverged(message, result)
    if progress is not None:
        progress(steps, steps)
    return result


class Log:
    """Preallocated per-step arrays of one run (rows = control instants)."""

    def __init__(self, rows: int, nq: int, nv: int) -> None:
        self.q = np.zeros((rows, nq))
        self.v = np.zeros((rows, nv))
        self.tau_cmd = np.zeros((rows, nv))
        self.ctrl_time = np.zeros(rows)


def _result(
    robot,
    controller,
    reference,
    log,
    limit,
    actuator,
    scenario,
    options,
    integration,
    wall_start,
    plant_time,
    rows,
    p=None,
    e_q=None,
) -> Result:
    """The Result of the logs' first ``rows`` rows; ``p`` and ``e_q`` where the compiled loop computed them."""
    q, v, tau_cmd = log.q[:rows], log.v[:rows], log.tau_cmd[:rows]
    q_d, v_d = reference.q[:rows], reference.v[:rows]
    model = robot.model
    if e_q is not None:
        pass
    elif is_vector_space(model):  # q ⊖ q_d is q − q_d there, and numpy does all rows at once
        e_q = q - q_d
    else:
        e_q = np.array([pin.difference(model, qd_k, q_k) for qd_k, q_k in zip(q_d, q)]).reshape(rows, robot.n)
    if p is None:
        p = np.array([_ee_position(robot, q_k) for q_k in q]).reshape(rows, 3)
    tau = np.minimum(np.maximum(tau_cmd, -limit), limit)  # what the plant received
    if actuator is not None:
        tau = tau * actuator[:rows]
    wall = time.perf_counter() - wall_start
    controller_time = float(log.ctrl_time[:rows].sum())
    meta = {
        "robot": {
            "name": robot.name,
            # the URDF the model was built from (a xacro's expansion: what reloads it exactly),
            # or "in-memory model" (Robot.from_model); "file": the file the user named
            "urdf": str(robot.urdf_path) if robot.urdf_path is not None else robot.source,
            **({"file": str(robot.file)} if robot.file is not None else {}),
            "n": robot.n,
            "nq": robot.nq,
            "ee_frame": robot.ee_frame,
            "locked": dict(robot.locked),
            "balance_inertia": robot.balance_inertia,
        },
        "dof_names": robot.dof_names,
        "torque_limit": [float(x) if np.isfinite(x) else None for x in limit],  # in force; None: none
        "controller": controller.describe(),
        "scenario": dataclasses.asdict(scenario),
        "simulation": {
            **dataclasses.asdict(options),
            **integration,  # integrator_used, substeps_used, and the plant: NativePlant, Plant or a peer
            "dt": reference.dt,
            "duration": float(reference.t[rows - 1]),
        },
        "reference": reference.kind,
        "wall_time": wall,
        "real_time_factor": float(reference.t[rows - 1]) / wall if wall > 0 else float("inf"),
        # where the wall time went [s]: the law, the plant (all substeps), the rest (the
        # loop's own bookkeeping and the logs' post-processing)
        "timing": {"controller": controller_time, "plant": plant_time, "other": wall - controller_time - plant_time},
        "partial": rows < reference.t.size,
        "versions": versions(),
    }
    result = Result(
        t=reference.t[:rows].copy(),
        q=q,
        v=v,
        tau=tau,
        tau_cmd=tau_cmd,
        q_d=q_d.copy(),
        v_d=v_d.copy(),
        a_d=reference.a[:rows].copy(),
        e_q=e_q,
        e_v=v - v_d,
        p=p,
        p_d=reference.p[:rows].copy(),
        ctrl_time=log.ctrl_time[:rows],
        meta=meta,
    )
    return result


def _ee_position(robot: Robot, q: np.ndarray) -> np.ndarray:
    """``robot.ee_position`` without updating every other frame (same product oMi · placement)."""
    pin.forwardKinematics(robot.model, robot.data, q)
    # a view into the SE3 this call returns (a new object each call), copied by np.array
    return pin.updateFramePlacement(robot.model, robot.data, robot.ee_frame_id).translation
