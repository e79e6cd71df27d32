"""Summary figures of a sweep table: error against a grid axis, and error distributions.

- With a numeric grid axis: RMS joint and Cartesian error against it, one line per
  controller (the median over the random draws and other grid axes, shaded from min to max).
- With random draws only: the distribution of the same errors per controller (box plots), one
  column per base experiment, and the errors against the first drawn key that every point has.
Only ok rows are drawn; the number of failed points is written in each title.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from nsmc.results.output import slug
from nsmc.results.plots import subplots
from nsmc.studies.sweep.spec import Sweep

#: (column, axis label, scale to display units)
ERRORS = (("rms_joint_error_max", "RMS Δq, worst joint [rad]", 1.0), ("rms_cartesian_error", "RMS Cartesian error [mm]", 1e3))


def summary_figures(table: pd.DataFrame, sweep: Sweep, folder: Path) -> list[Path]:
    """Write the figures that fit the sweep's axes into ``folder``; return their paths."""
    if table.empty or "status" not in table:
        return []
    files = []
    numeric = [a for a in sweep.axes if a in table and pd.api.types.is_numeric_dtype(table[a]) and table[a].nunique() > 1]
    grid_axes = [a for a in numeric if a in sweep.grid_axes]
    if grid_axes:
        files.append(_against(table, grid_axes[0], folder / f"{slug(sweep.name)}_vs_{_slug(grid_axes[0])}.png", sweep.name))
    if sweep.draws and not grid_axes:  # with a grid axis the draws are the spread of its figure
        files.append(_distribution(table, folder / f"{slug(sweep.name)}_distribution.png", sweep.name))
        drawn = [a for a in numeric if a in sweep.random_axes and table[a].notna().all()]
        if drawn:  # which drawn value the error follows
            files.append(_scatter(table, drawn[0], folder / f"{slug(sweep.name)}_vs_{_slug(drawn[0])}.png", sweep.name))
    return files


def _slug(key: str) -> str:
    """The last part of an axis key, as a safe file-name part (a key or name may hold '/' or '..')."""
    return slug(key.rsplit(".", 1)[-1])


def _failed(table: pd.DataFrame) -> str:
    bad = int((table["status"] != "ok").sum())
    return f" ({bad} failed point{'s' if bad != 1 else ''} not drawn)" if bad else ""


def _against(table: pd.DataFrame, axis: str, file: Path, name: str) -> Path:
    def draw(ax, group: pd.DataFrame, column: str, scale: float, controller: str) -> None:
        stats = group.groupby(axis)[column].agg(["median", "min", "max"]).sort_index() * scale
        x = stats.index.to_numpy(dtype=float)
        (line,) = ax.plot(x, stats["median"], marker="o", ms=3, label=controller)
        if (stats["max"] > stats["min"]).any():
            ax.fill_between(x, stats["min"], stats["max"], color=line.get_color(), alpha=0.2)

    return _per_controller(table, axis, file, f"{name}: median over draws, shaded min–max", draw)


def _scatter(table: pd.DataFrame, axis: str, file: Path, name: str) -> Path:
    def draw(ax, group: pd.DataFrame, column: str, scale: float, controller: str) -> None:
        ax.scatter(group[axis], group[column] * scale, s=8, alpha=0.7, label=controller)

    return _per_controller(table, axis, file, f"{name}: one dot per run", draw)


def _per_controller(table: pd.DataFrame, axis: str, file: Path, title: str, draw) -> Path:
    """One row of panels per base, one panel per error, ``draw`` once per controller."""
    ok = table[table["status"] == "ok"]
    bases = list(dict.fromkeys(table["base"]))
    fig, axes = subplots(len(bases), len(ERRORS), figsize=(5.5 * len(ERRORS), 3.6 * len(bases)), squeeze=False)
    for row, base in enumerate(bases):
        for col, (column, label, scale) in enumerate(ERRORS):
            ax = axes[row][col]
            for controller, group in ok[ok["base"] == base].groupby("controller", sort=False):
                draw(ax, group, column, scale, str(controller))
            ax.set_yscale("log")
            ax.set_xlabel(axis)
            ax.set_ylabel(label)
            ax.grid(True, which="both", alpha=0.3)
            ax.set_title(base, fontsize=9)
        axes[row][0].legend(fontsize=8)
    fig.suptitle(f"{title}{_failed(table)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    return file


def _distribution(table: pd.DataFrame, file: Path, name: str) -> Path:
    ok = table[table["status"] == "ok"]
    bases = list(dict.fromkeys(table["base"]))
    fig, axes = subplots(len(ERRORS), len(bases), figsize=(5.5 * len(bases), 3.6 * len(ERRORS)), squeeze=False)
    for col, base in enumerate(bases):
        here = ok[ok["base"] == base]
        controllers = list(dict.fromkeys(table[table["base"] == base]["controller"]))
        for row, (column, label, scale) in enumerate(ERRORS):
            ax = axes[row][col]
            data = [here[here["controller"] == c][column].to_numpy(dtype=float) * scale for c in controllers]
            ax.boxplot([d if d.size else np.array([np.nan]) for d in data], whis=(5, 95), showfliers=True)
            ax.set_xticks(range(1, len(controllers) + 1), [f"{c}\n(n = {d.size})" for c, d in zip(controllers, data)], fontsize=8)
            ax.set_yscale("log")
            ax.set_ylabel(label)
            ax.grid(True, which="both", axis="y", alpha=0.3)
            ax.set_title(base, fontsize=9)
    fig.suptitle(f"{name}: distribution over the draws (box: quartiles, whiskers: 5–95 %){_failed(table)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    return file
