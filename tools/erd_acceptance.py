"""How many of example-robot-data's URDFs load (issue 25's goal: ≥ 95 % with defaults, warnings
allowed, and every other one with the one flag its refusal names).

Counts every URDF the installed example-robot-data ships whose Pinocchio model builds
(fixed base, as `nsmc check` reads it) with at least one movable joint, runs `nsmc check`
on each (in this process: the same code path as the command, about a minute in all); a file
refused with a line that names a flag (`--balance-inertia`, `--inertia-from-geometry`) is
checked again with that flag. Lists every warning count, retry and refusal. A script, not a
suite test: it reads ~100 files.

    python tools/erd_acceptance.py
"""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import pinocchio as pin

from nsmc.cli import main
from nsmc.errors import NsmcError
from nsmc.robots.robot import example_robot_data_share, load_robot


def candidates(robots: Path) -> tuple[list[Path], dict[str, str]]:
    """(URDFs whose model builds with a movable joint, skipped file -> why)."""
    kept, skipped = [], {}
    for path in sorted(robots.rglob("*.urdf")):
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            skipped[str(path.relative_to(robots))] = f"Pinocchio cannot build it: {str(exc).splitlines()[0]}"
            continue
        if model.nv == 0:
            skipped[str(path.relative_to(robots))] = "no movable joint"
            continue
        kept.append(path)
    return kept, skipped


#: flags a refusal may name as its repair
FLAGS = ("--balance-inertia", "--inertia-from-geometry")


def check(path: Path, *flags: str) -> tuple[int, str]:
    """`nsmc check PATH [FLAGS]`: (exit status, first error line or warning count)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(["check", str(path), *flags])
    if status:
        lines = [line for line in err.getvalue().splitlines() if line.startswith("nsmc: error:")]
        first = lines[0].removeprefix("nsmc: error: ").removeprefix(f"{path}: ") if lines else err.getvalue().strip()
        return status, first + (f" (and {len(lines) - 1} more problems)" if len(lines) > 1 else "")
    warnings = sum(1 for line in out.getvalue().splitlines() if line.strip().startswith("warning:"))
    return status, f"{warnings} warning(s)"


def loads(path: Path, flag: str) -> bool:
    """Whether `load_robot` (what `nsmc run` calls) accepts the file with the flag."""
    try:
        load_robot(path, **{flag.removeprefix("--").replace("-", "_"): True})
    except NsmcError:
        return False
    return True


def main_script() -> int:
    share = example_robot_data_share()
    if share is None:
        print("example-robot-data is not installed", file=sys.stderr)
        return 2
    robots = share / "example-robot-data" / "robots"
    kept, skipped = candidates(robots)
    refused, retried, loaded = {}, {}, {}
    for path in kept:
        name = str(path.relative_to(robots))
        status, detail = check(path)
        if not status:
            loaded[name] = detail
            continue
        named = [
            flag
            for flag in FLAGS
            if detail.split(" (and ")[0].rstrip(")").endswith(f"{flag} repairs it")
            or f"name {flag}" in detail
            or detail.endswith(flag)
        ]
        if len(named) == 1:
            again, again_detail = check(path, named[0])
            if not again:
                retried[name] = f"{named[0]}: {again_detail} (refused first: {detail})"
                continue
            if loads(path, named[0]):  # what nsmc run needs; check also fails on meshes it may not read
                retried[name] = f"{named[0]}: loads as nsmc run loads it; nsmc check still refuses: {again_detail}"
                continue
            detail = f"{detail}; with {named[0]}: {again_detail}"
        refused[name] = detail
    accepted = len(loaded)
    print(f"example-robot-data at {robots}")
    print(f"{len(kept) + len(skipped)} URDFs; {len(kept)} build in Pinocchio with a movable joint ({len(skipped)} skipped)")
    total = max(len(kept), 1)
    print(f"nsmc check accepts {accepted} of {len(kept)} with defaults ({100 * accepted / total:.1f} %)")
    print(f"with the one flag the refusal names: {len(retried)} more ({100 * (accepted + len(retried)) / total:.1f} % in all)")
    for name, why in skipped.items():
        print(f"  skipped {name}: {why}")
    for name, why in loaded.items():
        print(f"  loaded {name}: {why}")
    for name, why in retried.items():
        print(f"  loaded {name} with {why}")
    for name, why in refused.items():
        print(f"  refused {name}: {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main_script())
