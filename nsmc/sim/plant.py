"""The plant: the robot's exact forward dynamics, integrated over one step with τ held.

``Plant`` is the reference implementation in Python (``pin.aba`` at each RK4 stage, ``q ⊕ h·q̇``
by ``pin.integrate``); ``NativePlant`` runs the very same step in C++ (nsmc/sim/native/plant_step.cpp,
built once per machine by ``nsmc.sim.native_build``), bit for bit the same, about five times
faster on the paper's arm. ``make_plant`` picks the native one when it can be built.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin

from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.sim import native_build
from nsmc.sim.joint_losses import FRICTION_SMOOTHING, joint_losses
from nsmc.sim.scenario import Scenario

INTEGRATORS = ("rk4", "euler")


@dataclasses.dataclass(frozen=True)
class SimOptions:
    """How the plant is integrated.

    Attributes:
        integrator: 'rk4' (default) or 'euler' (semi-implicit: v then q).
        substeps: plant steps per control period (τ held across them); 0 picks the fewest
            that keep the URDF's damping and smoothed friction stable (see ``auto_substeps``).
        saturate: clip τ at the URDF's effort limits (where it gives one).
        friction_smoothing: velocity scale of the tanh that smooths dry friction [rad/s].
        divergence_factor: a speed above this many times the velocity limit is divergence
            (1000 rad/s where the URDF gives no limit).
    """

    integrator: str = "rk4"
    substeps: int = 0
    saturate: bool = True
    friction_smoothing: float = FRICTION_SMOOTHING
    divergence_factor: float = 10.0

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise BadParameter(f"unknown integrator '{self.integrator}'; choose from {', '.join(INTEGRATORS)}")
        if not (isinstance(self.substeps, int) and 0 <= self.substeps <= 10_000):
            raise BadParameter(f"substeps must be an integer from 0 (automatic) to 10000, got {self.substeps!r}")
        if self.friction_smoothing <= 0 or self.divergence_factor <= 0:
            raise BadParameter("friction_smoothing and divergence_factor must be positive")


class Plant:
    """Forward dynamics of the robot plus the effects ``aba`` ignores.

    Any object with the same ``step`` and ``switch_payload`` can stand in for it in
    ``simulate`` (e.g. a MuJoCo model of the same URDF, ``nsmc.sim.peers``).
    """

    def __init__(self, robot: Robot, scenario: Scenario, options: SimOptions) -> None:
        self.robot = robot
        self.model = robot.model
        self.loaded_model = scenario.payload.add_to(robot, robot.model) if scenario.payload else None
        self.payload_on = scenario.payload.t_on if scenario.payload else np.inf
        self.data = self.model.createData()
        self.damping = robot.damping
        self.friction = robot.friction if np.any(robot.friction) else None
        self.v_smooth = options.friction_smoothing
        # Without damping and friction τ goes to aba as it is: skips two array operations
        # per stage (τ − 0·q̇ = τ exactly), a third of a microsecond each.
        self.lossless = self.friction is None and not np.any(self.damping)
        self._factors_h, self._factors = None, (np.zeros(0),)
        self._bind()

    def _bind(self) -> None:
        """``self.forward(q, v, tau)``: the acceleration, with aba bound to the current model
        in the lossless case (a Python method call per RK4 stage is as dear as a small numpy
        operation, and a step is nothing but small operations)."""
        self.forward = functools.partial(pin.aba, self.model, self.data) if self.lossless else self.acceleration

    def switch_payload(self, t: float) -> None:
        """Carry the payload from its pick time on (the model object is swapped once)."""
        if self.loaded_model is not None and t >= self.payload_on and self.model is not self.loaded_model:
            self.model = self.loaded_model
            self.data = self.model.createData()
            self._bind()

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = H⁻¹(τ − damping·q̇ − friction·tanh(q̇/v_s) − C q̇ − g) (``forward`` skips the losses
        when the robot has none)."""
        return pin.aba(self.model, self.data, q, v, tau - joint_losses(self.damping, self.friction, v, self.v_smooth))

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q, q̇) by h [s] with τ held (RK4 stages on the manifold: q ⊕ h·q̇)."""
        model, integrate, f = self.model, pin.integrate, self.forward
        if integrator == "euler":
            v_next = v + h * f(q, v, tau)
            return integrate(model, q, v_next * h), v_next
        half, whole, sixth, two = self._rk4_factors(h, v.size)
        a1 = f(q, v, tau)
        v2 = v + half * a1
        a2 = f(integrate(model, q, half * v), v2, tau)
        v3 = v + half * a2
        a3 = f(integrate(model, q, half * v2), v3, tau)
        v4 = v + whole * a3
        a4 = f(integrate(model, q, whole * v3), v4, tau)
        q_next = integrate(model, q, sixth * (v + two * v2 + two * v3 + v4))
        return q_next, v + sixth * (a1 + two * a2 + two * a3 + a4)

    def _rk4_factors(self, h: float, n: int) -> tuple[np.ndarray, ...]:
        """0.5 h, h, h/6 and 2 as n-vectors, made once per step size.

        An n-vector times an n-vector is the same product as a float times it, element by
        element, but numpy skips converting a Python scalar: about 0.2 µs of the 0.5 µs that
        a small product costs, and an RK4 step has eight of them.
        """
        if h != self._factors_h or n != self._factors[0].size:
            self._factors_h = h
            self._factors = tuple(np.full(n, c) for c in (0.5 * h, h, h / 6.0, 2.0))
        return self._factors


def auto_substeps(robot: Robot, q: np.ndarray, dt: float, friction_smoothing: float) -> int:
    """Fewest plant steps per period with h·ρ ≤ 1, ρ the fastest dissipative rate at q.

    Joint damping d and the tanh friction (slope f / v_s at rest) act like a damper whose
    rate on DOF i is (d_i + f_i / v_s)·(H⁻¹)_ii [1/s]; explicit RK4 (and Euler) lose
    stability when h·ρ grows past about 2, so light wrists with URDF damping need substeps.
    """
    rate_damping = robot.damping + robot.friction / friction_smoothing
    if not np.any(rate_damping):
        return 1
    Minv = pin.computeMinverse(robot.model, robot.model.createData(), q)
    rho = float(np.max(rate_damping * np.diag(Minv)))
    return max(1, int(np.ceil(dt * rho)))


class NativePlant(Plant):
    """``Plant`` with its step in C++: one call per step instead of some thirty.

    The C++ stepper holds a copy of the current model (sent as Pinocchio's own text
    serialisation, which round-trips every double); picking up the payload loads the loaded
    model into the same stepper, so a ``step`` bound before the switch stays valid.
    """

    def __init__(self, robot: Robot, scenario: Scenario, options: SimOptions, module) -> None:
        self._stepper = module.Stepper.__new__(module.Stepper)
        super().__init__(robot, scenario, options)
        self.step = self._stepper.step  # (q, v, tau, h, integrator[, substeps]) -> (q, v)

    def _bind(self) -> None:
        super()._bind()
        self._stepper.__init__(self.model.saveToString(), self.damping, self.friction, self.v_smooth)

    def aba_loop(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, calls: int) -> None:
        """``calls`` aba per row of (q, v, tau) from C++, nothing else (``nsmc bench``'s floor)."""
        self._stepper.aba_loop(q, v, tau, calls)


def make_plant(robot: Robot, scenario: Scenario, options: SimOptions) -> Plant:
    """The native plant when it is available here, else the Python one (same numbers)."""
    module = native_build.plant_module()
    return Plant(robot, scenario, options) if module is None else NativePlant(robot, scenario, options, module)
