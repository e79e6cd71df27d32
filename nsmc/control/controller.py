"""The Controller base: what every control law shares, and the checks of its parameters.

A controller sees what a real one would: time, the measured state, the reference sample,
its own parameters and, where its law needs one, a nominal model (the ``robot`` handed to
``reset``, which is the plant's URDF model only when an experiment says ``nominal = "urdf"``).

Subclasses declare a frozen dataclass ``Params``; fields whose metadata says ``gain`` accept
a scalar (broadcast to n) or one value per DOF and are checked once here.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np

from nsmc.errors import BadParameter, close_matches, deprecated
from nsmc.robots.robot import Robot


class RefSample(NamedTuple):
    """The reference at one control instant: q_d (nq), q̇_d and q̈_d (nv)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


def gain(default: float | list[float], *, minimum: str = "positive", doc: str = "") -> Any:
    """A per-DOF gain field: scalar or list; ``minimum`` is 'positive' or 'nonnegative'."""
    value = tuple(default) if isinstance(default, list) else default
    return dataclasses.field(default=value, metadata={"gain": minimum, "doc": doc})


@functools.cache
def _type_hints(params_class: type) -> dict[str, Any]:
    """typing.get_type_hints of a law's Params, once per class (it evaluates every annotation:
    about a millisecond, paid by every run of a batch otherwise)."""
    return typing.get_type_hints(params_class)


class Controller(abc.ABC):
    """A sampled control law τ = law(t, q, q̇, reference).

    Subclasses set ``name`` (the registry key), ``Params`` (a frozen dataclass) and implement
    ``_reset`` and ``compute``. After ``reset``, per-DOF gains are numpy arrays in ``self.gains``.
    """

    name: ClassVar[str]
    Params: ClassVar[type]
    #: True when the law's feedback acts on the whole start error at t0 (auto gains then keep
    #: that start torque within the effort limits: nsmc.control.auto_gains.effort_scale).
    feeds_back_start_error: ClassVar[bool] = True
    #: old parameter name -> its new name: still accepted, with a deprecation notice
    renamed: ClassVar[Mapping[str, str]] = {}

    def __init__(self, **params: Any) -> None:
        self.params = self.make_params(params)
        self.robot: Robot | None = None
        self.gains: dict[str, np.ndarray] = {}

    @classmethod
    def current_names(cls, params: Mapping[str, Any], where: str) -> dict[str, Any]:
        """``params`` with every renamed parameter under its new name (a deprecation notice
        naming ``where`` for each old one); an old and a new spelling together are an error."""
        out = dict(params)
        for old, new in cls.renamed.items():
            if old in out:
                if new in out:
                    raise BadParameter(f"{where}: '{old}' is the old name of '{new}'; give only '{new}'")
                deprecated(where, f"{cls.name} parameter '{old}'", f"'{new}'")
                out[new] = out.pop(old)
        return out

    @classmethod
    def make_params(cls, params: Mapping[str, Any]):
        """Build ``Params`` from a mapping; unknown names are errors naming the nearest one."""
        params = cls.current_names(params, cls.__name__)
        fields = {f.name: f for f in dataclasses.fields(cls.Params)}
        for key in params:
            if key not in fields:
                raise BadParameter(
                    f"controller '{cls.name}' has no parameter '{key}'{close_matches(key, fields)}; "
                    f"parameters: {', '.join(fields)}"
                )
        hints = _type_hints(cls.Params)
        values = {}
        for key, value in params.items():
            values[key] = _check_type(cls.name, key, value, hints[key], fields[key])
        return cls.Params(**values)

    def reset(self, robot: Robot, t0: float, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> None:
        """Start a run at time t0 [s] from the measured state (q0, v0).

        Args:
            robot: the model this controller may know (nominal; model-free laws use only its
                sizes and manifold operations).
        """
        self.robot = robot
        self.gains = self.resolve_gains(self.params, robot.n)
        self._reset(robot, t0, q0, v0, ref0)

    @classmethod
    def resolve_gains(cls, params, n: int) -> dict[str, np.ndarray]:
        """Every per-DOF gain of ``params`` as an (n,) array, checked for length and sign."""
        return {
            f.name: broadcast_gain(cls.name, f.name, getattr(params, f.name), n, f.metadata["gain"])
            for f in dataclasses.fields(params)
            if "gain" in f.metadata
        }

    @abc.abstractmethod
    def _reset(self, robot: Robot, t0: float, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> None:
        """Initialise the law's own state (integrals, adaptive weights) for a new run."""

    @abc.abstractmethod
    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        """Torque τ [N m] (size n) for measured q (nq), q̇ (nv) at time t [s]; then advance state."""

    @classmethod
    def matched_gains(cls, alpha: np.ndarray, omega: np.ndarray, inertia: np.ndarray) -> dict[str, np.ndarray]:
        """Gains that put this law's nominal closed-loop poles at −α and −ω per joint.

        The common yardstick of nsmc.control.gain_rule: α [1/s] is the pole of the position error
        (the sliding surface's), ω [1/s] the faster velocity-loop pole, and inertia the joint's
        H_jj [kg m²] at the start of the run (all (n,) arrays). Laws that have no such rule
        raise BadParameter.
        """
        raise BadParameter(f"controller '{cls.name}' has no pole-matching gain rule (Controller.matched_gains)")

    def describe(self) -> dict[str, Any]:
        """Name and parameters, as plain values for the results' metadata."""
        return {"name": self.name, **{k: _plain(v) for k, v in dataclasses.asdict(self.params).items()}}


def broadcast_gain(controller: str, key: str, value, n: int, minimum: str = "positive") -> np.ndarray:
    """A gain as an (n,) array: a scalar broadcasts; a list must have n entries."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise BadParameter(f"controller '{controller}': gain '{key}' needs 1 or {n} values (n = {n}), got {arr.size}")
    bad = ~np.isfinite(arr) | ((arr <= 0) if minimum == "positive" else (arr < 0))
    if bad.any():
        word = "positive" if minimum == "positive" else "non-negative"
        raise BadParameter(
            f"controller '{controller}': gain '{key}' must be {word}, got {arr[bad][0]:g} at DOF {int(np.argmax(bad))}"
        )
    return arr


def is_gain_value(value: Any) -> bool:
    """A number, or a list or tuple of numbers (one per DOF): what a gain holds (a bool is not one)."""
    values = value if isinstance(value, (list, tuple)) else [value]
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in values)


def _check_type(controller: str, key: str, value, hint, field) -> Any:
    """Coerce TOML values to the field's type, or raise naming the key."""
    if "gain" in field.metadata:
        if not is_gain_value(value):
            raise BadParameter(f"controller '{controller}': gain '{key}' must be a number or a list of numbers, got {value!r}")
        return tuple(float(x) for x in value) if isinstance(value, (list, tuple)) else float(value)
    origin = typing.get_origin(hint)
    allowed = typing.get_args(hint) if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) else (hint,)
    allowed = tuple(typing.get_origin(a) or a for a in allowed)
    if float in allowed and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, list) and tuple in allowed:
        return tuple(value)
    if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
        names = " or ".join(getattr(a, "__name__", str(a)) for a in allowed)
        raise BadParameter(f"controller '{controller}': parameter '{key}' must be {names}, got {value!r}")
    numbers = value if isinstance(value, tuple) else (value,)
    if any(isinstance(x, float) and not math.isfinite(x) for x in numbers):
        raise BadParameter(f"controller '{controller}': parameter '{key}' must be finite, got {value!r}")
    return value


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value
