"""Sweep files: base experiments and the axes to vary, expanded into points (resolved runs).

A point is one base experiment's TOML document with one controller kept and some keys
overridden, so every value goes through ``parse_experiment``'s own checks when it runs. Keys
are dotted paths into the document: ``scenario.payload.mass``, ``initial.offset``,
``controllers.<label>.<parameter>`` (``*`` for every controller), ``controllers.<label>.nominal``.

    name = "sweep_payload"
    base = "compare_planar2_payload.toml"   # one file, or a list (the base is then an axis)
    keep = ["NSMC", "CT nominal model"]     # controllers by label (default: all)
    [[controllers]]                          # added to the base(s); base = "stem": to that one only
    [set]                                    # fixed overrides for every point
    [grid]                                   # key = [values] | {start, stop, num} | {start, stop, step}
    [random]                                 # draws, seed, key = {uniform | log_uniform | normal | integers | choice = [...]}
    [output]                                 # folder

Points are the product base × grid × draws × controllers; a point is keyed by a hash of its
resolved document, so a point whose swept key does not apply (a gain of another controller)
collapses into one, and a rerun recognises the points it has already done.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.control.registry import controller_class
from nsmc.errors import BadExperimentFile, NsmcError, close_matches, deprecated
from nsmc.experiment.experiment import current_spellings, parse_experiment, read_toml
from nsmc.experiment.schema import CONTROLLER_KEYS, TABLES, OutputTable, SweepFile, check_table, table_keys, toml_types
from nsmc.robots.formats import looks_like_robot_file
from nsmc.sim.nominal import KEYS as NOMINAL_KEYS
from nsmc.sim.nominal import OLD_URDF, URDF

NUMBER = (int, float)
DISTRIBUTIONS = ("uniform", "log_uniform", "normal", "integers", "choice")
#: Bumped when the meaning of a resolved document changes, so old stored points are not reused.
HASH_VERSION = "nsmc-sweep-1"
#: Points (and grid values, draws) a sweep may make: each is a run and a file; more is a typo.
MAX_POINTS = 100_000


@dataclasses.dataclass(frozen=True)
class Point:
    """One run of a sweep.

    Attributes:
        index: position in the sweep's order; base: the base file's stem; controller: label;
        values: swept key -> value (None where the key does not apply to this controller);
        draw: random draw number (None without [random]); path: the base file (for messages
        and relative URDF paths); doc: the resolved experiment document; hash: its key.
    """

    index: int
    base: str
    controller: str
    values: dict[str, Any]
    draw: int | None
    path: str
    doc: dict[str, Any]
    hash: str

    def task(self) -> dict[str, Any]:
        """What a worker receives: small, plain and picklable (no Robot, no arrays)."""
        return {"hash": self.hash, "path": self.path, "doc": self.doc}

    def info(self) -> dict[str, Any]:
        """The point's columns in the table (before its outcome)."""
        return {"point": self.index, "hash": self.hash, "base": self.base, "controller": self.controller, "draw": self.draw}


@dataclasses.dataclass
class Sweep:
    """A parsed, checked sweep file and its points."""

    path: Path
    text: str
    name: str
    grid_axes: list[str]
    random_axes: list[str]
    points: list[Point]
    output: Path
    draws: int | None

    @property
    def axes(self) -> list[str]:
        """Every swept key: the grid's, then the random ones."""
        return self.grid_axes + self.random_axes


def _type_name(types: tuple[type, ...]) -> str:
    def name(t: type) -> str:
        if t in NUMBER:
            return "number" if float in types else "an integer"
        return {"dict": "a table", "list": "a list", "str": "a string", "bool": "true or false"}.get(t.__name__, t.__name__)

    return " or ".join(dict.fromkeys(name(t) for t in types))


def _check_type(value: Any, types: tuple[type, ...], what: str, path: Path) -> None:
    if isinstance(value, bool) and bool not in types or not isinstance(value, types):
        raise BadExperimentFile(f"{path}: {what} must be {_type_name(types)}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class GridRange:
    """A [grid] key's values as a range: start, stop and one of num (linspace) or step."""

    start: float
    stop: float
    num: int | None = None
    step: float | None = None


def _check_keys(table: Mapping, cls: type, where: str, path: Path) -> None:
    check_table(table, cls, where, path, _type_name)


def load_sweep(path: Path | str) -> Sweep:
    """Read, check and expand a sweep file; BadExperimentFile names the file and key."""
    doc, text = read_toml(path)
    return parse_sweep(doc, Path(path), text)


def parse_sweep(doc: Mapping[str, Any], path: Path, text: str = "") -> Sweep:
    _check_keys(doc, SweepFile, "the top level", path)
    if "base" not in doc:
        raise BadExperimentFile(f'{path}: a sweep needs base = "EXPERIMENT.toml" (or a list of experiment files)')
    base_files = [doc["base"]] if isinstance(doc["base"], str) else list(doc["base"])
    if not base_files:
        raise BadExperimentFile(f"{path}: base lists no experiment file")
    for i, file in enumerate(base_files):
        _check_type(file, (str,), f"base entry {i + 1}", path)
    bases = [Path(f) if Path(f).is_absolute() else path.parent / f for f in base_files]
    base_docs = {b: _base_doc(b, path) for b in bases}
    stems = [b.stem for b in bases]
    if len(set(stems)) != len(stems):
        raise BadExperimentFile(f"{path}: two base files share the name '{next(s for s in stems if stems.count(s) > 1)}'")

    _add_controllers(doc.get("controllers", []), base_docs, path)
    _keep_controllers(doc.get("keep"), base_docs, path)
    labels = {_label(e): e["name"] for d in base_docs.values() for e in d["controllers"]}

    _check_keys(doc.get("output", {}), OutputTable, "[output]", path)
    fixed = doc.get("set", {})
    grid = {key: _grid_values(key, spec, path) for key, spec in doc.get("grid", {}).items()}
    draws, random_values = _random_values(doc.get("random"), path)
    for key in set(grid) & set(random_values):
        raise BadExperimentFile(f"{path}: key '{key}' is both in [grid] and in [random]; sweep it in one of them")
    spelled: dict[str, str] = {}  # a key under its new spelling -> as the file wrote it
    for section, keys in (("[set]", fixed), ("[grid]", grid), ("[random]", random_values)):
        for key in keys:
            check_key(key, labels, section, path)
            values = keys[key] if section != "[set]" else [keys[key]]
            if key.startswith("controllers.") and key.endswith(".nominal") and OLD_URDF in values:
                deprecated(f"{path}: {section} key '{key}'", f'"{OLD_URDF}"', f'"{URDF}" (the URDF\'s own model)')
            new = _new_spelling(key, labels)
            if new in spelled and spelled[new] != key:
                raise BadExperimentFile(
                    f"{path}: {section} key '{key}' and '{spelled[new]}' name the same parameter; give only '{new}'"
                )
            spelled[new] = key
    for base, base_doc in base_docs.items():
        _dry_check(base, base_doc, fixed, path)

    total = len(base_docs) * math.prod(len(v) for v in grid.values()) * (draws or 1)
    total *= max(len(d["controllers"]) for d in base_docs.values())
    if total > MAX_POINTS:
        raise BadExperimentFile(f"{path}: the sweep makes up to {total:.3g} points, over the limit of {MAX_POINTS}; split it")
    points: list[Point] = []
    seen: set[str] = set()
    combos = list(itertools.product(*grid.values()))
    for base, base_doc in base_docs.items():
        for combo in combos:
            for draw in range(draws) if draws else [None]:
                values = dict(zip(grid, combo))
                if draw is not None:
                    values.update({key: v[draw] for key, v in random_values.items()})
                for entry in base_doc["controllers"]:
                    point = _point(len(points), base, base_doc, entry, fixed, values, draw, path)
                    if point.hash not in seen:  # a swept key that does not apply: same run
                        seen.add(point.hash)
                        points.append(point)
    output = Path(doc.get("output", {}).get("folder", Path("results") / path.stem))
    return Sweep(path, text, doc.get("name", path.stem), list(grid), list(random_values), points, output, draws)


def _label(entry: Mapping[str, Any]) -> str:
    return entry.get("label", entry["name"])


def _base_doc(base: Path, path: Path) -> dict[str, Any]:
    try:
        doc, _ = read_toml(base)
    except BadExperimentFile as exc:
        raise BadExperimentFile(f"{path}: base {exc}") from None
    if not isinstance(doc.get("controllers"), list) or not all(isinstance(e, dict) and "name" in e for e in doc["controllers"]):
        raise BadExperimentFile(f"{path}: base {base} needs [[controllers]] entries with a name")
    robot = doc.get("robot", {})
    name = robot.get("name") if isinstance(robot, dict) else None
    if isinstance(name, str) and looks_like_robot_file(name) and not Path(name).is_absolute():
        robot["name"] = str((base.parent / name).resolve())  # the point no longer depends on the file's folder
    for key in ("name", "description", "output"):  # not part of a run: points of two sweeps may coincide
        doc.pop(key, None)
    # new spellings only in the points: an old file and its rewrite give the same hashes
    doc["controllers"] = [
        current_spellings(e, f"{base}: [[controllers]] entry {i + 1}") for i, e in enumerate(doc["controllers"])
    ]
    return doc


def _add_controllers(entries: list, base_docs: dict[Path, dict], path: Path) -> None:
    stems = {b.stem: b for b in base_docs}
    for i, entry in enumerate(entries):
        where = f"[[controllers]] entry {i + 1}"
        if not isinstance(entry, dict) or "name" not in entry:
            raise BadExperimentFile(f"{path}: {where} needs a name")
        entry = current_spellings(entry, f"{path}: {where}")
        only = entry.pop("base", None)
        if only is not None and Path(str(only)).stem not in stems:
            raise BadExperimentFile(
                f"{path}: {where}: base '{only}' is not one of the sweep's bases{close_matches(str(only), stems)}; bases: {', '.join(stems)}"
            )
        for base, base_doc in base_docs.items():
            if only is None or Path(str(only)).stem == base.stem:
                if _label(entry) in {_label(e) for e in base_doc["controllers"]}:
                    raise BadExperimentFile(
                        f"{path}: {where}: base {base.name} already has a controller labelled '{_label(entry)}'"
                    )
                base_doc["controllers"].append(copy.deepcopy(entry))


def _keep_controllers(keep: list | None, base_docs: dict[Path, dict], path: Path) -> None:
    if keep is None:
        return
    if not keep:
        raise BadExperimentFile(f"{path}: keep lists no controller")
    labels = {_label(e) for d in base_docs.values() for e in d["controllers"]}
    for label in keep:
        if label not in labels:
            raise BadExperimentFile(
                f"{path}: keep names '{label}', which no base controller is labelled{close_matches(str(label), labels)}; "
                f"labels: {', '.join(sorted(labels))}"
            )
    for base, base_doc in base_docs.items():
        base_doc["controllers"] = [e for e in base_doc["controllers"] if _label(e) in keep]
        if not base_doc["controllers"]:
            raise BadExperimentFile(f"{path}: keep leaves no controller of base {base.name}")


def _grid_values(key: str, spec: Any, path: Path) -> list[Any]:
    where = f"[grid] '{key}'"
    if isinstance(spec, list):
        if not spec:
            raise BadExperimentFile(f"{path}: {where} lists no value")
        return list(spec)
    if not isinstance(spec, dict):
        raise BadExperimentFile(f"{path}: {where} must be a list of values or a table {{start, stop, num | step}}, got {spec!r}")
    _check_keys(spec, GridRange, where, path)
    if "start" not in spec or "stop" not in spec or ("num" in spec) == ("step" in spec):
        raise BadExperimentFile(f"{path}: {where} needs start, stop and one of num, step")
    start, stop = float(spec["start"]), float(spec["stop"])
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise BadExperimentFile(f"{path}: {where} start and stop must be finite, got {spec}")
    values: np.ndarray
    if "num" in spec:
        if not 1 <= spec["num"] <= MAX_POINTS:
            raise BadExperimentFile(f"{path}: {where} num must be from 1 to {MAX_POINTS}, got {spec['num']}")
        values = np.linspace(start, stop, spec["num"])
    else:
        step = float(spec["step"])
        if step <= 0 or stop < start:
            raise BadExperimentFile(f"{path}: {where} needs step > 0 and stop >= start, got {spec}")
        if (stop - start) / step >= MAX_POINTS:
            raise BadExperimentFile(f"{path}: {where} makes {(stop - start) / step:.3g} values, over the limit of {MAX_POINTS}")
        values = start + step * np.arange(int(np.floor((stop - start) / step + 1e-9)) + 1)
    return [round(float(v), 12) for v in values]  # 0.75, not 0.7500000000000001


def _random_values(spec: Mapping | None, path: Path) -> tuple[int | None, dict[str, list[Any]]]:
    """(draws, key -> one value per draw); the draws come from one generator seeded by ``seed``."""
    if spec is None:
        return None, {}
    for key in ("draws", "seed"):
        if key in spec:
            _check_type(spec[key], (int,), f"[random] {key}", path)
    if "draws" not in spec or not 1 <= spec["draws"] <= MAX_POINTS:
        raise BadExperimentFile(f"{path}: [random] needs draws = N (1 <= N <= {MAX_POINTS}), got {spec.get('draws')!r}")
    axes = {k: v for k, v in spec.items() if k not in ("draws", "seed")}
    if not axes:
        raise BadExperimentFile(
            f'{path}: [random] has draws but no key to draw (e.g. "scenario.payload.mass" = {{ uniform = [0, 2] }})'
        )
    rng = np.random.default_rng(spec.get("seed", 0))
    draws = spec["draws"]
    return draws, {key: _draw(key, law, draws, rng, path) for key, law in axes.items()}


def _draw(key: str, law: Any, draws: int, rng: np.random.Generator, path: Path) -> list[Any]:
    where = f"[random] '{key}'"
    if not isinstance(law, dict) or len(law) != 1:
        raise BadExperimentFile(f"{path}: {where} must be a table with one of {', '.join(DISTRIBUTIONS)}, got {law!r}")
    ((kind, args),) = law.items()
    if kind not in DISTRIBUTIONS:
        raise BadExperimentFile(
            f"{path}: {where}: unknown distribution '{kind}'{close_matches(kind, DISTRIBUTIONS)}; distributions: {', '.join(DISTRIBUTIONS)}"
        )
    if not isinstance(args, list) or not args:
        raise BadExperimentFile(f"{path}: {where} {kind} needs a list of values, got {args!r}")
    if kind == "choice":
        return [args[i] for i in rng.integers(0, len(args), draws)]
    if len(args) != 2 or not all(isinstance(a, NUMBER) and not isinstance(a, bool) for a in args):
        raise BadExperimentFile(f"{path}: {where} {kind} needs two numbers [low, high] (normal: [mean, std]), got {args!r}")
    lo, hi = args
    if kind == "normal":
        if hi < 0:
            raise BadExperimentFile(f"{path}: {where} normal std must be >= 0, got {hi}")
        return [float(x) for x in rng.normal(lo, hi, draws)]
    if not lo < hi:
        raise BadExperimentFile(f"{path}: {where} {kind} needs low < high, got {args}")
    if kind == "integers":
        return [int(x) for x in rng.integers(int(lo), int(hi), draws, endpoint=True)]
    if kind == "log_uniform":
        if lo <= 0:
            raise BadExperimentFile(f"{path}: {where} log_uniform needs low > 0, got {lo}")
        return [float(x) for x in np.exp(rng.uniform(np.log(lo), np.log(hi), draws))]
    return [float(x) for x in rng.uniform(lo, hi, draws)]


def check_key(key: str, labels: Mapping[str, str], section: str, path: Path) -> None:
    """A dotted key must name a key of the experiment schema or a controller's parameter."""
    parts = key.split(".")
    if any(not p for p in parts):
        raise BadExperimentFile(f"{path}: {section} key '{key}' has an empty part")
    if parts[0] == "controllers":
        _check_controller_key(key, parts, labels, section, path)
        return
    table = ""
    for i, part in enumerate(parts):
        keys = table_keys(TABLES[table])
        where = f"[{table}]" if table else "the top level of an experiment"
        if part not in keys:
            raise BadExperimentFile(
                f"{path}: {section} key '{key}': no '{part}' in {where}{close_matches(part, keys)}; keys: {', '.join(keys)}"
            )
        sub = f"{table}.{part}" if table else part
        if i < len(parts) - 1 and sub not in TABLES:
            raise BadExperimentFile(f"{path}: {section} key '{key}': '{part}' is a value, not a table")
        if i == len(parts) - 1 and sub in TABLES and dict not in toml_types(keys[part]):
            raise BadExperimentFile(f"{path}: {section} key '{key}': '{part}' is a list of tables; it cannot be swept by key")
        table = sub


def _check_controller_key(key: str, parts: list[str], labels: Mapping[str, str], section: str, path: Path) -> None:
    if len(parts) < 3:
        raise BadExperimentFile(f"{path}: {section} key '{key}' must be controllers.<label>.<parameter> (label * for all)")
    label, name = parts[1], parts[2]
    if label != "*" and label not in labels and label not in labels.values():
        raise BadExperimentFile(
            f"{path}: {section} key '{key}': no controller labelled '{label}'{close_matches(label, labels)}; "
            f"labels: {', '.join(labels)}"
        )
    laws = set(labels.values()) if label == "*" else {labels.get(label, label)}
    allowed = set(CONTROLLER_KEYS)
    for law in laws:
        try:
            cls = controller_class(law)
        except NsmcError:
            continue  # an unknown law is reported by the base's own check
        allowed |= {f.name for f in dataclasses.fields(cls.Params)}
        if name in cls.renamed:  # ``apply`` sets the new name
            deprecated(f"{path}: {section} key '{key}'", f"{law} parameter '{name}'", f"'{cls.renamed[name]}'")
            allowed.add(name)
    if name not in allowed:
        raise BadExperimentFile(
            f"{path}: {section} key '{key}': controller '{label}' has no parameter '{name}'{close_matches(name, allowed)}; "
            f"parameters: {', '.join(sorted(allowed))}"
        )
    rest = parts[3:]
    if rest and name != "nominal":
        raise BadExperimentFile(f"{path}: {section} key '{key}': '{name}' is a value, not a table")
    if rest and rest[0] not in NOMINAL_KEYS:
        raise BadExperimentFile(
            f"{path}: {section} key '{key}': no '{rest[0]}' in a nominal model{close_matches(rest[0], NOMINAL_KEYS)}; "
            f"keys: {', '.join(NOMINAL_KEYS)}"
        )
    if len(rest) > 1 and (rest[0] != "payload" or len(rest) > 2 or rest[1] not in table_keys(TABLES["scenario.payload"])):
        raise BadExperimentFile(f"{path}: {section} key '{key}' does not name a key of the nominal model")


def apply(doc: dict[str, Any], key: str, value: Any, path: Path) -> bool:
    """Set dotted ``key`` in a one-controller document; False when it names another controller."""
    parts = key.split(".")
    table = doc
    if parts[0] == "controllers":
        (entry,) = doc["controllers"]
        if parts[1] not in ("*", _label(entry), entry["name"]):
            return False
        table, parts = entry, parts[2:]
        parts[0] = _renamed(entry["name"]).get(parts[0], parts[0])  # an old spelling (check_key said so)
        if parts == ["nominal"] and value == OLD_URDF:
            value = URDF
    for part in parts[:-1]:
        sub = table.setdefault(part, {})
        if not isinstance(sub, dict):
            raise BadExperimentFile(f"{path}: key '{key}': '{part}' is {sub!r}, not a table (set it to a table in [set] first)")
        table = sub
    table[parts[-1]] = copy.deepcopy(value)
    return True


def _new_spelling(key: str, labels: Mapping[str, str]) -> str:
    """A dotted key with an old parameter name of a labelled controller under its new name."""
    parts = key.split(".")
    if parts[0] != "controllers" or len(parts) < 3 or parts[1] == "*":
        return key
    parts[2] = _renamed(labels.get(parts[1], parts[1])).get(parts[2], parts[2])
    return ".".join(parts)


def _renamed(law: str) -> Mapping[str, str]:
    """The law's old parameter names -> new (none for a law that is not registered)."""
    try:
        return controller_class(law).renamed
    except NsmcError:
        return {}


def _dry_check(base: Path, base_doc: dict, fixed: Mapping[str, Any], path: Path) -> None:
    """The base with the fixed overrides must be a valid experiment (swept values are checked per point)."""
    entries = []
    for entry in base_doc["controllers"]:
        one = {**base_doc, "controllers": [copy.deepcopy(entry)]}
        for key, value in fixed.items():
            apply(one, key, value, path)
        entries.append(one["controllers"][0])
    checked = copy.deepcopy(base_doc)
    for key, value in fixed.items():
        if not key.startswith("controllers."):
            apply(checked, key, value, path)
    checked["controllers"] = entries
    try:
        parse_experiment(checked, base)
    except NsmcError as exc:
        raise BadExperimentFile(f"{path}: base {base.name} with [set]: {exc}") from None


def _point(
    index: int, base: Path, base_doc: dict, entry: dict, fixed: Mapping, values: Mapping, draw: int | None, path: Path
) -> Point:
    doc = copy.deepcopy({**base_doc, "controllers": [entry]})
    for key, value in fixed.items():
        apply(doc, key, value, path)
    applied = {key: value if apply(doc, key, value, path) else None for key, value in values.items()}
    return Point(index, base.stem, _label(entry), applied, draw, str(base.resolve()), doc, run_hash(doc))


def run_hash(doc: Mapping[str, Any]) -> str:
    """A key of the resolved run: the same document (whatever the sweep) gives the same hash."""
    text = json.dumps([HASH_VERSION, doc], sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]
