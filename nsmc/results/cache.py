"""The cache folder nsmc keeps between runs, and the digest that names what is in it.

Everything cached is a pure function of its inputs (the native plant's build, circle
references), so a cached copy is what a fresh computation would give; each entry is named
by a digest of all it depends on.

``NSMC_CACHE_DIR`` moves the cache (default ``$XDG_CACHE_HOME/nsmc`` or ``~/.cache/nsmc``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_dir() -> Path:
    if os.environ.get("NSMC_CACHE_DIR"):
        return Path(os.environ["NSMC_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nsmc"


def key(parts, length: int) -> str:
    """The first ``length`` hex digits of a SHA-256 over ``parts`` (str or bytes), each ended
    by a NUL so that text moved from one part to the next changes the key."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part if isinstance(part, bytes) else part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:length]
