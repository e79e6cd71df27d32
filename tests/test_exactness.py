"""Speed work must not change results: metrics and sampled trajectories match a baseline to 1e-9.

The baseline (``tests/data/exactness_baseline.json``) was written by the loop as it was
before the speed work (commit 004acb4); ``python tests/test_exactness.py --write`` rewrites
it, which should only happen when a change of results is intended and explained.

Cases: the paper's two NSMC runs, computed torque, UR5 and Panda circles, the payload
comparison (three controllers), and one run through every other code path of the loop
(continuous + prismatic joints, Euler, substeps, noise, quantisation, finite-difference
velocity, a disturbance, the TBG).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import nsmc
from nsmc.results.metrics import compute_metrics
from nsmc.sim.scenario import Disturbance, Scenario, Sensing
from nsmc.sim.simulator import SimOptions
from nsmc.studies.experiment import load_experiment, run_experiment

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


def _close(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            _close(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-9, atol=1e-12, err_msg=where)
    elif isinstance(a, (int, float)):
        np.testing.assert_allclose(float(a), float(b), rtol=1e-9, atol=1e-12, err_msg=where)
    else:
        assert a == b, where


@pytest.fixture(scope="module")
def baseline() -> dict:
    return json.loads(BASELINE.read_text())


@pytest.mark.parametrize("case", [*EXPERIMENTS, "every_path"])
def test_results_match_the_baseline_to_1e_9(case, baseline):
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
