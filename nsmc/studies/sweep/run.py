"""Running a sweep: in this process for a few points, else on Dask (a LocalCluster on this
machine, loopback only, or an existing cluster).

Points go out in batches (``nsmc.studies.batch``): a batch is a list of points' resolved TOML
documents (small, picklable) and comes back as their rows; the experiment machinery does the
rest where it runs, loading each robot once per batch. A failed point (diverged, bad value,
even a bug) comes back as a row with its status and message, and the sweep goes on. The
driver stores each row as it arrives (sweep_store), so an interrupted sweep resumes where it
stopped; a worker that dies mid-batch has its batch rescheduled by the scheduler, and the
store, keyed by the point's hash, keeps each point exactly once.

A sweep of at most ``IN_PROCESS_POINTS`` points to run, with neither ``--scheduler`` nor
``--workers``, runs in this process on threads: a LocalCluster costs seconds to start
(measured in docs/speed.md), more than a few runs.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import json
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nsmc.errors import NsmcError
from nsmc.robots.formats import looks_like_robot_file, robot_file_stem

if TYPE_CHECKING:  # this module is imported to build the CLI parser: keep that light
    from nsmc.studies.sweep.spec import Point, Sweep

#: Per worker process: references by (robot, reference, duration, dt). The circle's IK costs
#: 1.7 s (planar2) to 3 s (ur5) per 12 s run, far more than many of the runs themselves; a
#: payload, a gain or a nominal model does not change it, so most points of a sweep reuse one.
_REFERENCES: collections.OrderedDict[str, Any] = collections.OrderedDict()
_CACHE_SIZE = 8
_REFERENCES_LOCK = threading.Lock()  # the threads of a batch share the cache; one IK per reference

#: At most this many points to run, and neither --scheduler nor --workers: in this process.
IN_PROCESS_POINTS = 8
#: Batches per worker thread (so a slow batch does not leave the others idle at the end), and
#: the most points in one (an interrupted or killed batch is run again whole).
BATCHES_PER_THREAD = 4
MAX_BATCH_POINTS = 25


def _reference(experiment) -> tuple[Any, bool]:
    key = json.dumps(
        [str(experiment.robot.urdf_path), experiment.robot.name, experiment.robot.ee_frame, sorted(experiment.robot.locked)]
        + [experiment.reference_spec, experiment.duration, experiment.dt],
        sort_keys=True,
        default=str,
    )
    with _REFERENCES_LOCK:
        if key in _REFERENCES:
            _REFERENCES.move_to_end(key)
            return _REFERENCES[key], True
        ref = experiment.reference()
        _REFERENCES[key] = ref
        if len(_REFERENCES) > _CACHE_SIZE:
            _REFERENCES.popitem(last=False)
        return ref, False


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point (in this process): its row, never an exception."""
    (row,) = run_points([task], threads=1)
    return row


def run_points(
    tasks: list[dict[str, Any]],
    threads: int | None = 1,
    done: Callable[[dict[str, Any]], None] | None = None,
    engine: str | None = None,
) -> list[dict[str, Any]]:
    """Run a batch of points (on a worker, or here): their rows in order, never an exception.

    ``threads``: runs at once (``run_batch``; 1 on a Dask worker, whose own threads are the
    cluster's share of the cores); ``done(row)`` is called as each row is ready; ``engine``:
    the closed loop of every point (None: each point's own ``[simulation]``).
    """
    from nsmc.experiment.experiment import parse_experiment
    from nsmc.studies.batch import RobotLoader, RunOutcome, experiment_specs, run_batch

    loader = RobotLoader()  # each robot once per batch
    rows: list[dict[str, Any]] = []
    for task in tasks:
        robot = str(task["doc"].get("robot", {}).get("name", ""))  # the loaded robot's name replaces it
        rows.append({"hash": task["hash"], "robot": robot_file_stem(robot) if looks_like_robot_file(robot) else robot})

    def maker(i: int) -> Callable:
        def make():
            task = tasks[i]
            experiment = parse_experiment(task["doc"], Path(task["path"]), load=loader)
            rows[i]["robot"] = experiment.robot.name
            ref, rows[i]["reference_cached"] = _reference(experiment)
            (spec,) = experiment_specs(experiment, ref)
            return spec

        return make

    def finish(i: int, outcome: RunOutcome) -> dict[str, Any]:
        row = rows[i]
        error = outcome.error
        if outcome.status == "error":  # a point holds one controller: name it by label, not as "entry 1" of the base file
            entry = tasks[i]["doc"]["controllers"][0]
            error = error.replace("[[controllers]] entry 1", f"[[controllers]] '{entry.get('label', entry.get('name'))}'")
        row.update(status=outcome.status, error=error, metrics=outcome.metrics, engine=outcome.engine)
        row["wall_s"] = outcome.wall_s
        row["cpu_s"] = outcome.cpu_s  # below wall_s when the run waited for a core
        row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
        if done is not None:
            done(row)
        return row

    run_batch([maker(i) for i in range(len(tasks))], threads=threads, done=finish, engine=engine)
    return rows


def batches(points: list[Point], threads: int) -> list[list[Point]]:
    """Consecutive points (the same base, so the same robot and reference) in batches: about
    ``BATCHES_PER_THREAD`` per worker thread, at most ``MAX_BATCH_POINTS`` points each."""
    size = max(1, min(MAX_BATCH_POINTS, math.ceil(len(points) / (BATCHES_PER_THREAD * max(1, threads)))))
    return [points[i : i + size] for i in range(0, len(points), size)]


#: set in a worker of the local cluster when the terminal's Ctrl-C reaches it (``dask_setup``)
_INTERRUPTED = threading.Event()


class ShutdownRaces(logging.Filter):
    """Drops the two error records a Ctrl-C can leave behind when the driver closes the cluster
    while Dask is mid-call, each seen in CI about 1 in 8 runs on a loaded machine, where nothing
    failed: a worker's "Failed to communicate with scheduler during heartbeat" whose cause is its
    own connection pool closing, or, once the Ctrl-C has reached that worker, any closed comm
    (the stream the shutdown closed under the heartbeat: "Stream is closed", seen in CI on
    2026-12-24), and in the driver tornado's "Exception in callback" for distributed's
    ``sync.<locals>.cancel``, which reads its ``future`` before ``sync`` assigned it (a NameError,
    distributed 2026.11). Every other record passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        from distributed.comm.core import CommClosedError  # installed only where distributed runs

        cause = record.exc_info[1] if record.exc_info else None
        message = record.getMessage()
        heartbeat = (
            message.startswith("Failed to communicate with scheduler during heartbeat")
            and isinstance(cause, CommClosedError)
            and ("ConnectionPool closing" in str(cause) or _INTERRUPTED.is_set())
        )
        cancel = (
            message.startswith("Exception in callback") and "sync.<locals>.cancel" in message and isinstance(cause, NameError)
        )
        return not (heartbeat or cancel)


def quiet_shutdown_races(logger_name: str) -> None:
    """``ShutdownRaces`` on the logger ``logger_name``, once."""
    logger = logging.getLogger(logger_name)
    if not any(isinstance(f, ShutdownRaces) for f in logger.filters):
        logger.addFilter(ShutdownRaces())


def dask_setup(worker: Any) -> None:
    """Worker preload of a local cluster: Ctrl-C on a terminal reaches the whole process group;
    the driver shuts the cluster down, so the workers ignore it (no tracebacks, no lost point),
    and a heartbeat caught by that shutdown is not reported as an error (``ShutdownRaces``)."""
    with contextlib.suppress(ValueError):  # not the main thread: nothing to do
        signal.signal(signal.SIGINT, lambda signum, frame: _INTERRUPTED.set())  # ignored, but noted
    quiet_shutdown_races("distributed.worker")


@dataclasses.dataclass
class Outcome:
    """What one invocation did: points in the sweep, skipped (already stored), run now, failed."""

    total: int
    skipped: int
    ran: int
    failed: int
    interrupted: bool
    wall: float


class Progress:
    """points done / total, failures, ETA: one rewritten line on a terminal, else a line per 10 %."""

    def __init__(self, tty: bool, enabled: bool = True) -> None:
        self.tty, self.enabled = tty, enabled
        self.start = time.perf_counter()
        self.last_decile = -1

    def __call__(self, done: int, total: int, failed: int, ran: int, todo: int) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        eta = elapsed / ran * (todo - ran) if ran else float("nan")
        line = f"  points {done}/{total}, {failed} failed, {_clock(elapsed)} elapsed, ETA {_clock(eta)}"
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done >= total else ""))
            sys.stderr.flush()
        elif (decile := 10 * done // max(total, 1)) != self.last_decile:
            self.last_decile = decile
            print(line, file=sys.stderr, flush=True)


def _clock(seconds: float) -> str:
    if seconds != seconds:
        return "--:--"
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes}:{secs:02d}"


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None, workers: int | None = None, dashboard: str | None = "127.0.0.1:8787"
) -> Iterator[Any]:
    """A Client: to ``scheduler`` (tcp://HOST:PORT) or to a new LocalCluster on 127.0.0.1.

    The local cluster has ``workers`` single-threaded worker processes (default: one per core):
    the simulator is pure Python around Pinocchio and holds the GIL, so threads would not help.
    """
    from distributed import Client, LocalCluster

    quiet_shutdown_races("tornado.application")  # the driver's side of a Ctrl-C (``ShutdownRaces``)
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise NsmcError(f"cannot reach the Dask scheduler at {scheduler} ({' '.join(str(exc).split())[:200]})") from None
        with client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=dashboard,
            # Without a dashboard the scheduler still serves health routes: on a free loopback port.
            scheduler_kwargs=None if dashboard else {"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
            preload=["nsmc.studies.sweep.run"],  # dask_setup below
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def run_sweep(
    sweep: Sweep,
    folder: Path,
    client: Any,
    progress: Callable[[int, int, int, int, int], None] | None = None,
    threads: int | None = None,
    engine: str | None = None,
) -> Outcome:
    """Run every point not yet stored in ``folder``, store each row as it arrives, write the table.

    ``client``: a Dask Client, whose workers get the points in batches; None runs them in this
    process, on ``threads`` threads (default: every core). ``engine``: the closed loop of every
    point (``SimOptions.engine``; None: the points' own).

    On KeyboardInterrupt the pending points are cancelled, the table is written from what is
    stored, and the interrupt propagates; ``Outcome`` is then available as ``exc.outcome``.
    """
    from nsmc.studies.sweep.store import PointStore, frame, write_table

    start = time.perf_counter()
    store = PointStore(folder)
    stored = store.done()
    todo = [p for p in sweep.points if p.hash not in stored]
    by_hash = {p.hash: p for p in todo}
    total, skipped = len(sweep.points), len(sweep.points) - len(todo)
    counts = {"ran": 0, "failed": sum(1 for p in sweep.points if p.hash in stored and stored[p.hash]["status"] != "ok")}

    def keep(row: dict[str, Any]) -> None:
        point = by_hash[row["hash"]]
        store.put({**point.info(), **row, "values": point.values})
        stored[point.hash] = row
        counts["ran"] += 1
        counts["failed"] += row["status"] != "ok"
        if progress:
            progress(skipped + counts["ran"], total, counts["failed"], counts["ran"], len(todo))

    if progress:
        progress(skipped, total, counts["failed"], 0, len(todo))
    try:
        if client is None:
            run_points([p.task() for p in todo], threads=threads, done=keep, engine=engine)
        else:
            _on_dask(client, todo, keep, engine)
    except KeyboardInterrupt as exc:
        stored = store.done()
        write_table(frame(sweep.points, sweep.axes, stored), folder)
        exc.outcome = Outcome(total, skipped, counts["ran"], counts["failed"], True, time.perf_counter() - start)  # type: ignore[attr-defined]
        raise
    write_table(frame(sweep.points, sweep.axes, stored), folder)
    return Outcome(total, skipped, counts["ran"], counts["failed"], False, time.perf_counter() - start)


def _on_dask(client: Any, todo: list[Point], keep: Callable[[dict[str, Any]], None], engine: str | None) -> None:
    """Submit the points in batches, ``keep`` each row as its batch comes back."""
    from distributed import as_completed

    threads = sum(w.get("nthreads", 1) for w in client.scheduler_info().get("workers", {}).values())
    by_key: dict[str, list[Point]] = {}
    futures = []
    for batch in batches(todo, threads):
        key = f"nsmc-batch-{batch[0].hash}-{len(batch)}"
        future = client.submit(run_points, [p.task() for p in batch], 1, None, engine, key=key, pure=False)
        by_key[future.key] = batch
        futures.append(future)
    try:
        for future in as_completed(futures):
            batch = by_key[future.key]
            try:
                rows = future.result()
            except Exception as exc:  # e.g. KilledWorker: the batch took down its worker repeatedly
                error = f"{type(exc).__name__}: {exc}"
                rows = [{"hash": p.hash, "status": "error", "error": error, "metrics": None} for p in batch]
            for row in rows:
                keep(row)
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise


def dask_arguments(parser: argparse.ArgumentParser, scheduler: str, workers: str) -> None:
    """The Dask options of ``nsmc sweep`` and ``nsmc tune`` (--scheduler and --workers with the
    command's own help), --dashboard and --dashboard-public."""
    parser.add_argument("--scheduler", help=scheduler)
    parser.add_argument("--workers", type=int, help=workers)
    parser.add_argument(
        "--dashboard", default="127.0.0.1:8787", help="local cluster dashboard address (default 127.0.0.1:8787; 'none': off)"
    )
    parser.add_argument(
        "--dashboard-public",
        action="store_true",
        help="let --dashboard bind an address other than loopback (others can reach it)",
    )


def check_dask_arguments(args: argparse.Namespace) -> str | None:
    """--workers, --scheduler, --engine and --dashboard checked before anything runs (one line
    each, not one per point): the dashboard address to bind, or None for none."""
    from nsmc.studies.sweep.addresses import check_dashboard, check_scheduler

    if args.workers is not None and args.workers < 1:
        raise NsmcError(f"--workers must be at least 1, got {args.workers}")
    if args.scheduler:
        check_scheduler(args.scheduler)
    if args.engine is not None:
        from nsmc.sim.simulator import SimOptions
        from nsmc.studies.batch import with_engine

        with_engine(SimOptions(), args.engine)
    return None if args.dashboard.lower() == "none" else check_dashboard(args.dashboard, args.dashboard_public)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``nsmc sweep``."""
    parser.add_argument("sweep", help="sweep TOML (a base experiment and the axes to vary)")
    parser.add_argument("--out", help="results folder (default: the file's [output] folder or results/<name>)")
    dask_arguments(
        parser,
        scheduler="an existing Dask scheduler, tcp://HOST:PORT (default: a local cluster)",
        workers="local cluster worker processes (default: one per core)",
    )
    parser.add_argument(
        "--allow-outside", action="store_true", help="let the file's [output] folder lie outside the working directory"
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help=f"run every point in this process on threads, no Dask (the default up to {IN_PROCESS_POINTS} points to run)",
    )
    parser.add_argument(
        "--engine", help="the closed loop of every point: auto, python or compiled (default: each point's [simulation])"
    )
    parser.add_argument("--restart", action="store_true", help="forget the stored points and run every point again")
    parser.add_argument("--no-plots", action="store_true", help="skip the summary figures")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def sweep_command(args: argparse.Namespace) -> int:
    """``nsmc sweep``: expand, run on Dask, store, tabulate, plot; an interrupt keeps what is done."""
    from nsmc.results.claim import check_inside, check_output, claim
    from nsmc.studies.sweep.spec import load_sweep

    sweep = load_sweep(args.sweep)
    folder = Path(args.out) if args.out else sweep.output
    dashboard = check_dask_arguments(args)
    if args.in_process and (args.scheduler or args.workers is not None):
        raise NsmcError("--in-process runs without Dask: it takes neither --scheduler nor --workers")
    if not args.out:
        check_inside(folder, args.allow_outside, str(args.sweep))
    if not folder.is_dir():
        check_output(folder, overwrite=False)  # writable, before any point runs
    with claim(folder):  # one driver per sweep folder; a resumed sweep (this process gone) claims it again
        return _sweep_claimed(sweep, folder, dashboard, args)


def _sweep_claimed(sweep, folder: Path, dashboard: str | None, args: argparse.Namespace) -> int:
    from nsmc.studies.sweep.addresses import bound_link
    from nsmc.studies.sweep.store import PointStore, frame

    store = PointStore(folder)
    if args.restart:
        store.clear()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.toml").write_text(sweep.text)
    print(f"sweep {sweep.name}: {len(sweep.points)} points ({', '.join(sweep.axes) or 'controllers only'}); results in {folder}")
    progress = Progress(sys.stderr.isatty(), not args.quiet)
    todo = sum(p.hash not in store.done() for p in sweep.points)
    in_process = args.in_process or (not args.scheduler and args.workers is None and todo <= IN_PROCESS_POINTS)
    try:
        if in_process:  # no cluster to start: seconds saved, more than a few runs take
            from nsmc.studies.batch import cores

            workers, unit = min(cores(), max(1, todo)), "thread(s)"
            print(f"in this process: {workers} thread(s), {todo} point(s) to run (no Dask cluster)")
            sys.stdout.flush()
            outcome = run_sweep(sweep, folder, None, progress, threads=workers, engine=args.engine)
        else:
            with dask_client(args.scheduler, args.workers, dashboard) as client:
                info = client.scheduler_info()
                workers, unit = len(info.get("workers", {})), "worker(s)"
                where = args.scheduler or "local cluster on 127.0.0.1"
                print(
                    f"dask: {where}, {workers} worker(s)"
                    + (f", dashboard {bound_link(client.dashboard_link, dashboard)}" if not args.scheduler and dashboard else "")
                )
                sys.stdout.flush()
                outcome = run_sweep(sweep, folder, client, progress, engine=args.engine)
    except KeyboardInterrupt:
        done = len([p for p in sweep.points if p.hash in store.done()])
        print(f"\ninterrupted: {done} of {len(sweep.points)} points stored in {folder}; rerun the same command to resume")
        return 130
    print(
        f"{outcome.total} points: {outcome.skipped} already done (skipped), {outcome.ran} run now, "
        f"{outcome.failed} failed; wall time {outcome.wall:.1f} s on {workers} {unit}"
    )
    if not args.no_plots:
        from nsmc.studies.sweep.plots import summary_figures

        for file in summary_figures(frame(sweep.points, sweep.axes, store.done()), sweep, folder):
            print(f"  figure {file}")
    print(f"table: {folder / 'sweep.csv'}, {folder / 'sweep.parquet'}")
    return 0
