"""Many runs in one call: a list of run specs in, a list of outcomes out, spread over threads.

A batch is what a sweep point, a tuning trial or a Monte Carlo draw needs from the closed
loop: the run's status (``nsmc.results.status``; ``error`` for a run refused before it
started, with its one-line reason), its metrics and the engine that ran it, not its arrays
(600 UR5 runs of 12 000 steps would be gigabytes): ``keep_arrays=True`` keeps each Result.

Threads: one run per thread at a time, never more runs at once in the whole process than the
cores this process may run on (``os.sched_getaffinity``), however many batches run at once.
The Python loop holds the GIL, so its threads take turns (correct, not faster); a loop that
releases it (a compiled engine, ``SimOptions.engine``) runs them side by side. The robots
are shared read-only: each run gets its own view of the model with its own Pinocchio Data
(``Robot.copy_with_model``), and every controller, plant and sensor is made per run, so the
outcomes are the same whatever the thread count and order.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter, NsmcError, SimulationDiverged
from nsmc.experiment.experiment import Experiment, law_setup
from nsmc.results.metrics import MetricOptions, compute_metrics
from nsmc.results.result import Result
from nsmc.results.status import run_status
from nsmc.robots.robot import Robot, load_robot
from nsmc.sim.reference import Reference
from nsmc.sim.scenario import Scenario
from nsmc.sim.simulator import SimOptions, cyclic_gc_paused, simulate

#: The status of a run refused before it started (a bad gain, an unknown law, a bad file).
REFUSED = "error"
#: Runs between two full collections while a threaded batch holds the cyclic collector paused.
COLLECT_EVERY = 16
#: Metrics that measure the machine, not the run: they differ between two runs of the same spec.
TIMING_METRICS = ("controller_us_per_step", "real_time_factor")


@dataclasses.dataclass
class RunSpec:
    """One closed-loop run: the plant, the law and its parameters, the reference, the start.

    Attributes:
        robot: the plant (its model is the exact dynamics); shared read-only between runs.
        law: a registered controller name (``nsmc controllers``), e.g. "neuro_sliding_mode".
        params: the law's parameters (its gains), as an experiment file gives them.
        reference: samples on the control grid (its spacing is the control period).
        q0, v0: initial state (v0 None: at rest).
        scenario, options: the plant's scenario and integration (defaults: nominal, SimOptions()).
        controller_robot: the model the law is given (a nominal one); None: the plant's.
        metric_options: the metrics' window and tolerances.
        label: a name for tables and messages.
        meta: entries added to the Result's meta (label, experiment, gains from the model...).
    """

    robot: Robot
    law: str
    params: Mapping[str, Any]
    reference: Reference
    q0: np.ndarray
    v0: np.ndarray | None = None
    scenario: Scenario | None = None
    options: SimOptions | None = None
    controller_robot: Robot | None = None
    metric_options: MetricOptions | None = None
    label: str = ""
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class RunOutcome:
    """What one run of a batch gave.

    Attributes:
        label: the spec's label.
        status: ``diverged``, ``saturated``, ``chattering``, ``ok`` (``run_status``), or
            ``error`` for a run refused before it started.
        error: the refusal's or the divergence's one-line message; "" otherwise.
        metrics: ``compute_metrics`` of the run (of what was simulated, for a diverged run);
            None for a refused run.
        engine: the closed loop that ran it (``meta["simulation"]["engine"]``; "python" where
            the simulator records none); "" for a refused run.
        cpu_s, wall_s: this run's CPU time (its thread's) and wall time, metrics included.
        result: the Result, with ``keep_arrays`` only.
    """

    label: str
    status: str
    error: str = ""
    metrics: dict[str, Any] | None = None
    engine: str = ""
    cpu_s: float = 0.0
    wall_s: float = 0.0
    result: Result | None = None


#: A batch item: a spec, or a function that makes one in the batch's thread (its cost is then
#: spread too; an NsmcError it raises is that run's refusal).
Item = RunSpec | Callable[[], RunSpec]


# --- threads -------------------------------------------------------------------------------------
def cores() -> int:
    """The cores this process may run on (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


#: One slot per core: a run holds one while it runs, so however many batches run at once (from
#: several threads of the caller), no more runs go at once than there are cores.
_CORE_SLOTS = threading.BoundedSemaphore(cores())


# --- the batch -----------------------------------------------------------------------------------
def run_batch(
    items: Sequence[Item],
    *,
    threads: int | None = None,
    keep_arrays: bool = False,
    engine: str | None = None,
    done: Callable[[int, RunOutcome], object] | None = None,
) -> list[RunOutcome]:
    """Run every item; the outcomes in the items' order.

    Args:
        items: RunSpecs, or functions that make one (see ``Item``).
        threads: at most this many runs at once (default: every core); never more than the
            cores, and the runs of all the batches of this process share them (a run waits
            for a free core). A function in ``items`` must not start a batch of its own.
        keep_arrays: keep each run's Result in its outcome (a diverged run's partial one).
        engine: the closed loop for every run (``SimOptions.engine``: "auto", "python",
            "compiled"); None keeps each spec's options.
        done: called as done(index, outcome) in the calling thread as each run finishes (in
            the order they finish): a caller stores results as they come.

    A diverged run is an outcome, not an exception; so is a refused one. Ctrl-C stops the
    batch: the runs not started are dropped, the running ones finish, KeyboardInterrupt
    propagates.
    """
    if threads is not None and threads < 1:
        raise BadParameter(f"a batch needs at least one thread, got {threads}")
    one = functools.partial(_run_one, keep_arrays=keep_arrays, engine=engine)
    outcomes: list[RunOutcome | None] = [None] * len(items)
    size = min(threads or cores(), cores(), max(1, len(items)))
    if size == 1:  # in the calling thread: no pool to start
        for i, item in enumerate(items):
            outcome = outcomes[i] = one(item)
            if done is not None:
                done(i, outcome)
    else:
        ended, lock = [0], threading.Lock()

        def one_then_collect(item: Item) -> RunOutcome:
            outcome = one(item)
            with lock:
                ended[0] += 1
                collect = ended[0] % COLLECT_EVERY == 0
            if collect:  # in the runs' own threads: the caller's thread may wait long for the GIL
                gc.collect()  # what the runs left in cycles (a user law may make some)
            return outcome

        interrupted = threading.Event()
        with (
            cyclic_gc_paused(),  # once around every run: overlapping runs would restore it under each other
            ThreadPoolExecutor(max_workers=size, thread_name_prefix="nsmc-batch") as pool,
            _ctrl_c_sets(interrupted),
        ):
            futures: dict[Future, int] = {pool.submit(one_then_collect, item): i for i, item in enumerate(items)}
            pending = set(futures)
            try:
                while pending and not interrupted.is_set():
                    finished, pending = wait(pending, timeout=WAIT_SLICE, return_when=FIRST_COMPLETED)
                    for future in sorted(finished, key=futures.__getitem__):
                        i = futures[future]
                        outcome = outcomes[i] = future.result()
                        if done is not None:
                            done(i, outcome)
                if interrupted.is_set():
                    raise KeyboardInterrupt
            except BaseException:
                for future in pending:
                    future.cancel()
                raise
    return [o for o in outcomes if o is not None]


#: how long the batch's thread waits for a run before it looks at Ctrl-C again [s]
WAIT_SLICE = 0.1


@contextlib.contextmanager
def _ctrl_c_sets(flag: threading.Event) -> Iterator[None]:
    """Ctrl-C sets ``flag`` instead of raising while the block waits on the pool's futures: a
    KeyboardInterrupt raised inside ``concurrent.futures.wait`` while it holds some futures'
    locks left them held, and every worker then blocked in ``set_result`` (a sweep hung on
    Ctrl-C, found under load). The loop raises KeyboardInterrupt itself, at a safe point.
    Off the main thread (where no signal arrives) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: flag.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _run_one(item: Item, *, keep_arrays: bool, engine: str | None) -> RunOutcome:
    """One run, in whatever thread: its outcome, never an exception (but Ctrl-C)."""
    with _CORE_SLOTS:
        return _run_in_slot(item, keep_arrays=keep_arrays, engine=engine)


def _run_in_slot(item: Item, *, keep_arrays: bool, engine: str | None) -> RunOutcome:
    wall, cpu = time.perf_counter(), time.thread_time()
    label = item.label if isinstance(item, RunSpec) else ""
    try:
        spec = item if isinstance(item, RunSpec) else item()
        label = spec.label
        outcome = _simulate(spec, keep_arrays, engine)
    except NsmcError as exc:
        outcome = RunOutcome(label, REFUSED, str(exc))
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # a bug in one run must not stop the other hundreds; its type says it is one
        outcome = RunOutcome(label, REFUSED, f"{type(exc).__name__}: {exc}")
    outcome.wall_s, outcome.cpu_s = time.perf_counter() - wall, time.thread_time() - cpu
    return outcome


def _simulate(spec: RunSpec, keep_arrays: bool, engine: str | None) -> RunOutcome:
    options = with_engine(spec.options or SimOptions(), engine)
    controller = controller_class(spec.law)(**dict(spec.params))
    plant = _own_data(spec.robot)
    known = plant if spec.controller_robot is None or spec.controller_robot is spec.robot else _own_data(spec.controller_robot)
    error = ""
    try:
        result = simulate(
            plant,
            controller,
            spec.reference,
            spec.q0,
            v0=spec.v0,
            scenario=spec.scenario,
            options=options,
            controller_robot=known,
        )
    except SimulationDiverged as exc:
        result, error = exc.result, str(exc)
    result.meta.update(spec.meta)
    metrics = compute_metrics(result, spec.metric_options)
    return RunOutcome(
        spec.label,
        run_status(metrics, error or None),
        error,
        metrics,
        str(result.meta["simulation"].get("engine", "python")),
        result=result if keep_arrays else None,
    )


def _own_data(robot: Robot) -> Robot:
    """The same model (shared, read only) with Data of its own: ``simulate`` writes the robot's
    Data (end-effector positions), so two threads must not share one."""
    return robot.copy_with_model(robot.model)


def with_engine(options: SimOptions, engine: str | None) -> SimOptions:
    """``options`` with ``engine`` in force; None leaves them as they are."""
    if engine is None:
        return options
    if "engine" not in {f.name for f in dataclasses.fields(options)}:
        if engine in ("auto", "python"):  # the only loop this build has
            return options
        raise BadParameter(f"engine '{engine}': this nsmc has only the Python closed loop (engine 'python')")
    changes: dict[str, Any] = {"engine": engine}  # a field only the compiled loop's build has
    return dataclasses.replace(options, **changes)


# --- from experiment files -----------------------------------------------------------------------
class RobotLoader:
    """``load_robot`` that loads each robot once (a URDF and its checks: 3 to 80 ms), for a batch.

    The loaded robot is shared by every run of the batch that names it with the same options;
    ``simulate`` never changes a model (a payload, a nominal model or extra friction is a copy),
    and each run gets Data of its own (``_own_data``). Safe to call from several threads.
    """

    def __init__(self) -> None:
        self._robots: dict[str, Robot] = {}
        self._lock = threading.Lock()

    def __call__(self, spec: str | Path, **options: Any) -> Robot:
        key = repr((str(spec), sorted((k, repr(v)) for k, v in options.items())))
        with self._lock:  # one load per key, even when two threads ask at once
            robot = self._robots.get(key)
            if robot is None:
                robot = self._robots[key] = load_robot(spec, **options)
        return _own_data(robot)  # the caller's own Data (reference IK writes it)


def experiment_specs(experiment: Experiment, reference: Reference | None = None) -> list[RunSpec]:
    """One RunSpec per controller of an experiment, as ``run_experiment`` would run them."""
    ref = reference if reference is not None else experiment.reference()
    q0, v0 = experiment.initial_state(ref)
    specs = []
    for spec in experiment.controllers:
        known, params, from_model = law_setup(experiment, spec, ref, q0, v0)
        meta: dict[str, Any] = {"label": spec.label, "experiment": experiment.name, "nominal": spec.nominal}
        if spec.auto:
            meta["gains_from_model"] = from_model
        specs.append(
            RunSpec(
                robot=experiment.robot,
                law=spec.name,
                params=params,
                reference=ref,
                q0=q0,
                v0=v0,
                scenario=experiment.scenario,
                options=experiment.sim,
                controller_robot=known,
                metric_options=experiment.metric_options,
                label=spec.label,
                meta=meta,
            )
        )
    return specs
