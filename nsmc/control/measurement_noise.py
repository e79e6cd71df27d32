"""The NSMC's own velocity filter, sized from the measurement chain the gain rule is told about.

An encoder of quantum δ_j differenced at T makes the velocity's noise e_k − e_{k−1} over T, e
the quantisation error (uniform, variance δ²/12, white where a joint moves more than a count per
period), through the chain's first-order filter (cutoff f_c, blend b_c = 1 − e^{−2π f_c T}):
v_n(z) = (1 − z⁻¹)/T · b_c/(1 − (1 − b_c) z⁻¹) · e(z). The law answers it with
τ_n = −K_d,j (v_n + α_j e) (S_r = Δq̇ + αΔq + ...). Its power above the chattering band's edge
f_h (25 Hz) is N_j = K_d,j² (δ_j²/12) (1/π) ∫_{2π f_h T}^{π} |G(e^{iθ})|² dθ, G the chain's
transfer from e to K_d's input (``noise_power``). At 17 bits, 1 kHz and 200 Hz that is σ ≈ 0.012
rad/s, nearly all of it above 25 Hz (the difference's spectrum rises as f²), and K_d of the
velocity loop turns it into N m: 3.3 N m on the UR5's shoulder, whose torque varies by 1 N m.

The run's status counts the share of τ's power above f_h, its mean included
(``nsmc.results.metrics``); the rule bounds it from above by the share of τ's variance, the noise
share N_j / (N_j + S_j), S_j the variance of the torque the reference needs (τ_ref along q_d with
the URDF's declared damping and friction as bounds; a holding torque only lowers the status's share). Two ways lower it:
a smaller K_d,j (N_j ∝ K_d,j²: the share falls only as fast as the joint slows), or a first-order
low-pass of cutoff f_v on the law's velocity, which cuts the noise's high band as (f_v/f)² and
costs the loop the lag 1/(2π f_v), which the rule counts in ρ (``auto_gains.loop_rate``): on the
UR5's shoulder the share 0.9 → 0.05 takes K_d ÷ 13, or the filter at about 30 Hz with K_d ÷ 3.
So the rule filters: per joint, the largest f_v whose predicted share, with K_d,j and α_j at
that joint's lag, is at most ``NOISE_SHARE_MAX`` (a quarter of the status's 10 %); none where
the unfiltered share is already below it. The law then gets the lowest of those cutoffs on every
joint (``auto_gains.velocity_filter_cutoffs``): a joint's velocity noise also reaches the others'
torques through the Adaline's inputs (α Δq̇ and K_i tanh(λ S_q) in q̈_cont), and with only the
deciding joints filtered the UR5's shoulder chattered (15–20 % above 25 Hz, 2.5 % predicted).
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: the status's chattering share and deciding torque share (nsmc.results.status, a higher wing
#: than the gain rule's; tests/test_sensing_chain.py checks they are the same)
CHATTERING_SHARE = 0.10
DECIDING_TORQUE_SHARE = 0.02
#: the predicted noise share of τ's power above the band's edge the rule allows a joint: a quarter
#: of the status's, the other HF sources (torque noise, the sign integral's ripple) taking their part
#: and the measured shares running to 1.7× the prediction (the UR5's shoulder: 2.5 % → 4.3 %)
NOISE_SHARE_MAX = CHATTERING_SHARE / 4
#: the lowest cutoff [Hz] the rule gives the law's velocity filter (below it the loop is too slow to track)
FILTER_CUTOFF_MIN = 5.0
#: the chattering band's edge [Hz] (MetricOptions.hf_cutoff's default)
BAND_EDGE = 25.0


@dataclasses.dataclass(frozen=True)
class MeasurementChain:
    """What the rule is told about the measurement: the encoder quantum per DOF [rad or m], and the
    first-order filter [Hz] the chain puts on the differenced velocity (None: the difference as it is)."""

    steps: np.ndarray
    dt: float
    cutoff: float | None = None

    def blend(self, cutoff: float | None) -> float:
        """1 − e^{−2π f T}: a first-order low-pass's step at T (1: no filter)."""
        return 1.0 if cutoff is None or cutoff <= 0 else 1.0 - float(np.exp(-2 * np.pi * cutoff * self.dt))


def noise_power(
    chain: MeasurementChain, law_cutoff: float, alpha: float, band_edge: float = BAND_EDGE, grid: int = 4096
) -> float:
    """(1/π) ∫ |G|² dθ over the band above ``band_edge``, per unit quantisation variance (δ²/12 = 1):
    G(z) = (1 − z⁻¹)/T · F_c(z) F_v(z) + α, the chain's filter F_c and the law's F_v (cutoff
    ``law_cutoff``, 0: none) on the difference, α on the position error."""
    theta = np.linspace(2 * np.pi * band_edge * chain.dt, np.pi, grid)
    z_inv = np.exp(-1j * theta)
    G = (1 - z_inv) / chain.dt
    for b in (chain.blend(chain.cutoff), chain.blend(law_cutoff)):
        G = G * b / (1 - (1 - b) * z_inv)
    G = G + alpha
    return float(np.trapezoid(np.abs(G) ** 2, theta) / np.pi)


def noise_torque_power(chain: MeasurementChain, j: int, kd: float, alpha: float, law_cutoff: float) -> float:
    """N_j [N² m²]: the power of joint j's noise torque above the band's edge."""
    return kd**2 * chain.steps[j] ** 2 / 12 * noise_power(chain, law_cutoff, alpha)


def noise_share(chain: MeasurementChain, j: int, kd: float, alpha: float, signal: float, law_cutoff: float) -> float:
    """N_j / (N_j + S_j): the predicted share of joint j's torque power above the band's edge."""
    N = noise_torque_power(chain, j, kd, alpha, law_cutoff)
    return N / (N + signal) if N + signal > 0 else 0.0


def filter_cutoffs(chain: MeasurementChain, gains_at, signal: np.ndarray, deciding: np.ndarray) -> np.ndarray:
    """Per DOF, the law's velocity filter cutoff [Hz] (0: none): the largest f_v whose predicted
    share is at most NOISE_SHARE_MAX on a joint that decides the status (``deciding``).

    ``gains_at(j, f)`` gives (K_d,j, α_j) with joint j's loop slowed by the filter's lag (f = 0: none);
    ``signal``: S_j, the variance of the torque the reference needs."""
    n = chain.steps.size
    cutoffs = np.zeros(n)
    nyquist = 0.5 / chain.dt
    for j in (int(k) for k in np.flatnonzero(deciding & (chain.steps > 0))):

        def share(f: float, j: int = j) -> float:
            kd, alpha = gains_at(j, f)
            return noise_share(chain, j, kd, alpha, signal[j], f)

        if share(0.0) <= NOISE_SHARE_MAX:
            continue
        low, high = FILTER_CUTOFF_MIN, nyquist  # the share rises with f_v: bisect on log f
        if share(low) > NOISE_SHARE_MAX:
            cutoffs[j] = low
            continue
        for _ in range(30):
            middle = float(np.sqrt(low * high))
            low, high = (middle, high) if share(middle) <= NOISE_SHARE_MAX else (low, middle)
        cutoffs[j] = low
    return cutoffs
