"""Time base generator: a position gain that makes the error vanish by a chosen time t_g.

ξ(t) = 10r³ − 15r⁴ + 6r⁵ with r = (t − t0)/t_g (ξ = 1 after t_g), and
α(t) = α0 ξ̇ / (1 − ξ + δ) + α_c. With α_c = 0, ẏ = −α(t) y gives
y(t_g)/y(t0) = (δ/(1 + δ))^α0 (docs/method.md); α_c keeps position feedback after t_g, where ξ̇ = 0.
"""

from __future__ import annotations

import numpy as np

from nsmc.errors import BadParameter

#: shortest convergence time t_g accepted [s]
MIN_TIME = 1e-6


class TimeBaseGenerator:
    """α(t) and α̇(t) of the finite-time variant.

    Args:
        t_g: convergence time [s] after t0.
        alpha0: α0 per DOF; alpha_c: constant floor α_c per DOF [1/s]; delta: δ > 0.
    """

    def __init__(self, t_g: float, alpha0: np.ndarray, alpha_c: np.ndarray, delta: float = 1e-3, t0: float = 0.0) -> None:
        # t_g below a microsecond is no convergence time a sampled loop can follow (and t_g**2
        # underflows); delta must keep 1 - xi + delta away from zero
        if not (np.isfinite(t_g) and t_g >= MIN_TIME and np.isfinite(delta) and delta > 0):
            raise BadParameter(f"time base generator needs t_g >= {MIN_TIME:g} s and delta > 0, got t_g = {t_g}, delta = {delta}")
        self.t_g, self.delta, self.t0 = float(t_g), float(delta), float(t0)
        self.alpha0, self.alpha_c = np.asarray(alpha0, dtype=float), np.asarray(alpha_c, dtype=float)

    def xi(self, t: float) -> tuple[float, float, float]:
        """(ξ, ξ̇, ξ̈) at time t."""
        r = (t - self.t0) / self.t_g
        if r >= 1.0:
            return 1.0, 0.0, 0.0
        r = max(r, 0.0)
        xi = r**3 * (10.0 - 15.0 * r + 6.0 * r**2)
        dxi = r**2 * (30.0 - 60.0 * r + 30.0 * r**2) / self.t_g
        ddxi = r * (60.0 - 180.0 * r + 120.0 * r**2) / self.t_g**2
        return xi, dxi, ddxi

    def alpha(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(α(t), α̇(t)) per DOF [1/s, 1/s²]."""
        xi, dxi, ddxi = self.xi(t)
        den = 1.0 - xi + self.delta
        shape = dxi / den
        dshape = (ddxi * den + dxi**2) / den**2
        return self.alpha0 * shape + self.alpha_c, self.alpha0 * dshape
