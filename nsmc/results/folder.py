"""Reading a results folder back: the runs ``nsmc run``/``nsmc compare`` wrote, in order."""

from __future__ import annotations

import tomllib
from pathlib import Path

from nsmc.errors import BadResults
from nsmc.results.output import slug
from nsmc.results.result import Result


def load_results_folder(folder: Path) -> list[tuple[str, Result]]:
    """(label, Result) of every run in a results folder: a run folder, or a run/compare folder.

    Raises:
        BadResults: the folder is missing, holds no run, or a run cannot be read.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise BadResults(f"{folder}: no such results folder")
    if (folder / "meta.json").is_file():
        runs = [folder]
    else:
        runs = _ordered([d for d in folder.iterdir() if (d / "meta.json").is_file()], folder)
    if not runs:
        raise BadResults(f"{folder}: not a results folder (no meta.json in it or in its sub-folders)")
    out = []
    for run in runs:
        result = Result.load(run)
        out.append((str(result.meta.get("label", run.name)), result))
    return out


def _ordered(runs: list[Path], folder: Path) -> list[Path]:
    """Runs in the order of the experiment file's [[controllers]] (the table's order)."""
    order: dict[str, int] = {}
    try:
        doc = tomllib.loads((folder / "experiment.toml").read_text())
        for i, entry in enumerate(doc.get("controllers", [])):
            order[slug(str(entry.get("label", entry.get("name", ""))))] = i
    except (OSError, ValueError, TypeError, AttributeError, RecursionError):  # a file it cannot use: folder-name order
        pass
    return sorted(runs, key=lambda d: (order.get(d.name, len(order)), d.name))
