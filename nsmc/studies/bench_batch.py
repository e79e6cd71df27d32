"""``nsmc bench --batch``: whole runs on the batch entry point, the unit a sweep or a tune pays.

Per robot and controller of the bench: ``reps`` full runs (the bench's reference and gains),
each one batch of one run on one thread (``run_batch(threads=1)``), timed as the run's own
thread CPU time from the law's first step to its metrics (Result and ``compute_metrics``
included; the robot and the reference are built before, untimed); the median gives runs per
CPU second. Then one batch of ``PARALLEL_RUNS_PER_CORE`` runs per core on every core, timed
on the wall clock: runs per wall second, which the threads raise only where the closed loop
releases the GIL (the compiled engine); the Python loop's threads take turns.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from nsmc.results.table import render_csv, render_markdown
from nsmc.studies.batch import RunSpec, cores, run_batch
from nsmc.studies.bench import BenchOptions, make_setup

#: Runs per core in the all-cores batch.
PARALLEL_RUNS_PER_CORE = 2


@dataclasses.dataclass
class BatchRow:
    """One robot and controller: medians over the repetitions."""

    robot: str
    controller: str
    engine: str
    duration: float
    reps: int
    cpu_s: float  #: CPU seconds per run (median), one thread, metrics included
    spread: float  #: (max − min) / median of those
    threads: int
    runs_per_wall_s: float  #: a batch on every core
    status: str

    @property
    def runs_per_cpu_s(self) -> float:
        return 1.0 / self.cpu_s


HEADER = (
    "robot",
    "controller",
    "engine",
    "simulated [s]",
    "reps",
    "CPU s per run",
    "spread",
    "runs per CPU second",
    "threads",
    "runs per wall second",
    "status",
)


def table(rows: Sequence[BatchRow]) -> list[list[str]]:
    return [
        list(HEADER),
        *(
            [
                r.robot,
                r.controller,
                r.engine,
                f"{r.duration:g}",
                str(r.reps),
                f"{r.cpu_s:.3f}",
                f"{100 * r.spread:.0f} %",
                f"{r.runs_per_cpu_s:.1f}",
                str(r.threads),
                f"{r.runs_per_wall_s:.1f}",
                r.status,
            ]
            for r in rows
        ),
    ]


def run_batch_bench(options: BenchOptions, report: Callable[[str], None] = print) -> list[BatchRow]:
    """The rows of every robot and controller of ``options`` (its reps and duration)."""
    specs: dict[tuple[str, str], RunSpec] = {}
    for name in options.robots:
        setup = make_setup(name, options.duration)
        for controller in options.controllers:
            law, params = setup.laws[controller]
            specs[(name, controller)] = RunSpec(setup.robot, law, params, setup.reference, setup.q0, setup.v0, label=name)
    samples: dict[tuple[str, str], list] = {key: [] for key in specs}
    for rep in range(options.reps):  # round robin, as the bench's own rows
        report(f"batch round {rep + 1}/{options.reps}: {len(specs)} runs")
        for key, spec in specs.items():
            samples[key] += run_batch([spec], threads=1)
    rows = []
    threads = cores()
    for (name, controller), spec in specs.items():
        outcomes = samples[(name, controller)]
        cpu = [o.cpu_s for o in outcomes]
        runs = PARALLEL_RUNS_PER_CORE * threads
        tic = time.perf_counter()
        run_batch([spec] * runs, threads=threads)
        wall = time.perf_counter() - tic
        median = statistics.median(cpu)
        rows.append(
            BatchRow(
                name,
                controller,
                outcomes[0].engine or "-",
                float(spec.reference.t[-1]),
                len(cpu),
                median,
                (max(cpu) - min(cpu)) / median,
                threads,
                runs / wall,
                outcomes[0].status,
            )
        )
        r = rows[-1]
        report(
            f"  {name:<8} {controller:<4} {r.engine:<8} {r.cpu_s:.3f} CPU s per run: {r.runs_per_cpu_s:.1f} runs per CPU second;"
            f" {r.runs_per_wall_s:.1f} runs per wall second on {threads} thread(s) ({r.status})"
        )
    return rows


def write(rows: Sequence[BatchRow], folder: Path) -> list[Path]:
    """batch.csv and batch.md in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    cells = table(rows)
    paths = [folder / "batch.csv", folder / "batch.md"]
    paths[0].write_text(render_csv(cells))
    paths[1].write_text(render_markdown(cells))
    return paths
