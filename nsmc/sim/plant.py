"""The plant: the robot's exact forward dynamics, integrated over one step with τ held.

``Plant`` is the reference implementation in Python (``pin.aba`` at each stage, ``q ⊕ h·q̇``
by ``pin.integrate``); ``NativePlant`` runs the very same step in C++ (nsmc/sim/native/plant_step.cpp,
built once per machine by ``nsmc.sim.native_build``), bit for bit the same without dry friction
(to 1e-12 per step with it: numpy's tanh is not the C library's), about five times faster on
the paper's arm. ``make_plant`` picks the native one when it can be built.

Three integrators (``INTEGRATORS``), and ``"auto"`` to choose between the first two:

- ``rk4``: classic explicit RK4. Explicit in the joint losses too, so a damped or frictional
  light joint needs substeps (``auto_substeps``).
- ``rosenbrock``: ROS2, the second-order, L-stable linearly implicit Rosenbrock-W method of
  Verwer, Spee, Blom & Hundsdorfer (SIAM J. Sci. Comput. 20, 1999), implicit in the joint
  losses only. Their Jacobian ∂(D q̇ + F tanh(q̇/v_s))/∂q̇ is diagonal, J = D + (F/v_s)·sech²(q̇/v_s),
  so the stage matrix H + γhJ is H with γhJ added to the joint armature, and ``aba`` (which
  honours ``model.armature``) does the implicit solve: two ``aba`` per step, no matrix built.
  ROS2 is of order 2 for any W, here W = I + γh H⁻¹J (the rigid-body terms stay explicit).
  Chosen by measurement (docs/speed.md) over a linearly implicit Euler step (one ``aba``;
  diverges on the Z1 circle) and implicit Euler with Newton (three ``aba``; no more accurate).
  Its limit: J is taken at the step's start, so a joint sliding into its friction band can
  jump across it; a light wrist then cycles at about ±0.2 rad/s instead of sticking.
- ``euler``: semi-implicit Euler (q̇ then q), explicit in the losses.

``auto`` is RK4 unless the losses are stiff for it (RK4 would need more than
``RK4_AUTO_MAX_SUBSTEPS`` substeps per period), then ROS2 at ``ROSENBROCK_SUBSTEPS`` per period;
docs/speed.md gives the measurements behind both numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.sim import native_build
from nsmc.sim.joint_losses import FRICTION_SMOOTHING, joint_losses
from nsmc.sim.scenario import Scenario

INTEGRATORS = ("rk4", "euler", "rosenbrock")
#: The ABA's frame convention, in this plant and the C++ one alike: WORLD (Pinocchio 2's
#: algorithm) takes 7 % (planar2) to 17 % (UR5, Panda) fewer instructions per call than
#: Pinocchio's default LOCAL in the wheel's build; the two agree to rounding (≤ 3e-13 of
#: |q̈| on the dev arms and the Kinova). docs/speed.md, "The plant's ABA".
ABA_CONVENTION = pin.Convention.WORLD
#: What ``SimOptions.integrator`` accepts: an integrator, or "auto" (``choose_integration``).
CHOICES = ("auto", *INTEGRATORS)
#: RK4's stability limit on the negative real axis: |1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1 for
#: −2.785 ≤ z ≤ 0; a substep h keeps the loss term's fastest rate ρ at h·ρ within it.
RK4_REAL_LIMIT = 2.785
#: reference postures "auto" checks besides the start state, evenly spaced over the run: the start
#: (0.1 rad or m off q_d(0)) may be far less stiff than the path (gymnasium's kitchen Franka:
#: h·ρ 1.76 at its start, 3.33 at q_d(0); one RK4 step per period blew up at 0.16 s, both laws)
POSTURES_CHECKED = 16
#: "auto" keeps RK4 up to this many substeps per period; beyond, the losses are stiff.
RK4_AUTO_MAX_SUBSTEPS = 4
#: ROS2 steps per control period under "auto" (docs/speed.md: the error against substeps).
ROSENBROCK_SUBSTEPS = 1
#: a ROS2 step halves where a frictional joint's friction changes over the step's first stage by more
#: than this share of it from what the loss Jacobian at the step's start predicts (the step would jump
#: across the tanh band that Jacobian does not see), at most ``BAND_SPLITS`` times (h / 4096)
BAND_TOL = 0.1
BAND_SPLITS = 12
#: γ = 1 + 1/√2 of ROS2 (the L-stable choice).
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: What ``SimOptions.engine`` accepts: the compiled closed loop where it can ("auto"), or one of the two.
ENGINES = ("auto", "python", "compiled")
#: More plant substeps per period than this and simulate says so before the run starts.
MANY_SUBSTEPS = 1000


@dataclasses.dataclass(frozen=True)
class SimOptions:
    """How the plant is integrated.

    Attributes:
        integrator: 'auto' (default: RK4, or ROS2 where the joint losses are stiff for RK4;
            ``choose_integration``), 'rk4', 'rosenbrock' (ROS2, implicit in the losses) or
            'euler' (semi-implicit: v then q).
        substeps: plant steps per control period (τ held across them); 0 picks them: for RK4
            and Euler the fewest that keep the URDF's damping and smoothed friction stable
            (``auto_substeps``), for ROS2 ``ROSENBROCK_SUBSTEPS``.
        saturate: clip τ at the URDF's effort limits (where it gives one).
        friction_smoothing: velocity scale of the tanh that smooths dry friction [rad/s].
        divergence_factor: a speed above this many times the velocity limit is divergence
            (1000 rad/s where the URDF gives no limit).
        engine: 'auto' (default: the compiled closed loop where it knows the law and the
            native build exists, else the Python loop), 'python' or 'compiled'
            (``nsmc.sim.compiled_loop``; the same numbers to about 1e-15 rad).
    """

    integrator: str = "auto"
    substeps: int = 0
    saturate: bool = True
    friction_smoothing: float = FRICTION_SMOOTHING
    divergence_factor: float = 10.0
    engine: str = "auto"

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise BadParameter(f"unknown engine '{self.engine}'; choose from {', '.join(ENGINES)}")
        if self.integrator not in CHOICES:
            raise BadParameter(f"unknown integrator '{self.integrator}'; choose from {', '.join(CHOICES)}")
        if not (isinstance(self.substeps, int) and 0 <= self.substeps <= 10_000):
            raise BadParameter(f"substeps must be an integer from 0 (automatic) to 10000, got {self.substeps!r}")
        if self.friction_smoothing <= 0 or self.divergence_factor <= 0:
            raise BadParameter("friction_smoothing and divergence_factor must be positive")


class Plant:
    """Forward dynamics of the robot plus the effects ``aba`` ignores.

    Any object with the same ``step`` and ``switch_payload`` can stand in for it in
    ``simulate`` (e.g. a MuJoCo model of the same URDF, ``nsmc.sim.peers``); its
    ``integrators``, where it has them, are those "auto" may choose for it.
    """

    integrators: tuple[str, ...] = INTEGRATORS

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
        self.friction_slope = None if self.friction is None else self.friction / self.v_smooth  # F / v_s
        # the scenario's Stribeck term S (F + S e^{−(q̇/v_st)²} at the tanh), None without one
        friction_effect = scenario.friction
        self.stribeck = (
            friction_effect.stribeck_term(robot) if friction_effect is not None and self.friction is not None else None
        )
        self.stribeck_velocity = (
            friction_effect.stribeck_velocity if friction_effect is not None and self.stribeck is not None else 1.0
        )
        self._factors_h: float | None = None
        self._factors: tuple[np.ndarray, ...] = (np.zeros(0),)
        self._bind()

    def _bind(self) -> None:
        """``self.forward(q, v, tau)``: the acceleration, with aba bound to the current model
        in the lossless case (a Python method call per RK4 stage is as dear as a small numpy
        operation, and a step is nothing but small operations). ROS2 changes the armature of
        a model, so it gets a copy of the current one (the robot's own stays as it is)."""
        self.forward: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
        if self.lossless:
            self.forward = functools.partial(pin.aba, self.model, self.data, convention=ABA_CONVENTION)
        else:  # acceleration's sum, over its values and not self (a bound method kept on self is a cycle)
            model, data, damping, friction, v_s = self.model, self.data, self.damping, self.friction, self.v_smooth
            stribeck, v_st = self.stribeck, self.stribeck_velocity
            if stribeck is None:
                self.forward = lambda q, v, tau: pin.aba(
                    model, data, q, v, tau - joint_losses(damping, friction, v, v_s), ABA_CONVENTION
                )
            else:
                self.forward = lambda q, v, tau: pin.aba(
                    model, data, q, v, tau - joint_losses(damping, friction, v, v_s, stribeck, v_st), ABA_CONVENTION
                )
        self.implicit_model = pin.Model(self.model)
        self.armature = self.model.armature.copy()

    def switch_payload(self, t: float) -> None:
        """Carry the payload from its pick time on (the model object is swapped once)."""
        if self.loaded_model is not None and t >= self.payload_on and self.model is not self.loaded_model:
            self.model = self.loaded_model
            self.data = self.model.createData()
            self._bind()

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = H⁻¹(τ − damping·q̇ − friction·tanh(q̇/v_s) − C q̇ − g) (``forward`` skips the losses
        when the robot has none)."""
        losses = joint_losses(self.damping, self.friction, v, self.v_smooth, self.stribeck, self.stribeck_velocity)
        return pin.aba(self.model, self.data, q, v, tau - losses, ABA_CONVENTION)

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q, q̇) by h [s] with τ held (RK4 stages on the manifold: q ⊕ h·q̇)."""
        model, integrate, f = self.model, pin.integrate, self.forward
        if integrator == "rosenbrock":
            return self.rosenbrock_step(q, v, tau, h)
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

    def rosenbrock_step(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, depth: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """One ROS2 step of h, linearly implicit in the joint losses L(q̇) = D q̇ + F tanh(q̇/v_s).

        ROS2 on y = (q, q̇): (I − γhA) k1 = f(y), (I − γhA) k2 = f(y + h k1) − 2 k1,
        y⁺ = y + h (3/2 k1 + 1/2 k2), with A the stiff part of ∂f/∂y only: ∂q̇/∂q̇ = I and
        ∂q̈/∂q̇ = −H⁻¹J, J = ∂L/∂q̇ (diagonal, at the step's start). The rigid-body terms stay
        explicit. Solving with that A, H_γ = H + γhJ (the armature plus γhJ):
            k1_v = H_γ(q)⁻¹ (τ − C q̇ − g − L(q̇))                              aba at (q, q̇)
            k1_q = q̇ + γh k1_v
            q₂ = q ⊕ h k1_q,  q̇₂ = q̇ + h k1_v
            k2_v = H_γ(q₂)⁻¹ (τ − C₂ q̇₂ − g₂ − L(q̇₂) + 2γhJ k1_v) − 2 k1_v      aba at (q₂, q̇₂)
            k2_q = q̇₂ − 2 k1_q + γh k2_v
        H⁻¹ of stage 2 is taken at q₂ (k2 then differs by O(h²), the step by O(h³): still order
        2). The q-rows of A make q take the relaxed speed: where hJ/H → ∞ (a joint stuck in its
        friction) q⁺ = q ⊕ h q̇* with q̇* the quasi-static speed, not the step's start speed.
        The Jacobian at the step's start does not see the friction's tanh band where the step starts
        outside it: a joint pushed against a large dry friction would jump across the band and out
        the other side (a 1e-4 kg m² link with 30 N m of friction: −0.125 → −214 rad/s in one 1 ms
        step, where it creeps at −0.053). So where the first stage's friction change parts from its
        linearisation by more than ``BAND_TOL`` of the friction, the step is two steps of h/2, down
        to ``BAND_SPLITS`` halvings; elsewhere it is one step, the same bits as without the check.
        The C++ step (stepper.hpp) does the same operations in the same order.
        """
        model, data, aba, integrate = self.implicit_model, self.data, pin.aba, pin.integrate
        gh = ROS2_GAMMA * h
        damping, friction, slope = self.damping, self.friction, self.friction_slope
        stribeck, v_st = self.stribeck, self.stribeck_velocity
        if friction is None or slope is None:  # both None or neither (__init__)
            losses, jac = damping * v, damping
        elif stribeck is not None:
            # J's stiff part only: the friction's slope at the tanh, (F + S e) / v_s sech²; the Stribeck
            # fall's own slope, negative, stays explicit (it is no stiffness)
            t = np.tanh(v / self.v_smooth)
            dry = friction + stribeck * np.exp(-((v / v_st) ** 2))
            losses = damping * v + dry * t
            jac = damping + (dry / self.v_smooth) * (1.0 - t * t)
        else:
            t = np.tanh(v / self.v_smooth)
            losses = damping * v + friction * t
            jac = damping + slope * (1.0 - t * t)
        model.armature = self.armature + gh * jac
        k1_v = aba(model, data, q, v, tau - losses, ABA_CONVENTION)
        k1_q = v + gh * k1_v
        v2 = v + h * k1_v
        if friction is not None and depth < BAND_SPLITS:
            dry_now = dry if stribeck is not None else friction
            change = dry_now * (np.tanh(v2 / self.v_smooth) - t)
            if np.any(np.abs(change - (jac - damping) * (v2 - v)) > BAND_TOL * dry_now):
                q_mid, v_mid = self.rosenbrock_step(q, v, tau, 0.5 * h, depth + 1)
                return self.rosenbrock_step(q_mid, v_mid, tau, 0.5 * h, depth + 1)
        q2 = integrate(model, q, h * k1_q)
        tau2 = tau - joint_losses(damping, friction, v2, self.v_smooth, stribeck, v_st) + (2.0 * gh) * (jac * k1_v)
        k2_v = aba(model, data, q2, v2, tau2, ABA_CONVENTION) - 2.0 * k1_v
        k2_q = v2 - 2.0 * k1_q + gh * k2_v
        q_next = integrate(model, q, h * (1.5 * k1_q + 0.5 * k2_q))
        return q_next, v + h * (1.5 * k1_v + 0.5 * k2_v)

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


def auto_substeps(
    robot: Robot,
    q: np.ndarray,
    dt: float,
    friction_smoothing: float,
    integrator: str,
    stribeck: float = 0.0,
    postures: Sequence[np.ndarray] = (),
) -> int:
    """Fewest explicit plant steps per period that keep the joint losses stable at q and at
    every one of ``postures`` (the stiffest of them decides).

    Joint damping d and the tanh friction (slope f / v_s at rest) act like a damper
    J = diag(d + f / v_s). Euler keeps h·ρ ≤ 1 with ρ = max_i J_i (H⁻¹)_ii [1/s] (its limit is
    2; the rule as it always was). RK4 keeps h·ρ ≤ 2.785, its own real-axis stability limit,
    with ρ the largest eigenvalue of H⁻¹J (the fastest decay rate of q̈ = −H⁻¹J q̇, which the
    diagonal underestimates where joints couple).
    """
    rate_damping = robot.damping + (1.0 + stribeck) * robot.friction / friction_smoothing  # the static friction's slope
    if not np.any(rate_damping):
        return 1
    data, root, rho = robot.model.createData(), np.sqrt(rate_damping), 0.0
    for at in (q, *postures):
        Minv = pin.computeMinverse(robot.model, data, at)
        if integrator != "rk4":
            rho = max(rho, float(np.max(rate_damping * np.diag(Minv))))
            continue
        Minv = np.triu(Minv) + np.triu(Minv, 1).T  # computeMinverse fills the upper triangle
        rho = max(rho, float(np.linalg.eigvalsh(root[:, None] * Minv * root[None, :])[-1]))  # eig(H⁻¹J) = eig(√J H⁻¹ √J)
    return max(1, int(np.ceil(dt * rho / (RK4_REAL_LIMIT if integrator == "rk4" else 1.0))))


def choose_integration(
    robot: Robot,
    q: np.ndarray,
    dt: float,
    options: SimOptions,
    stribeck: float = 0.0,
    postures: Sequence[np.ndarray] = (),
) -> tuple[str, int]:
    """(integrator, substeps per period) for a run from q through ``postures`` (the reference's);
    ``options``' own where given; ``stribeck``: the scenario's Stribeck share (the friction's slope
    at rest is (1 + stribeck) F / v_s).

    "auto" is RK4 where its automatic substeps are at most ``RK4_AUTO_MAX_SUBSTEPS``, else ROS2
    (the losses are stiff: RK4 would spend its substeps on stability, not on accuracy).
    """
    integrator, substeps = options.integrator, options.substeps
    rk4 = None  # RK4's own count, found once: "auto" decides by it and then runs it
    if integrator == "auto":
        rk4 = auto_substeps(robot, q, dt, options.friction_smoothing, "rk4", stribeck, postures)
        integrator = "rosenbrock" if rk4 > RK4_AUTO_MAX_SUBSTEPS else "rk4"
    if substeps:
        return integrator, substeps
    if integrator == "rosenbrock":
        return integrator, ROSENBROCK_SUBSTEPS
    if integrator == "rk4" and rk4 is not None:
        return integrator, rk4
    return integrator, auto_substeps(robot, q, dt, options.friction_smoothing, integrator, stribeck, postures)


class NativePlant(Plant):
    """``Plant`` with its step in C++: one call per step instead of some thirty.

    The C++ stepper holds a copy of the current model (sent as Pinocchio's own text
    serialisation, which round-trips every double); picking up the payload loads the loaded
    model into the same stepper, so a ``step`` bound before the switch stays valid.
    """

    def __init__(self, robot: Robot, scenario: Scenario, options: SimOptions, module) -> None:
        self._stepper = module.Stepper.__new__(module.Stepper)
        super().__init__(robot, scenario, options)
        # (q, v, tau, h, integrator[, substeps]) -> (q, v): the C++ method replaces the Python one per instance
        self.step = self._stepper.step  # type: ignore[method-assign]

    def _bind(self) -> None:
        super()._bind()
        self._stepper.__init__(
            self.model.saveToString(),
            self.damping,
            self.friction,
            self.v_smooth,
            ROS2_GAMMA,
            self.stribeck,
            self.stribeck_velocity,
        )

    def aba_loop(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, calls: int) -> None:
        """``calls`` aba per row of (q, v, tau) from C++, nothing else (``nsmc bench``'s floor)."""
        self._stepper.aba_loop(q, v, tau, calls)


def make_plant(robot: Robot, scenario: Scenario, options: SimOptions) -> Plant:
    """The native plant when it is available here, else the Python one (same numbers)."""
    module = native_build.plant_module()
    return Plant(robot, scenario, options) if module is None else NativePlant(robot, scenario, options, module)
