"""Faults during a run (experiments/faults.toml): the NSMC stays bounded and recovers.

Each case of the shipped file is run for the NSMC alone; the bounds are on the Cartesian
error: its peak after the fault and the time until it stays under 0.01 mm again.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nsmc.experiment.cases import parse_cases
from nsmc.experiment.experiment import read_toml, run_experiment
from nsmc.results.metrics import settling_time

FAULTS = Path(__file__).resolve().parent.parent / "experiments" / "faults.toml"
RECOVERED = 1e-5  # [m]


@pytest.fixture(scope="module")
def cases():
    doc, text = read_toml(FAULTS)
    cases = {case.label: case.experiment for case in parse_cases(doc, FAULTS, text)}
    return cases, next(iter(cases.values())).reference()


def _run(cases, case: str, controller: str):
    experiments, reference = cases
    experiment = experiments[case]
    chosen = [c for c in experiment.controllers if c.label == controller]
    (run,) = run_experiment(dataclasses.replace(experiment, controllers=chosen), reference=reference)
    assert run.error is None and np.isfinite(run.result.tau).all()
    return run.result


def _peak_and_recovery(result, onset: float) -> tuple[float, float]:
    after = result.t >= onset
    error = result.cartesian_error[after]
    return float(error.max()), settling_time(result.t[after], error, RECOVERED) - onset


@pytest.mark.parametrize(
    "case, peak_bound",
    [("joint1 dead 50 ms", 1e-3), ("joint2 dead 50 ms", 1e-3), ("2 kg payload", 5e-4), ("step disturbance", 5e-4)],
)
def test_nsmc_recovers_from_a_fault_at_6_s(cases, case, peak_bound):
    peak, recovery = _peak_and_recovery(_run(cases, case, "NSMC"), 6.0)
    assert peak <= peak_bound, f"{case}: peak Cartesian error {peak * 1e3:.3g} mm"
    assert recovery <= 0.5, f"{case}: back under 0.01 mm only {recovery:.3f} s after the fault"


def test_nsmc_with_anti_windup_recovers_on_weak_actuators(cases):
    result = _run(cases, "weak actuators", "NSMC anti-windup")
    assert np.abs(result.tau).max(axis=0) == pytest.approx([3.0, 0.5])  # the plant saturated
    _, recovery = _peak_and_recovery(result, 0.0)
    assert recovery <= 2.5, f"under 0.01 mm only from t = {recovery:.3f} s"


def test_nsmc_stays_bounded_with_noisy_quantised_encoders(cases):
    result = _run(cases, "noisy encoders", "NSMC")
    window = result.t >= 3.0
    assert np.sqrt(np.mean(result.e_q[window] ** 2, axis=0)).max() <= 1.5e-3
    assert result.cartesian_error[window].max() <= 2e-3
