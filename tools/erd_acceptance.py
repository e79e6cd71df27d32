"""How many of example-robot-data's URDFs `nsmc check` accepts (issue 13's loader goal: ≥ 95 %).

Counts every URDF the installed example-robot-data ships whose Pinocchio model builds
(fixed base, as `nsmc check` reads it) with at least one movable joint, runs `nsmc check`
on each (in this process: the same code path as the command, about a minute in all) and
lists every refusal with its reason. A script, not a suite test: it reads ~100 files.

    python tools/erd_acceptance.py
"""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import pinocchio as pin

from nsmc.cli import main
from nsmc.robots.robot import example_robot_data_share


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


def check(path: Path) -> tuple[int, str]:
    """`nsmc check PATH`: (exit status, first error line or warning count)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(["check", str(path)])
    if status:
        lines = [line for line in err.getvalue().splitlines() if line.startswith("nsmc: error:")]
        first = lines[0].removeprefix("nsmc: error: ").removeprefix(f"{path}: ") if lines else err.getvalue().strip()
        return status, first + (f" (and {len(lines) - 1} more problems)" if len(lines) > 1 else "")
    warnings = sum(1 for line in out.getvalue().splitlines() if line.strip().startswith("warning:"))
    return status, f"{warnings} warning(s)"


def main_script() -> int:
    share = example_robot_data_share()
    if share is None:
        print("example-robot-data is not installed", file=sys.stderr)
        return 2
    robots = share / "example-robot-data" / "robots"
    kept, skipped = candidates(robots)
    refused = {}
    for path in kept:
        status, detail = check(path)
        if status:
            refused[str(path.relative_to(robots))] = detail
    accepted = len(kept) - len(refused)
    print(f"example-robot-data at {robots}")
    print(f"{len(kept) + len(skipped)} URDFs; {len(kept)} build in Pinocchio with a movable joint ({len(skipped)} skipped)")
    print(f"nsmc check accepts {accepted} of {len(kept)} ({100 * accepted / max(len(kept), 1):.1f} %)")
    for name, why in skipped.items():
        print(f"  skipped {name}: {why}")
    for name, why in refused.items():
        print(f"  refused {name}: {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main_script())
