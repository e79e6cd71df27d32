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


class OutputExists(NsmcError):
    """The results folder exists and overwriting was not asked for."""


def ensure_free(folder: Path, overwrite: bool) -> None:
    """Refuse an existing results folder unless overwriting was asked for (checked before a run)."""
    if Path(folder).exists() and not overwrite:
        raise OutputExists(f"{folder}: results folder exists; pass --overwrite to replace it (or --out another folder)")


def write_folder(folder: Path, fill: Callable[[Path], None], overwrite: bool = False) -> Path:
    """Create ``folder`` atomically: ``fill(tmp)`` writes its content into a temporary folder."""
    folder = Path(folder)
    ensure_free(folder, overwrite)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
    try:
        fill(tmp)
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


def write_file(path: Path, write: Callable[[Path], None]) -> Path:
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


def slug(label: str) -> str:
    """A folder name for a run label."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
