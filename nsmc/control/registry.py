"""Controllers by name: the ``nsmc.controllers`` entry-point group, and laws registered at run time.

nsmc never imports its laws' package (``nsmc.controllers``) by module name: the distribution
declares its laws in pyproject.toml, and any other installed package can add its own the same
way. A law defined in a notebook or a script joins with :func:`register_controller`, for this
process only: a sweep's Dask workers are other processes and find a law through an entry point.
"""

from __future__ import annotations

import importlib.metadata
from functools import cache

from nsmc.control.controller import Controller
from nsmc.errors import BadParameter, UnknownController, close_matches

GROUP = "nsmc.controllers"

#: laws registered in this process (register_controller), by name; they win over entry points
_REGISTERED: dict[str, type[Controller]] = {}


@cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=GROUP)}


def controller_names() -> list[str]:
    """Every registered controller name, sorted."""
    return sorted(set(_entry_points()) | set(_REGISTERED))


def register_controller(cls: type[Controller], name: str | None = None) -> type[Controller]:
    """Make ``cls`` available by ``name`` (default: ``cls.name``) to make_controller and to
    experiment documents run in this process; returns ``cls``, so it also works as a decorator.

    A name already taken by another class is refused (pass another ``name``); registering the
    same class again is harmless.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise BadParameter(f"register_controller needs a Controller subclass, got {cls!r}")
    name = name or getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise BadParameter(f"{cls.__name__}: give the law a name (class attribute 'name' or name=...)")
    taken = _REGISTERED.get(name)
    if taken is None and name in _entry_points():
        taken = _entry_points()[name].load()
    if taken is not None and taken is not cls:
        raise BadParameter(f"controller name '{name}' is taken by {taken.__module__}.{taken.__qualname__}; pass name=...")
    _REGISTERED[name] = cls
    return cls


def controller_class(name: str) -> type[Controller]:
    """The Controller subclass registered as ``name``."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    points = _entry_points()
    if name not in points:
        known = ", ".join(controller_names()) or "none (is nsmc installed? pip install nsmc)"
        raise UnknownController(f"unknown controller '{name}'{close_matches(name, controller_names())}; registered: {known}")
    return points[name].load()


def make_controller(name: str, **params) -> Controller:
    """An instance of the controller ``name`` with the given parameters (checked)."""
    return controller_class(name)(**params)
