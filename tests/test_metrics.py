"""Metrics on signals whose answers are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.results.metrics import MetricOptions, compute_metrics, high_frequency_fraction, settling_time
from nsmc.results.result import Result

DT = 1e-3


def synthetic(t: np.ndarray, e_q: np.ndarray, tau: np.ndarray, cart: np.ndarray | None = None, **meta) -> Result:
    """A Result with the given joint error and torque; p − p_d = (cart, 0, 0)."""
    rows, n = e_q.shape
    zeros = np.zeros((rows, n))
    p_d = np.zeros((rows, 3))
    p = p_d.copy()
    if cart is not None:
        p[:, 0] = cart
    return Result(
        t=t,
        q=e_q.copy(),
        v=zeros,
        tau=tau,
        tau_cmd=tau,
        q_d=zeros,
        v_d=zeros,
        a_d=zeros,
        e_q=e_q,
        e_v=zeros,
        p=p,
        p_d=p_d,
        ctrl_time=np.full(rows, 2e-5),
        meta={"real_time_factor": 25.0, **meta},
    )


# --- settling time -------------------------------------------------------------------------
def test_settling_time_of_an_exponential():
    t = np.arange(0, 5 + DT / 2, DT)
    error = np.exp(-t)
    # e^{-t} < 0.1 from t = ln 10 on; the first sample at or after it.
    ts = settling_time(t, error, 0.1)
    assert np.log(10) <= ts < np.log(10) + DT
    assert error[t >= ts].max() < 0.1 and error[t < ts].min() >= 0.1


def test_settling_time_counts_the_last_excursion():
    t = np.arange(0, 4 + DT / 2, DT)
    error = np.full(t.size, 1e-4)
    error[(t > 2.0) & (t < 2.5)] = 1.0  # leaves the band for a while, then comes back
    assert settling_time(t, error, 1e-3) == pytest.approx(2.5, abs=1.5 * DT)


def test_settling_time_never_and_always():
    t = np.arange(0, 1 + DT / 2, DT)
    # below the band only at the last sample: settled there (it stays below "to the end")
    assert settling_time(t, np.linspace(1.0, 0.0, t.size), 1e-6) == pytest.approx(1.0)
    assert settling_time(t, np.ones(t.size), 0.5) == np.inf
    assert settling_time(t, np.zeros(t.size), 0.5) == 0.0


# --- high-frequency fraction ------------------------------------------------------------------
@pytest.mark.parametrize("duration", [1.0, 2.0, 3.7])
def test_high_frequency_fraction_of_sines(duration):
    t = np.arange(0, duration, DT)
    low = np.sin(2 * np.pi * 5 * t + 0.3)
    high = 0.2 * np.sin(2 * np.pi * 100 * t + 1.1)
    held = 7.0 + high  # a held torque of 7 with the 100 Hz ripple on it
    fractions = high_frequency_fraction(np.column_stack([low + 7.0, high, low + high, held]), DT, 25.0)
    assert fractions[0] < 1e-4  # a 5 Hz sine (and an offset): no power above 25 Hz
    assert fractions[1] > 1 - 1e-4  # a 100 Hz sine: all of it
    # amplitudes 1 and 0.2: the 100 Hz share of the power is 0.02 / (0.5 + 0.02)
    assert fractions[2] == pytest.approx(0.02 / 0.52, rel=1e-3)
    # the mean counts in the power (7² against the ripple's 0.02): about the mean it would be 1
    assert fractions[3] == pytest.approx(0.02 / (49 + 0.02), rel=1e-3)


def test_high_frequency_fraction_of_a_constant_is_zero():
    assert high_frequency_fraction(np.full((500, 2), 3.0), DT, 25.0).tolist() == [0.0, 0.0]


# --- compute_metrics on known signals ---------------------------------------------------------
@pytest.fixture(scope="module")
def known() -> tuple[Result, dict]:
    t = np.arange(0, 10 + DT / 2, DT)
    a1, a2, f = 2e-3, 5e-4, 2.0
    e_q = np.column_stack([a1 * np.sin(2 * np.pi * f * t), np.full(t.size, a2)])
    e_q[t < 3.0] *= 100  # a large transient before the window
    tau = np.column_stack([3.0 * np.sin(2 * np.pi * f * t), np.full(t.size, -4.0)])
    cart = np.where(t < 1.5, 0.01, 2e-4)
    result = synthetic(t, e_q, tau, cart)
    return result, compute_metrics(result, MetricOptions(t_start=3.0, cartesian_tol=1e-3, joint_tol=1e-2))


def test_rms_and_max_over_the_window(known):
    _, m = known
    assert m["window"] == [pytest.approx(3.0), pytest.approx(10.0)]
    # 14 whole periods of a 2 Hz sine in [3, 10] s: RMS A/√2 (one extra endpoint sample)
    np.testing.assert_allclose(m["rms_joint_error"], [2e-3 / np.sqrt(2), 5e-4], rtol=1e-3)
    np.testing.assert_allclose(m["max_joint_error"], [2e-3, 5e-4], rtol=1e-6)
    np.testing.assert_allclose(m["rms_torque"], [3.0 / np.sqrt(2), 4.0], rtol=1e-3)
    np.testing.assert_allclose(m["max_torque"], [3.0, 4.0], rtol=1e-6)
    assert m["rms_cartesian_error"] == pytest.approx(2e-4) and m["max_cartesian_error"] == pytest.approx(2e-4)
    assert m["rms_joint_velocity_error"] == [0.0, 0.0]


def test_torque_energy_variation_and_chattering(known):
    _, m = known
    # ∫ τᵀτ dt over the window [3, 10] s: 9/2 · 7 + 16 · 7 (the sine has whole periods)
    assert m["torque_energy"] == pytest.approx(4.5 * 7 + 16 * 7, rel=1e-3)
    # Total variation per second of A sin(2π f t) is 4 A f; of a constant, 0.
    assert m["torque_variation_per_s"][0] == pytest.approx(4 * 3.0 * 2.0, rel=1e-3)
    assert m["torque_variation_per_s"][1] == 0.0
    assert m["torque_hf_fraction"][0] < 1e-4 and m["torque_hf_fraction"][1] == 0.0


def test_settling_times_and_bookkeeping(known):
    _, m = known
    assert m["settling_time_cartesian"] == pytest.approx(1.5, abs=1.5 * DT)
    # joint error: max over joints of |e_q|, 100× (2e-3 and 5e-4) before 3 s, then below 1e-2
    assert m["settling_time_joint"] == pytest.approx(3.0, abs=1.5 * DT)
    assert m["controller_us_per_step"] == pytest.approx(20.0)
    assert m["real_time_factor"] == 25.0
    assert m["partial"] is False


def test_window_shorter_than_the_run_falls_back_to_the_whole_run():
    t = np.arange(0, 1 + DT / 2, DT)
    result = synthetic(t, np.full((t.size, 1), 1e-3), np.ones((t.size, 1)))
    m = compute_metrics(result, MetricOptions(t_start=5.0))  # a run that stopped before t_a
    assert m["window"] == [0.0, pytest.approx(1.0)]
    assert m["rms_joint_error"] == [pytest.approx(1e-3)]
