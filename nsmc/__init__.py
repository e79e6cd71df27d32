"""nsmc: tracking control of robot manipulators on exact Pinocchio dynamics.

The core a user needs, re-exported: load a robot, build a reference, simulate a controller,
measure the Result.
"""

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.control.registry import controller_names, make_controller
from nsmc.errors import NsmcError
from nsmc.results.metrics import MetricOptions, compute_metrics
from nsmc.results.result import Result
from nsmc.robots.robot import Robot, available_robots, load_robot
from nsmc.sim.reference import Reference, circle, multisine, quintic
from nsmc.sim.scenario import ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing
from nsmc.sim.simulator import SimOptions, simulate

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
