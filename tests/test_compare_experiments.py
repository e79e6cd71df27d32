"""The head-to-head issue's floors, measured on the shipped compare files (planar2).

Only the controllers a floor names are run, to keep the suite short; their labels are the
files' own.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nsmc.experiment.experiment import load_experiment, run_experiment

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def _runs(name: str, labels: list[str]) -> dict:
    experiment = load_experiment(EXPERIMENTS / f"{name}.toml")
    chosen = [c for c in experiment.controllers if c.label in labels]
    assert sorted(c.label for c in chosen) == sorted(labels)
    runs = run_experiment(dataclasses.replace(experiment, controllers=chosen))
    assert all(r.error is None for r in runs)
    return {r.label: r.metrics for r in runs}


@pytest.fixture(scope="module")
def nominal():
    return _runs("compare_planar2_nominal", ["NSMC", "CT exact", "SMC (phi = 0.1)", "SMC (sign)"])


@pytest.fixture(scope="module")
def payload():
    return _runs(
        "compare_planar2_payload",
        [
            "NSMC",
            "CT nominal model",
            "CT+I nominal model",
            "CT exact (payload-aware)",
            "CT nominal (kp 400, kv 40)",
            "CT exact (kp 400, kv 40)",
            "Slotine-Li",
        ],
    )


@pytest.mark.parametrize("label", ["NSMC", "CT exact"])
def test_nominal_nsmc_and_exact_computed_torque_meet_the_nsmc_floors(nominal, label):
    m = nominal[label]
    assert max(m["rms_joint_error"]) <= 1.5e-3
    assert m["max_cartesian_error"] <= 2e-3
    assert max(m["torque_hf_fraction"]) <= 0.01


@pytest.mark.parametrize("ct", ["CT nominal model", "CT nominal (kp 400, kv 40)"])
def test_payload_nsmc_is_five_times_better_than_computed_torque_with_the_nominal_model(payload, ct):
    nsmc_rms = np.array(payload["NSMC"]["rms_joint_error"])
    assert np.all(nsmc_rms <= np.array(payload[ct]["rms_joint_error"]) / 5)


def test_payload_nsmc_is_within_3x_of_payload_aware_computed_torque_at_the_paper_gains(payload):
    # At the matched (much higher) gains CT exact is 4x / 16x better than the NSMC per joint:
    # see docs/head-to-head.md. This floor holds against kp = 400, kv = 40.
    nsmc_rms = np.array(payload["NSMC"]["rms_joint_error"])
    assert np.all(nsmc_rms <= 3 * np.array(payload["CT exact (kp 400, kv 40)"]["rms_joint_error"]))


def test_payload_integral_action_cuts_computed_torques_error(payload):
    """Same poles plus an integral: observed 7.9x / 7.6x smaller than CT nominal model."""
    ct = np.array(payload["CT nominal model"]["rms_joint_error"])
    assert np.all(np.array(payload["CT+I nominal model"]["rms_joint_error"]) <= ct / 5)


def test_payload_slotine_li_beats_computed_torque_with_the_nominal_model_tenfold(payload):
    """The true Slotine–Li at its best Γ of the sweep below (γ = 3000, bound 6): observed 21x / 21x."""
    ct = np.array(payload["CT nominal model"]["rms_joint_error"])
    assert np.all(np.array(payload["Slotine-Li"]["rms_joint_error"]) <= ct / 10)


def test_payload_slotine_li_error_falls_as_gamma_rises_over_two_decades():
    """Worst-joint RMS at γ = 10, 100, 1000 (the file's bound): each decade no worse than the one
    before. Observed 9.2e-4, 8.1e-5, 6.1e-5 rad (and 2.4e-5 at the file's γ = 3000)."""
    experiment = load_experiment(EXPERIMENTS / "compare_planar2_payload.toml")
    (spec,) = [c for c in experiment.controllers if c.label == "Slotine-Li"]
    specs = [dataclasses.replace(spec, label=f"gamma {g:g}", params={**spec.params, "gamma": g}) for g in (10.0, 100.0, 1000.0)]
    runs = run_experiment(dataclasses.replace(experiment, controllers=specs))
    worst = [max(r.metrics["rms_joint_error"]) for r in runs]
    assert all(r.error is None for r in runs)
    assert worst[1] <= worst[0] and worst[2] <= worst[1], worst


def test_sign_law_chatters_and_the_boundary_layer_does_not(nominal):
    sign, layer, ref = nominal["SMC (sign)"], nominal["SMC (phi = 0.1)"], nominal["NSMC"]
    assert min(sign["torque_hf_fraction"]) >= 100 * max(ref["torque_hf_fraction"])
    assert min(sign["torque_variation_per_s"]) >= 100 * max(ref["torque_variation_per_s"])
    assert max(layer["torque_hf_fraction"]) <= 1e-6
    assert max(layer["torque_variation_per_s"]) <= 2 * max(ref["torque_variation_per_s"])


def test_on_the_vertical_arm_the_nsmc_learns_gravity_and_meets_its_floors():
    """Gravity on both links, unknown to the law: at matched gains the NSMC meets the floors
    that its paper gains miss there (docs/head-to-head.md: 0.0018 against 6.4 mm)."""
    m = _runs("compare_planar2_vertical", ["NSMC"])["NSMC"]
    assert max(m["rms_joint_error"]) <= 1.5e-3
    assert m["max_cartesian_error"] <= 2e-3
    assert max(m["torque_hf_fraction"]) <= 0.01
