"""The metrics of docs/method.md, computed from a Result only (same definitions for every law).

Over a window [t_a, t_end]: per-joint RMS and max |Δq|; RMS and max Cartesian error;
settling time; RMS torque per joint and ∫τᵀτ dt; chattering as the total variation of τ per
second and the fraction of τ's power above 25 Hz; the share of steps at the torque limit;
controller µs per step and the run's real-time factor. ``nsmc.results.status`` turns them
into a run's status.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from nsmc.results.result import Result


@dataclasses.dataclass(frozen=True)
class MetricOptions:
    """Attributes: t_start: window start t_a [s]; cartesian_tol [m] and joint_tol [rad]: settling
    tolerances; hf_cutoff: the chattering band's lower edge [Hz]."""

    t_start: float = 3.0
    cartesian_tol: float = 1e-3
    joint_tol: float = 1e-3
    hf_cutoff: float = 25.0


def settling_time(t: np.ndarray, error: np.ndarray, tol: float) -> float:
    """First time after which ``error`` stays below ``tol`` to the end; inf if it never does."""
    above = np.nonzero(error >= tol)[0]
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("inf")


def high_frequency_fraction(signal: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """Per column, the share of the signal's power above ``cutoff`` [Hz], the mean included in
    the power: the band's power over the Hann-windowed mean square. A joint that holds a steady
    torque with a small ripple has a small share; taken about the mean, the better a law held
    such a joint still, the nearer its share came to 1 (the ripple being all that varies)."""
    rows = signal.shape[0]
    window = _hann(rows)[:, None]
    # the band from the mean-removed signal: a constant has no power above the cutoff, and the
    # window's leakage of a large mean (1e-9 of it at 500 samples) is not the signal's
    spectrum = np.fft.rfft((signal - signal.mean(axis=0)) * window, axis=0)
    power = spectrum.real**2 + spectrum.imag**2  # |X|², without the square root abs() takes
    # rfftfreq(rows, dt)[k] = k / (rows·dt) rises with k: the band above the cutoff is a tail;
    # each of its bins stands for itself and its negative frequency (an even length's last bin,
    # Nyquist's, for itself alone)
    first_high = int(np.searchsorted(np.fft.rfftfreq(rows, dt), cutoff, side="right"))
    high = 2.0 * power[first_high:].sum(axis=0)
    if rows % 2 == 0 and first_high < power.shape[0]:
        high -= power[-1]
    total = rows * np.sum((signal * window) ** 2, axis=0)  # Parseval: Σ_k |X_k|² = N Σ_n x_n²
    return np.divide(high, total, out=np.zeros_like(total), where=total > 0)


@functools.lru_cache(maxsize=8)
def _hann(rows: int) -> np.ndarray:
    """np.hanning(rows), made once per length (every run of a batch has the same window)."""
    window = np.hanning(rows)
    window.flags.writeable = False
    return window


def saturated_fraction(result: Result, window: slice | np.ndarray) -> np.ndarray:
    """Per joint, the share of the window's steps whose command was at or beyond the torque
    limit in force (``meta["torque_limit"]``, None where a joint has none; zero for runs saved
    before the limit was recorded)."""
    limits = result.meta.get("torque_limit")
    if limits is None:
        return np.zeros(result.tau.shape[1])
    limit = np.array([np.inf if x is None else float(x) for x in limits])
    return np.mean(np.abs(result.tau_cmd[window]) >= limit, axis=0)


def compute_metrics(result: Result, options: MetricOptions | None = None) -> dict:
    """All metrics as plain JSON values (lists are per DOF)."""
    options = options or MetricOptions()
    t, dt = result.t, result.dt
    # t rises: the samples at t ≥ t_a are a tail, taken as a view (no masked copies)
    start = int(np.searchsorted(t, options.t_start - 1e-12, side="left"))
    window = slice(start if t.size - start >= 2 else 0, None)
    e_q = np.abs(result.e_q[window])
    cart = result.cartesian_error
    tau = result.tau[window]
    span = float(t[window][-1] - t[window][0]) or dt
    joint_err = np.abs(result.e_q).max(axis=1)
    with np.errstate(over="ignore"):  # a diverged run's torques square to inf: its metrics say so
        return {
            "window": [float(t[window][0]), float(t[window][-1])],
            "rms_joint_error": np.sqrt(np.mean(e_q**2, axis=0)).tolist(),
            "max_joint_error": e_q.max(axis=0).tolist(),
            "rms_joint_velocity_error": np.sqrt(np.mean(result.e_v[window] ** 2, axis=0)).tolist(),
            "rms_cartesian_error": float(np.sqrt(np.mean(cart[window] ** 2))),
            "max_cartesian_error": float(cart[window].max()),
            "settling_time_cartesian": settling_time(t, cart, options.cartesian_tol),
            "settling_time_joint": settling_time(t, joint_err, options.joint_tol),
            "rms_torque": np.sqrt(np.mean(tau**2, axis=0)).tolist(),
            "max_torque": np.abs(tau).max(axis=0).tolist(),
            "torque_energy": float(np.sum(tau**2) * dt),
            "torque_variation_per_s": (np.abs(np.diff(tau, axis=0)).sum(axis=0) / span).tolist(),
            "torque_hf_fraction": high_frequency_fraction(tau, dt, options.hf_cutoff).tolist(),
            "saturated_fraction": saturated_fraction(result, window).tolist(),
            "controller_us_per_step": float(np.mean(result.ctrl_time) * 1e6),
            "real_time_factor": float(result.meta.get("real_time_factor", float("nan"))),
            "partial": result.partial,
        }
