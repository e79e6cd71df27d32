"""How robust the NSMC's friction weights are: the four frictional arms' default experiments.

Per arm (``nsmc run --robot``'s experiment, NSMC only, 12 s, metrics over the last 70 %): the
gains from the model as they are; without the friction weights (the law before them); the
friction time constant t_L halved and doubled (the rule's t_L = 2nT/ρT); and the plant's dry
friction and damping at 1.5× and 0.5× what the URDF declares (the scenario's friction
``scale``, unknown to the law). Prints a Markdown table: status, worst-joint RMS Δq, max Cartesian error, worst HF.

    python tools/friction_robustness.py [ROBOT ...]
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np

ARMS = {"xarm7": None, "z1": None, "tiago": "torso_lift_link..arm_7_link", "talos": "torso_2_link..arm_left_7_link"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", help="default: the four frictional arms")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from nsmc.experiment.default_experiment import build_doc
    from nsmc.experiment.experiment import parse_experiment, run_experiment
    from nsmc.results.status import run_status

    print("| robot | variant | t_L [ms] | status | RMS Δq [rad] | max cart [mm] | worst HF [%] |")
    print("|---|---|---|---|---|---|---|")
    for name in args.robots or list(ARMS):
        doc = build_doc(name, chain=ARMS.get(name))
        doc["controllers"] = [c for c in doc["controllers"] if c["label"] == "NSMC"]
        entry = doc["controllers"][0]
        kd, gamma_f = np.asarray(entry["kd"], dtype=float), np.asarray(entry["friction_gamma"], dtype=float)
        t_l = float(np.median(kd[gamma_f > 0] / gamma_f[gamma_f > 0]))
        variants = [("gains from the model", {}, None, t_l), ("no friction weights", {"friction_inputs": False}, None, None)]
        for scale in (0.5, 2.0):
            variants.append((f"t_L × {scale:g}", {"friction_gamma": (gamma_f / scale).tolist()}, None, scale * t_l))
        for scale in (1.5, 0.5):  # the declared losses as bounds: the plant's may be more or less
            variants.append((f"plant friction and damping × {scale:g}", {}, {"friction": {"scale": scale}}, t_l))
        for label, change, scenario, shown in variants:
            run_doc = copy.deepcopy(doc)
            run_doc["controllers"][0].update(change)
            if change.get("friction_inputs") is False:
                run_doc["controllers"][0].pop("friction_gamma")
            if scenario:
                run_doc["scenario"] = scenario
            (run,) = run_experiment(parse_experiment(run_doc, Path(f"{doc['name']}.toml")))
            m = run.metrics
            print(
                f"| {name} | {label} | {'' if shown is None else f'{1e3 * shown:.0f}'} | {run_status(m, run.error)} "
                f"| {max(m['rms_joint_error']):.2e} | {1e3 * m['max_cartesian_error']:.2f} | {100 * max(m['torque_hf_fraction']):.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
