"""Computed torque: τ = H(q)(q̈_d − K_v Δq̇ − K_p Δq) + C(q, q̇) q̇ + g(q) + D q̇ + F tanh(q̇/v_s).

The last two terms compensate the joint damping D and dry friction F the model declares
(``rnea`` knows neither), with the simulator's default smoothing v_s = 0.02 rad/s.

Model-based: H, C q̇ + g come from the model handed to ``reset``, which is the URDF's own only
when the experiment says ``nominal = "urdf"``; otherwise a nominal model with the stated
errors (nsmc.sim.nominal).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.robots.robot import Robot
from nsmc.sim.joint_losses import joint_losses


@dataclasses.dataclass(frozen=True)
class ComputedTorqueParams:
    """kp [1/s²] and kv [1/s]: the error dynamics Δq̈ + K_v Δq̇ + K_p Δq = 0."""

    kp: float | tuple[float, ...] = gain(400.0)
    kv: float | tuple[float, ...] = gain(40.0)


class ComputedTorque(Controller):
    """Feedback linearisation with the (nominal) model's inverse dynamics."""

    name = "computed_torque"
    Params = ComputedTorqueParams

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # s² + K_v s + K_p = (s + α)(s + ω)
        return {"kp": alpha * omega, "kv": alpha + omega}

    def _reset(self, robot: Robot, t0, q0, v0, ref0: RefSample) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.kp, self.kv = self.gains["kp"], self.gains["kv"]
        self.damping = robot.damping
        self.friction = robot.friction if np.any(robot.friction) else None
        self.lossless = self.friction is None and not np.any(self.damping)  # skip adding D q̇ = 0

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        dq = pin.difference(self.model, ref.q, q)
        a_cmd = ref.a - self.kv * (v - ref.v) - self.kp * dq
        # H a_cmd + C q̇ + g, plus the D q̇ + F tanh(q̇/v_s) that rnea leaves out
        tau = pin.rnea(self.model, self.data, q, v, a_cmd)
        return tau if self.lossless else tau + joint_losses(self.damping, self.friction, v)
