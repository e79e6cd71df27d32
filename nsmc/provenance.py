"""Versions of what produced a run, for the results' metadata."""

from __future__ import annotations

import importlib.metadata
import platform


def versions() -> dict[str, str]:
    """Python and the versions of nsmc and the packages that shape its numbers."""
    found = {"python": platform.python_version()}
    for dist in ("nsmc", "pin", "numpy", "example-robot-data"):
        try:
            found[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            found[dist] = "not installed"
    return found
