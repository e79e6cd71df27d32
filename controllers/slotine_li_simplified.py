"""Simplified Slotine–Li: the regressor with q̇ in both velocity slots (kept for comparison).

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d
    S_r = Δq̇ + Λ Δq = q̇ − q̇_r
    q̇_r = q̇_d − Λ Δq,  q̈_r = q̈_d − Λ Δq̇
    Y_r = Y(q, q̇, q̈_r)              (pin.computeJointTorqueRegressor)
    τ   = Y_r π̂ − K_d S_r
    dπ̂/dt = −Γ Y_rᵀ S_r              (forward Euler over each control period)

Simplification: Pinocchio's regressor takes a single velocity, so Y_r π = H q̈_r + C(q, q̇) q̇
+ g rather than Slotine–Li's H q̈_r + C(q, q̇) q̇_r + g; q̇ fills both velocity slots. The two
differ by C(q, q̇) S_r, which vanishes on the surface but breaks the passivity argument of the
law (docs/head-to-head.md). The law itself is ``slotine_li``
(controllers/slotine_li.py); this variant stays only to show the difference.

π̂ stacks each moving body's 10 dynamic parameters (m, m c, I in Pinocchio's
``Inertia.toDynamicParameters`` order, the regressor's column order) and starts at those of
the model handed to ``reset`` (the nominal model; the URDF's own with nominal = "urdf").
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.control.regressor import dynamic_parameters
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot


@dataclasses.dataclass(frozen=True)
class SlotineLiSimplifiedParams:
    """surface_rate: Λ [1/s]; kd: K_d [N m s/rad]; gamma: adaptation gain Γ (one scalar times the
    identity on π; π mixes kg, kg m, kg m², so it is a compromise).

    The defaults are planar2's on the paper circle (docs/head-to-head.md, "The baselines'
    defaults"): a fast S_r loop, because the gradient law adapts slowly on a reference that
    excites π little.
    """

    surface_rate: float | tuple[float, ...] = gain(10.0)
    kd: float | tuple[float, ...] = gain([150.0, 8.0])
    gamma: float = 0.01


class SlotineLiSimplified(Controller):
    """τ = Y_r π̂ − K_d S_r with the gradient law dπ̂/dt = −Γ Y_rᵀ S_r."""

    name = "slotine_li_simplified"
    Params = SlotineLiSimplifiedParams
    #: old name, kept working: the NSMC's lam is a tanh slope, not Λ
    renamed = {"lam": "surface_rate"}

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # With π̂ exact, H Ṡ_r = −K_d S_r and S_r = Δq̇ + ΛΔq: the same poles as the NSMC
        return {"surface_rate": alpha, "kd": omega * inertia}

    def _reset(self, robot: Robot, t0: float, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> None:
        gamma = self.params.gamma
        if not (np.isfinite(gamma) and gamma >= 0):
            raise BadParameter(f"controller '{self.name}': gamma must be >= 0 (0: no adaptation), got {gamma}")
        self.model = robot.model
        self.data = robot.model.createData()
        self.surface_rate, self.kd = self.gains["surface_rate"], self.gains["kd"]
        self.pi_hat = dynamic_parameters(robot.model)  # π̂(t0): the nominal model's π
        self.pi0 = self.pi_hat.copy()
        self._pending: tuple[float, np.ndarray, np.ndarray] | None = None

    def regressor(self, q: np.ndarray, v: np.ndarray, ref: RefSample) -> tuple[np.ndarray, np.ndarray]:
        """Y_r = Y(q, q̇, q̈_r) and S_r for the measured state and reference sample."""
        dq = pin.difference(self.model, ref.q, q)
        dv = v - ref.v
        S_r = dv + self.surface_rate * dq  # S_r = Δq̇ + ΛΔq
        a_r = ref.a - self.surface_rate * dv  # q̈_r = q̈_d − ΛΔq̇
        Y_r = pin.computeJointTorqueRegressor(self.model, self.data, q, v, a_r)  # q̇ in the velocity slot
        return Y_r, S_r

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        self._advance(t)
        Y_r, S_r = self.regressor(q, v, ref)
        tau = Y_r @ self.pi_hat - self.kd * S_r  # τ = Y_r π̂ − K_d S_r
        self._pending = (t, Y_r, S_r)
        return tau

    def _advance(self, t: float) -> None:
        """Forward Euler over the period that just ended: π̂ −= T Γ Y_rᵀ S_r."""
        if self._pending is None:
            return
        t_prev, Y_r, S_r = self._pending
        self.pi_hat -= (t - t_prev) * self.params.gamma * (Y_r.T @ S_r)
        self._pending = None
