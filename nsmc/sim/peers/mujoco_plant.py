"""MuJoCo as the plant: the same URDF, stepped by MuJoCo's own integrator.

The URDF is loaded by MuJoCo's URDF compiler after removing its geometry (only the inertial
data matter, and MuJoCo cannot resolve ``package://`` meshes) and turning the robot's locked
joints into fixed ones. Constraints are disabled (no joint limits, contacts or frictionloss:
Pinocchio's plant has none), τ enters as ``qfrc_applied`` held over the step (the zero-order
hold) and the URDF's viscous damping is MuJoCo's ``dof_damping``. With RK4 both plants then
integrate the same ODE; MuJoCo's Euler is semi-implicit in the damping, ours explicit.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.robots.validate import urdf_source
from nsmc.sim.scenario import Scenario

try:
    import mujoco
except ImportError as exc:  # an optional extra: pip install -e ".[peers]"
    raise ImportError("the MuJoCo plant needs mujoco: pip install -e '.[peers]'") from exc


def mujoco_model(robot: Robot) -> mujoco.MjModel:
    """MuJoCo's model of the robot's URDF, without geometry, locked joints fixed, no constraints."""
    if robot.urdf_path is None:
        raise BadParameter(f"MuJoCo plant: {robot.name} is a model in memory; MuJoCo reads a URDF file")
    text, spherical = urdf_source(robot.urdf_path)
    if spherical:  # the text writes them as continuous for Pinocchio's parser; MuJoCo's URDF import has no ball
        raise BadParameter(
            f"MuJoCo plant: {robot.urdf_path}: joint '{spherical[0]}' is pybullet's spherical, which MuJoCo's URDF import lacks"
        )
    root = ET.fromstring(text)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.iter("joint"):
        name = joint.get("name", "")  # URDF joints are named; "" matches no locked joint
        if name in robot.locked:
            if robot.locked[name] != 0.0:
                raise BadParameter(
                    f"MuJoCo plant: joint '{name}' is locked at {robot.locked[name]:g}; only 0 can become a fixed joint"
                )
            joint.set("type", "fixed")
    # fusestatic merges fixed-jointed links into their parent, as Pinocchio's URDF parser does
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", {"fusestatic": "true", "discardvisual": "true"})
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return model


class MujocoPlant:
    """A drop-in for ``nsmc.sim.simulator.Plant`` that steps MuJoCo (``simulate(..., plant=...)``).

    MuJoCo keeps the state between steps; it is written only when the (q, q̇) handed in are
    not the arrays this plant returned last (the start of a run).
    """

    def __init__(self, robot: Robot, scenario: Scenario | None = None) -> None:
        if scenario is not None and (scenario.payload is not None):
            raise BadParameter("MuJoCo plant: payloads are not supported (the payload model is Pinocchio's)")
        if np.any(robot.friction):
            raise BadParameter("MuJoCo plant: the URDF's dry friction is smoothed by tanh in nsmc; MuJoCo has no such term")
        self.robot = robot
        self.model = mujoco_model(robot)
        self.data = mujoco.MjData(self.model)
        if self.model.nv != robot.n:
            raise BadParameter(f"MuJoCo plant: MuJoCo's model of {robot.name} has {self.model.nv} DOF, nsmc's {robot.n}")
        # joint i of Pinocchio ↔ the MuJoCo joint of the same name; a continuous joint is
        # (cos θ, sin θ) in Pinocchio and θ in MuJoCo
        self.dof = np.array([self.model.joint(name).dofadr[0] for name in robot.joint_names])
        self.continuous = [robot.model.joints[j].nq == 2 for j in range(1, robot.model.njoints)]
        self.identity = not any(self.continuous) and np.array_equal(self.dof, np.arange(robot.n))
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._options: tuple[float, str] | None = None
        # nsmc's integrator names → MuJoCo's; "rosenbrock" (implicit in the joint losses) maps to
        # implicitfast, MuJoCo's counterpart: implicit in the joint damping, the rest explicit
        self.integrators = {
            "rk4": mujoco.mjtIntegrator.mjINT_RK4,
            "euler": mujoco.mjtIntegrator.mjINT_EULER,
            "rosenbrock": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        }

    def switch_payload(self, t: float) -> None:
        """No payload on this plant (refused at construction)."""

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        qpos = np.empty(self.robot.n)
        iq = 0
        for i, continuous in enumerate(self.continuous):
            qpos[i] = math.atan2(q[iq + 1], q[iq]) if continuous else q[iq]
            iq += 2 if continuous else 1
        self.data.qpos[self.dof] = qpos
        self.data.qvel[self.dof] = v

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        if self.identity:
            return self.data.qpos.copy(), self.data.qvel.copy()
        theta, v = self.data.qpos[self.dof], self.data.qvel[self.dof]
        parts = [[math.cos(x), math.sin(x)] if c else [x] for x, c in zip(theta, self.continuous)]
        return np.array([x for p in parts for x in p]), v.copy()

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
        """Advance MuJoCo's state by h [s] with τ held; returns (q, q̇) in Pinocchio's coordinates."""
        if (h, integrator) != self._options:  # MuJoCo's option struct is slow to read: set it once
            self._options = (h, integrator)
            self.model.opt.timestep = h
            self.model.opt.integrator = self.integrators[integrator]
        last = self._last
        if last is None or q is not last[0] or v is not last[1]:
            self.set_state(q, v)
        data = self.data
        if self.identity:
            data.qfrc_applied[:] = tau
            mujoco.mj_step(self.model, data)
            self._last = data.qpos.copy(), data.qvel.copy()
        else:
            data.qfrc_applied[self.dof] = tau
            mujoco.mj_step(self.model, data)
            self._last = self.state()
        return self._last
