"""The typed schema of experiment and sweep files: one dataclass per TOML table.

A table that builds an object is described by that object's own dataclass (``[simulation]``
by ``SimOptions`` plus the run's duration and period, ``[scenario.payload]`` by ``Payload``,
``[metrics]`` by ``MetricOptions``, ...); the tables that build none (``[robot]``,
``[reference]``, ``[initial]``, ``[output]``, the top levels) have theirs here. A key is a
field; its type annotation says which TOML values it takes and its default is the default.

``check_table`` validates a table against its dataclass with msgspec: an unknown key (with
the nearest known one) or a value of the wrong TOML type is a BadExperimentFile naming the
file, the table and the key. Only the TOML type is checked here (number, string, array,
table, ...); lengths per joint, signs and names are checked by what the table builds, whose
messages say what a value must be for this robot.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import msgspec

from nsmc.drivers.safety import SafetySettings
from nsmc.errors import BadExperimentFile, close_matches
from nsmc.results.metrics import MetricOptions
from nsmc.robots.limits import MAX_BODIES
from nsmc.sim.plant import SimOptions
from nsmc.sim.scenario import Actuation, ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing

#: a number or one per joint (the dataclasses' own spelling)
Vector = float | tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class RobotTable:
    """``[robot]``: what ``nsmc.load_robot`` takes. name: a robot name or a robot file's path
    (URDF, xacro or MJCF, told apart by content; relative to the experiment file);
    package_dirs: folders relative to the file, each a root of packages or ``NAME=PATH`` for one
    package; xacro_args: a xacro file's arguments; xacro_env: the variables its ``$(env)`` may
    read; inertia_from_geometry: mass properties of links without ``<inertial>`` from their
    geometry, at density [kg/m³], or total_mass [kg] shared by volume."""

    name: str
    lock: tuple[str, ...] | dict[str, float] | None = None
    ee_frame: str | None = None
    package_dirs: tuple[str, ...] = ()
    max_bodies: int = MAX_BODIES
    chain: str | None = None
    balance_inertia: bool = False
    # the robot file's own needs (nsmc.robots.formats.FileOptions; load_robot's keywords)
    xacro_args: dict[str, str | int | float | bool] = dataclasses.field(default_factory=dict)
    xacro_env: tuple[str, ...] = ()
    inertia_from_geometry: bool = False
    density: float = 1000.0
    total_mass: float | None = None


@dataclasses.dataclass(frozen=True)
class ReferenceTable:
    """``[reference]``: the desired motion. A circle takes preset (``"paper"``) or centre,
    radius, period, with plane and posture; a quintic start, goal, move_time; a multisine
    posture, amplitude, frequencies, seed. Unset: start and posture are the robot's neutral
    configuration, move_time half the run. A multisine frequency or a circle's 1/period above the
    Nyquist frequency 1/(2 dt) of the control period is refused (the loop would see an alias)."""

    kind: str = "circle"
    preset: str | None = None
    centre: tuple[float, float, float] | None = None
    radius: float | None = None
    period: float | None = None
    plane: str | tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    posture: tuple[float, ...] | None = None
    start: tuple[float, ...] | None = None
    goal: tuple[float, ...] | None = None
    move_time: float | None = None
    amplitude: Vector = 0.2
    frequencies: tuple[float, ...] = (0.2, 0.5)
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class SimulationTable(SimOptions):
    """``[simulation]``: the run's length and control period, and how the plant is integrated
    (every field of ``SimOptions``)."""

    duration: float = 12.0
    dt: float = 1e-3


@dataclasses.dataclass(frozen=True)
class InitialTable:
    """``[initial]``: the start state. q (nq values) or q_d(0) ⊕ offset; v defaults to rest.
    A v above a joint's velocity limit (100 rad/s or m/s where the file declares none) is refused."""

    offset: Vector = 0.0
    q: tuple[float, ...] | None = None
    v: Vector = 0.0


@dataclasses.dataclass(frozen=True)
class OutputTable:
    """``[output]``: folder, relative to the working directory (default ``results/<file stem>``)."""

    folder: str | None = None


@dataclasses.dataclass(frozen=True)
class HardwareTable(SafetySettings):
    """``[hardware]``: how ``nsmc drive`` reaches the robot (driver, host, realtime: the
    command line's flags win) and what it carries (load: mass [kg], centre of mass [m] in the
    flange frame, inertia [kg m²], 9 values row-major) and the motors' reflected inertia the
    URDF leaves out (armature [kg m²]: one value for every joint, or one per joint), added to
    the laws' model, and the ticks between a state and the first physics step its answer acts on
    (command_delay: the worst case the gain rule is told; default the driver's), beside the safety
    layer's keys (``nsmc.drivers.safety.SafetySettings``)."""

    driver: str = "franka"
    host: str | None = None
    realtime: str = "enforce"
    load_mass: float = 0.0
    load_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_inertia: tuple[float, float, float, float, float, float, float, float, float] = (0.0,) * 9
    armature: Vector = 0.0
    command_delay: int | None = None


@dataclasses.dataclass(frozen=True)
class CaseTable:
    """``[[cases]]``: one case of a case study, the base experiment under another scenario."""

    label: str
    scenario: Scenario = Scenario()


@dataclasses.dataclass(frozen=True)
class TuneDraw:
    """``[[tune.draws]]`` and ``[[tune.held_out]]``: one scenario draw of ``nsmc tune``, the
    file's [scenario] with these keys replaced (sub-tables merged key by key)."""

    label: str | None = None
    scenario: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class TuneTable:
    """``[tune]``: read by ``nsmc tune`` only (nsmc.studies.tune). trials per law; seed; the
    objective (a per-joint metric, its worst joint) and how the draws combine (max or mean);
    each gain's multiplier range [low, high], and how many times a law's range may widen where
    its best sits at a bound (widenings; nsmc.studies.tune_box); the tuning and held-out draws;
    also: per law, parameters its gain rule does not set, searched the same way."""

    trials: int = 30
    seed: int = 0
    objective: str = "rms_joint_error"
    aggregate: str = "max"
    low: float = 0.1
    high: float = 10.0
    widenings: int = 3
    draws: tuple[TuneDraw, ...] = ()
    held_out: tuple[TuneDraw, ...] = ()
    also: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class ExperimentFile:
    """The top level of an experiment file. name: default the file's stem; controllers: the
    laws' entries (``CONTROLLER_KEYS`` plus each law's own parameters)."""

    robot: RobotTable
    reference: ReferenceTable
    controllers: tuple[dict[str, Any], ...]
    name: str | None = None
    description: str = ""
    simulation: SimulationTable = SimulationTable()
    initial: InitialTable = InitialTable()
    scenario: Scenario = Scenario()
    metrics: MetricOptions = MetricOptions()
    output: OutputTable = OutputTable()
    cases: tuple[CaseTable, ...] = ()
    tune: TuneTable | None = None
    hardware: HardwareTable | None = None


@dataclasses.dataclass(frozen=True)
class SweepFile:
    """The top level of a sweep file (nsmc.studies.sweep.spec): base experiment(s), the
    controllers kept or added, and fixed ([set]), grid and random overrides by dotted key."""

    base: str | tuple[str, ...]
    name: str | None = None
    description: str = ""
    keep: tuple[str, ...] | None = None
    controllers: tuple[dict[str, Any], ...] = ()
    set: dict[str, Any] = dataclasses.field(default_factory=dict)
    grid: dict[str, Any] = dataclasses.field(default_factory=dict)
    random: dict[str, Any] | None = None
    output: OutputTable = OutputTable()


#: Every table of an experiment file by its dotted name ("" the top level), as its dataclass.
TABLES: dict[str, type] = {
    "": ExperimentFile,
    "cases": CaseTable,
    "robot": RobotTable,
    "reference": ReferenceTable,
    "simulation": SimulationTable,
    "initial": InitialTable,
    "scenario": Scenario,
    "scenario.actuator_faults": ActuatorFault,
    "scenario.friction": Friction,
    "scenario.payload": Payload,
    "scenario.disturbances": Disturbance,
    "scenario.sensing": Sensing,
    "scenario.actuation": Actuation,
    "metrics": MetricOptions,
    "output": OutputTable,
    "hardware": HardwareTable,
    "tune": TuneTable,
    "tune.draws": TuneDraw,
    "tune.held_out": TuneDraw,
}
#: keys of a [[controllers]] entry besides the law's own parameters.
CONTROLLER_KEYS = ("name", "label", "nominal", "gains")
#: The TOML type of each Python type a field may have (dataclasses and mappings are tables).
TOML_TYPES: dict[type, type] = {float: float, int: int, str: str, bool: bool, tuple: list, list: list, dict: dict}


@cache
def table_keys(cls: type) -> dict[str, Any]:
    """A table's keys (its dataclass's fields, in order) and their type annotations."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def required_keys(cls: type) -> list[str]:
    """The keys a table must give (fields without a default)."""
    return [
        f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]


@cache
def toml_types(hint: Any) -> tuple[type, ...]:
    """The TOML types a field of type ``hint`` accepts: float (a number: TOML integers too),
    int, str, bool, list (an array) or dict (a table: a nested dataclass or a mapping)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return tuple(dict.fromkeys(t for arg in typing.get_args(hint) if arg is not type(None) for t in toml_types(arg)))
    if dataclasses.is_dataclass(hint):
        return (dict,)
    origin = typing.get_origin(hint) or hint
    if origin is Any:
        return (object,)
    return (TOML_TYPES[origin],)


@cache
def _validator(types_: tuple[type, ...]) -> Any:
    """The msgspec type that accepts exactly these TOML types."""
    return typing.Union[tuple(Any if t is object else t for t in types_)]  # noqa: UP007  (a tuple built at run time)


def type_name(types_: tuple[type, ...]) -> str:
    """How an error message names the TOML types: number, int, str, bool, list, table."""
    return " or ".join(dict.fromkeys("number" if t is float else t.__name__.replace("dict", "table") for t in types_))


def check_table(
    table: Mapping,
    cls: type,
    where: str,
    path: Path,
    name_types: Callable[[tuple[type, ...]], str] = type_name,
) -> None:
    """An unknown key (with the nearest valid one) or a value of the wrong TOML type in
    ``table`` is a BadExperimentFile naming the file, the table (``where``) and the key."""
    keys = table_keys(cls)
    for key, value in table.items():
        if key not in keys:
            raise BadExperimentFile(f"{path}: unknown key '{key}' in {where}{close_matches(key, keys)}; keys: {', '.join(keys)}")
        accepted = toml_types(keys[key])
        try:
            msgspec.convert(value, _validator(accepted))
        except msgspec.ValidationError:
            raise BadExperimentFile(f"{path}: key '{key}' in {where} must be {name_types(accepted)}, got {value!r}") from None
        check_finite(value, key, where, path, may_be_infinite(cls, key))


#: keys where ``inf`` means "no limit" (besides those whose default is inf): a joint of
#: ``torque_limit`` that is not weaker than its URDF's limit
NO_LIMIT_KEYS = frozenset({"torque_limit"})


def may_be_infinite(cls: type, key: str) -> bool:
    """Whether ``inf`` is a documented value of the key: "no limit" (NO_LIMIT_KEYS) or "never"
    (a field whose default is inf, e.g. a disturbance's ``t_off``)."""
    field = next(f for f in dataclasses.fields(cls) if f.name == key)
    return key in NO_LIMIT_KEYS or (isinstance(field.default, float) and field.default == float("inf"))


def check_finite(value: Any, key: str, where: str, path: Path, infinite_ok: bool) -> None:
    """Refuse NaN in any number of a key, and ±inf unless the key documents it (``may_be_infinite``)."""
    numbers = value if isinstance(value, list) else [value]
    for x in numbers:
        if isinstance(x, float) and x != x:
            raise BadExperimentFile(f"{path}: key '{key}' in {where} is NaN; give a number")
        if isinstance(x, float) and x in (float("inf"), float("-inf")) and not (infinite_ok and x > 0):
            raise BadExperimentFile(f"{path}: key '{key}' in {where} must be finite, got {x}")


def check_experiment_table(table: Mapping, name: str, path: Path) -> None:
    """``check_table`` for the experiment table of dotted ``name`` ("" the top level)."""
    check_table(table, TABLES[name], f"[{name}]" if name else "top level", path)


def default(cls: type, key: str) -> Any:
    """The default of a table's key (its field's default)."""
    field = next(f for f in dataclasses.fields(cls) if f.name == key)
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default
