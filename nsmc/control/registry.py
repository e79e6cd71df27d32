"""Controllers by name, found through the ``nsmc.controllers`` entry-point group.

nsmc never imports ``controllers`` by module name: the distribution declares its laws in
pyproject.toml, and any other installed package can add its own the same way.
"""

from __future__ import annotations

import importlib.metadata
from functools import cache

from nsmc.control.controller import Controller
from nsmc.errors import UnknownController, close_matches

GROUP = "nsmc.controllers"


@cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=GROUP)}


def controller_names() -> list[str]:
    """Every registered controller name, sorted."""
    return sorted(_entry_points())


def controller_class(name: str) -> type[Controller]:
    """The Controller subclass registered as ``name``."""
    points = _entry_points()
    if name not in points:
        known = ", ".join(sorted(points)) or "none (is nsmc installed? pip install -e .)"
        raise UnknownController(f"unknown controller '{name}'{close_matches(name, points)}; registered: {known}")
    return points[name].load()


def make_controller(name: str, **params) -> Controller:
    """An instance of the controller ``name`` with the given parameters (checked)."""
    return controller_class(name)(**params)
