"""Experiment files: TOML → robot, reference, scenario, controllers → runs → results folder.

An experiment names one robot, one reference and one scenario, and lists one or more
controllers (``[[controllers]]``), each run on the same plant and reference. Every table is
checked against its dataclass in ``nsmc.experiment.schema``: an unknown key (with the nearest
valid one) or a wrong type is an error naming the file and key. A relative URDF path is taken
from the file's folder; the output folder (default ``results/<file stem>``) from the working
directory.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.control.auto_gains import resolve
from nsmc.control.registry import controller_class
from nsmc.errors import (
    BadExperimentFile,
    BadRobotFile,
    FloatingBase,
    NsmcError,
    RunsInterrupted,
    SimulationDiverged,
    close_matches,
    deprecated,
)
from nsmc.experiment.meaningful import check_frequencies, check_initial_speed
from nsmc.experiment.schema import (
    CONTROLLER_KEYS,
    ExperimentFile,
    RobotTable,
    SimulationTable,
    check_experiment_table,
    default,
    required_keys,
)
from nsmc.results.metrics import MetricOptions, compute_metrics
from nsmc.results.output import check_run_names
from nsmc.results.result import Result
from nsmc.robots.formats import file_options, looks_like_robot_file
from nsmc.robots.packages import relative_entry
from nsmc.robots.robot import Robot, load_robot, shipped_folder
from nsmc.sim.nominal import OLD_URDF, URDF, nominal_robot, oracle_label
from nsmc.sim.reference import PAPER_CIRCLE, Reference, multisine, quintic
from nsmc.sim.reference_cache import cached_circle
from nsmc.sim.scenario import Actuation, ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing, with_preset
from nsmc.sim.simulator import MAX_LOG_BYTES, SimOptions, check_log_size, simulate

MAX_TOML_BYTES = 16 * 2**20
MAX_TOML_DEPTH = 32
#: A multisine's frequencies (each one costs a (samples, joints) array while the sum is built).
MAX_FREQUENCIES = 100
#: Entries of a [[scenario.*]] list (each one costs arrays of the run's length).
MAX_EFFECTS = 100
REFERENCE_KINDS = ("circle", "quintic", "multisine")
PRESETS = {"paper": PAPER_CIRCLE}


@dataclasses.dataclass
class ControllerSpec:
    """One [[controllers]] entry: the law's name, a label for tables, its parameters, its model."""

    name: str
    label: str
    params: dict[str, Any]
    nominal: str | dict = URDF
    #: gains from the model (``gains = "auto"``, or an entry that gives no gain at all): the
    #: gains the entry does not give are resolved at run time by ``nsmc.control.auto_gains``
    auto: bool = False


@dataclasses.dataclass
class Experiment:
    """A parsed, checked experiment file (the reference is built on demand: IK takes time)."""

    path: Path
    text: str
    name: str
    robot: Robot
    reference_spec: dict[str, Any]
    duration: float
    dt: float
    sim: SimOptions
    initial: dict[str, Any]
    scenario: Scenario
    controllers: list[ControllerSpec]
    metric_options: MetricOptions
    output: Path
    warnings: list[str] = dataclasses.field(default_factory=list)  #: what the checks found worth telling

    def reference(self) -> Reference:
        return build_reference(self.robot, self.reference_spec, self.duration, self.dt, self.path)

    def initial_state(self, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """(q0, v0): explicit ``q``, or q_d(0) ⊕ offset; ``v`` defaults to rest."""
        robot = self.robot
        where = f"{self.path}: [initial]"
        if "q" in self.initial:
            q0 = _floats(self.initial["q"], robot.nq, f"{where} q")
        else:
            q0 = pin.integrate(robot.model, ref.q[0], _floats(self.initial.get("offset", 0.0), robot.n, f"{where} offset"))
        v0 = _floats(self.initial.get("v", 0.0), robot.n, f"{where} v")
        for key, value in (("q", q0), ("v", v0)):
            if not np.all(np.isfinite(value)):
                raise BadExperimentFile(f"{where} {key}: the initial {key} = {value.tolist()} is not finite")
        check_initial_speed(robot, v0, where)
        return q0, v0


def _floats(value, size: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadExperimentFile(f"{what} must be a number or a list of {size} numbers, got {value!r}"[:300]) from None
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise BadExperimentFile(f"{what} needs 1 or {size} values, got {arr.size}")
    return arr


#: The experiment files nsmc ships (``experiments/`` of the repository, ``nsmc/experiments`` installed).
EXPERIMENTS_DIR = shipped_folder("nsmc.experiments")


def shipped_experiments() -> dict[str, Path]:
    """The shipped experiment files, by file stem (what ``nsmc run NAME`` accepts)."""
    return {p.stem: p for p in sorted(EXPERIMENTS_DIR.glob("*.toml"))}


def find_experiment(spec: Path | str) -> Path:
    """A user's file by path (it wins when it exists), else a shipped experiment by name
    (``paper_theorem1``, with or without ``.toml``)."""
    path = Path(spec).expanduser()
    if path.exists() or len(path.parts) > 1:
        return path
    shipped = shipped_experiments()
    name = path.stem if path.suffix == ".toml" else path.name
    if name in shipped:
        return shipped[name]
    if path.suffix == ".toml":
        return path  # read_toml says it cannot be read, naming the file
    raise BadExperimentFile(
        f"{spec}: no such file, and no shipped experiment of that name{close_matches(name, shipped)}; shipped: {', '.join(shipped)}"
    )


def read_toml(path: Path | str) -> tuple[dict[str, Any], str]:
    """(document, text) of a TOML file; BadExperimentFile names the file when it cannot be read."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_TOML_BYTES:
            raise BadExperimentFile(f"{path}: over {MAX_TOML_BYTES // 2**20} MB; not an experiment file")
        raw = path.read_bytes()
    except OSError as exc:
        raise BadExperimentFile(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise BadExperimentFile(f"{path}: line {line}: not UTF-8 text (TOML files are UTF-8)") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadExperimentFile(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise BadExperimentFile(f"{path}: nested too deeply to read (more than {MAX_TOML_DEPTH} levels)") from None
    _check_depth(doc, path)
    return doc, text


def _check_depth(doc: Mapping, path: Path) -> None:
    """Refuse tables and arrays nested deeper than MAX_TOML_DEPTH (no experiment key needs it,
    and deep values break what copies or prints them later)."""
    stack: list[tuple[Any, int, str]] = [(doc, 0, "")]
    while stack:
        value, depth, key = stack.pop()
        if depth > MAX_TOML_DEPTH:
            raise BadExperimentFile(f"{path}: key '{key}' is nested more than {MAX_TOML_DEPTH} levels deep")
        if isinstance(value, Mapping):
            stack += [(v, depth + 1, f"{key}.{k}" if key else str(k)) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(v, depth + 1, key) for v in value]


def load_experiment(path: Path | str) -> Experiment:
    """Read and check an experiment file (a path, or a shipped experiment's name, see
    ``find_experiment``); NsmcError subclasses name the file and key."""
    path = find_experiment(path)
    doc, text = read_toml(path)
    return parse_experiment(doc, path, text)


def parse_experiment(
    doc: Mapping[str, Any], path: Path, text: str = "", *, load: Callable[..., Robot] = load_robot
) -> Experiment:
    """Build an Experiment from a TOML document (already parsed).

    ``load`` is ``load_robot`` or a stand-in with its signature: a batch of runs passes one
    that loads each robot once (``nsmc.studies.batch``).
    """
    check_experiment_table(doc, "", path)
    for key in required_keys(ExperimentFile):
        if key not in doc:
            raise BadExperimentFile(f"{path}: missing [{key}]")
    for key in ("robot", "reference", "simulation", "initial", "scenario", "metrics", "output"):
        check_experiment_table(doc.get(key, {}), key, path)

    robot_doc = doc["robot"]
    if "name" not in robot_doc:  # the one required key of RobotTable
        raise BadExperimentFile(f"{path}: [robot] needs a name (a robot name or a URDF path)")
    spec = robot_doc["name"]
    if looks_like_robot_file(spec) and not Path(spec).is_absolute():
        spec = str(path.parent / spec)
    dirs = robot_doc.get("package_dirs", [])
    if not all(isinstance(d, str) for d in dirs):
        raise BadExperimentFile(f"{path}: key 'package_dirs' in [robot] must be a list of folder names, got {dirs!r}")
    bodies = robot_doc.get("max_bodies", default(RobotTable, "max_bodies"))
    if bodies < 1:
        raise BadExperimentFile(f"{path}: key 'max_bodies' in [robot] must be a positive integer, got {bodies!r}")
    try:
        robot = load(
            spec,
            lock=robot_doc.get("lock"),
            ee_frame=robot_doc.get("ee_frame"),
            package_dirs=[relative_entry(d, path.parent) for d in dirs],
            max_bodies=bodies,
            chain=robot_doc.get("chain"),
            balance_inertia=robot_doc.get("balance_inertia", default(RobotTable, "balance_inertia")),
            **file_options(robot_doc),
        )
    except (BadRobotFile, FloatingBase) as exc:  # check is the report; a run stops at the first problem
        raise type(exc)(f"{path}: [robot] {exc} (nsmc check {spec} lists every problem)") from None
    except NsmcError as exc:
        raise type(exc)(f"{path}: [robot] {exc}") from None

    sim_doc = dict(doc.get("simulation", {}))
    duration = float(sim_doc.pop("duration", default(SimulationTable, "duration")))
    dt = float(sim_doc.pop("dt", default(SimulationTable, "dt")))
    if not (dt > 0 and duration > 0):
        raise BadExperimentFile(f"{path}: [simulation] dt and duration must be positive, got dt = {dt}, duration = {duration}")
    if duration < 2 * dt:
        raise BadExperimentFile(f"{path}: [simulation] duration {duration} s is shorter than two periods dt = {dt} s")
    if not (math.isfinite(dt) and math.isfinite(duration)):
        raise BadExperimentFile(f"{path}: [simulation] dt and duration must be finite, got dt = {dt}, duration = {duration}")
    try:
        check_log_size(duration / dt + 1, robot.nq, robot.n)
        sim = SimOptions(**sim_doc)
    except NsmcError as exc:
        raise BadExperimentFile(f"{path}: [simulation] {exc}") from None
    metrics_doc = doc.get("metrics", {})
    t_start = metrics_doc.get("t_start")
    if t_start is not None and t_start < 0:
        raise BadExperimentFile(f"{path}: key 't_start' in [metrics] is {t_start} s; the run starts at 0 s")
    warnings = []
    window_start = MetricOptions().t_start if t_start is None else t_start
    if window_start > duration - 2 * dt:  # compute_metrics needs two samples in the window
        warnings.append(
            f"{path}: [metrics] t_start = {window_start:g} s leaves no window in a {duration:g} s run: metrics are over the whole run"
        )

    check_frequencies(doc["reference"], doc.get("scenario", {}), dt, path)
    experiment = Experiment(
        path=path,
        text=text,
        name=doc.get("name", path.stem),
        robot=robot,
        reference_spec=dict(doc["reference"]),
        duration=duration,
        dt=dt,
        sim=sim,
        initial=dict(doc.get("initial", {})),
        scenario=_scenario(doc.get("scenario", {}), robot, path),
        controllers=_controllers(doc["controllers"], robot, path),
        metric_options=MetricOptions(**metrics_doc),
        output=Path(doc.get("output", {}).get("folder", Path("results") / path.stem)),
        warnings=warnings,
    )
    if "v" in experiment.initial:  # refused now, before any folder is claimed
        check_initial_speed(robot, _floats(experiment.initial["v"], robot.n, f"{path}: [initial] v"), f"{path}: [initial]")
    return experiment


def _scenario(doc: Mapping[str, Any], robot: Robot, path: Path) -> Scenario:
    def effect(cls: type, table: Any, schema_key: str):
        """A [scenario.*] table (or an entry of its list) as its dataclass; lists become tuples."""
        if not isinstance(table, Mapping):
            raise BadExperimentFile(f"{path}: [{schema_key}] must be a table, got {table!r}")
        check_experiment_table(table, schema_key, path)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})

    try:
        doc = with_preset(dict(doc))  # a preset's tables under the file's own keys
    except NsmcError as exc:
        raise BadExperimentFile(f"{path}: [scenario] preset: {exc}") from None
    for key in ("actuator_faults", "disturbances"):
        if isinstance(doc.get(key), list) and len(doc[key]) > MAX_EFFECTS:
            raise BadExperimentFile(f"{path}: [[scenario.{key}]] lists {len(doc[key])} entries, over the limit of {MAX_EFFECTS}")
    try:
        limit = doc.get("torque_limit")
        scenario = Scenario(
            payload=effect(Payload, doc["payload"], "scenario.payload") if "payload" in doc else None,
            friction=effect(Friction, doc["friction"], "scenario.friction") if "friction" in doc else None,
            torque_limit=tuple(limit) if isinstance(limit, list) else limit,
            actuator_faults=tuple(effect(ActuatorFault, e, "scenario.actuator_faults") for e in doc.get("actuator_faults", [])),
            disturbances=tuple(effect(Disturbance, e, "scenario.disturbances") for e in doc.get("disturbances", [])),
            sensing=effect(Sensing, doc["sensing"], "scenario.sensing") if "sensing" in doc else Sensing(),
            actuation=effect(Actuation, doc["actuation"], "scenario.actuation") if "actuation" in doc else Actuation(),
        )
        scenario.check(robot)  # before any run
    except BadExperimentFile:
        raise
    except (NsmcError, TypeError) as exc:
        raise BadExperimentFile(f"{path}: [scenario] {exc}") from None
    return scenario


def current_spellings(entry: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A [[controllers]] entry with renamed keys and values under their new spelling (a
    deprecation notice naming ``where`` for each old one): the law's renamed parameters
    (``Controller.renamed``) and ``nominal = "exact"`` (now ``"urdf"``). Giving a parameter
    under both its old and its new name is a BadExperimentFile."""
    out = dict(entry)
    if out.get("nominal") == OLD_URDF:
        deprecated(where, f'nominal = "{OLD_URDF}"', f'nominal = "{URDF}" (the URDF\'s own model)')
        out["nominal"] = URDF
    try:
        cls = controller_class(out["name"]) if isinstance(out.get("name"), str) else None
    except NsmcError:
        return out  # an unknown law: its own check names it
    if cls is not None:
        try:
            out = cls.current_names(out, where)
        except NsmcError as exc:
            raise BadExperimentFile(str(exc)) from None
    return out


def _controllers(entries: list, robot: Robot, path: Path) -> list[ControllerSpec]:
    if not entries:
        raise BadExperimentFile(f"{path}: [[controllers]] lists no controller")
    specs, labels = [], set()
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or "name" not in entry:
            raise BadExperimentFile(f"{path}: [[controllers]] entry {i + 1} needs a name")
        entry = current_spellings(entry, f"{path}: [[controllers]] entry {i + 1}")
        params = {k: v for k, v in entry.items() if k not in CONTROLLER_KEYS}
        if entry.get("gains", "auto") != "auto":
            raise BadExperimentFile(
                f'{path}: [[controllers]] entry {i + 1}: gains must be "auto" (gains from the model), got {entry["gains"]!r}'
            )
        try:
            cls = controller_class(entry["name"])
            given = cls.resolve_gains(cls.make_params(params), robot.n)  # lengths and signs, before any run
        except NsmcError as exc:
            raise BadExperimentFile(f"{path}: [[controllers]] entry {i + 1}: {exc}") from None
        auto = "gains" in entry or not set(given) & set(params)
        label: str = entry["label"] if "label" in entry else entry["name"]  # text: checked with the table
        if isinstance(label, str):  # a law handed the plant's own model says so in every table
            label = oracle_label(label, entry.get("nominal", URDF))
        if label in labels:
            raise BadExperimentFile(f"{path}: two [[controllers]] share the label '{label}'; give each a distinct label")
        labels.add(label)
        specs.append(ControllerSpec(entry["name"], label, params, entry.get("nominal", URDF), auto))
        try:
            nominal_robot(robot, specs[-1].nominal)
        except NsmcError as exc:
            raise BadExperimentFile(f"{path}: [[controllers]] entry {i + 1} ('{label}'): {exc}") from None
    try:
        check_run_names([spec.label for spec in specs], f"{path}: [[controllers]]")
    except NsmcError as exc:
        raise BadExperimentFile(str(exc)) from None
    return specs


def build_reference(robot: Robot, spec: Mapping[str, Any], duration: float, dt: float, path: Path) -> Reference:
    """The reference of an experiment's [reference] table; errors name the file and table."""
    try:
        return _reference(robot, dict(spec), duration, dt, path)
    except BadExperimentFile:
        raise
    except NsmcError as exc:
        raise type(exc)(f"{path}: [reference] {exc}") from None


def _reference(robot: Robot, spec: dict[str, Any], duration: float, dt: float, path: Path) -> Reference:
    kind = spec.pop("kind", "circle")
    if kind not in REFERENCE_KINDS:
        raise BadExperimentFile(
            f"{path}: unknown reference kind '{kind}'{close_matches(kind, REFERENCE_KINDS)}; kinds: {', '.join(REFERENCE_KINDS)}"
        )
    if kind == "circle":
        preset = spec.pop("preset", None)
        if preset is not None and preset not in PRESETS:
            raise BadExperimentFile(f"{path}: unknown circle preset '{preset}'; presets: {', '.join(PRESETS)}")
        args = {**PRESETS.get(preset, {}), **spec}
        allowed = {"centre", "radius", "period", "plane", "posture"}
        missing = {"centre", "radius", "period"} - set(args)
        if missing:
            raise BadExperimentFile(f'{path}: circle reference needs {", ".join(sorted(missing))} (or preset = "paper")')
        _only(args, allowed, kind, path)
        return cached_circle(robot, duration=duration, dt=dt, **args)
    if kind == "quintic":
        _only(spec, {"start", "goal", "move_time"}, kind, path)
        if "goal" not in spec:
            raise BadExperimentFile(f"{path}: quintic reference needs goal (a configuration, nq values)")
        return quintic(robot, spec.get("start", robot.neutral()), spec["goal"], spec.get("move_time", duration / 2), duration, dt)
    _only(spec, {"posture", "amplitude", "frequencies", "seed"}, kind, path)
    frequencies = spec.get("frequencies", [0.2, 0.5])
    if isinstance(frequencies, list):  # the sum is built over (samples, joints, frequencies) at once
        if len(frequencies) > MAX_FREQUENCIES:
            raise BadExperimentFile(f"{path}: multisine frequencies: at most {MAX_FREQUENCIES}, got {len(frequencies)}")
        need = 3 * 8 * (duration / dt + 1) * robot.n * len(frequencies)
        if need > MAX_LOG_BYTES:
            raise BadExperimentFile(
                f"{path}: multisine of {len(frequencies)} frequencies over {duration / dt + 1:.3g} samples would take"
                f" {need / 2**30:.3g} GiB while it is built, over the {MAX_LOG_BYTES / 2**30:.0f} GiB limit"
            )
    return multisine(
        robot,
        spec.get("posture", robot.neutral()),
        spec.get("amplitude", 0.2),
        spec.get("frequencies", [0.2, 0.5]),
        duration,
        dt,
        spec.get("seed", 0),
    )


def _only(args: Mapping, allowed: set, kind: str, path: Path) -> None:
    extra = set(args) - allowed
    if extra:
        raise BadExperimentFile(
            f"{path}: key '{sorted(extra)[0]}' does not apply to a {kind} reference; it takes {', '.join(sorted(allowed))}"
        )


@dataclasses.dataclass
class Run:
    """One controller's outcome in an experiment: its Result and metrics, and the error text of
    a run that diverged (whose Result then holds what was simulated)."""

    label: str
    result: Result
    metrics: dict
    error: str | None = None


def law_setup(
    experiment: Experiment,
    spec: ControllerSpec,
    ref: Reference,
    q0: np.ndarray,
    v0: np.ndarray,
    extra_delay: int = 0,
) -> tuple[Robot, dict[str, Any], dict[str, Any]]:
    """(the model the law knows, its parameters, the gains taken from that model) of one entry.

    Gains from the model (``spec.auto``) are read once, from the nominal model at q_d(0): the
    loop stays as model-free as the law. ``extra_delay``: periods the plant adds to the
    scenario's chain (a robot that applies each command a tick late), told to the rule.
    """
    known = nominal_robot(experiment.robot, spec.nominal, experiment.scenario.friction)
    params, from_model = spec.params, {}
    if spec.auto:
        # the chain's lag and pure delay, told to the rule
        lag = experiment.scenario.loop_lag(experiment.dt) + extra_delay * experiment.dt
        delay = experiment.scenario.sensing.delay + extra_delay
        chain = experiment.scenario.sensing.measurement_chain(known, experiment.dt)
        resolved = resolve(
            spec.name, known, ref.q, ref.v, ref.a, q0, v0, experiment.dt, given=params, lag=lag, delay=delay, chain=chain
        )
        from_model = {k: v for k, v in resolved.items() if k not in params}
        params = {**from_model, **params}
    return known, params, from_model


def run_experiment(
    experiment: Experiment,
    progress: Callable[[str, int, int], None] | None = None,
    reference: Reference | None = None,
    observe: Callable[[str], Callable[[int, float, np.ndarray], None]] | None = None,
) -> list[Run]:
    """Run every controller of the experiment on the same plant, reference and scenario.

    ``observe(label)``, when given, returns the per-step observer of that run (the live
    viewer, ``nsmc run --view``).

    A diverged run is kept (partial Result, metrics of what was simulated, the error text)
    and the others go on. Ctrl-C raises RunsInterrupted with the runs finished so far.
    """
    ref = reference if reference is not None else experiment.reference()
    q0, v0 = experiment.initial_state(ref)
    runs: list[Run] = []
    for i, spec in enumerate(experiment.controllers):
        known, params, from_model = law_setup(experiment, spec, ref, q0, v0)
        controller = controller_class(spec.name)(**params)
        step = (lambda k, total, label=spec.label: progress(label, k, total)) if progress else None
        try:
            try:
                observer = observe(spec.label) if observe else None
                result = simulate(
                    experiment.robot,
                    controller,
                    ref,
                    q0,
                    v0=v0,
                    scenario=experiment.scenario,
                    options=experiment.sim,
                    controller_robot=known,
                    progress=step,
                    observer=observer,
                )
                error = None
            except SimulationDiverged as exc:
                result, error = exc.result, str(exc)
            result.meta.update({"label": spec.label, "experiment": experiment.name, "nominal": spec.nominal})
            if spec.auto:
                result.meta["gains_from_model"] = from_model
            metrics = compute_metrics(result, experiment.metric_options)
        except KeyboardInterrupt:  # also between runs, in the metrics: the finished runs are kept
            raise RunsInterrupted(runs, [s.label for s in experiment.controllers[i:]]) from None
        runs.append(Run(spec.label, result, metrics, error))
    return runs
