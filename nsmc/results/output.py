"""Results folders and files, written so that nothing is lost or half-written.

Everything goes into a temporary sibling first, which is renamed into place at the end; an
existing folder is replaced only with ``overwrite`` (and then only after the new one is
complete). ``write_file`` does the same for one file.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from nsmc.errors import NsmcError
from nsmc.results import table
from nsmc.results.claim import MARKER, check_output, folder_mode, mark


def ensure_free(folder: Path, overwrite: bool) -> None:
    """Refuse, before a run, an existing folder unless overwriting was asked for and it is a
    results folder, and a location that cannot be written (:func:`nsmc.results.claim.check_output`)."""
    check_output(folder, overwrite)


def write_folder(folder: Path, fill: Callable[[Path], None], overwrite: bool = False) -> Path:
    """Create ``folder`` atomically: ``fill(tmp)`` writes its content into a temporary folder."""
    folder = Path(folder)
    ensure_free(folder, overwrite)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
    try:
        fill(tmp)
        mark(tmp)
        folder_mode(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if folder.exists():
        old = folder.with_name(f".{folder.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
        tmp.rename(folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(folder)
    return folder


def write_file(path: Path, write: Callable[[Path], object]) -> Path:  # its return value is ignored
    """Create or replace the file ``path`` atomically: ``write(tmp)`` writes it under a
    temporary name beside it (unique to this process and thread), which is then renamed onto
    ``path``. A reader sees the old file or the whole new one; if ``write`` fails, the
    temporary file is removed and ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_runs(folder: Path, runs: Sequence, experiment_text: str) -> None:
    """One sub-folder per run (Result.save) plus the summary table as Markdown and CSV."""
    for run in runs:
        run.result.save(folder / slug(run.label), run.metrics, experiment_text)
    (folder / "metrics.md").write_text(table.markdown(runs))
    (folder / "metrics.csv").write_text(table.to_csv(runs))
    (folder / "experiment.toml").write_text(experiment_text)


#: Names a results folder holds at its top level, which no run's folder may take.
TOP_LEVEL_NAMES = (
    "metrics.md",
    "metrics.csv",
    "experiment.toml",
    "replay.html",
    "INTERRUPTED.txt",
    "overlay_cartesian_error.png",
    "overlay_torques.png",
)
SLUG_CHARS = 60


def slug(label: str) -> str:
    """A folder name for a run label: letters, digits, ``-_.`` (others become ``_``), no
    leading dot (``.``, ``..`` and hidden names cannot arise), at most SLUG_CHARS characters."""
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)[:SLUG_CHARS]
    stripped = name.lstrip(".")
    name = "_" * (len(name) - len(stripped)) + stripped
    return name or "_"


def check_run_names(labels: Sequence[str], where: str) -> None:
    """Refuse labels whose folder names collide (after slugging, ignoring case: some file
    systems do) or take a name the results folder uses itself."""
    seen: dict[str, str] = {}
    reserved = {name.lower() for name in TOP_LEVEL_NAMES} | {MARKER.lower()}
    for label in labels:
        name = slug(label)
        if name.lower() in reserved:
            raise NsmcError(f"{where}: label {label!r} would be saved as {name!r}, a name the results folder uses; rename it")
        if name.lower() in seen:
            raise NsmcError(
                f"{where}: labels {seen[name.lower()]!r} and {label!r} would share the folder {name!r}; give them distinct labels"
            )
        seen[name.lower()] = label
