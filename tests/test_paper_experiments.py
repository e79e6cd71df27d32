"""The issue's floors, measured on the shipped experiment files with the metrics of docs/method.md."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nsmc.experiment.experiment import load_experiment, run_experiment

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def _run(name):
    (run,) = run_experiment(load_experiment(EXPERIMENTS / f"{name}.toml"))
    assert run.error is None
    return run


def test_theorem1_run_meets_the_floors():
    m = _run("paper_theorem1").metrics
    assert m["window"] == [3.0, 12.0]
    assert max(m["rms_joint_error"]) <= 1.5e-3
    assert m["max_cartesian_error"] <= 2e-3
    assert max(m["torque_hf_fraction"]) <= 0.01


def test_tbg_run_is_within_2_mm_from_t_g_on():
    run = _run("paper_tbg")
    assert run.metrics["window"][0] == pytest.approx(1.5)
    after = run.result.cartesian_error[run.result.t >= 1.5]
    assert after.max() <= 2e-3


def test_tbg_at_matched_gains_meets_the_finite_time_claim():
    """paper_tbg_finite_time's TBG run: from t_g on, |Δq| <= 1e-5 rad per joint, Cartesian error
    <= 0.01 mm, torque power above 25 Hz <= 1 % over [t_g, 12] s. Observed 1.1e-6 / 3.5e-6 rad,
    0.0013 mm, 0.73 %."""
    experiment = load_experiment(EXPERIMENTS / "paper_tbg_finite_time.toml")
    tbg = [c for c in experiment.controllers if c.params.get("tbg_time", 0) > 0]
    (run,) = run_experiment(dataclasses.replace(experiment, controllers=tbg))
    assert run.error is None
    m, result = run.metrics, run.result
    assert m["window"][0] == pytest.approx(1.5)
    after = result.t >= 1.5 - 1e-12
    assert np.all(np.abs(result.e_q[after]).max(axis=0) <= 1e-5)
    assert result.cartesian_error[after].max() <= 1e-5
    assert max(m["torque_hf_fraction"]) <= 0.01


@pytest.mark.parametrize("name", ["ur5_circle", "panda_circle"])
def test_other_robots_meet_the_floors_with_the_default_input_set(name):
    run = _run(name)
    assert run.result.meta["controller"]["inputs"] == "q+a_cont" and run.result.meta["controller"]["bias"] is True
    assert run.result.meta["controller"]["adaline_shape"] == [2 * run.result.q.shape[1] + 1, run.result.q.shape[1]]
    assert run.metrics["window"][0] == pytest.approx(0.3 * 12.0)  # last 70 % of the run
    assert max(run.metrics["rms_joint_error"]) <= 1.5e-3
    assert run.metrics["max_cartesian_error"] <= 2e-3
    assert np.all(np.isfinite(run.result.tau))


@pytest.mark.parametrize("name", ["xarm7_circle", "z1_circle"])
def test_damped_arms_track_without_saturating(name):
    """xArm7 and Z1: URDF damping and dry friction the law does not know. With the gain rule
    K_d = max(35 H_jj, D_j / 2) and a posture away from collinear axes they track (docs/robots.md,
    "Other robots": they do not meet the UR5's floors; dry friction is what remains)."""
    experiment = load_experiment(EXPERIMENTS / f"{name}.toml")
    experiment.duration = 3.0
    (run,) = run_experiment(experiment)
    assert run.error is None
    result, limit = run.result, experiment.robot.effort_limit
    after = result.t >= 0.5
    assert not np.any(np.abs(result.tau[after]) >= 0.999 * limit)
    error = np.abs(result.q - experiment.reference().q)[result.t >= 2.0]
    assert error.max() <= 0.06
