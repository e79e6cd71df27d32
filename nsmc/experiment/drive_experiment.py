"""An experiment on a robot: each law driven from the same start, ``nsmc drive`` for Python callers.

The experiment's robot is the model the laws and the gain rule know (the URDF the user names);
a robot that compensates gravity itself (a Franka) gets a model without gravity, so no law
adds g(q) a second time. The reference is ramped in and out (``nsmc.drivers.drive.ramped``),
every law starts at q_d(0) at rest after the same move there, and its gains come from the
model at that start. With ``compare_sim`` each driven run is followed by a simulated run of the
same law, reference and start state (the driven run's first sample) on the same model.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from nsmc.control.registry import controller_class
from nsmc.drivers import DRIVERS
from nsmc.drivers.drive import drive, move_time, ramped
from nsmc.drivers.driver import Driver
from nsmc.drivers.safety import SafetyLayer, SafetySettings
from nsmc.errors import BadParameter, DriveStopped, RobotUnavailable, RunsInterrupted, SimulationDiverged
from nsmc.experiment.experiment import Experiment, Run, law_setup
from nsmc.results.metrics import compute_metrics
from nsmc.sim.reference import Reference
from nsmc.sim.simulator import simulate

#: the label suffix of a simulated run beside a driven one
SIMULATED = " (sim)"


def connect_driver(name: str, host: str, realtime: str = "enforce", load: tuple | None = None) -> Driver:
    """The driver ``name`` (``nsmc.drivers.DRIVERS``) connected to ``host``; RobotUnavailable if not."""
    if name not in DRIVERS:
        raise RobotUnavailable(f"unknown driver '{name}'; drivers: {', '.join(DRIVERS)}")
    module, _, cls = DRIVERS[name].partition(":")
    return getattr(importlib.import_module(module), cls)(host, realtime=realtime, load=load)


def prepare_model(experiment: Experiment, driver: Driver, armature=0.0, where: str = "[hardware]") -> None:
    """The laws' model without gravity when the robot compensates it (the driver never adds g),
    with ``armature`` [kg m²] (one value, or one per joint) on its joints: the motors' reflected
    inertia, which a URDF does not carry (franka_description's FR3 has none) and without which the
    gain rule sizes a wrist for a thousandth of its inertia. The simulated run beside a driven one
    (``compare_sim``) uses the same model."""
    if driver.gravity_compensated:
        experiment.robot.model.gravity.setZero()
    n = experiment.robot.n
    values = np.atleast_1d(np.asarray(armature, dtype=float))
    if values.shape not in ((1,), (n,)) or not np.all(np.isfinite(values) & (values >= 0)):
        raise BadParameter(f"{where}: key 'armature' must be one value or {n} values >= 0 [kg m²], got {armature!r}")
    if np.any(values > 0):
        experiment.robot.model.armature[:] = np.broadcast_to(values, (n,))  # one per degree of freedom


def plan(experiment: Experiment, driver: Driver, settings: SafetySettings) -> tuple[Reference, dict[str, Any]]:
    """The ramped reference and what a dry run prints: the robot's state, the start, the move, the limits."""
    reference = ramped(experiment.reference(), experiment.robot)
    q, v = driver.state()
    robot = experiment.robot
    return reference, {
        "robot state q [rad]": np.round(q, 4).tolist(),
        "robot state dq [rad/s]": np.round(v, 4).tolist(),
        "start q_d(0) [rad]": np.round(reference.q[0], 4).tolist(),
        "move to the start [s]": round(move_time(q, reference.q[0], robot), 3),
        "path": f"{reference.kind}, {reference.t[-1]:g} s, end effector from {np.round(reference.p[0], 4).tolist()} m",
        "end-effector box [m]": [list(settings.workspace[0]), list(settings.workspace[1])],
        "effort limits [N m]": robot.effort_limit.tolist(),
        "speed guard [rad/s]": np.round(settings.velocity_share * robot.velocity_limit, 3).tolist(),
        "joint margin [rad]": settings.position_margin,
    }


def drive_experiment(
    experiment: Experiment,
    driver: Driver,
    *,
    settings: SafetySettings | None = None,
    labels: Sequence[str] | None = None,
    compare_sim: bool = False,
    reference: Reference | None = None,
    started: Callable[[str, str], None] | None = None,
) -> list[Run]:
    """Drive each law of ``experiment`` (those of ``labels``, in that order) on ``driver``.

    A run the safety layer stops (or a robot lost) is kept with status ``stopped: <reason>``
    and ends the experiment: the next law does not start on a robot that just tripped.
    ``started(label, phase)`` is told each phase. Ctrl-C raises RunsInterrupted with the runs
    so far, the interrupted one included (its samples up to the stop).
    """
    settings = settings or SafetySettings()
    prepare_model(experiment, driver)
    ref = reference if reference is not None else ramped(experiment.reference(), experiment.robot)
    specs = [s for s in experiment.controllers if labels is None or s.label in labels]
    q0, v0 = ref.q[0], np.zeros(experiment.robot.n)
    runs: list[Run] = []
    for i, spec in enumerate(specs):
        known, params, from_model = law_setup(experiment, spec, ref, q0, v0, driver.command_delay)
        layer = SafetyLayer(experiment.robot, driver, settings)
        say = (lambda phase, label=spec.label: started(label, phase)) if started else None
        try:
            result, error = drive(driver, layer, known, controller_class(spec.name)(**params), ref, started=say), None
        except DriveStopped as stop:
            if stop.result is None:  # before the first sample (Ctrl-C in the setup, a trip at the first state)
                if stop.interrupted:
                    raise RunsInterrupted(runs, [s.label for s in specs[i:]]) from None
                raise
            result, error = stop.result, f"stopped: {stop.reason}"
            result.meta.setdefault("driver", {**driver.describe(), **layer.report()})  # stopped before any phase's Result
            result.meta["stopped"] = stop.reason
            if stop.interrupted:
                runs.append(_run(experiment, spec, result, error, from_model))
                raise RunsInterrupted(runs, [s.label for s in specs[i + 1 :]]) from None
        runs.append(_run(experiment, spec, result, error, from_model))
        if error:
            break
        if compare_sim:
            runs.append(_simulated(experiment, spec, known, params, from_model, ref, result))
    return runs


def _run(experiment: Experiment, spec, result, error, from_model) -> Run:
    result.meta.update({"label": spec.label, "experiment": experiment.name, "nominal": spec.nominal})
    if spec.auto:
        result.meta["gains_from_model"] = from_model
    metrics = compute_metrics(result, experiment.metric_options)
    if result.meta.get("stopped"):
        metrics["stopped"] = result.meta["stopped"]
    return Run(spec.label, result, metrics, error)


def _simulated(experiment: Experiment, spec, known, params, from_model, ref: Reference, driven) -> Run:
    """The same law, reference and start state (the driven run's first sample) in the simulator."""
    label = spec.label + SIMULATED
    law = controller_class(spec.name)(**params)
    try:
        result = simulate(experiment.robot, law, ref, driven.q[0], v0=driven.v[0], options=experiment.sim, controller_robot=known)
        error = None
    except SimulationDiverged as exc:
        result, error = exc.result, str(exc)
    result.meta.update({"label": label, "experiment": experiment.name, "nominal": spec.nominal, "simulated_beside": spec.label})
    metrics = compute_metrics(result, experiment.metric_options)
    if spec.auto:
        result.meta["gains_from_model"] = from_model
    return Run(label, result, metrics, error)


__all__ = ["SIMULATED", "connect_driver", "drive_experiment", "plan", "prepare_model"]
