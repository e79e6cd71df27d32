"""The metrics table: one row per run, the same columns for every controller.

Two forms: ``markdown``/``plain`` for display (rounded, per-DOF values reduced to the worst
joint), and ``to_csv`` for reading back (every metric and DOF its own column, full precision).
"""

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
        table.append(
            [run.label, run_status(run.metrics, run.error), *(_cell(run.metrics, key, red, fmt) for _, key, red, fmt in COLUMNS)]
        )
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


def numeric_rows(runs: Sequence) -> list[list]:
    """Header, then one row per run: ``run``, ``status``, then every metric as numbers, a
    per-DOF metric as one column per DOF (``rms_joint_error[joint1]``), the window as
    ``window[start]``/``window[end]``, ``partial`` as 0/1."""
    header: dict[str, None] = {"run": None, "status": None}
    records = []
    for run in runs:
        record = {"run": run.label, "status": run_status(run.metrics, run.error), **_numeric_columns(run)}
        header.update(dict.fromkeys(record))
        records.append(record)
    return [list(header), *([record.get(column, "") for column in header] for record in records)]


def _numeric_columns(run) -> dict[str, float | int]:
    dofs = run.result.meta.get("dof_names") or []
    columns: dict[str, float | int] = {}
    for key, value in run.metrics.items():
        if key == "window":
            columns["window[start]"], columns["window[end]"] = value
        elif isinstance(value, bool):
            columns[key] = int(value)
        elif isinstance(value, list):
            names = dofs if len(dofs) == len(value) else [str(i) for i in range(len(value))]
            columns.update({f"{key}[{name}]": x for name, x in zip(names, value)})
        elif isinstance(value, int | float):
            columns[key] = value
    return columns


def to_csv(runs: Sequence) -> str:
    """metrics.csv: ``numeric_rows``, floats written with repr (they read back exactly)."""
    return render_csv([[repr(x) if isinstance(x, float) else x for x in row] for row in numeric_rows(runs)])


def plain(runs: Sequence) -> str:
    """A terminal table: one block per run, one metric per line (wide tables wrap badly)."""
    table = rows(runs)
    width = max(len(h) for h in table[0])
    blocks = []
    for r in table[1:]:
        blocks.append("\n".join(f"  {h:<{width}}  {v}" for h, v in zip(table[0], r)))
    return "\n\n".join(blocks)
