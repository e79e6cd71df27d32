"""Computed torque with integral action (PID computed torque).

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d, z = ∫ Δq dt
    τ  = H(q)(q̈_d − K_v Δq̇ − K_p Δq − K_i z) + C(q, q̇) q̇ + g(q) + D q̇ + F tanh(q̇/v_s)

With the model exact the error obeys Δq⃛ + K_v Δq̈ + K_p Δq̇ + K_i Δq = 0 per joint; a
constant model error (an unknown payload held still, a constant disturbance) is then
rejected by z, which plain computed torque leaves as a steady error.

Conditional integration (clamping): z_j is held while the command τ_j is at or beyond its
limit and integrating would push it further (−Δq_j has τ_j's sign, K_i z enters the command
with a minus sign), so z does not wind up while the actuator saturates. The limits are
``tau_max`` or, where 0, the effort limits of the model given to ``reset`` (the URDF's).

Model-based like computed torque: H, C q̇ + g from the model handed to ``reset``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.robots.robot import Robot
from nsmc.sim.joint_losses import joint_losses


@dataclasses.dataclass(frozen=True)
class ComputedTorqueIntegralParams:
    """kp [1/s²], kv [1/s], ki [1/s³]: Δq⃛ + K_v Δq̈ + K_p Δq̇ + K_i Δq = 0; tau_max [N m]:
    the limits of the clamping (0: the model's effort limits).

    Defaults: poles (s + 20)²(s + 20), computed torque's usual kp = 400, kv = 40 made cubic.
    """

    kp: float | tuple[float, ...] = gain(1200.0)
    kv: float | tuple[float, ...] = gain(60.0)
    ki: float | tuple[float, ...] = gain(8000.0)
    tau_max: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")


class ComputedTorqueIntegral(Controller):
    """Feedback linearisation with the (nominal) model's inverse dynamics and an error integral."""

    name = "computed_torque_integral"
    Params = ComputedTorqueIntegralParams

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # s³ + K_v s² + K_p s + K_i = (s + α)²(s + ω): the position pole α doubled by the integral
        return {"kp": alpha**2 + 2 * alpha * omega, "kv": 2 * alpha + omega, "ki": alpha**2 * omega}

    def _reset(self, robot: Robot, t0, q0, v0, ref0: RefSample) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        g = self.gains
        self.kp, self.kv, self.ki = g["kp"], g["kv"], g["ki"]
        self.tau_max = np.where(g["tau_max"] > 0, g["tau_max"], robot.effort_limit)
        self.damping = robot.damping
        self.friction = robot.friction if np.any(robot.friction) else None
        self.lossless = self.friction is None and not np.any(self.damping)
        self.z = np.zeros(robot.n)  # ∫ Δq dt
        self._pending: tuple[float, np.ndarray] | None = None

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        self._advance(t)
        dq = pin.difference(self.model, ref.q, q)
        a_cmd = ref.a - self.kv * (v - ref.v) - self.kp * dq - self.ki * self.z
        tau = pin.rnea(self.model, self.data, q, v, a_cmd)
        if not self.lossless:
            tau = tau + joint_losses(self.damping, self.friction, v)
        # clamping: hold z_j while τ_j saturates and integrating Δq_j would drive it further
        winding = (np.abs(tau) >= self.tau_max) & (-dq * tau > 0)
        self._pending = (t, np.where(winding, 0.0, dq))
        return tau

    def _advance(self, t: float) -> None:
        """Forward Euler over the period that just ended: z += T Δq (held joints add 0)."""
        if self._pending is None:
            return
        t_prev, dq = self._pending
        self.z += (t - t_prev) * dq
        self._pending = None
