"""PD plus gravity compensation (Arimoto): τ = −K_p Δq − K_v Δq̇ + g(q).

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d
    τ  = −K_p Δq − K_v Δq̇ + g(q)

Model-based only through g(q), the generalized gravity of the model handed to ``reset``
(the URDF's own when the experiment says ``nominal = "urdf"``). No feedforward of q̈_d,
so on a moving reference the error does not vanish: it is driven by H q̈_d + C q̇ and
shrinks as K_p grows.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.robots.robot import Robot


@dataclasses.dataclass(frozen=True)
class PDGravityParams:
    """kp [N m/rad] and kv [N m s/rad], per DOF.

    Defaults: about computed torque's kp = 400 [1/s²], kv = 40 [1/s] (closed-loop
    bandwidth ≈ 20 rad/s, critically damped) times the diagonal of planar2's H(q) at the
    paper circle's posture [-0.5, 1.5] (H_11 ≈ 0.81, H_22 ≈ 0.043 kg m²), rounded up; kp_1·0.3
    rad = 105 N m stays inside the 200 N m effort limit for the 0.3 rad start offset.
    """

    kp: float | tuple[float, ...] = gain([350.0, 20.0])
    kv: float | tuple[float, ...] = gain([35.0, 2.0])


class PDGravity(Controller):
    """Joint-space PD with the (nominal) model's gravity torque added."""

    name = "pd_gravity"
    Params = PDGravityParams

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # H_jj s² + K_v s + K_p = H_jj (s + α)(s + ω), the joint's own inertia frozen at the start
        return {"kp": alpha * omega * inertia, "kv": (alpha + omega) * inertia}

    def _reset(self, robot: Robot, t0, q0, v0, ref0: RefSample) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.kp, self.kv = self.gains["kp"], self.gains["kv"]

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        dq = pin.difference(self.model, ref.q, q)  # Δq = q ⊖ q_d
        g = pin.computeGeneralizedGravity(self.model, self.data, q)  # g(q)
        return -self.kp * dq - self.kv * (v - ref.v) + g
