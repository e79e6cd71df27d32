"""End-to-end wall time of ``nsmc run --no-plots --no-html`` (the paper's run) for two source
trees, alternated, in one script (min and median of at least 5 alternations, warm caches).

    python scripts/run_speed.py OLD_TREE NEW_TREE [--reps 7]

Each tree is put first on PYTHONPATH and run with the same interpreter and installed
dependencies, from a scratch directory; the native build and the reference cache are warmed
by one untimed run of each. Prints min and median per tree and their ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(tree: Path, work: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-m", "nsmc.cli", "run", "--no-plots", "--no-html", "--quiet", "--overwrite", "--out", "out"]
    tic = time.perf_counter()
    done = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - tic
    if done.returncode != 0:
        sys.exit(f"{tree}: exit {done.returncode}\n{done.stderr}")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--reps", type=int, default=7)
    args = parser.parse_args()
    trees = {"old": args.old.resolve(), "new": args.new.resolve()}
    times: dict[str, list[float]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as scratch:
        work = Path(scratch)
        for tree in trees.values():  # warm: native build, reference cache, file system cache
            run(tree, work)
        for _ in range(args.reps):
            for name, tree in trees.items():
                times[name].append(run(tree, work))
    for name, values in times.items():
        print(
            f"{name}: min {min(values):.3f} s, median {statistics.median(values):.3f} s  ({', '.join(f'{v:.2f}' for v in values)})"
        )
    old, new = times["old"], times["new"]
    print(f"speed-up: {min(old) / min(new):.2f}x by min, {statistics.median(old) / statistics.median(new):.2f}x by median")


if __name__ == "__main__":
    main()
