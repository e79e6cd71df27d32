"""Where the CPU time of one compiled run goes: the Python preparation, the C++ loop, the Result,
the metrics (docs/speed.md, "The compiled closed loop").

    python tools/compiled_loop_cost.py [--reps 7] [EXPERIMENT ...]

For each experiment (default: the paper run, the UR5 and Panda circles, 12 s, their first law),
medians over ``reps`` runs of CPU time (time.process_time, one thread) of: ``simulate`` as a
whole; inside it the C++ ``run_loop`` call alone (the loop, the end-effector positions and
Δq); the rest of ``simulate`` (the law's reset, the sensor, the model text sent to C++, the
Result and its meta); then ``compute_metrics`` on the Result. Runs per CPU second count a run
as simulate plus its metrics.
"""

from __future__ import annotations

import argparse
import statistics
import time

from nsmc.control.registry import controller_class
from nsmc.experiment.experiment import load_experiment
from nsmc.results.metrics import compute_metrics
from nsmc.sim import native_build
from nsmc.sim.simulator import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiments", nargs="*", default=["paper_theorem1", "ur5_circle", "panda_circle"])
    parser.add_argument("--reps", type=int, default=7)
    args = parser.parse_args()
    module = native_build.prepare()
    assert module is not None, "no native build"
    inner = module.run_loop
    spent: list[float] = []

    def timed(spec):
        tic = time.process_time()
        try:
            return inner(spec)
        finally:
            spent.append(time.process_time() - tic)

    module.run_loop = timed
    print("| run | steps | simulate [ms] | of which C++ loop [ms] | rest of simulate [ms] | metrics [ms] | runs per CPU s |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in args.experiments:
        experiment = load_experiment(name)
        ref = experiment.reference()
        q0, v0 = experiment.initial_state(ref)
        spec = experiment.controllers[0]
        rows: dict[str, list[float]] = {"sim": [], "loop": [], "metrics": []}
        for rep in range(args.reps + 1):
            law = controller_class(spec.name)(**spec.params)
            spent.clear()
            tic = time.process_time()
            result = simulate(experiment.robot, law, ref, q0, v0=v0, scenario=experiment.scenario, options=experiment.sim)
            middle = time.process_time()
            compute_metrics(result, experiment.metric_options)
            end = time.process_time()
            assert result.meta["simulation"]["engine"] == "compiled" and len(spent) == 1
            if rep:  # the first run warms the caches
                rows["sim"].append(middle - tic)
                rows["loop"].append(spent[0])
                rows["metrics"].append(end - middle)
        med = {key: statistics.median(values) * 1e3 for key, values in rows.items()}
        per_second = 1e3 / (med["sim"] + med["metrics"])
        print(
            f"| {name} | {ref.t.size - 1} | {med['sim']:.1f} | {med['loop']:.1f} | {med['sim'] - med['loop']:.1f} "
            f"| {med['metrics']:.1f} | {per_second:.1f} |"
        )


if __name__ == "__main__":
    main()
