"""Speed work must not change results: metrics and sampled trajectories match a baseline.

The baseline (``tests/data/exactness_baseline.json``) was written by the loop as it was
before the speed work (commit 004acb4); ``python tests/test_exactness.py --write`` rewrites
it, which should only happen when a change of results is intended and explained.

Cases: the paper's two NSMC runs, computed torque, UR5 and Panda circles, the payload
comparison (three controllers), and one run through every other code path of the loop
(continuous + prismatic joints, Euler, substeps, noise, quantisation, finite-difference
velocity, a disturbance, the TBG).

Tolerances, in two tiers. The same code gives slightly different last bits on another CPU
(numpy's and libm's sin, cos, exp and tanh pick their code by the CPU's instruction set), and
the loop's gains amplify them into the torques. Measured on clean main on an AMD EPYC (AVX2)
against this baseline: q, p, Δq and the error metrics differ by at most 2e-14 (rad, m), the
torques by 5e-10 of their scale (UR5: 1.6e-8 N·m of 34 N·m), the torque metrics by up to 2e-9
of theirs (the sign law's total variation). States and errors are held to 1e-12 in their units
(rad, m, rad/s, s), torques and torque metrics to 1e-7 of their scale (the largest magnitude in
the baseline; for a share, 1): fifty times what another CPU gives, and far below any change of
results made on purpose (those moved the metrics by 1e-4 or more).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import nsmc
from nsmc.experiment.experiment import load_experiment, run_experiment
from nsmc.results.metrics import compute_metrics
from nsmc.sim.scenario import Disturbance, Scenario, Sensing
from nsmc.sim.simulator import SimOptions

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "tests" / "data" / "exactness_baseline.json"
EXPERIMENTS = {
    name: REPO / "experiments" / f"{name}.toml"
    for name in ("paper_theorem1", "paper_tbg", "paper_computed_torque", "ur5_circle", "panda_circle")
}
# the payload comparison as it was at 004acb4 (the shipped file has since been retuned)
EXPERIMENTS["compare_planar2_payload"] = REPO / "tests" / "data" / "exactness_compare_planar2_payload.toml"
#: Wall-clock metrics differ from run to run by nature.
TIMING = {"controller_us_per_step", "real_time_factor"}
SAMPLE_EVERY = 250


def _fingerprint(result: nsmc.Result) -> dict:
    metrics = {k: v for k, v in compute_metrics(result).items() if k not in TIMING} if result.t.size > 10 else {}
    return {
        "metrics": metrics,
        "q": result.q[::SAMPLE_EVERY].tolist(),
        "tau": result.tau[::SAMPLE_EVERY].tolist(),
        "p": result.p[::SAMPLE_EVERY].tolist(),
        "e_q": result.e_q[::SAMPLE_EVERY].tolist(),
        "final": [*result.q[-1], *result.v[-1], *result.tau[-1]],
    }


def _experiment(path: Path) -> dict:
    runs = run_experiment(load_experiment(path))
    return {run.label: _fingerprint(run.result) for run in runs}


def _every_path() -> dict:
    robot = nsmc.load_robot(REPO / "tests" / "data" / "chain_continuous_prismatic.urdf")
    q_c = robot.neutral()
    q_c[2] = 0.2  # prismatic joint mid-stroke
    ref = nsmc.multisine(robot, q_c, [0.3, 0.05, 0.3], [0.3, 0.7], duration=2.0, dt=1e-3, seed=1)
    scenario = Scenario(
        disturbances=(Disturbance(0.5, "sine", t_on=0.5, frequency=2.0),),
        sensing=Sensing(q_noise=1e-5, resolution=1e-6, velocity="finite_difference", seed=3),
    )
    out = {}
    for integrator in ("euler", "rk4"):
        law = nsmc.make_controller(
            "neuro_sliding_mode", kd=5.0, alpha=3.0, ki=0.05, gamma=1.0, tbg_time=0.5, alpha_floor=2.0, bias=True
        )
        options = SimOptions(integrator=integrator, substeps=3)
        out[integrator] = _fingerprint(nsmc.simulate(robot, law, ref, ref.q[0], scenario=scenario, options=options))
    return out


def _cases() -> dict:
    return {**{name: _experiment(path) for name, path in EXPERIMENTS.items()}, "every_path": _every_path()}


#: Torques and what is computed from them: amplified by the gains (see the docstring).
TORQUE_KEYS = {"tau", "final", "rms_torque", "max_torque", "torque_energy", "torque_variation_per_s"}
#: Shares in [0, 1]: their scale is 1 (a share near 0 is round-off, not a scale).
SHARE_KEYS = {"torque_hf_fraction", "saturated_fraction"}
STATE_TOLERANCE, TORQUE_TOLERANCE = 1e-12, 1e-7  # in the quantity's units; of its scale


def _close(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            _close(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple, int, float)) and not isinstance(a, bool):
        actual, desired = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        key = where.rsplit(".", 1)[-1]
        if key in TORQUE_KEYS | SHARE_KEYS:
            finite = desired[np.isfinite(desired)]
            scale = 1.0 if key in SHARE_KEYS or not finite.size else max(float(np.abs(finite).max()), 1e-300)
            atol = TORQUE_TOLERANCE * scale
        else:
            atol = STATE_TOLERANCE
        np.testing.assert_allclose(actual, desired, rtol=0.0, atol=atol, err_msg=where)
    else:
        assert a == b, where


@pytest.fixture(scope="module")
def baseline() -> dict:
    return json.loads(BASELINE.read_text())


@pytest.mark.parametrize("case", [*EXPERIMENTS, "every_path"])
def test_results_match_the_baseline(case, baseline):
    now = _experiment(EXPERIMENTS[case]) if case != "every_path" else _every_path()
    _close(now, baseline[case], case)


if __name__ == "__main__":
    if "--write" in sys.argv:
        BASELINE.write_text(json.dumps(_cases(), indent=None, separators=(",", ":")))
        print(f"wrote {BASELINE}")


def test_simulate_pauses_the_cyclic_gc_and_restores_it_even_on_divergence():
    import gc

    robot = nsmc.load_robot("planar2")
    ref = nsmc.quintic(robot, robot.neutral(), robot.neutral() + 0.1, 0.05, duration=0.1, dt=1e-3)
    seen = []
    law = nsmc.make_controller("computed_torque")
    original = law.compute

    def compute(t, q, v, r):
        seen.append(gc.isenabled())
        return original(t, q, v, r)

    law.compute = compute
    nsmc.simulate(robot, law, ref, ref.q[0])
    assert gc.isenabled() and seen and not any(seen)
    law = nsmc.make_controller("computed_torque", kp=1e9, kv=1.0)  # diverges at once
    with pytest.raises(nsmc.NsmcError):
        nsmc.simulate(robot, law, ref, ref.q[0] + 0.1, options=SimOptions(saturate=False))
    assert gc.isenabled()
