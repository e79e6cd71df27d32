"""Scenario effects the controller does not know about: payload, friction, weak or failing
actuators, disturbances, sensor faults.

All random effects draw from one seeded generator, so a run is reproducible.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.errors import BadParameter, close_matches
from nsmc.robots.robot import Robot


def per_dof(value, n: int, what: str, minimum: float | None = None) -> np.ndarray:
    """``value`` as an (n,) array: a scalar broadcasts, a list needs n finite entries >= minimum."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise BadParameter(f"{what} needs 1 or {n} values (n = {n}), got {arr.size}")
    if not np.all(np.isfinite(arr)) or (minimum is not None and np.any(arr < minimum)):
        bound = "" if minimum is None else f" and >= {minimum:g}"
        raise BadParameter(f"{what} must be finite{bound}, got {arr.tolist()}")
    return arr


@dataclasses.dataclass(frozen=True)
class Payload:
    """A rigid load fixed to a frame from time ``t_on`` on.

    Attributes:
        mass: [kg]; com: centre of mass in the frame [m]; inertia: principal moments about
        the centre of mass along the frame's axes [kg m²] (a point mass by default);
        frame: where it is held (default: the end-effector frame); t_on: when it is picked [s].
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: str | None = None
    t_on: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass >= 0):  # 0: no load (a sweep may start there)
            raise BadParameter(f"payload mass must be >= 0 [kg], got {self.mass}")
        if len(self.com) != 3 or len(self.inertia) != 3 or min(self.inertia) < 0:
            raise BadParameter("payload com needs 3 values [m] and inertia 3 non-negative moments [kg m^2]")

    def add_to(self, robot: Robot, model: pin.Model) -> pin.Model:
        """A copy of ``model`` whose body carrying ``frame`` also carries this payload."""
        name = self.frame or robot.ee_frame
        if not model.existFrame(name):
            frames = [f.name for f in model.frames]
            raise BadParameter(f"payload frame '{name}' does not exist in {robot.name}{close_matches(name, frames)}")
        frame = model.frames[model.getFrameId(name)]
        loaded = model.copy()
        body = pin.Inertia(self.mass, np.asarray(self.com, dtype=float), np.diag(self.inertia))
        loaded.inertias[frame.parentJoint] = loaded.inertias[frame.parentJoint] + frame.placement.act(body)
        return loaded


@dataclasses.dataclass(frozen=True)
class Friction:
    """Joint friction of the plant beyond what its URDF declares (worn gears, seals).

    Attributes:
        viscous: extra damping per DOF [N m s/rad]; coulomb: extra dry friction [N m]
        (scalars broadcast). The simulator adds them to the plant only; a controller's
        model, "urdf" included, keeps the URDF's values.
    """

    viscous: float | tuple[float, ...] = 0.0
    coulomb: float | tuple[float, ...] = 0.0

    def add_to(self, robot: Robot) -> Robot:
        """The robot with this friction added to its model's damping and dry friction."""
        viscous = per_dof(self.viscous, robot.n, "friction viscous", minimum=0.0)
        coulomb = per_dof(self.coulomb, robot.n, "friction coulomb", minimum=0.0)
        model = robot.model.copy()
        model.damping = model.damping + viscous
        model.upperDryFrictionLimit = model.upperDryFrictionLimit + coulomb
        model.lowerDryFrictionLimit = model.lowerDryFrictionLimit - coulomb
        return robot.copy_with_model(model)


@dataclasses.dataclass(frozen=True)
class ActuatorFault:
    """Joint ``joint`` (name or DOF index) delivers ``gain`` × its torque for ``duration`` [s]
    from ``t_on`` [s]; gain 0 (the default) is a dead actuator, e.g. a drive that trips."""

    joint: int | str
    t_on: float
    duration: float
    gain: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration > 0 and np.isfinite(self.t_on) and 0 <= self.gain <= 1):
            raise BadParameter(f"actuator fault needs duration > 0, a finite t_on and 0 <= gain <= 1, got {self}")

    def dof(self, robot: Robot) -> int:
        """The DOF index of ``joint``."""
        if isinstance(self.joint, str):
            if self.joint not in robot.dof_names:
                raise BadParameter(
                    f"actuator fault on unknown joint '{self.joint}'{close_matches(self.joint, robot.dof_names)}; "
                    f"joints: {', '.join(robot.dof_names)}"
                )
            return robot.dof_names.index(self.joint)
        if not 0 <= self.joint < robot.n:
            raise BadParameter(f"actuator fault on DOF {self.joint}: {robot.name} has DOFs 0..{robot.n - 1}")
        return int(self.joint)


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """External joint torque: ``magnitude`` [N m] per DOF (scalar broadcasts).

    kind 'step' is on for t_on <= t < t_off; 'sine' is magnitude·sin(2π f (t − t_on)) there.
    """

    magnitude: float | tuple[float, ...]
    kind: str = "step"
    t_on: float = 0.0
    t_off: float = np.inf
    frequency: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("step", "sine"):
            raise BadParameter(f"unknown disturbance kind '{self.kind}'; choose from step, sine")

    def profile(self, t: np.ndarray, n: int) -> np.ndarray:
        """Torque at each time, shape (len(t), n)."""
        mag = per_dof(self.magnitude, n, "disturbance magnitude")
        on = ((t >= self.t_on) & (t < self.t_off)).astype(float)
        shape = on if self.kind == "step" else on * np.sin(2 * np.pi * self.frequency * (t - self.t_on))
        return shape[:, None] * mag[None, :]


@dataclasses.dataclass(frozen=True)
class Sensing:
    """How the controller measures the state.

    Attributes:
        q_noise, v_noise: standard deviation of white noise on q [rad] and q̇ [rad/s].
        resolution: encoder quantisation step [rad] (0: none).
        velocity: 'measured' (true q̇ plus noise) or 'finite_difference' (backward difference
            of the measured q, as on an arm with encoders only).
        seed: of the noise generator.
    """

    q_noise: float = 0.0
    v_noise: float = 0.0
    resolution: float = 0.0
    velocity: str = "measured"
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.q_noise, self.v_noise, self.resolution) < 0:
            raise BadParameter("sensing q_noise, v_noise and resolution must be non-negative")
        if self.velocity not in ("measured", "finite_difference"):
            raise BadParameter(f"unknown velocity sensing '{self.velocity}'; choose from measured, finite_difference")

    @property
    def ideal(self) -> bool:
        return self.q_noise == 0 and self.v_noise == 0 and self.resolution == 0 and self.velocity == "measured"


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Everything the plant does that the controller is not told about."""

    payload: Payload | None = None
    friction: Friction | None = None
    torque_limit: float | tuple[float, ...] | None = None
    actuator_faults: tuple[ActuatorFault, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()
    sensing: Sensing = Sensing()

    def check(self, robot: Robot) -> None:
        """BadParameter unless every effect fits ``robot``: the payload's frame, the faulty
        joints, the sizes and signs of friction, torque limits and disturbances."""
        if self.payload is not None:
            self.payload.add_to(robot, robot.model)
        if self.friction is not None:
            self.friction.add_to(robot)
        for fault in self.actuator_faults:
            fault.dof(robot)
        self.torque_limits(robot, True)
        self.disturbance_torque(np.zeros(1), robot.n)

    def torque_limits(self, robot: Robot, saturate: bool) -> np.ndarray:
        """|τ| the actuators deliver per DOF [N m]: the URDF's effort limits (when ``saturate``),
        lowered to ``torque_limit`` for actuators weaker than the file says (always applied)."""
        limit = robot.effort_limit if saturate else np.full(robot.n, np.inf)
        if self.torque_limit is None:
            return limit
        weak = per_dof(self.torque_limit, robot.n, "torque_limit")
        if not np.all(weak > 0):
            raise BadParameter(f"torque_limit must be positive, got {weak.tolist()}")
        return np.minimum(limit, weak)

    def actuator_gains(self, t: np.ndarray, robot: Robot) -> np.ndarray | None:
        """Per time and DOF, the fraction of its torque each actuator delivers; None if all."""
        if not self.actuator_faults:
            return None
        gains = np.ones((t.size, robot.n))
        for fault in self.actuator_faults:
            on = (t >= fault.t_on - 1e-12) & (t < fault.t_on + fault.duration - 1e-12)
            gains[on, fault.dof(robot)] *= fault.gain
        return gains

    def disturbance_torque(self, t: np.ndarray, n: int) -> np.ndarray:
        """Sum of all disturbance profiles, shape (len(t), n)."""
        total = np.zeros((t.size, n))
        for d in self.disturbances:
            total += d.profile(t, n)
        return total


class Sensor:
    """Turns the true state into what the controller reads (noise, quantisation, FD velocity)."""

    def __init__(self, robot: Robot, sensing: Sensing, dt: float) -> None:
        self.model = robot.model
        self.sensing = sensing
        self.dt = dt
        self.rng = np.random.default_rng(sensing.seed)
        self.origin = pin.neutral(robot.model)
        self.previous_q: np.ndarray | None = None

    def measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.sensing
        if s.ideal:
            return q, v
        n = self.model.nv
        u = pin.difference(self.model, self.origin, q)
        if s.q_noise:
            u = u + self.rng.normal(0.0, s.q_noise, n)
        if s.resolution:
            u = np.round(u / s.resolution) * s.resolution
        q_meas = pin.integrate(self.model, self.origin, u)
        if s.velocity == "finite_difference":
            prev = q_meas if self.previous_q is None else self.previous_q
            v_meas = pin.difference(self.model, prev, q_meas) / self.dt
        else:
            v_meas = v + self.rng.normal(0.0, s.v_noise, n) if s.v_noise else v
        self.previous_q = q_meas
        return q_meas, v_meas
