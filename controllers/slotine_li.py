"""Slotine–Li adaptive control (the paper's Remark 2: regressor known, parameters estimated).

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d
    q̇_r = q̇_d − Λ Δq,  q̈_r = q̈_d − Λ Δq̇
    S_r = q̇ − q̇_r = Δq̇ + Λ Δq
    Y_r = Y(q, q̇, q̇_r, q̈_r):  Y_r π = H(q) q̈_r + C(q, q̇) q̇_r + g(q)   (nsmc.control.regressor)
    τ   = Y_r π̂ − K_d S_r
    dπ̂/dt = −Γ Y_rᵀ S_r              (forward Euler over each control period)
    |π̂_i − π̂_i(0)| ≤ b s_i           (only with bound b > 0: projection onto a box)

C is the Christoffel-consistent matrix (Ḣ − 2C skew), so with π̃ = π̂ − π the closed loop
H Ṡ_r + C S_r + K_d S_r = Y_r π̃ makes V = ½ S_rᵀ H S_r + ½ π̃ᵀ Γ⁻¹ π̃ non-increasing,
V̇ = −S_rᵀ K_d S_r, for every Γ > 0 (the passivity argument of the law).

Γ = γ diag(s²), with s the scale of each parameter in its own unit from the model handed to
``reset`` (``parameter_scales``: mass, mass × length, mass × length² of each body): the gain
γ on the dimensionless parameters π_i / s_i. π̂ starts at the model's π (the nominal model;
the URDF's own with nominal = "urdf").

Projection (``bound`` > 0): after each update π̂ is clipped to the box π̂(0) ± b s. With Γ
diagonal this is the projection in Γ⁻¹'s metric, so when the true π lies in the box it only
shortens π̃ and V stays non-increasing. It matters for a start far off the reference: the
transient (S_r ≈ Λ Δq(0)) is the largest excitation of the run, and with the high Γ that the
slow reference needs to adapt quickly it throws π̂ far off (V allows |π̃_i / s_i|² up to
2γV(0)), from where it recovers slowly.

The older variant with q̇ in both velocity slots is ``slotine_li_simplified``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.control.regressor import ReferenceRegressor, dynamic_parameters, parameter_scales
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot


@dataclasses.dataclass(frozen=True)
class SlotineLiParams:
    """surface_rate: Λ [1/s]; kd: K_d [N m s/rad]; gamma: γ of Γ = γ diag(s²) [1/J]: the
    adaptation rate of the dimensionless parameters π_i / s_i (0: no adaptation);
    bound: b of the projection box π̂(0) ± b s (0: none, the plain gradient law).

    Defaults: ``slotine_li_simplified``'s Λ and K_d; γ = 1 (docs/head-to-head.md has the Γ
    sweep that chose the shipped files' values).
    """

    surface_rate: float | tuple[float, ...] = gain(10.0)
    kd: float | tuple[float, ...] = gain([150.0, 8.0])
    gamma: float = 1.0
    bound: float = 0.0


class SlotineLi(Controller):
    """τ = Y(q, q̇, q̇_r, q̈_r) π̂ − K_d S_r with the gradient law dπ̂/dt = −Γ Y_rᵀ S_r."""

    name = "slotine_li"
    Params = SlotineLiParams
    #: old name, kept working: the NSMC's lam is a tanh slope, not Λ
    renamed = {"lam": "surface_rate"}

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # With π̂ exact, H Ṡ_r + C S_r = −K_d S_r and S_r = Δq̇ + ΛΔq: the NSMC's poles
        return {"surface_rate": alpha, "kd": omega * inertia}

    def _reset(self, robot: Robot, t0: float, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> None:
        gamma = self.params.gamma
        if not (np.isfinite(gamma) and gamma >= 0):
            raise BadParameter(f"controller '{self.name}': gamma must be >= 0 (0: no adaptation), got {gamma}")
        bound = self.params.bound
        if not (np.isfinite(bound) and bound >= 0):
            raise BadParameter(f"controller '{self.name}': bound must be >= 0 (0: no projection), got {bound}")
        self.model = robot.model
        self.Y = ReferenceRegressor(robot.model)
        self.surface_rate, self.kd = self.gains["surface_rate"], self.gains["kd"]
        self.pi_hat = dynamic_parameters(robot.model)  # π̂(t0): the nominal model's π
        self.pi0 = self.pi_hat.copy()
        scales = parameter_scales(robot.model)
        self.Gamma = gamma * scales**2  # diagonal of Γ
        self.box = (self.pi0 - bound * scales, self.pi0 + bound * scales) if bound > 0 else None
        self._pending: tuple[float, np.ndarray, np.ndarray] | None = None

    def regressor(self, q: np.ndarray, v: np.ndarray, ref: RefSample) -> tuple[np.ndarray, np.ndarray]:
        """Y_r = Y(q, q̇, q̇_r, q̈_r) and S_r for the measured state and reference sample."""
        dq = pin.difference(self.model, ref.q, q)
        dv = v - ref.v
        S_r = dv + self.surface_rate * dq  # S_r = Δq̇ + ΛΔq
        v_r = v - S_r  # q̇_r = q̇_d − ΛΔq
        a_r = ref.a - self.surface_rate * dv  # q̈_r = q̈_d − ΛΔq̇
        return self.Y(q, v, v_r, a_r), S_r

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        self._advance(t)
        Y_r, S_r = self.regressor(q, v, ref)
        tau = Y_r @ self.pi_hat - self.kd * S_r  # τ = Y_r π̂ − K_d S_r
        self._pending = (t, Y_r, S_r)
        return tau

    def _advance(self, t: float) -> None:
        """Forward Euler over the period that just ended: π̂ −= T Γ Y_rᵀ S_r (then the box)."""
        if self._pending is None:
            return
        t_prev, Y_r, S_r = self._pending
        self.pi_hat -= (t - t_prev) * self.Gamma * (Y_r.T @ S_r)
        if self.box is not None:
            np.clip(self.pi_hat, *self.box, out=self.pi_hat)
        self._pending = None
