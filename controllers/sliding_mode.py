"""First-order sliding mode with a boundary layer.

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d
    s  = Δq̇ + Λ Δq
    τ  = −K_d s − K sat(s / φ)                        (φ = 0: −K sign(s), the plain law)
       [+ H(q)(q̈_d − Λ Δq̇) + C(q, q̇) q̇ + g(q)]      (only with model_term = true)

sat(x) = clip(x, −1, 1) per DOF. With ``model_term`` false the law is model-free: the model
handed to ``reset`` serves only its size n and the manifold operations (⊖), and the switching
gain K must dominate the whole H q̈ + C q̇ + g the robot needs. With ``model_term`` true the
nominal inverse dynamics (``pin.rnea`` with q̇ in the velocity slot and q̈_d − Λ Δq̇ as the
acceleration) are added and K need only dominate the model error.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller, RefSample, gain
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot


@dataclasses.dataclass(frozen=True)
class SlidingModeParams:
    """surface_rate: Λ [1/s]; kd: K_d [N m s/rad]; switching_gain: K [N m]; phi: boundary-layer
    width φ [rad/s] (0: sign law); model_term: add the nominal H(q)(q̈_d − ΛΔq̇) + C q̇ + g.

    The defaults are planar2's on the paper circle (docs/head-to-head.md, "The baselines'
    defaults"). φ has a floor: inside the layer the gain on s is K_d + K/φ, and the sampled
    loop chatters unless (K_d + K/φ) T / H_jj stays well below 1.
    """

    surface_rate: float | tuple[float, ...] = gain(20.0)
    kd: float | tuple[float, ...] = gain([35.0, 2.0])
    switching_gain: float | tuple[float, ...] = gain([30.0, 2.5])
    phi: float = 0.1
    model_term: bool = False


class SlidingMode(Controller):
    """τ = −K_d s − K sat(s/φ) on s = Δq̇ + ΛΔq, optionally plus the nominal model."""

    name = "sliding_mode"
    Params = SlidingModeParams
    #: old names, kept working: the NSMC's lam (a tanh slope) and k (the S_d decay) mean other things
    renamed = {"lam": "surface_rate", "k": "switching_gain"}

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # Outside the layer the poles of the NSMC (Λ = α, K_d = ω H_jj); K = 0.05 K_d [N m]
        # adds K/φ = 0.5 K_d inside the default layer φ = 0.1 rad/s, which keeps
        # (K_d + K/φ) T / H_jj = 1.5 ω T below 1 for ω up to about 650 rad/s at T = 1 ms.
        kd = omega * inertia
        return {"surface_rate": alpha, "kd": kd, "switching_gain": 0.05 * kd}

    def _reset(self, robot: Robot, t0, q0, v0, ref0: RefSample) -> None:
        p = self.params
        if not (np.isfinite(p.phi) and p.phi >= 0):
            raise BadParameter(f"controller '{self.name}': phi must be >= 0 (0: sign law), got {p.phi}")
        self.model = robot.model
        self.data = robot.model.createData()
        self.surface_rate, self.kd = self.gains["surface_rate"], self.gains["kd"]
        self.switching_gain = self.gains["switching_gain"]

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        dq = pin.difference(self.model, ref.q, q)
        dv = v - ref.v
        s = dv + self.surface_rate * dq  # s = Δq̇ + ΛΔq
        phi = self.params.phi
        switch = np.sign(s) if phi == 0 else np.clip(s / phi, -1.0, 1.0)  # sign(s) or sat(s/φ)
        tau = -self.kd * s - self.switching_gain * switch
        if self.params.model_term:
            tau = tau + pin.rnea(self.model, self.data, q, v, ref.a - self.surface_rate * dv)  # H(q̈_d − ΛΔq̇) + C q̇ + g
        return tau
