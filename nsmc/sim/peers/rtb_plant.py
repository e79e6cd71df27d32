"""The Robotics Toolbox for Python's dynamics as the plant, under nsmc's own RK4.

The toolbox reads the same URDF (``roboticstoolbox.Robot.URDF``); its forward dynamics
``accel(q, q̇, τ)`` replaces ``pin.aba`` in the plant, and everything else (the RK4 stages on
the configuration, the zero-order hold) is nsmc's ``Plant.step``, so the comparison isolates
the cost and the values of the dynamics. Revolute and prismatic joints only (the toolbox has
no cos/sin continuous joints), no damping or friction (its ``accel`` has none of the URDF's).
"""

from __future__ import annotations

import numpy as np

from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.sim.plant import Plant, SimOptions
from nsmc.sim.scenario import Scenario

try:
    import roboticstoolbox
except ImportError as exc:  # an optional extra: pip install -e ".[peers]"
    raise ImportError("the Robotics Toolbox plant needs roboticstoolbox-python: pip install -e '.[peers]'") from exc


def rtb_robot(robot: Robot):
    """The toolbox's model of the robot's URDF."""
    if robot.nq != robot.n:
        raise BadParameter(f"Robotics Toolbox plant: {robot.name} has continuous joints (nq {robot.nq} != nv {robot.n})")
    if robot.urdf_path is None:
        raise BadParameter(f"Robotics Toolbox plant: {robot.name} is a model in memory; the toolbox reads a URDF file")
    if robot.locked:
        raise BadParameter(f"Robotics Toolbox plant: {robot.name} has locked joints, which the toolbox's loader cannot lock")
    if np.any(robot.damping) or np.any(robot.friction):
        raise BadParameter(
            f"Robotics Toolbox plant: {robot.name} declares damping or friction, which the toolbox's accel ignores"
        )
    return roboticstoolbox.Robot.URDF(str(robot.urdf_path))


class RtbPlant(Plant):
    """nsmc's Plant with the toolbox's forward dynamics in place of ``pin.aba``."""

    #: ROS2's stages are Pinocchio's aba with a changed armature, which the toolbox has not:
    #: "auto" stays with RK4 on this plant
    integrators = ("rk4", "euler")

    def __init__(self, robot: Robot, scenario: Scenario | None = None, options: SimOptions | None = None) -> None:
        scenario = scenario or Scenario()
        if scenario.payload is not None:
            raise BadParameter("Robotics Toolbox plant: payloads are not supported")
        self.toolbox_robot = rtb_robot(robot)
        super().__init__(robot, scenario, options or SimOptions())

    def _bind(self) -> None:
        self.forward = self.toolbox_robot.accel
