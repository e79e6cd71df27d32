"""nsmc: tracking control of robot manipulators on exact Pinocchio dynamics.

The core a user needs, re-exported: load a robot, build a reference, simulate a controller,
measure the Result.
"""

from nsmc.controller import Controller, RefSample, gain
from nsmc.errors import NsmcError
from nsmc.metrics import MetricOptions, compute_metrics
from nsmc.reference import Reference, circle, multisine, quintic
from nsmc.registry import controller_names, make_controller
from nsmc.result import Result
from nsmc.robot import Robot, available_robots, load_robot
from nsmc.scenario import ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing
from nsmc.simulator import SimOptions, simulate

__all__ = [
    "ActuatorFault",
    "Controller",
    "Disturbance",
    "Friction",
    "MetricOptions",
    "NsmcError",
    "Payload",
    "RefSample",
    "Reference",
    "Result",
    "Robot",
    "Scenario",
    "Sensing",
    "SimOptions",
    "available_robots",
    "circle",
    "compute_metrics",
    "controller_names",
    "gain",
    "load_robot",
    "make_controller",
    "multisine",
    "quintic",
    "simulate",
]
