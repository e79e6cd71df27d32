"""What the realistic sensing and actuation chain costs in the compiled loop: real-time factors.

Per arm, the default experiment's laws (``nsmc run --robot``: the NSMC and computed torque, gains
from the model), each run nominal and under ``[scenario] preset = "realistic"`` (the gains told
its lag), alternated ``--reps`` times in this one process with the same warm caches; prints
the real-time factor's min and median per law and scenario and the realistic/nominal ratio of
the medians (the goal: at least 0.75).

    python tools/chain_speed.py [--reps N] [ROBOT ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ARMS = ("ur5", "panda", "xarm7")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", help=f"default: {', '.join(ARMS)}")
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from nsmc.experiment.default_experiment import build_doc
    from nsmc.experiment.experiment import parse_experiment, run_experiment
    from nsmc.sim import native_build

    assert native_build.prepare() is not None, "the compiled loop needs the native build (nsmc build)"
    print("| robot | law | nominal RTF min / median | realistic RTF min / median | realistic / nominal (medians) | engine |")
    print("|---|---|---|---|---|---|")
    for name in args.robots or ARMS:
        experiments = {}
        for scenario in ("nominal", "realistic"):
            doc = build_doc(name, scenario=None if scenario == "nominal" else scenario)
            doc["simulation"]["engine"] = "compiled"
            experiments[scenario] = parse_experiment(doc, Path(f"{doc['name']}.toml"))
        rtf: dict[tuple[str, str], list[float]] = {}
        engines = set()
        for _ in range(args.reps):
            for scenario, experiment in experiments.items():  # alternated: the same machine load for both
                for run in run_experiment(experiment):
                    rtf.setdefault((run.label, scenario), []).append(run.metrics["real_time_factor"])
                    engines.add(run.result.meta["simulation"]["engine"])
        for label in sorted({label for label, scenario in rtf if scenario == "nominal"}):  # "CT oracle": realistic only
            nominal, realistic = rtf[(label, "nominal")], rtf[(label, "realistic")]
            ratio = statistics.median(realistic) / statistics.median(nominal)
            print(
                f"| {name} | {label} | {min(nominal):.1f} / {statistics.median(nominal):.1f} "
                f"| {min(realistic):.1f} / {statistics.median(realistic):.1f} | {ratio:.2f} | {', '.join(sorted(engines))} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
