"""A sweep's results folder: one JSON file per finished point, and the table built from them.

Each point is written as ``points/<hash>.json`` the moment its result arrives (to a temporary
name, then renamed), so killing the driver loses nothing that was done, and a rerun of the
same sweep skips every point whose file exists. The table (``sweep.csv``, ``sweep.parquet``)
is assembled from those files in the sweep's order: one row per point, exactly once.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from nsmc.errors import BadResults
from nsmc.results.output import write_file
from nsmc.studies.sweep.spec import Point


class PointStore:
    """The ``points/`` folder of a sweep's results folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.points = self.folder / "points"

    def clear(self) -> None:
        shutil.rmtree(self.points, ignore_errors=True)

    def done(self) -> dict[str, dict[str, Any]]:
        """hash -> stored row, for every complete point file (a torn temporary file is ignored)."""
        rows = {}
        if self.points.is_dir():
            for file in self.points.glob("*.json"):
                try:
                    row = json.loads(file.read_text(encoding="utf-8"))
                except (OSError, ValueError, RecursionError) as exc:  # ValueError: JSON and UTF-8 errors
                    reason = " ".join(str(exc).split())[:200]
                    raise BadResults(f"{file}: unreadable point file ({reason}); delete it to rerun that point") from None
                if not (isinstance(row, dict) and row.get("hash") == file.stem and isinstance(row.get("status"), str)):
                    raise BadResults(
                        f"{file}: not a sweep point (a JSON object with this file's hash and a status);"
                        " delete it to rerun that point"
                    )
                rows[row["hash"]] = row
        return rows

    def put(self, row: dict[str, Any]) -> None:
        """Store one finished point atomically (write a temporary file, then rename)."""
        self.points.mkdir(parents=True, exist_ok=True)
        text = json.dumps(row, allow_nan=True, default=str)
        write_file(self.points / f"{row['hash']}.json", lambda tmp: tmp.write_text(text))


def frame(points: Sequence[Point], axes: Sequence[str], rows: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """One row per point that has a stored result, in the sweep's order.

    Columns: point, hash, base, robot, controller, draw, the swept keys, status, error, every
    metric (per-DOF ones as lists plus ``<name>_max``), the closed loop that ran it (engine), wall
    and CPU time, worker, and whether the worker had the reference cached.
    """
    records = []
    for p in points:
        row = rows.get(p.hash)
        if row is None:
            continue
        record = {**p.info(), "robot": row.get("robot")}
        record.update({key: p.values.get(key) for key in axes})
        record.update({"status": row["status"], "error": row.get("error", "")})
        for key, value in (row.get("metrics") or {}).items():
            record[key] = value
            if isinstance(value, list) and key != "window":
                record[f"{key}_max"] = max(value) if value else float("nan")
        for key in ("engine", "wall_s", "cpu_s", "worker", "reference_cached"):
            record[key] = row.get(key)
        records.append(record)
    return pd.DataFrame.from_records(records)


def write_table(table: pd.DataFrame, folder: Path) -> list[Path]:
    """sweep.csv (lists as JSON text) and sweep.parquet (lists as list columns), each atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    csv = table.copy()
    for column in csv.columns:
        if csv[column].map(lambda v: isinstance(v, list)).any():
            csv[column] = csv[column].map(lambda v: json.dumps(v) if isinstance(v, list) else v)
    return [
        write_file(folder / "sweep.csv", lambda tmp: csv.to_csv(tmp, index=False)),
        write_file(folder / "sweep.parquet", lambda tmp: _parquet(table, tmp)),
    ]


def _parquet(table: pd.DataFrame, file: Path) -> None:
    # Swept values may mix types across points (None where a key does not apply, strings for a
    # choice): give pyarrow one type per column.
    out = table.copy()
    for column in out.columns:
        values = [v for v in out[column] if v is not None and not (isinstance(v, float) and v != v)]
        if values and not all(isinstance(v, (int, float, bool, list)) for v in values):
            out[column] = out[column].map(lambda v: None if v is None else str(v))
    out.to_parquet(file, index=False)
