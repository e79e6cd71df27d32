"""What a run costs on the batch entry point, and what a whole sweep costs (issue 19).

Three measurements, each printed as a table (and all of them written to ``--out``/batch_speed.json):

1. **Runs per CPU second**: full 12 s runs, metrics included, one thread (``run_batch(threads=1)``),
   of the paper run (``paper_theorem1``, its NSMC) and the UR5 circle (``ur5_circle``), on
   ``--engine`` and on ``--baseline`` alternately, ``--reps`` times each; CPU time is the run's
   thread's (``RunOutcome.cpu_s``). The engine column says which loop ran (``meta``).
2. **A whole sweep** (``--sweep``, default ``experiments/sweep_uncertainty.toml``): ``nsmc sweep FILE
   --no-plots`` in a fresh process, once with ``--engine`` and once with ``--baseline``
   (``--sweep-reps`` rounds, alternating), fresh output folder each time; wall time of the whole
   command, and the sum of the points' CPU seconds from its table. With ``--before DIR`` (a
   checkout of the code before the batch path, e.g. ``git archive 607adfd | tar -x -C DIR``)
   its ``nsmc sweep`` runs in the same rounds. ``--draws N`` cuts the sweep's [random] draws.
3. **Start-up** (with ``--before``): ``nsmc sweep`` of a 2-point file (the sweep's first base,
   its first controller, two draws), before and after alternately, ``--startup-reps`` times.

    python tools/batch_speed.py                                    # 1 and 2 with the default engine vs python
    python tools/batch_speed.py --engine compiled --baseline python
    python tools/batch_speed.py --before /tmp/before --draws 10 --sweep-reps 3

Warm caches, as a before/after speed claim needs them: the circle references are solved and the native plant step
is built before anything is timed; each sweep gets a new output folder (no stored points).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from nsmc.experiment.experiment import load_experiment
from nsmc.sim import native_build
from nsmc.studies.batch import RunSpec, experiment_specs, run_batch

REPO = Path(__file__).resolve().parents[1]
RUNS = {"paper run (planar2)": "paper_theorem1", "UR5 circle": "ur5_circle"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--engine", default="auto", help="the engine measured (default auto)")
    parser.add_argument("--baseline", default="python", help="the engine it is compared with (default python)")
    parser.add_argument("--reps", type=int, default=5, help="runs of each robot per engine (default 5; 0: none)")
    parser.add_argument("--sweep", default=str(REPO / "experiments" / "sweep_uncertainty.toml"))
    parser.add_argument("--draws", type=int, help="cut the sweep's [random] draws to this many")
    parser.add_argument("--sweep-reps", type=int, default=1, help="rounds of the whole sweep (default 1)")
    parser.add_argument("--no-sweep", action="store_true", help="only the runs per CPU second")
    parser.add_argument("--before", type=Path, help="a checkout of the code before the batch path: its sweep and start-up too")
    parser.add_argument("--startup-reps", type=int, default=5, help="start-up alternations (default 5; 0: none)")
    parser.add_argument("--out", type=Path, default=Path("results/batch_speed"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    native = native_build.plant_module() is not None  # built here if needed, before any timing
    print(f"native plant step: {'built' if native else 'not available'}; load average {os.getloadavg()[0]:.1f}")
    report: dict = {"engine": args.engine, "baseline": args.baseline, "load_average_start": os.getloadavg()[0]}
    engines = list(dict.fromkeys([args.engine, args.baseline]))
    report["runs"] = runs_per_cpu_second(engines, args.reps) if args.reps > 0 else []
    if not args.no_sweep:
        with tempfile.TemporaryDirectory(prefix="nsmc-batch-speed-") as tmp:
            sweep = cut_sweep(Path(args.sweep), args.draws, Path(tmp))
            report["sweep"] = whole_sweep(sweep, engines, args.sweep_reps, args.before, Path(tmp))
            if args.before is not None and args.startup_reps > 0:
                report["startup"] = startup(Path(args.sweep), args.before, args.startup_reps, Path(tmp))
    report["load_average_end"] = os.getloadavg()[0]
    (args.out / "batch_speed.json").write_text(json.dumps(report, indent=1))
    print(f"written {args.out / 'batch_speed.json'}")


# --- 1. runs per CPU second ----------------------------------------------------------------------
def runs_per_cpu_second(engines: list[str], reps: int) -> list[dict]:
    specs: dict[str, RunSpec] = {}
    for name, file in RUNS.items():
        experiment = load_experiment(file)
        specs[name] = experiment_specs(experiment)[0]  # the reference (IK) solved here, untimed
    samples: dict[tuple[str, str], list] = {}
    for _ in range(reps):  # round robin: a burst of load lands on every row a little
        for name, spec in specs.items():
            for engine in engines:
                (outcome,) = run_batch([spec], threads=1, engine=engine)
                if outcome.status == "error":
                    raise SystemExit(f"{name}, engine {engine}: {outcome.error}")
                samples.setdefault((name, engine), []).append(outcome)
    rows = []
    print("\n| run | engine asked | engine used | CPU s per run (median) | min | runs per CPU second (median) | status |")
    print("|---|---|---|---|---|---|---|")
    for (name, engine), outcomes in samples.items():
        cpu = [o.cpu_s for o in outcomes]
        row = {
            "run": name,
            "engine": engine,
            "engine_used": outcomes[0].engine,
            "cpu_s_median": statistics.median(cpu),
            "cpu_s_min": min(cpu),
            "cpu_s": cpu,
            "runs_per_cpu_s": 1.0 / statistics.median(cpu),
            "status": outcomes[0].status,
        }
        rows.append(row)
        print(
            f"| {name} | {engine} | {row['engine_used']} | {row['cpu_s_median']:.3f} | {row['cpu_s_min']:.3f} |"
            f" {row['runs_per_cpu_s']:.1f} | {row['status']} |"
        )
    return rows


# --- 2. a whole sweep ----------------------------------------------------------------------------
def cut_sweep(sweep: Path, draws: int | None, tmp: Path) -> Path:
    """The sweep file, or a copy with fewer draws beside links to its base files."""
    if draws is None:
        return sweep
    text = sweep.read_text()
    text, count = re.subn(r"(?m)^draws\s*=\s*\d+", f"draws = {draws}", text)
    if count != 1:
        raise SystemExit(f"{sweep}: no [random] draws line to cut")
    folder = tmp / "cut"
    folder.mkdir()
    for file in sweep.parent.glob("*.toml"):
        (folder / file.name).symlink_to(file.resolve())
    (folder / sweep.name).unlink()
    (folder / sweep.name).write_text(text)
    return folder / sweep.name


def _sweep_once(sweep: Path, out: Path, engine: str | None, before: Path | None, extra: list[str]) -> dict:
    command = [sys.executable, "-m", "nsmc.cli", "sweep", str(sweep), "--out", str(out), "--no-plots", "--quiet", *extra]
    command += ["--dashboard", "none"] + (["--engine", engine] if engine else [])
    env = dict(os.environ)
    if before is not None:  # the old code first on the path: its nsmc, its controllers
        env["PYTHONPATH"] = os.pathsep.join([str(before), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    tic = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=out.parent)
    wall = time.perf_counter() - tic
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    table = pd.read_parquet(out / "sweep.parquet")
    where = next((line for line in done.stdout.splitlines() if line.startswith(("dask:", "in this process:"))), "")
    return {
        "wall_s": wall,
        "points": len(table),
        "points_cpu_s": float(table["cpu_s"].sum()),
        "statuses": table["status"].value_counts().to_dict(),
        "engine_used": sorted(set(table["engine"].dropna())) if "engine" in table else ["python (before)"],
        "where": where,
    }


def whole_sweep(sweep: Path, engines: list[str], reps: int, before: Path | None, tmp: Path) -> list[dict]:
    variants: list[tuple[str, str | None, Path | None]] = [(f"batch, engine {e}", e, None) for e in engines]
    if before is not None:
        variants.append(("before (a Dask task per point)", None, before))
    rows: dict[str, list[dict]] = {}
    for rep in range(reps):
        for label, engine, old in variants:
            folder = tmp / f"sweep-{rep}-{label.split(',')[0].split()[0]}-{engine}"
            rows.setdefault(label, []).append(_sweep_once(sweep, folder, engine, old, []))
            print(f"  {label}: {rows[label][-1]['wall_s']:.1f} s wall ({rows[label][-1]['where']})", flush=True)
    print(f"\nwhole sweep: {sweep.name}, {rows[variants[0][0]][0]['points']} points")
    print("| path | engine used | wall s (median) | min | points' CPU s (median) | statuses |")
    print("|---|---|---|---|---|---|")
    out = []
    for label, runs in rows.items():
        wall = [r["wall_s"] for r in runs]
        row = {
            "path": label,
            "wall_s": wall,
            "wall_s_median": statistics.median(wall),
            "points_cpu_s_median": statistics.median(r["points_cpu_s"] for r in runs),
            **{k: runs[0][k] for k in ("points", "statuses", "engine_used", "where")},
        }
        out.append(row)
        print(
            f"| {label} | {', '.join(row['engine_used'])} | {row['wall_s_median']:.1f} | {min(wall):.1f} |"
            f" {row['points_cpu_s_median']:.1f} | {row['statuses']} |"
        )
    base = out[0]["wall_s_median"]
    for row in out[1:]:
        print(f"  {row['path']} / {out[0]['path']}: {row['wall_s_median'] / base:.2f} x the wall time")
    return out


# --- 3. start-up ---------------------------------------------------------------------------------
def startup(sweep: Path, before: Path, reps: int, tmp: Path) -> dict:
    """``nsmc sweep`` of a 2-point file, before and after, alternately."""
    import tomllib

    doc = tomllib.loads(sweep.read_text())
    base = doc["base"] if isinstance(doc["base"], str) else doc["base"][0]
    base_path = (sweep.parent / base).resolve()
    first = tomllib.loads(base_path.read_text())["controllers"][0]
    label = first.get("label", first["name"])
    two = tmp / "two_points.toml"
    two.write_text(
        f'name = "two_points"\nbase = "{base_path}"\nkeep = ["{label}"]\n'
        '[random]\ndraws = 2\nseed = 1\n"scenario.payload.mass" = { uniform = [0.0, 2.0] }\n'
    )
    times: dict[str, list[float]] = {"before": [], "after": []}
    where = {}
    for rep in range(reps):
        for name, old in (("before", before), ("after", None)):
            result = _sweep_once(two, tmp / f"two-{name}-{rep}", None, old, [])
            times[name].append(result["wall_s"])
            where[name] = result["where"]
    print(f"\nnsmc sweep of a 2-point file ({base_path.name}, '{label}'), wall s, {reps} alternations")
    print("| code | how it ran | min | median |")
    print("|---|---|---|---|")
    for name, values in times.items():
        print(f"| {name} | {where[name]} | {min(values):.2f} | {statistics.median(values):.2f} |")
    return {"file": str(two), "wall_s": times, "where": where}


if __name__ == "__main__":
    main()
