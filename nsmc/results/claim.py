"""Output folders: what may be written or replaced, and one writer at a time.

- A results folder carries a marker file (:data:`MARKER`); ``--overwrite`` replaces only a
  folder that has it, or, for folders written before the marker existed, one holding
  ``meta.json`` or ``metrics.csv``. Anything else (a source tree, the working directory, a
  file) is refused.
- The location is checked for writability before the simulation starts, so a read-only or
  missing parent is an error in the first second, not after an hour of runs.
- :func:`claim` holds an exclusive lock (``fcntl.flock`` on ``.<name>.lock`` beside the
  folder) for the whole run: two runs into one folder cannot both succeed. The lock dies
  with its process, so a sweep resumed after a killed driver claims its folder again.
- Folders get the umask's mode, as files do (``mkdtemp`` would make them 0700).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from nsmc.errors import NsmcError

MARKER = ".nsmc-results"
#: What a results folder written before the marker holds.
OLD_RESULTS_FILES = ("meta.json", "metrics.csv")


class OutputRefused(NsmcError):
    """The output location cannot or may not be written."""


class OutputExists(NsmcError):
    """The results folder exists and overwriting was not asked for."""


def mark(folder: Path) -> None:
    """Mark ``folder`` as a results folder nsmc wrote (``--overwrite`` may replace it)."""
    (Path(folder) / MARKER).write_text("a results folder written by nsmc; --overwrite may replace it\n")


def is_results_folder(folder: Path) -> bool:
    folder = Path(folder)
    return (folder / MARKER).is_file() or any((folder / name).is_file() for name in OLD_RESULTS_FILES)


def check_output(folder: Path, overwrite: bool) -> None:
    """Refuse, before any run, a folder that may not be written: an existing one without
    ``overwrite``, one ``overwrite`` may not replace, or a location that is not writable."""
    folder = Path(folder)
    if folder.exists() or folder.is_symlink():
        if not overwrite:
            raise OutputExists(f"{folder}: results folder exists; pass --overwrite to replace it (or --out another folder)")
        if folder.is_symlink() or not folder.is_dir():
            raise OutputRefused(f"{folder}: exists and is not a folder; --overwrite replaces only results folders")
        here = Path.cwd().resolve()
        if folder.resolve() == here or here.is_relative_to(folder.resolve()):
            raise OutputRefused(f"{folder}: is the working directory (or holds it); --out a sub-folder instead")
        if not is_results_folder(folder):
            raise OutputRefused(
                f"{folder}: not a results folder (no {MARKER}, meta.json or metrics.csv); --overwrite replaces only those"
            )
    parent = _existing_ancestor(folder.parent)
    if not parent.is_dir():
        raise OutputRefused(f"{folder}: cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputRefused(f"{folder}: cannot be created: {parent} is not writable")


def _existing_ancestor(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_inside(folder: Path, anywhere: bool, source: str) -> None:
    """Refuse a folder an experiment file names outside the working directory, unless the
    user said so (``--out`` or ``--allow-outside``): a shared file should not write anywhere."""
    here = Path.cwd().resolve()
    target = Path(os.path.abspath(folder))
    resolved = _existing_ancestor(target).resolve() / target.relative_to(_existing_ancestor(target))
    if not anywhere and not resolved.is_relative_to(here):
        raise OutputRefused(
            f"{source}: [output] folder {folder} is outside the working directory; pass --out {folder} or --allow-outside"
        )


@contextlib.contextmanager
def claim(folder: Path) -> Iterator[None]:
    """Hold the exclusive claim on ``folder`` (and its ``.partial``/``.interrupted`` siblings) for the block."""
    import fcntl  # here, not at import: importing nsmc stays portable (the claim itself is POSIX's flock)

    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True, mode=0o777)
    lock = folder.parent / f".{folder.name}.lock"
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OutputRefused(f"{folder}: cannot be claimed ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputRefused(f"{folder}: another nsmc is writing this results folder; wait for it or --out another") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the holder before us unlinked it between our open and our lock
            raise OutputRefused(f"{folder}: another nsmc is writing this results folder; wait for it or --out another")
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()  # unlinked while held: a later claim makes a new lock file
        os.close(fd)


def umask() -> int:
    """The process's umask (read without changing it where /proc says it)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def folder_mode(folder: Path) -> None:
    """Give ``folder`` and the folders in it the umask's mode (mkdtemp makes 0700)."""
    mode = 0o777 & ~umask()
    for path in [Path(folder), *(p for p in Path(folder).rglob("*") if p.is_dir() and not p.is_symlink())]:
        os.chmod(path, mode)
