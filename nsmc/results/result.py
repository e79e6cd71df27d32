"""The Result of one run: plain arrays every consumer reads, and their round trip to disk.

A results folder holds ``arrays.npz`` (the arrays below), ``meta.json`` (robot, controller,
scenario, timings, versions), ``metrics.json`` and, when the run came from one, the resolved
experiment file ``experiment.toml``.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.errors import BadResults

FORMAT_VERSION = 1
ARRAYS = ("t", "q", "v", "tau", "tau_cmd", "q_d", "v_d", "a_d", "e_q", "e_v", "p", "p_d", "ctrl_time")


@dataclasses.dataclass(eq=False)
class Result:
    """One closed-loop run, sampled at the control instants t_k = k T (k = 0..N).

    Attributes:
        t: [s]; q: measured-free true configuration (nq); v: true q̇ [rad/s];
        tau: torque applied to the plant (after saturation) [N m]; tau_cmd: controller output;
        q_d, v_d, a_d: reference; e_q = q ⊖ q_d and e_v = q̇ − q̇_d in the tangent space;
        p, p_d: end-effector position and its reference [m]; ctrl_time: controller wall time
        per step [s]; meta: what produced the run (plain JSON values).
        partial: True when the run stopped early (divergence, interruption).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    tau_cmd: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    e_q: np.ndarray
    e_v: np.ndarray
    p: np.ndarray
    p_d: np.ndarray
    ctrl_time: np.ndarray
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def partial(self) -> bool:
        return bool(self.meta.get("partial", False))

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def cartesian_error(self) -> np.ndarray:
        """‖p − p_d‖ per sample [m]."""
        return np.linalg.norm(self.p - self.p_d, axis=1)

    def check(self) -> None:
        """Raise BadResults when arrays disagree in length or hold non-finite values."""
        rows = self.t.shape[0]
        for name in ARRAYS:
            arr = getattr(self, name)
            if arr.shape[0] != rows:
                raise BadResults(f"result array '{name}' has {arr.shape[0]} rows, t has {rows}")
            if not np.all(np.isfinite(arr)):
                raise BadResults(f"result array '{name}' holds non-finite values")

    def truncated(self, rows: int) -> Result:
        """The first ``rows`` samples (for a run that stopped early), marked partial."""
        arrays = {name: getattr(self, name)[:rows].copy() for name in ARRAYS}
        return Result(**arrays, meta={**self.meta, "partial": True})

    def save(self, folder: Path, metrics: dict | None = None, experiment_text: str | None = None) -> None:
        """Write the arrays, metadata, metrics and resolved experiment file into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(folder / "arrays.npz", **{name: getattr(self, name) for name in ARRAYS})
        meta = {"format_version": FORMAT_VERSION, **self.meta}
        (folder / "meta.json").write_text(json.dumps(meta, indent=2, default=_json_default) + "\n")
        if metrics is not None:
            (folder / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_json_default) + "\n")
        if experiment_text is not None:
            (folder / "experiment.toml").write_text(experiment_text)

    @classmethod
    def load(cls, folder: Path) -> Result:
        """Read a folder written by :meth:`save`; BadResults names what is wrong with it."""
        folder = Path(folder)
        try:
            meta = json.loads((folder / "meta.json").read_text())
        except FileNotFoundError:
            raise BadResults(f"{folder}: not a results folder (no meta.json)") from None
        except json.JSONDecodeError as exc:
            raise BadResults(f"{folder / 'meta.json'}: corrupted ({exc})") from None
        if not isinstance(meta, dict):
            raise BadResults(f"{folder / 'meta.json'}: corrupted (a JSON object expected, got {type(meta).__name__})")
        version = meta.pop("format_version", None)
        if version != FORMAT_VERSION:
            raise BadResults(f"{folder}: results format version {version}, this nsmc reads version {FORMAT_VERSION}")
        try:
            with np.load(folder / "arrays.npz") as npz:
                missing = [name for name in ARRAYS if name not in npz.files]
                if missing:
                    raise BadResults(f"{folder / 'arrays.npz'}: array '{missing[0]}' is missing")
                arrays = {name: npz[name] for name in ARRAYS}
        except FileNotFoundError:
            raise BadResults(f"{folder}: arrays.npz is missing") from None
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
            raise BadResults(f"{folder / 'arrays.npz'}: corrupted ({exc})") from None
        result = cls(**arrays, meta=meta)
        result.check()
        return result


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
