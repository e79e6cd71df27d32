"""Nominal models: what a model-based controller believes, built from the robot with errors.

A nominal model is never the plant's model object: even "urdf" (the URDF's own parameters)
is a copy, so a controller cannot change the plant through it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.errors import BadParameter, close_matches, deprecated
from nsmc.robots.robot import Robot
from nsmc.sim.scenario import Payload

KEYS = ("mass_scale", "inertia_scale", "random_error", "seed", "payload")
#: the URDF's own model, errors none (the plant's parameters without the scenario's effects)
URDF = "urdf"
#: URDF's old spelling, still accepted with a deprecation notice
OLD_URDF = "exact"
#: the plant's own model: the URDF's plus the scenario's extra joint friction, i.e. knowledge a
#: user would not have; a law handed it is an oracle and its label says so (``oracle_label``)
PLANT = "plant"


def oracle_label(label: str, spec: str | Mapping[str, Any]) -> str:
    """``label`` with " oracle" appended when ``spec`` hands the law the plant's own model."""
    return f"{label} oracle" if spec == PLANT and "oracle" not in label else label


def nominal_robot(robot: Robot, spec: str | Mapping[str, Any] = URDF, plant_friction: Any = None) -> Robot:
    """The robot as a model-based controller knows it.

    Args:
        spec: "urdf" (a copy of the URDF's parameters; "exact", its old name, still works),
            "plant" (the plant's own: the URDF's plus ``plant_friction``, the scenario's
            ``Friction`` or None; an oracle), or a table with any of
            mass_scale / inertia_scale (scalar or one per moving body: link masses and
            rotational inertias scaled), random_error (each body's mass and inertia scaled
            by an independent factor uniform in [1 − e, 1 + e], drawn with ``seed``), and
            payload (a Payload table the controller believes is held from the start).
    """
    model = robot.model.copy()
    if spec == OLD_URDF:
        deprecated("nominal_robot", f'nominal "{OLD_URDF}"', f'"{URDF}"')
        spec = URDF
    if spec == URDF:
        return robot.copy_with_model(model)
    if spec == PLANT:
        return plant_friction.add_to(robot) if plant_friction is not None else robot.copy_with_model(model)
    if not isinstance(spec, Mapping):
        raise BadParameter(
            f'nominal model must be "{URDF}" (the URDF\'s own), "{PLANT}" (the plant\'s own: an oracle) or a table of {", ".join(KEYS)}, got {spec!r}'
        )
    for key in spec:
        if key not in KEYS:
            raise BadParameter(f"nominal model has no key '{key}'{close_matches(key, KEYS)}; keys: {', '.join(KEYS)}")
    bodies = model.njoints - 1
    mass = _per_body(spec.get("mass_scale", 1.0), bodies, "mass_scale")
    inertia = _per_body(spec.get("inertia_scale", 1.0), bodies, "inertia_scale")
    if "random_error" in spec:
        e = float(spec["random_error"])
        if not 0 <= e < 1:
            raise BadParameter(f"nominal random_error must be in [0, 1), got {e}")
        rng = np.random.default_rng(int(spec.get("seed", 0)))
        mass = mass * rng.uniform(1 - e, 1 + e, bodies)
        inertia = inertia * rng.uniform(1 - e, 1 + e, bodies)
    for j in range(1, model.njoints):
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(body.mass * mass[j - 1], body.lever, body.inertia * inertia[j - 1])
    if "payload" in spec:
        model = Payload(**spec["payload"]).add_to(robot, model)
    return robot.copy_with_model(model)


def _per_body(value, bodies: int, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    arr = np.full(bodies, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (bodies,) or np.any(arr <= 0):
        raise BadParameter(f"nominal {key} needs 1 or {bodies} positive values, got {value!r}")
    return arr
