"""nsmc: tracking control of robot manipulators on exact Pinocchio dynamics.

The core a user needs, re-exported: load a robot (from a name, a URDF, or a Pinocchio model),
build a reference, simulate a controller, measure the Result; run an experiment file and write
its results folder as ``nsmc run`` does; drive a real robot with the same laws (``connect_driver``,
``drive_experiment``: ``nsmc drive``).

The names are imported on first use (PEP 562), so that ``import nsmc`` and ``nsmc --help``
load neither numpy nor Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS = {
    "ActuatorFault": "nsmc.sim.scenario",
    "Controller": "nsmc.control.controller",
    "Disturbance": "nsmc.sim.scenario",
    "Experiment": "nsmc.experiment.experiment",
    "Friction": "nsmc.sim.scenario",
    "MetricOptions": "nsmc.results.metrics",
    "NsmcError": "nsmc.errors",
    "Payload": "nsmc.sim.scenario",
    "RefSample": "nsmc.control.controller",
    "Reference": "nsmc.sim.reference",
    "Result": "nsmc.results.result",
    "Robot": "nsmc.robots.robot",
    "Run": "nsmc.experiment.experiment",
    "Scenario": "nsmc.sim.scenario",
    "Sensing": "nsmc.sim.scenario",
    "SimOptions": "nsmc.sim.simulator",
    "available_robots": "nsmc.robots.robot",
    "circle": "nsmc.sim.reference_cache",
    "compute_metrics": "nsmc.results.metrics",
    "connect_driver": "nsmc.experiment.drive_experiment",
    "controller_names": "nsmc.control.registry",
    "drive_experiment": "nsmc.experiment.drive_experiment",
    "gain": "nsmc.control.controller",
    "load_experiment": "nsmc.experiment.experiment",
    "load_robot": "nsmc.robots.robot",
    "make_controller": "nsmc.control.registry",
    "multisine": "nsmc.sim.reference",
    "quintic": "nsmc.sim.reference",
    "register_controller": "nsmc.control.registry",
    "run_experiment": "nsmc.experiment.experiment",
    "simulate": "nsmc.sim.simulator",
    "write_results": "nsmc.experiment.results_folder",
}

__all__ = [
    "__version__",
    "ActuatorFault",
    "Controller",
    "Disturbance",
    "Experiment",
    "Friction",
    "MetricOptions",
    "NsmcError",
    "Payload",
    "RefSample",
    "Reference",
    "Result",
    "Robot",
    "Run",
    "Scenario",
    "Sensing",
    "SimOptions",
    "available_robots",
    "circle",
    "compute_metrics",
    "connect_driver",
    "controller_names",
    "drive_experiment",
    "gain",
    "load_experiment",
    "load_robot",
    "make_controller",
    "multisine",
    "quintic",
    "register_controller",
    "run_experiment",
    "simulate",
    "write_results",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'nsmc' has no attribute '{name}'")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from nsmc.control.controller import Controller, RefSample, gain
    from nsmc.control.registry import controller_names, make_controller, register_controller
    from nsmc.errors import NsmcError
    from nsmc.experiment.drive_experiment import connect_driver, drive_experiment
    from nsmc.experiment.experiment import Experiment, Run, load_experiment, run_experiment
    from nsmc.experiment.results_folder import write_results
    from nsmc.results.metrics import MetricOptions, compute_metrics
    from nsmc.results.result import Result
    from nsmc.robots.robot import Robot, available_robots, load_robot
    from nsmc.sim.reference import Reference, multisine, quintic
    from nsmc.sim.reference_cache import circle
    from nsmc.sim.scenario import ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing
    from nsmc.sim.simulator import SimOptions, simulate
