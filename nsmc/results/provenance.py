"""Versions of what produced a run, for the results' metadata."""

from __future__ import annotations

import functools
import importlib.metadata
import platform


def versions() -> dict[str, str]:
    """Python and the versions of nsmc and the packages that shape its numbers."""
    return dict(_versions())


@functools.cache  # metadata look-ups cost about a millisecond; a process's versions do not change
def _versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for dist in ("nsmc", "pin", "numpy", "example-robot-data"):
        try:
            found[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            found[dist] = "not installed"
    return found
