"""The metrics table: one row per run, the same columns for every controller."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

from nsmc.results.status import run_status

#: (column header, metrics key, how to reduce a per-DOF list, format)
COLUMNS = (
    ("RMS Δq max joint [rad]", "rms_joint_error", max, ".3e"),
    ("max abs Δq [rad]", "max_joint_error", max, ".3e"),
    ("RMS cart [mm]", "rms_cartesian_error", None, "mm"),
    ("max cart [mm]", "max_cartesian_error", None, "mm"),
    ("settle 1 mm [s]", "settling_time_cartesian", None, ".3f"),
    ("RMS τ max joint [N m]", "rms_torque", max, ".3g"),
    ("∫τᵀτ dt [N² m² s]", "torque_energy", None, ".4g"),
    ("TV(τ)/s max joint [N m/s]", "torque_variation_per_s", max, ".3g"),
    ("τ power >25 Hz max joint", "torque_hf_fraction", max, ".2e"),
    ("at τ limit max joint", "saturated_fraction", max, ".3f"),
    ("ctrl [µs/step]", "controller_us_per_step", None, ".1f"),
    ("real-time factor", "real_time_factor", None, ".1f"),
)


def _cell(metrics: dict, key: str, reduce, fmt: str) -> str:
    value = metrics[key]
    if reduce is not None:
        value = reduce(value)
    if fmt == "mm":
        return f"{value * 1e3:.4f}"
    return format(value, fmt)


def rows(runs: Sequence) -> list[list[str]]:
    """Header row, then one row per run (label, status, then COLUMNS)."""
    table = [["run", "status", *(c[0] for c in COLUMNS)]]
    for run in runs:
        table.append([run.label, run_status(run.metrics, run.error), *(_cell(run.metrics, key, red, fmt) for _, key, red, fmt in COLUMNS)])
    return table


def render_markdown(table: Sequence[Sequence[str]]) -> str:
    """A header row and body rows as a Markdown table."""
    lines = ["| " + " | ".join(table[0]) + " |", "|" + "---|" * len(table[0])]
    lines += ["| " + " | ".join(r) + " |" for r in table[1:]]
    return "\n".join(lines) + "\n"


def render_csv(table: Sequence[Sequence[str]]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer).writerows(table)
    return buffer.getvalue()


def markdown(runs: Sequence) -> str:
    return render_markdown(rows(runs))


def to_csv(runs: Sequence) -> str:
    return render_csv(rows(runs))


def plain(runs: Sequence) -> str:
    """A terminal table: one block per run, one metric per line (wide tables wrap badly)."""
    table = rows(runs)
    width = max(len(h) for h in table[0])
    blocks = []
    for r in table[1:]:
        blocks.append("\n".join(f"  {h:<{width}}  {v}" for h, v in zip(table[0], r)))
    return "\n\n".join(blocks)
