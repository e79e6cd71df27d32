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
#: A results file declaring more than this (all arrays) is refused from its header alone.
MAX_ARRAY_BYTES = 4 * 2**30
MAX_META_BYTES = 16 * 2**20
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
        """The control period T [s]; from meta when the run has one sample (diverged on its first step)."""
        if self.t.shape[0] >= 2:
            return float(self.t[1] - self.t[0])
        return float(dict(self.meta.get("simulation") or {}).get("dt", float("nan")))

    @property
    def cartesian_error(self) -> np.ndarray:
        """‖p − p_d‖ per sample [m]."""
        return np.linalg.norm(self.p - self.p_d, axis=1)

    def check(self) -> None:
        """Raise BadResults when arrays disagree in length or hold non-finite values.

        A partial run (diverged) may hold non-finite torques and errors in its last row (the
        step that diverged); its times, configurations and paths must still be finite, so
        that it can be shown."""
        rows = self.t.shape[0]
        finite = ("t", "q", "q_d", "p", "p_d") if self.partial else ARRAYS
        for name in ARRAYS:
            arr = getattr(self, name)
            if arr.shape[0] != rows:
                raise BadResults(f"result array '{name}' has {arr.shape[0]} rows, t has {rows}")
            if name in finite and not np.all(np.isfinite(arr)):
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
            if (folder / "meta.json").stat().st_size > MAX_META_BYTES:
                raise BadResults(f"{folder / 'meta.json'}: over {MAX_META_BYTES // 2**20} MB; not a meta.json nsmc wrote")
            meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise BadResults(f"{folder}: not a results folder (no meta.json)") from None
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            raise BadResults(f"{folder / 'meta.json'}: corrupted ({' '.join(str(exc).split())[:200]})") from None
        except OSError as exc:
            raise BadResults(f"{folder / 'meta.json'}: cannot read ({exc.strerror})") from None
        if not isinstance(meta, dict):
            raise BadResults(f"{folder / 'meta.json'}: corrupted (a JSON object expected, got {type(meta).__name__})")
        version = meta.pop("format_version", None)
        if version != FORMAT_VERSION:
            raise BadResults(f"{folder}: results format version {version}, this nsmc reads version {FORMAT_VERSION}")
        try:
            check_npz_header(folder / "arrays.npz")  # shapes and sizes, before anything is allocated
            with np.load(folder / "arrays.npz", allow_pickle=False) as npz:
                arrays = {name: npz[name] for name in ARRAYS}
        except FileNotFoundError:
            raise BadResults(f"{folder}: arrays.npz is missing") from None
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
            raise BadResults(f"{folder / 'arrays.npz'}: corrupted ({exc})") from None
        result = cls(**arrays, meta=meta)
        result.check()
        return result


def check_npz_header(path: Path) -> dict[str, tuple[int, ...]]:
    """The shape of each array of a Result's ``arrays.npz``, read from the .npy headers only.

    Raises BadResults, naming the array, for a missing array, a non-numeric or object dtype,
    shapes that disagree (rows with ``t``; q and q_d alike; v, tau, ... alike; p, p_d with 3
    columns), or more than MAX_ARRAY_BYTES in all: all before any array is read.
    """
    try:
        archive = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise BadResults(f"{path.parent}: arrays.npz is missing") from None
    shapes: dict[str, tuple[int, ...]] = {}
    total = 0
    with archive:
        members = set(archive.namelist())
        for name in ARRAYS:
            if f"{name}.npy" not in members:
                raise BadResults(f"{path}: array '{name}' is missing")
            with archive.open(f"{name}.npy") as stream:
                try:
                    version = np.lib.format.read_magic(stream)
                    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                    shape, _, dtype = read(stream)
                except (ValueError, SyntaxError, TypeError) as exc:
                    raise BadResults(f"{path}: array '{name}' has a corrupted header ({exc})") from None
            if dtype.hasobject or dtype.kind not in "fiu":
                raise BadResults(f"{path}: array '{name}' has dtype {dtype}, not numbers")
            shapes[name] = tuple(int(x) for x in shape)
            total += int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if total > MAX_ARRAY_BYTES:
        raise BadResults(f"{path}: its arrays declare {total / 2**30:.1f} GiB, over the {MAX_ARRAY_BYTES / 2**30:.0f} GiB limit")
    rows = shapes["t"][0] if len(shapes["t"]) == 1 else -1
    if rows < 1:
        raise BadResults(f"{path}: array 't' has shape {shapes['t']}; one row per sample (at least one) expected")
    widths = {"q": shapes["q"][1:], "v": shapes["v"][1:], "p": (3,)}
    for name, shape in shapes.items():
        like = "t" if name in ("t", "ctrl_time") else "q" if name in ("q", "q_d") else "p" if name in ("p", "p_d") else "v"
        expected = (rows,) if like == "t" else (rows, *widths[like])
        if shape != expected or (like != "t" and len(shape) != 2):
            raise BadResults(f"{path}: array '{name}' has shape {shape}, expected {expected if len(expected) > 1 else (rows,)}")
    return shapes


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
