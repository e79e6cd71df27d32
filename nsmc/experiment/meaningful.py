"""Values that parse but make a run meaningless, refused before anything runs.

A sampled-data loop at period dt sees nothing above the Nyquist frequency 1/(2 dt): a reference
or disturbance oscillating faster aliases into a slower signal the file did not ask for. A start
faster than the joint may ever move (its declared velocity limit, or ``UNDECLARED_SPEED`` where
the file declares none) is a run that tests the divergence guard, not a controller.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.errors import BadExperimentFile
from nsmc.robots.robot import Robot

#: The speed bound [rad/s or m/s] of a joint whose file declares no velocity limit.
UNDECLARED_SPEED = 100.0


def nyquist(dt: float) -> float:
    """The highest frequency [Hz] a loop sampled every ``dt`` seconds can represent."""
    return 0.5 / dt


def check_frequencies(reference: Mapping[str, Any], scenario: Mapping[str, Any], dt: float, path: Path) -> None:
    """Every frequency the file asks of the loop (a multisine's, a circle's 1/period, a sine
    disturbance's) at or below the Nyquist frequency of its control period."""
    limit = nyquist(dt)

    def refuse(what: str, frequency: float) -> None:
        raise BadExperimentFile(
            f"{path}: {what}: {frequency:.6g} Hz is above the Nyquist frequency {limit:g} Hz of the control period dt = {dt:g} s"
        )

    kind = reference.get("kind", "circle")
    if kind == "multisine":
        frequencies = reference.get("frequencies", [])
        for f in frequencies if isinstance(frequencies, list) else [frequencies]:
            if isinstance(f, (int, float)) and f > limit:
                refuse("[reference] frequencies", f)
    if kind == "circle":
        period = reference.get("period")
        if isinstance(period, (int, float)) and period > 0 and 1.0 / period > limit:
            refuse(f"[reference] period = {period:g} s", 1.0 / period)
    disturbances = scenario.get("disturbances", [])
    for i, entry in enumerate(disturbances if isinstance(disturbances, list) else []):
        if isinstance(entry, Mapping) and entry.get("kind") == "sine":
            f = entry.get("frequency", 1.0)
            if isinstance(f, (int, float)) and f > limit:
                refuse(f"[[scenario.disturbances]] entry {i + 1} frequency", f)


def check_initial_speed(robot: Robot, v0: np.ndarray, where: str) -> None:
    """|v0| within each joint's declared velocity limit (``UNDECLARED_SPEED`` where none)."""
    bound = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, UNDECLARED_SPEED)
    over = np.flatnonzero(np.abs(v0) > bound)
    if over.size:
        i = int(over[0])
        said = "its velocity limit" if np.isfinite(robot.velocity_limit[i]) else "the bound for a joint with no declared limit"
        raise BadExperimentFile(f"{where} v: {v0[i]:.6g} on joint {robot.dof_names[i]} is above {said}, {bound[i]:g}")
