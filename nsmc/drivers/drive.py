"""One law on a robot, started and ended like a real arm.

prepare (error recovery, collision behaviour, load) → read the state → move to q_d(0) with a
quintic joint-space profile (a joint PD with the driver's hold gains) → run the law on the
reference, ramped in and out (``ramped``) → hold the last point → stop. Every phase runs
through the simulator's loop (``simulate(..., loop_plant=...)``) behind the same safety
layer; the Result is the law's run alone, with the driver, the safety layer's counts and the
per-tick compute in its meta.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller
from nsmc.control.registry import controller_class
from nsmc.drivers.driver import Driver
from nsmc.drivers.safety import SafetyLayer
from nsmc.errors import BadParameter, DriveStopped, RobotLost
from nsmc.results.result import Result
from nsmc.robots.robot import Robot
from nsmc.sim.reference import Reference, quintic
from nsmc.sim.simulator import cyclic_gc_paused, simulate

#: peak joint speed of the move to the start [rad/s], and its shortest duration [s]
MOVE_SPEED, MOVE_MIN_TIME = 0.4, 1.0
#: after the move, the PD holds the start this long before the law takes over [s]
SETTLE_TIME = 0.5
#: the reference's speed ramps from 0 to 1 (and back at the end) over this time [s]
RAMP_TIME = 1.0
#: the last point is held this long after the run [s]
HOLD_TIME = 0.5


def ramped(reference: Reference, robot: Robot, ramp_time: float = RAMP_TIME) -> Reference:
    """The reference on a warped clock s(t): ṡ rises from 0 to 1 over ``ramp_time`` (quintic
    smoothstep) and falls back to 0 over the last ``ramp_time``, so the arm starts and ends at
    rest on the reference's own path. q_d(s) by cubic Hermite between the grid samples,
    q̇_d = q̇(s) ṡ, q̈_d = q̈(s) ṡ² + q̇(s) s̈."""
    t, dt = reference.t, reference.dt
    end = float(t[-1])
    if not 0 < 2 * ramp_time <= end:
        raise BadParameter(f"a {end:g} s run cannot ramp its reference in and out over {ramp_time:g} s each")

    def smooth(x):  # ξ, ξ' of the quintic smoothstep on [0, 1]
        x = np.clip(x, 0.0, 1.0)
        return 10 * x**3 - 15 * x**4 + 6 * x**5, 30 * x**2 - 60 * x**3 + 30 * x**4

    up, dup = smooth(t / ramp_time)
    down, ddown = smooth((end - t) / ramp_time)
    rate = np.minimum(up, down)  # ṡ
    accel = np.where(up < down, dup / ramp_time, np.where(down < up, -ddown / ramp_time, 0.0))
    s = np.concatenate(([0.0], np.cumsum((rate[1:] + rate[:-1]) / 2) * dt))  # ∫ṡ (trapezoid)
    i = np.minimum((s / dt).astype(int), t.size - 2)
    h = (s - t[i])[:, None]  # into the grid interval [t_i, t_i + dt]
    u = h / dt
    model = robot.model
    q, v, a = reference.q, reference.v, reference.a
    # cubic Hermite in the tangent space at q_i
    delta = np.array([pin.difference(model, q[k], q[k + 1]) for k in i])
    h10, h01, h11 = u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    step = h10 * dt * v[i] + h01 * delta + h11 * dt * v[i + 1]
    q_w = np.array([pin.integrate(model, q[k], d) for k, d in zip(i, step)])
    v_s = v[i] + u * (v[i + 1] - v[i])
    a_s = a[i] + u * (a[i + 1] - a[i])
    v_w = v_s * rate[:, None]
    a_w = a_s * rate[:, None] ** 2 + v_s * accel[:, None]
    p_w = np.array([robot.ee_position(qk) for qk in q_w])
    return Reference(t.copy(), q_w, v_w, a_w, p_w, f"{reference.kind} (ramped over {ramp_time:g} s)")


def move_time(q_from: np.ndarray, q_to: np.ndarray, robot: Robot) -> float:
    """The quintic move's duration: peak speed (15/8 of the mean) at most MOVE_SPEED."""
    distance = float(np.abs(pin.difference(robot.model, q_from, q_to)).max())
    return max(MOVE_MIN_TIME, 15 / 8 * distance / MOVE_SPEED)


def _phase(
    layer: SafetyLayer, robot: Robot, controller: Controller, reference: Reference, tracked: bool, done=None, hand_over=True
):
    """One phase through the simulator's loop on the guarded driver; ``done(result, guarded)``
    runs on its Result, also when the phase stops (before DriveStopped goes on)."""
    ref_q, dt = reference.q, reference.dt
    last = ref_q.shape[0] - 1

    def q_ref(t: float) -> np.ndarray:
        return ref_q[min(int(round(t / dt)), last)]

    guarded = layer.guard(q_ref if tracked else None, end=float(reference.t[-1]), hand_over=hand_over)
    try:
        result = simulate(robot, controller, reference, reference.q[0], controller_robot=robot, loop_plant=guarded)
    except DriveStopped as stop:
        if done is not None and stop.result is not None:
            done(stop.result, guarded)
        raise
    if done is not None:
        done(result, guarded)
    return result


def _holder(driver: Driver) -> Controller:
    """A joint PD with the driver's hold gains (the robot compensates gravity: the model has none)."""
    return controller_class("pd_gravity")(kp=tuple(driver.hold_stiffness), kv=tuple(driver.hold_damping))


def drive(
    driver: Driver,
    layer: SafetyLayer,
    robot: Robot,
    controller: Controller,
    reference: Reference,
    *,
    started: Callable[[str], None] | None = None,
) -> Result:
    """Run ``controller`` on the robot behind ``driver`` and ``layer`` (see the module's
    docstring); ``reference`` is tracked as given (``ramped`` makes one that starts and ends
    at rest). ``robot`` is the model the law knows (no gravity when the robot compensates it).

    ``started(phase)`` is told 'move', 'run', 'hold' as each begins.

    Raises:
        DriveStopped: a trip, the robot lost, or Ctrl-C: the robot is stopped, ``result``
            holds the law's samples so far (or the move's, if it stopped before the run).
    """
    say = started or (lambda phase: None)
    # the collector off for the whole drive: simulate pauses it within each phase, and between phases
    # the robot is still in torque control, waiting on the next tick; what is garbage now goes first
    gc.collect()
    with cyclic_gc_paused():
        return _drive(driver, layer, robot, controller, reference, say)


def _drive(driver: Driver, layer: SafetyLayer, robot: Robot, controller: Controller, reference: Reference, say) -> Result:
    try:
        wall = time.perf_counter()
        driver.prepare()
        q_now, _ = driver.state()
        target = reference.q[0]
        move = move_time(q_now, target, robot)
        start_path = quintic(robot, q_now, target, move, move + SETTLE_TIME, reference.dt)
        driver.start()
        say("move")

        def moved(result: Result, guarded) -> None:
            result.meta["phase"] = "move to the start"
            _describe(result, driver, layer, guarded, move, time.perf_counter() - wall)

        try:
            to_start = _phase(layer, robot, _holder(driver), start_path, tracked=True, done=moved)
        except DriveStopped as stop:
            stop.reason = f"{stop.reason} (moving to the start)"
            if stop.result is not None:
                stop.result.meta["stopped"] = stop.reason
            raise
        start_error = float(np.abs(pin.difference(robot.model, target, to_start.q[-1])).max())
        say("run")

        def ran(result: Result, guarded) -> None:
            _describe(result, driver, layer, guarded, move, time.perf_counter() - wall)
            result.meta["driver"]["start_error"] = start_error

        result = _phase(layer, robot, controller, reference, tracked=True, done=ran)
        say("hold")
        hold = quintic(robot, result.q[-1], result.q[-1], HOLD_TIME / 2, HOLD_TIME, reference.dt)
        try:
            _phase(layer, robot, _holder(driver), hold, tracked=False, hand_over=False)  # its end stops the robot
        except DriveStopped as stop:  # the law's run is whole: it is the result, marked with the stop
            stop.reason = f"{stop.reason} (holding after the run)"
            stop.result = _counted(result, layer, wall)
            result.meta["stopped"] = stop.reason
            raise
        return _counted(result, layer, wall)
    except DriveStopped:
        raise  # the loop has stopped the robot (through the driver's stop)
    except BaseException as exc:  # Ctrl-C between ticks, or anything unforeseen: stop the arm first
        try:
            driver.stop()
        except RobotLost:
            pass
        if isinstance(exc, KeyboardInterrupt):
            raise DriveStopped("interrupted (Ctrl-C)", None, interrupted=True) from None
        raise


def _counted(result: Result, layer: SafetyLayer, wall: float) -> Result:
    """The run's Result with the counts of every phase (the hold's included; the compute stays the
    run's) and the drive's wall time."""
    counts = layer.report()
    result.meta["driver"].update({k: v for k, v in counts.items() if k != "tick_compute_us"})
    result.meta["driver"]["wall_time"] = time.perf_counter() - wall
    return result


def _describe(result: Result, driver: Driver, layer: SafetyLayer, guarded, move: float, wall: float) -> None:
    """The torques the robot received in ``result.tau`` (clipped and rate-limited), and the
    driver, the safety layer's counts and the per-tick compute in its meta."""
    sent = np.array(guarded.sent).reshape(-1, result.tau.shape[1])
    rows = min(len(sent), result.tau.shape[0])
    result.tau[:rows] = sent[:rows]
    result.meta["driver"] = {
        **driver.describe(), "move_time": move, "wall_time": wall, **layer.report(guarded.first_tick),
        "motion_clock_ratio": motion_clock_ratio(result),
    }  # fmt: skip
    result.meta["simulation"]["dt"] = driver.period


def motion_clock_ratio(result: Result) -> float:
    """How far the arm moved per tick against how far its own velocities say it moved in the time
    its clock reports: the least-squares slope of Δq on q̇Δt (q̇ by the trapezoid, Δt on the
    robot's clock) over every joint and tick, so that noise in q averages out. 1 (to the
    integration's error) on a robot whose state clock is its motion's; a simulated server whose
    physics runs several steps per state it publishes reads above 1, and its loop then runs at
    that many times the period the law and the gain rule assume."""
    if result.q.shape[0] < 2 or result.q.shape[1] != result.v.shape[1]:  # a continuous joint's q is not additive
        return float("nan")
    moved = np.diff(result.q, axis=0)
    said = 0.5 * (result.v[1:] + result.v[:-1]) * np.diff(result.t[: result.q.shape[0]])[:, None]
    size = float(np.sum(said * said))
    return float(np.sum(moved * said)) / size if size > 0 else float("nan")


__all__ = ["drive", "motion_clock_ratio", "move_time", "ramped"]
