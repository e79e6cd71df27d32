"""Scenario effects the controller does not know about: payload, friction, weak or failing
actuators, disturbances, sensor faults.

All random effects draw from one seeded generator, so a run is reproducible.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.measurement_noise import MeasurementChain
from nsmc.errors import BadParameter, close_matches
from nsmc.robots.frames import frame_id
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
        frame = model.frames[frame_id(model, name)]  # the link, where a joint shares its name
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
    #: the plant's damping and dry friction are ``scale`` × the URDF's (then the extras above)
    scale: float = 1.0
    #: a Stribeck term: the plant's dry friction F (after scale and coulomb) is (1 + ``stribeck``) F
    #: at rest and falls to F above ``stribeck_velocity`` [rad/s or m/s]: F + stribeck F e^{−(q̇/v_st)²}
    stribeck: float = 0.0
    stribeck_velocity: float = 0.05

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and self.scale >= 0):
            raise BadParameter(f"friction scale must be >= 0 (1: the URDF's losses), got {self.scale}")
        if not (np.isfinite(self.stribeck) and self.stribeck >= 0):
            raise BadParameter(f"friction stribeck must be >= 0 (a share of the dry friction), got {self.stribeck}")
        if not (np.isfinite(self.stribeck_velocity) and self.stribeck_velocity > 0):
            raise BadParameter(f"friction stribeck_velocity must be > 0 [rad/s], got {self.stribeck_velocity}")

    def stribeck_term(self, robot: Robot) -> np.ndarray | None:
        """S per DOF [N m] of the plant ``robot`` (this friction already added): stribeck × its dry
        friction, or None where there is none."""
        if not self.stribeck or not np.any(robot.friction):
            return None
        return self.stribeck * robot.friction

    def add_to(self, robot: Robot) -> Robot:
        """The robot with its damping and dry friction scaled by ``scale`` and this friction added."""
        viscous = per_dof(self.viscous, robot.n, "friction viscous", minimum=0.0)
        coulomb = per_dof(self.coulomb, robot.n, "friction coulomb", minimum=0.0)
        model = robot.model.copy()
        if self.scale != 1.0:
            model.damping = self.scale * model.damping
            model.upperDryFrictionLimit = self.scale * model.upperDryFrictionLimit
            model.lowerDryFrictionLimit = self.scale * model.lowerDryFrictionLimit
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

    kind 'step' is on for t_on <= t < t_off; 'sine' is magnitude·sin(2π f (t − t_on)) there
    (an experiment file's f above the Nyquist frequency 1/(2 dt) of its control period is refused).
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


#: The finest encoder step taken [rad or m]: 2^42 counts per revolution. Below it a step is
#: no sensor, and the quantiser's u/step overflows.
FINEST_QUANTUM = 1e-12

VELOCITY_SENSING = ("measured", "finite_difference", "filtered")


@dataclasses.dataclass(frozen=True)
class Sensing:
    """How the controller measures the state.

    Attributes:
        q_noise, v_noise: standard deviation of white noise on q [rad] and q̇ [rad/s].
        resolution: encoder quantisation step [rad or m] on every joint (0: none, or the
            two keys below); a step finer than ``FINEST_QUANTUM`` (1e-12) is refused.
        counts_per_revolution: an encoder of this many counts per revolution on every revolute
            joint (step 2π/counts rad), where ``resolution`` is 0; linear_resolution: the step
            of a prismatic joint's encoder [m] there.
        velocity: 'measured' (true q̇ plus noise), 'finite_difference' (backward difference
            of the measured q, as on an arm with encoders only) or 'filtered' (that difference
            through a first-order low-pass of cutoff ``velocity_cutoff`` [Hz]).
        delay: the measurement reaches the law this many control periods late (0: at once).
        seed: of the noise generator.
    """

    q_noise: float = 0.0
    v_noise: float = 0.0
    resolution: float = 0.0
    counts_per_revolution: int = 0
    linear_resolution: float = 0.0
    velocity: str = "measured"
    velocity_cutoff: float = 200.0
    delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.q_noise, self.v_noise, self.resolution, self.linear_resolution, self.counts_per_revolution) < 0:
            raise BadParameter(
                "sensing q_noise, v_noise, resolution, counts_per_revolution and linear_resolution must be non-negative"
            )
        for key in ("resolution", "linear_resolution"):
            step = getattr(self, key)
            if 0 < step < FINEST_QUANTUM:
                raise BadParameter(
                    f"sensing {key} = {step:g} is finer than any encoder (at least {FINEST_QUANTUM:g} rad or m, or 0 for none)"
                )
        if self.counts_per_revolution > 2 * np.pi / FINEST_QUANTUM:
            raise BadParameter(
                f"sensing counts_per_revolution = {self.counts_per_revolution} is finer than any encoder (step below {FINEST_QUANTUM:g} rad)"
            )
        if self.velocity not in VELOCITY_SENSING:
            raise BadParameter(f"unknown velocity sensing '{self.velocity}'; choose from {', '.join(VELOCITY_SENSING)}")
        if not (np.isfinite(self.velocity_cutoff) and self.velocity_cutoff > 0):
            raise BadParameter(f"sensing velocity_cutoff must be > 0 [Hz], got {self.velocity_cutoff}")
        if not (isinstance(self.delay, int) and 0 <= self.delay <= 100):
            raise BadParameter(f"sensing delay must be a whole number of control periods in 0..100, got {self.delay!r}")

    @property
    def quantised(self) -> bool:
        return bool(self.resolution or self.counts_per_revolution or self.linear_resolution)

    @property
    def ideal(self) -> bool:
        return self.q_noise == 0 and self.v_noise == 0 and not self.quantised and self.velocity == "measured" and not self.delay

    def steps(self, robot: Robot) -> np.ndarray:
        """The quantisation step per DOF [rad or m] (0: not quantised)."""
        if self.resolution:
            return np.full(robot.n, float(self.resolution))
        angular = 2 * np.pi / self.counts_per_revolution if self.counts_per_revolution else 0.0
        return np.where(robot.prismatic, float(self.linear_resolution), angular)

    def measurement_chain(self, robot: Robot, dt: float) -> MeasurementChain | None:
        """What the gain rule is told about the quantisation noise in the velocity the law reads:
        the encoders' quantum and the chain's velocity filter, where the velocity is differenced
        from quantised positions (None otherwise: the rule then sizes nothing on it)."""
        if not self.quantised or self.velocity not in ("finite_difference", "filtered"):
            return None
        cutoff = self.velocity_cutoff if self.velocity == "filtered" else None
        return MeasurementChain(self.steps(robot), dt, cutoff)

    def lag(self, dt: float) -> float:
        """The lag [s] this sensing adds to the velocity loop beyond sampling: the delay's
        d·T and the velocity filter's time constant 1/(2π f_c)."""
        filtered = 1.0 / (2 * np.pi * self.velocity_cutoff) if self.velocity == "filtered" else 0.0
        return self.delay * dt + filtered


@dataclasses.dataclass(frozen=True)
class Actuation:
    """What the actuators do to the torque the law commands (the simulated plant's write).

    Attributes:
        torque_noise: white noise added to the applied torque, its standard deviation a share
            of each joint's effort limit (joints without a finite limit get none), one draw per
            control period; current_lag: the time constant [s] of a first-order current loop
            between the command and the torque (0: at once); seed: of the noise generator.
    """

    torque_noise: float = 0.0
    current_lag: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.torque_noise) and self.torque_noise >= 0):
            raise BadParameter(f"actuation torque_noise must be >= 0 (a share of the effort limit), got {self.torque_noise}")
        if not (np.isfinite(self.current_lag) and self.current_lag >= 0):
            raise BadParameter(f"actuation current_lag must be >= 0 [s], got {self.current_lag}")

    @property
    def ideal(self) -> bool:
        return self.torque_noise == 0 and self.current_lag == 0


class CurrentLoop:
    """τ_a' = (τ − τ_a)/τ_c over each substep h, τ held: the exact solution, τ_a ← τ + (τ_a − τ) e^{−h/τ_c},
    and the torque the substep applies, its mean over the substep."""

    def __init__(self, time_constant: float, h: float, n: int) -> None:
        self.decay = float(np.exp(-h / time_constant))
        self.mean = time_constant / h * (1.0 - self.decay)  # (1/h) ∫₀ʰ e^{−s/τ_c} ds
        self.state = np.zeros(n)

    def advance(self, tau: np.ndarray) -> np.ndarray:
        """The mean torque of the next substep with the command ``tau``; the state moves to its end."""
        gap = self.state - tau
        applied = tau + self.mean * gap
        self.state = tau + self.decay * gap
        return applied


class TorqueNoise:
    """One draw per control period: N(0, (share × effort limit)²) per joint with a finite limit."""

    def __init__(self, robot: Robot, share: float, seed: int) -> None:
        limit = robot.effort_limit
        self.scale = np.where(np.isfinite(limit), share * np.where(np.isfinite(limit), limit, 0.0), 0.0)
        self.rng = np.random.default_rng(seed)

    def draw(self) -> np.ndarray:
        return self.scale * self.rng.standard_normal(self.scale.size)


#: Named scenarios: a file's [scenario] preset = "NAME" starts from these tables, its own keys on top.
PRESETS: dict[str, dict[str, dict]] = {
    "realistic": {
        # 17-bit encoders (2^17 counts per revolution), 1 µm on prismatic joints; the velocity a
        # backward difference filtered at 200 Hz; the measurement one period late
        "sensing": {
            "counts_per_revolution": 2**17,
            "linear_resolution": 1e-6,
            "velocity": "filtered",
            "velocity_cutoff": 200.0,
            "delay": 1,
        },
        # torque noise 0.5 % of the effort limit, a 1 ms current loop
        "actuation": {"torque_noise": 0.005, "current_lag": 1e-3},
        # the plant's Coulomb and viscous friction 1.3× the URDF's, its static friction 1.5× the
        # Coulomb friction, falling to it above 0.05 rad/s (Stribeck)
        "friction": {"scale": 1.3, "stribeck": 0.5, "stribeck_velocity": 0.05},
    }
}


def with_scenario_preset(doc: dict, name: str) -> dict:
    """An experiment document whose [scenario] starts from the preset ``name`` (``--scenario``):
    the file's own [scenario] keys still win; a preset the file names itself is replaced."""
    out = dict(doc)
    own = out.get("scenario", {})
    out["scenario"] = {**own, "preset": name} if isinstance(own, dict) else own
    return out


def with_preset(doc: dict) -> dict:
    """A [scenario] table with its ``preset``'s tables under its own keys (a file's keys win,
    key by key within a table); unknown presets are a BadParameter naming the choices."""
    name = doc.get("preset")
    if name is None:
        return dict(doc)
    if name not in PRESETS:
        raise BadParameter(
            f"unknown scenario preset '{name}'{close_matches(str(name), list(PRESETS))}; presets: {', '.join(PRESETS)}"
        )
    out = {k: v for k, v in doc.items() if k != "preset"}
    for table, keys in PRESETS[name].items():
        own = out.get(table, {})
        out[table] = {**keys, **own} if isinstance(own, dict) else own
    return out


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Everything the plant does that the controller is not told about."""

    payload: Payload | None = None
    friction: Friction | None = None
    torque_limit: float | tuple[float, ...] | None = None
    actuator_faults: tuple[ActuatorFault, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()
    sensing: Sensing = Sensing()
    actuation: Actuation = Actuation()
    #: a named preset (``PRESETS``) the file's tables start from; resolved when the file is read
    preset: str | None = None

    def loop_lag(self, dt: float) -> float:
        """The lag [s] the sensing and actuation chain adds to a velocity loop sampled at ``dt``:
        the measurement delay, the velocity filter's and the current loop's time constants."""
        return self.sensing.lag(dt) + self.actuation.current_lag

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
    """Turns the true state into what the controller reads: noise, quantisation, the velocity
    (measured, differenced or differenced and filtered), then the delay. One sensor per run:
    every law of an experiment gets its own, built the same way, so all read the same values."""

    def __init__(self, robot: Robot, sensing: Sensing, dt: float) -> None:
        self.model = robot.model
        self.sensing = sensing
        self.dt = dt
        self.rng = np.random.default_rng(sensing.seed)
        self.origin = pin.neutral(robot.model)
        self.previous_q: np.ndarray | None = None
        self.step = sensing.steps(robot) if sensing.quantised else None
        self._scalar_step = bool(sensing.resolution)  # the compiled loop's one step for every joint
        # first-order low-pass of the differenced velocity, discretised exactly at T
        self.blend = 1.0 - float(np.exp(-2 * np.pi * sensing.velocity_cutoff * dt))
        self.v_filtered: np.ndarray | None = None
        self.queue: list[tuple[np.ndarray, np.ndarray]] = []

    def measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.sensing
        if s.ideal:
            return q, v
        n = self.model.nv
        u = pin.difference(self.model, self.origin, q)
        if s.q_noise:
            u = u + self.rng.normal(0.0, s.q_noise, n)
        if self.step is not None:
            if self._scalar_step:
                u = np.round(u / s.resolution) * s.resolution
            else:
                step = self.step
                u = np.where(step > 0, np.round(u / np.where(step > 0, step, 1.0)) * step, u)
        q_meas = pin.integrate(self.model, self.origin, u)
        if s.velocity in ("finite_difference", "filtered"):
            prev = q_meas if self.previous_q is None else self.previous_q
            v_meas = pin.difference(self.model, prev, q_meas) / self.dt
            if s.velocity == "filtered":
                # v_f ← v_f + (1 − e^{−2π f_c T})(v_fd − v_f), starting from the first difference (0)
                self.v_filtered = v_meas if self.v_filtered is None else self.v_filtered + self.blend * (v_meas - self.v_filtered)
                v_meas = self.v_filtered
        else:
            v_meas = v + self.rng.normal(0.0, s.v_noise, n) if s.v_noise else v
        self.previous_q = q_meas
        if s.delay:  # the law reads the measurement of d periods ago (the first one until then)
            self.queue.append((q_meas, v_meas))
            if len(self.queue) > s.delay + 1:
                self.queue.pop(0)
            return self.queue[0]
        return q_meas, v_meas
