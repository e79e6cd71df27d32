"""Circle references kept on disk (in the cache folder of ``nsmc.results.cache``).

A reference is a pure function of its inputs, so a cached copy is the same arrays a fresh
solve would give. The inverse kinematics of a 12 s circle takes 1.3 s
on the paper's arm and several seconds on a 6- or 7-joint arm, the bulk of ``nsmc run``'s
wall time; a reference is therefore kept under a key of everything it depends on (the
robot's model, its end-effector frame, the circle, the grid, the source of
``nsmc/sim/reference.py`` and the versions of Pinocchio and numpy), written atomically, and the
oldest are dropped beyond ``KEEP`` files.
"""

from __future__ import annotations

import json
import os
import sys
import zipfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from nsmc.results.cache import cache_dir, key
from nsmc.results.output import write_file
from nsmc.robots.robot import Robot
from nsmc.sim import reference as reference_module
from nsmc.sim.reference import Reference

#: circle references kept (about 1 MB each for 12 s of a 2-joint arm, 2.5 MB for 7 joints)
KEEP = 64


def circle_key(robot: Robot, duration: float, dt: float, args: dict) -> str:
    """A digest of everything ``circle(robot, duration, dt, **args)`` depends on."""
    parts = (
        robot.model.saveToString(),
        robot.ee_frame,
        json.dumps(args, sort_keys=True, default=repr),  # TOML's lists, numbers and strings
        repr((float(duration), float(dt))),
        Path(reference_module.__file__).read_bytes(),
        pin.__version__,
        np.__version__,
    )
    return key(parts, 32)


def circle(robot: Robot, centre, radius: float, period: float, duration: float, dt: float, plane="xy", posture=None) -> Reference:
    """``nsmc.circle``: ``reference.circle`` with its very arguments, through the cache the
    command line uses (a circle solved once is read back, not solved again)."""
    given = {"centre": centre, "radius": radius, "period": period}
    if not (isinstance(plane, str) and plane == "xy"):
        given["plane"] = plane
    if posture is not None:
        given["posture"] = posture
    return cached_circle(robot, duration, dt, **given)


def cached_circle(robot: Robot, duration: float, dt: float, **args) -> Reference:
    """``reference.circle``, from the cache when this very circle was solved before."""
    folder = cache_dir() / "references"
    path = folder / f"{circle_key(robot, duration, dt, args)}.npz"
    try:
        with np.load(path) as stored:
            ref = Reference(stored["t"], stored["q"], stored["v"], stored["a"], stored["p"], "circle")
        os.utime(path)  # recently used: the last to be dropped
        return ref
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        pass  # not there yet, or unreadable: solve it again and rewrite it
    # the only long silent wait of a first run (seconds to a minute on a 7-joint arm): say it
    # to a person at a terminal (a script's stderr keeps its one-line errors)
    if sys.stderr.isatty():
        print(
            f"nsmc: solving the circle's inverse kinematics for {robot.name} ({round(duration / dt) + 1} samples;"
            " cached for later runs)",
            file=sys.stderr,
            flush=True,
        )
    ref = reference_module.circle(robot, duration=duration, dt=dt, **args)
    _store(folder, path, ref)
    return ref


def _store(folder: Path, path: Path, ref: Reference) -> None:
    """Write atomically (a reader sees no file or the whole one); a cache that cannot be
    written is no error, only a slower next run."""

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as stream:  # a file object: given a path, np.savez would append .npz
            np.savez(stream, t=ref.t, q=ref.q, v=ref.v, a=ref.a, p=ref.p)

    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_file(path, save)
        for old in sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime)[:-KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
