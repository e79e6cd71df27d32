"""``nsmc tune``: every law's gains searched with the same trial budget (Optuna's TPE sampler).

An experiment file with a ``[tune]`` table is tuned law by law. For each ``[[controllers]]``
entry (gains from the model: it gives no gain, or ``gains = "auto"``) the tune searches one
multiplier per gain name on the matched gains at the law's unscaled poles
(``nsmc.control.auto_gains.resolve`` without its effort scaling: every law's box is relative
to the same poles, and the plant clips τ at the limits anyway), on a log scale between ``low``
and ``high`` (×0.1 to ×10), widened where the best sits at a bound (``nsmc.studies.tune_box``,
``[tune] widenings``); the names are whatever the law's gain rule returns, so a law's renamed
gain is tuned under its new name.

- Objective (``[tune] objective``, default ``rms_joint_error``): the metric over the metrics
  window, its worst joint for a per-joint metric, then the worst (``aggregate = "max"``) or
  the mean of the tuning draws.
- Constraint: every tuning draw's status ``ok`` (``nsmc.results.status``: not diverged, not
  saturated, not chattering). A trial with a draw that is not ok is infeasible: TPE is told
  so (``Trial.set_constraint``: the number of such draws), and it is never the best. A trial with
  a diverged draw has the value ``PENALTY``.
- Budget: ``trials`` complete trials for every law in the first box, and half as many more
  after each widening; trial 0 is the box's centre (every multiplier 1: the matched gains
  themselves wherever no effort limit scales a law's poles down). Trial k of a law samples
  with ``TPESampler(seed = seed + k)`` given the trials before it, so a tune is deterministic
  given its seed, interrupted or not.
- The study is an Optuna journal in the output folder (``study.journal``): an interrupted tune
  resumes from its finished trials when the same command runs again.
- ``[tune] also = { LABEL = ["name", ...] }`` adds a law's parameters that the gain rule does
  not set (Slotine–Li's adaptation gain γ), each with a multiplier on the entry's value.
- Draws: ``[[tune.draws]]`` (tuned on) and ``[[tune.held_out]]`` (judged on), each a label and
  a ``scenario`` table whose keys replace the file's ``[scenario]`` keys (tables merged key by
  key); without draws the file's scenario is the one tuning draw.

Outputs (``nsmc.studies.tune_report``): ``tuned.toml`` (the best gains, one ``[[cases]]`` per draw: a plain
``nsmc run`` of it reproduces the tune's numbers), ``tune.md``/``tune.csv`` (one row per law:
matched and tuned, on the tuning and the held-out draws, with statuses), ``runs.md`` (the
tuned gains on every draw, the metrics table's columns), ``trials.csv``, ``convergence.png``
and ``meta.json`` (wall and CPU time, trial counts).

Every run goes through an ``evaluate``: :func:`_evaluate` (a batch on this machine's cores) or,
with ``--scheduler``/``--workers``, :func:`dask_evaluator` (each trial's batch a task on a Dask
cluster, the laws' studies side by side).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import math
import shutil
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from nsmc.control.auto_gains import resolve
from nsmc.control.controller import is_gain_value
from nsmc.control.registry import controller_class
from nsmc.errors import BadExperimentFile, NsmcError, close_matches
from nsmc.experiment.experiment import (
    ControllerSpec,
    Experiment,
    find_experiment,
    parse_experiment,
    read_toml,
)
from nsmc.experiment.schema import TuneTable, check_experiment_table, default
from nsmc.robots.formats import looks_like_robot_file
from nsmc.robots.packages import relative_entry
from nsmc.sim.nominal import URDF, nominal_robot
from nsmc.sim.reference import Reference
from nsmc.sim.scenario import with_scenario_preset
from nsmc.studies.tune_box import best_trial, law_box

#: [tune] objective -> what it measures (a per-joint metric is reduced to its worst joint)
OBJECTIVES = {
    "rms_joint_error": "worst joint's RMS |Δq| over the metrics window [rad]",
    "max_joint_error": "worst joint's max |Δq| over the metrics window [rad]",
    "rms_cartesian_error": "RMS Cartesian error over the metrics window [m]",
    "max_cartesian_error": "max Cartesian error over the metrics window [m]",
}
AGGREGATES = {"max": "the worst tuning draw", "mean": "the mean over the tuning draws"}
#: [tune]'s scalar settings and their defaults (the schema's TuneTable)
DEFAULTS = {key: default(TuneTable, key) for key in ("trials", "seed", "objective", "aggregate", "low", "high", "widenings")}
#: the value of a trial in which a draw diverged (in the objective's unit; every such trial is infeasible too)
PENALTY = 1e3
#: TPE's random start: this many trials (at most a third of the budget) before its model is used
STARTUP_TRIALS = 10
STUDY_FILE = "study.journal"
SETTINGS_FILE = "tune.json"
TUNED_FILE = "tuned.toml"
MAX_TRIALS = 100_000
MAX_DRAWS = 100
MAX_WIDENINGS = 10


@dataclasses.dataclass
class Draw:
    """One scenario of the tune: its label, its experiment (the file with the draw's scenario),
    the merged ``[scenario]`` document (written into tuned.toml) and whether it is held out."""

    label: str
    experiment: Experiment
    scenario: dict[str, Any]
    held_out: bool


@dataclasses.dataclass
class Law:
    """One [[controllers]] entry to tune: its spec, the centre of its box (the matched gains at
    unscaled poles, what the multipliers multiply), its matched gains as ``nsmc run`` gives them
    (effort-scaled where the start would pass a limit) and the tuned names."""

    spec: ControllerSpec
    centre: dict[str, Any]  #: gain name -> value at multiplier 1 (a float or one per DOF)
    matched: dict[str, Any]  #: gain name -> matched value

    @property
    def names(self) -> list[str]:
        return list(self.centre)

    def gains(self, multipliers: Mapping[str, float]) -> dict[str, Any]:
        """The law's parameters at these multipliers: its own keys, then every tuned gain scaled."""
        scaled = {
            name: [float(x * multipliers[name]) for x in value] if isinstance(value, list) else float(value * multipliers[name])
            for name, value in self.centre.items()
        }
        return {**self.spec.params, **scaled}

    def at(self, multipliers: Mapping[str, float]) -> ControllerSpec:
        """The [[controllers]] entry with explicit gains, as tuned.toml's parses to."""
        return ControllerSpec(self.spec.name, self.spec.label, self.gains(multipliers), self.spec.nominal, auto=False)

    def matched_spec(self) -> ControllerSpec:
        """The entry with the matched gains, as ``nsmc run`` of the file runs it."""
        return ControllerSpec(
            self.spec.name, self.spec.label, {**self.spec.params, **self.matched}, self.spec.nominal, auto=False
        )


@dataclasses.dataclass
class Tune:
    """A parsed, checked tune: the file, the [tune] settings, the draws and the laws."""

    path: Path
    doc: dict[str, Any]
    trials: int
    seed: int
    objective: str
    aggregate: str
    low: float
    high: float
    widenings: int
    draws: list[Draw]
    held_out: list[Draw]
    laws: list[Law]
    reference: Reference
    output: Path

    @property
    def base(self) -> Experiment:
        return self.draws[0].experiment

    def settings(self) -> dict[str, Any]:
        """What a stored study must have been made with to be resumed (the budget may grow)."""
        doc = {k: v for k, v in self.doc.items() if k not in ("tune", "output", "name", "description")}
        tune = {k: v for k, v in self.doc["tune"].items() if k not in ("trials", "widenings")}
        text = json.dumps(
            [doc, tune, self.seed, self.objective, self.aggregate, self.low, self.high], sort_keys=True, default=str
        )
        return {"fingerprint": hashlib.sha256(text.encode()).hexdigest(), "file": str(self.path), "seed": self.seed}


def _merge(base: Mapping[str, Any], change: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``change``'s keys replaced; tables merged key by key, anything else replaced."""
    out = copy.deepcopy(dict(base))
    for key, value in change.items():
        out[key] = (
            _merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) else copy.deepcopy(value)
        )
    return out


def load_tune(
    path: Path | str, trials: int | None = None, seed: int | None = None, out: Path | None = None, scenario: str | None = None
) -> Tune:
    """Read and check a tune (a file with ``[tune]``); ``trials``/``seed`` override the table's;
    ``scenario`` names a preset under the file's [scenario] (``nsmc tune --scenario``).
    BadExperimentFile names the file and the key at fault."""
    path = find_experiment(path)
    doc, _ = read_toml(path)
    if scenario:
        doc = with_scenario_preset(doc, scenario)
    return parse_tune(doc, path, trials, seed, out)


def parse_tune(
    doc: Mapping[str, Any], path: Path, trials: int | None = None, seed: int | None = None, out: Path | None = None
) -> Tune:
    doc = dict(doc)
    check_experiment_table(doc, "", path)  # a misspelt [tune] is named as such
    if "tune" not in doc:
        raise BadExperimentFile(f"{path}: no [tune] table; nsmc tune needs one (trials, seed, objective, draws, ...)")
    if "cases" in doc:
        raise BadExperimentFile(f"{path}: [[cases]] cannot be tuned; give the scenarios as [[tune.draws]] and [[tune.held_out]]")
    table = doc["tune"]
    if not isinstance(table, Mapping):
        raise BadExperimentFile(f"{path}: [tune] must be a table, got {table!r}")
    check_experiment_table(table, "tune", path)
    settings = {**DEFAULTS, **table}
    if trials is not None:
        settings["trials"] = trials
    if seed is not None:
        settings["seed"] = seed
    if not 1 <= settings["trials"] <= MAX_TRIALS:
        where = "--trials" if trials is not None else "key 'trials' in [tune]"
        raise BadExperimentFile(f"{path}: {where} must be between 1 and {MAX_TRIALS}, got {settings['trials']}")
    if not 0 <= settings["seed"] < 2**31:
        where = "--seed" if seed is not None else "key 'seed' in [tune]"
        raise BadExperimentFile(f"{path}: {where} must be between 0 and 2^31 - 1, got {settings['seed']}")
    for key, choices in (("objective", OBJECTIVES), ("aggregate", AGGREGATES)):
        if settings[key] not in choices:
            raise BadExperimentFile(f"{path}: key '{key}' in [tune] is '{settings[key]}'; choose from {', '.join(choices)}")
    low, high = float(settings["low"]), float(settings["high"])
    if not (0 < low < high and math.isfinite(high)):
        raise BadExperimentFile(f"{path}: keys 'low' and 'high' in [tune] need 0 < low < high (finite), got {low:g} and {high:g}")
    widenings = settings["widenings"]
    if isinstance(widenings, bool) or not isinstance(widenings, int) or not 0 <= widenings <= MAX_WIDENINGS:
        raise BadExperimentFile(
            f"{path}: key 'widenings' in [tune] must be an integer from 0 to {MAX_WIDENINGS}, got {widenings!r}"
        )

    base = {k: v for k, v in doc.items() if k != "tune"}
    draws = _draws(table.get("draws"), "draws", base, path, held_out=False)
    held = _draws(table.get("held_out", []), "held_out", base, path, held_out=True)
    labels = [d.label for d in draws + held]
    for label in labels:
        if labels.count(label) > 1:
            raise BadExperimentFile(f"{path}: [tune] draw label '{label}' is used twice; give each draw its own label")
    experiment = draws[0].experiment
    reference = experiment.reference()
    q0, v0 = experiment.initial_state(reference)
    laws = []
    for i, spec in enumerate(experiment.controllers):
        if not spec.auto:
            raise BadExperimentFile(
                f"{path}: [[controllers]] entry {i + 1} ('{spec.label}') gives its gains; nsmc tune multiplies the matched"
                ' gains: give no gain (or gains = "auto")'
            )
        known = nominal_robot(experiment.robot, spec.nominal, experiment.scenario.friction)
        lag = experiment.scenario.loop_lag(experiment.dt)
        chain = experiment.scenario.sensing.measurement_chain(known, experiment.dt)

        rules = {}
        # the matched gains as nsmc run has them, and the box's centre: the same where no effort limit
        # can scale the law's poles (a law whose start torque does not feed back the start error)
        scalings = (True, False) if controller_class(spec.name).feeds_back_start_error else (True,)
        for effort_scaling in scalings:
            try:  # a law without a gain rule cannot be tuned by multipliers on it
                resolved = resolve(
                    spec.name, known, reference.q, reference.v, reference.a, q0, v0, experiment.dt, given=spec.params,
                    lag=lag, delay=experiment.scenario.sensing.delay, chain=chain, effort_scaling=effort_scaling,
                )  # fmt: skip
            except NsmcError as exc:
                raise BadExperimentFile(f"{path}: [[controllers]] entry {i + 1} ('{spec.label}'): {exc}") from None
            rules[effort_scaling] = {k: v for k, v in resolved.items() if k not in spec.params}
        # the rule's switches (anti_windup, friction_inputs) and choices (an input set) are the entry's,
        # not multipliers' to scale: only numbers are tuned
        fixed = {k: v for k, v in rules[True].items() if not is_gain_value(v)}
        spec = dataclasses.replace(spec, params={**spec.params, **fixed})
        rules = {scaled: {k: v for k, v in rule.items() if k not in fixed} for scaled, rule in rules.items()}
        matched, centre = rules[True], rules.get(False, rules[True])
        also = _also(table.get("also", {}), spec, centre, path)
        laws.append(Law(spec, {**centre, **also}, {**matched, **also}))
    unknown = set(table.get("also", {})) - {law.spec.label for law in laws}
    if unknown:
        label = sorted(unknown)[0]
        raise BadExperimentFile(
            f"{path}: key '{label}' in [tune.also] is no [[controllers]] label; labels: {', '.join(law.spec.label for law in laws)}"
        )
    return Tune(
        path=path,
        doc=doc,
        trials=int(settings["trials"]),
        seed=int(settings["seed"]),
        objective=settings["objective"],
        aggregate=settings["aggregate"],
        low=low,
        high=high,
        widenings=widenings,
        draws=draws,
        held_out=held,
        laws=laws,
        reference=reference,
        # beside the folder `nsmc run` of the file writes, so that its --overwrite cannot take the study
        output=Path(out) if out else experiment.output.with_name(f"{experiment.output.name}.tune"),
    )


def _also(table: Mapping[str, Any], spec: ControllerSpec, matched: Mapping[str, Any], path: Path) -> dict[str, float]:
    """The parameters ``[tune] also`` adds to this law's tuned names, at the entry's value (or
    the law's default): positive numbers the gain rule does not set (Slotine–Li's γ, say)."""
    names = table.get(spec.label, [])
    where = f"{path}: key '{spec.label}' in [tune.also]"
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise BadExperimentFile(f"{where} must be a list of parameter names, got {names!r}")
    params = controller_class(spec.name).make_params(spec.params)
    fields = {f.name: f for f in dataclasses.fields(params)}
    out = {}
    for name in names:
        value = getattr(params, name, None)
        if name in matched:
            raise BadExperimentFile(f"{where}: '{name}' is tuned already (a matched gain of {spec.name})")
        if name not in fields or isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise BadExperimentFile(
                f"{where}: '{name}' is not a positive number parameter of {spec.name}{close_matches(name, fields)}"
            )
        out[name] = float(value)
    return out


def _draws(entries: Any, key: str, base: Mapping[str, Any], path: Path, held_out: bool) -> list[Draw]:
    """The draws of [[tune.<key>]]; no tuning draw: the file's own scenario."""
    if entries is None:
        entries = [{"label": "file's scenario"}]
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise BadExperimentFile(f"{path}: key '{key}' in [tune] must be a list of tables ([[tune.{key}]])")
    if key == "draws" and not entries:
        raise BadExperimentFile(f"{path}: [[tune.draws]] lists no draw; give at least one (or none for the file's scenario)")
    if len(entries) > MAX_DRAWS:
        raise BadExperimentFile(f"{path}: [[tune.{key}]] lists {len(entries)} draws, over the limit of {MAX_DRAWS}")
    out = []
    for i, entry in enumerate(entries):
        check_experiment_table(entry, f"tune.{key}", path)
        label = entry.get("label") or f"{'held-out' if held_out else 'draw'} {i + 1}"
        scenario = _merge(base.get("scenario", {}), entry.get("scenario", {}))
        try:
            experiment = parse_experiment({**base, "scenario": scenario}, path)
        except NsmcError as exc:
            raise type(exc)(f"{exc} (in [[tune.{key}]] '{label}')") from None
        out.append(Draw(label, experiment, scenario, held_out))
    return out


@dataclasses.dataclass(frozen=True)
class RunCase:
    """One run: a draw's experiment with one controller entry (explicit gains); ``scenario`` is
    the draw's merged [scenario] document, from which a Dask worker parses the same experiment."""

    experiment: Experiment
    controller: ControllerSpec
    scenario: Mapping[str, Any]


def draw_cases(draws: Sequence[Draw], controller: ControllerSpec) -> list[RunCase]:
    """One RunCase per draw, all with ``controller``."""
    return [RunCase(d.experiment, controller, d.scenario) for d in draws]


def _evaluate(
    cases: Sequence[RunCase], reference: Reference, engine: str | None = None
) -> list[tuple[str, dict | None, str | None]]:
    """(status, metrics, error text) of every case, in order: the one place the tune runs anything.

    The cases run as one batch (``nsmc.studies.batch``: on every core, the compiled loop where
    it knows the law), each exactly as ``nsmc run`` would run its experiment with that one
    controller. A run that refuses its parameters is ``diverged`` with the refusal as its
    error; Ctrl-C propagates.
    """
    from nsmc.studies.batch import REFUSED, experiment_specs, run_batch

    def spec_of(case: RunCase):
        return lambda: experiment_specs(dataclasses.replace(case.experiment, controllers=[case.controller]), reference)[0]

    outcomes = run_batch([spec_of(case) for case in cases], engine=engine)
    return [("diverged" if o.status == REFUSED else o.status, o.metrics, o.error or None) for o in outcomes]


def engine_evaluator(engine: str | None) -> Callable | None:
    """:func:`_evaluate` with every run on ``engine``; None (each file's own [simulation]) gives
    None, which ``run_tune`` takes as :func:`_evaluate` itself."""
    return None if engine is None else functools.partial(_evaluate, engine=engine)


def absolute_paths(doc: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """``doc`` with the [robot] paths the file gave relative to its folder made absolute (the
    document is parsed elsewhere: tuned.toml in the results folder, a Dask worker)."""
    robot = dict(doc.get("robot", {}))
    name = robot.get("name", "")
    if isinstance(name, str) and looks_like_robot_file(name) and not Path(name).is_absolute():
        robot["name"] = str((path.parent / name).resolve())
    if isinstance(robot.get("package_dirs"), list):
        robot["package_dirs"] = [relative_entry(str(d), path.parent) for d in robot["package_dirs"]]
    return {**doc, "robot": robot}


def controller_entry(spec: ControllerSpec) -> dict[str, Any]:
    """The [[controllers]] entry of a spec with explicit gains, as a TOML table."""
    entry: dict[str, Any] = {"name": spec.name, "label": spec.label}
    if spec.nominal != URDF:
        entry["nominal"] = spec.nominal
    return {**entry, **spec.params}


def case_document(tune: Tune, case: RunCase) -> dict[str, Any]:
    """One case as an experiment document: the file without its [tune], the case's scenario,
    its one controller."""
    doc = {k: v for k, v in tune.doc.items() if k not in ("tune", "scenario", "output", "controllers", "cases")}
    return {**absolute_paths(doc, tune.path), "scenario": dict(case.scenario), "controllers": [controller_entry(case.controller)]}


def dask_evaluator(client: Any, tune: Tune, engine: str | None = None) -> Callable:
    """An ``evaluate`` that runs each call's cases as one batch on a Dask worker (``nsmc sweep``'s
    ``run_points``: the worker parses the documents, loads the robot once per batch and keeps
    the reference in its cache), giving what :func:`_evaluate` gives."""
    from nsmc.studies.batch import REFUSED
    from nsmc.studies.sweep.run import run_points

    def evaluate(batch: Sequence[RunCase], reference: Reference) -> list[tuple[str, dict | None, str | None]]:
        del reference  # the worker solves it from the document (once per process: the same samples)
        tasks = [{"doc": case_document(tune, c), "path": str(tune.path), "hash": str(i)} for i, c in enumerate(batch)]
        rows = client.submit(run_points, tasks, 1, None, engine, pure=False).result()
        return [("diverged" if r["status"] == REFUSED else r["status"], r["metrics"], r["error"] or None) for r in rows]

    return evaluate


def objective_value(metrics: Mapping | None, objective: str) -> float:
    """One run's objective: the metric, its worst joint for a per-joint metric."""
    if metrics is None:
        return math.inf
    value = metrics[objective]
    return float(max(value) if isinstance(value, list) else value)


def aggregate_value(values: Sequence[float], how: str) -> float:
    return max(values) if how == "max" else sum(values) / len(values)


def score(outcomes: Sequence[tuple[str, dict | None, str | None]], tune: Tune) -> tuple[float, int, list[float]]:
    """(trial value, draws not ok, per-draw objective) of a trial's outcomes on the tuning draws."""
    statuses = [status for status, _, _ in outcomes]
    values = [objective_value(metrics, tune.objective) for _, metrics, _ in outcomes]
    bad = sum(status != "ok" for status in statuses)
    if "diverged" in statuses or not all(math.isfinite(v) for v in values):
        return PENALTY, bad, values
    return aggregate_value(values, tune.aggregate), bad, values


def _optuna():
    try:
        import optuna
    except ImportError:
        raise NsmcError("nsmc tune needs the tune extra (optuna is not installed): pip install 'nsmc[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def open_storage(folder: Path):
    """The study's Optuna journal in ``folder`` (created on first use)."""
    _optuna()  # the extra's message when optuna is missing
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    return JournalStorage(JournalFileBackend(str(folder / STUDY_FILE)))


def _sampler(tune: Tune, k: int):
    """Trial k's sampler: seeded by k, so the k-th trial depends only on the trials before it."""
    optuna = _optuna()
    with warnings.catch_warnings():  # multivariate TPE is marked experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=(tune.seed + k) % 2**32,
            n_startup_trials=min(STARTUP_TRIALS, max(1, tune.trials // 3)),
            multivariate=True,
        )


def _complete(study) -> list:
    """The study's complete trials in the order they ran (trial k of the budget is the k-th)."""
    from optuna.trial import TrialState

    return sorted((t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE), key=lambda t: t.number)


def tune_law(
    study,
    law: Law,
    tune: Tune,
    progress: Callable[[str, int, int], None] | None = None,
    evaluate: Callable | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Run ``law``'s trials until its box's budget is complete (``tune_box.law_box``: ``tune.trials``
    and more after each widening; resuming a stored study); ``stop`` set (another law's study
    failed or was interrupted) ends it before its next trial."""
    evaluate = evaluate or _evaluate
    _optuna()
    from optuna.trial import TrialState

    for stale in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):  # an interrupted run's trial
        study.tell(stale.number, state=TrialState.FAIL)
    complete = _complete(study)
    if not complete and not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        centre = min(max(1.0, tune.low), tune.high)  # the box's centre, or the bound nearest to it
        study.enqueue_trial(dict.fromkeys(law.names, centre))  # trial 0
    while True:
        box = law_box(complete, law.names, tune)
        done = len(complete)
        if done >= box.budget:
            break
        if stop is not None and stop.is_set():
            raise KeyboardInterrupt
        study.sampler = _sampler(tune, done)
        trial = study.ask()
        multipliers = {name: trial.suggest_float(name, *box.ranges[name], log=True) for name in law.names}
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            outcomes = evaluate(draw_cases(tune.draws, law.at(multipliers)), tune.reference)
        except BaseException:
            study.tell(trial, state=TrialState.FAIL)  # not counted: the next run does it again
            raise
        value, bad, values = score(outcomes, tune)
        trial.set_constraint("draws_not_ok", float(bad))  # TPE ranks feasible trials (<= 0) first
        trial.set_user_attr("not_ok", bad)
        trial.set_user_attr("statuses", [status for status, _, _ in outcomes])
        trial.set_user_attr("values", [v if math.isfinite(v) else None for v in values])
        trial.set_user_attr("wall_s", time.perf_counter() - wall)
        trial.set_user_attr("cpu_s", time.process_time() - cpu)
        study.tell(trial, value)
        complete = _complete(study)
        if progress:
            progress(law.spec.label, len(complete), box.budget)


def _side_by_side(jobs: Sequence[Callable[[], None]], stop: threading.Event) -> None:
    """Run ``jobs`` in threads of their own; on the first error (Ctrl-C included) set ``stop``,
    which the jobs read between trials, and raise it once every job has stopped, each at the
    end of its current trial (a stopped study keeps its finished trials: the same command
    resumes)."""
    with ThreadPoolExecutor(max_workers=len(jobs), thread_name_prefix="nsmc-tune") as pool:
        futures = [pool.submit(job) for job in jobs]
        try:
            for future in futures:
                future.result()
        except BaseException:
            stop.set()
            raise


def trials_time(trials: Sequence, key: str = "wall_s") -> float:
    """The time the trials took [s], summed over every invocation that ran them."""
    return float(sum(t.user_attrs.get(key, 0.0) for t in trials))


def multipliers_of(trial, law: Law) -> dict[str, float]:
    return {name: float(trial.params[name]) for name in law.names}


def run_tune(
    tune: Tune,
    folder: Path,
    progress: Callable[[str, int, int], None] | None = None,
    evaluate: Callable | None = None,
    side_by_side: bool = False,
) -> dict[str, Any]:
    """Tune every law into ``folder`` (the study is created or resumed there), then evaluate the
    matched and the best gains on every draw. Returns what ``write_outputs`` writes.

    ``evaluate`` (default :func:`_evaluate`, looked up at call time) runs a list of RunCase.
    ``side_by_side``: the laws' studies run at once, one thread each (for an ``evaluate`` that
    runs elsewhere, ``dask_evaluator``: a trial waits on its batch, the cluster runs every law's).
    Each law's trials stay in order, so the result is the same either way."""
    evaluate = evaluate or _evaluate
    optuna = _optuna()
    storage = open_storage(folder)
    wall, cpu = time.perf_counter(), time.process_time()
    studies = {
        law.spec.label: optuna.create_study(storage=storage, study_name=law.spec.label, direction="minimize", load_if_exists=True)
        for law in tune.laws
    }
    if side_by_side and len(tune.laws) > 1:
        stop = threading.Event()
        jobs = [functools.partial(tune_law, studies[law.spec.label], law, tune, progress, evaluate, stop) for law in tune.laws]
        _side_by_side(jobs, stop)
    else:
        for law in tune.laws:
            tune_law(studies[law.spec.label], law, tune, progress, evaluate)
    tuned_s = time.perf_counter() - wall
    every = tune.draws + tune.held_out

    def judged(law: Law) -> dict[str, Any]:
        """The law's matched and best gains on every draw."""
        complete = _complete(studies[law.spec.label])
        box = law_box(complete, law.names, tune)
        trials = complete[: box.budget]  # a smaller --trials than a stored study has: its first ones
        best = best_trial(trials)
        chosen = multipliers_of(best, law)
        outcomes = evaluate(draw_cases(every, law.matched_spec()) + draw_cases(every, law.at(chosen)), tune.reference)
        return {
            "law": law,
            "best": best,
            "box": box,
            "multipliers": chosen,
            "matched_outcomes": outcomes[: len(every)],
            "tuned_outcomes": outcomes[len(every) :],
            "trials": trials,
        }

    if side_by_side and len(tune.laws) > 1:
        with ThreadPoolExecutor(max_workers=len(tune.laws), thread_name_prefix="nsmc-tune") as pool:
            summary = list(pool.map(judged, tune.laws))
    else:
        summary = [judged(law) for law in tune.laws]
    return {
        "summary": summary,
        "tuning_wall_s": tuned_s,
        "wall_s": time.perf_counter() - wall,
        "cpu_s": time.process_time() - cpu,
        "optuna": optuna.__version__,
    }


def prepare_folder(tune: Tune, folder: Path, overwrite: bool) -> bool:
    """Create ``folder`` for a new study, or check that the study in it is this tune's; whether
    it resumes. ``overwrite`` starts over (only in a results folder)."""
    from nsmc.results.claim import check_output, is_results_folder, mark

    folder = Path(folder)
    settings_file = folder / SETTINGS_FILE
    has_study = folder.is_dir() and is_results_folder(folder) and (folder / STUDY_FILE).is_file() and settings_file.is_file()
    if has_study and not overwrite:
        try:
            stored = json.loads(settings_file.read_text())
        except (OSError, ValueError):
            stored = {}
        if not isinstance(stored, dict) or stored.get("fingerprint") != tune.settings()["fingerprint"]:
            raise NsmcError(
                f"{folder}: holds the study of another tune (its file, [tune] settings or seed differ from {tune.path});"
                " pass --overwrite to start over, or --out another folder"
            )
        return True
    check_output(folder, overwrite)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    mark(folder)
    settings_file.write_text(json.dumps(tune.settings(), indent=2) + "\n")
    return False
