"""The ``nsmc`` command: robots, check, run, compare, view, sweep, tune, gains, bench.

Bad input prints one line ``nsmc: error: ...`` and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

from nsmc.errors import (
    BadParameter,
    BadRobotFile,
    FloatingBase,
    NsmcError,
    RunsInterrupted,
    interrupt_requested,
    sticky_interrupts,
)

#: What ``nsmc run`` runs with no file: the paper's Theorem 1 experiment (a shipped one, by name).
DEFAULT_EXPERIMENT = "paper_theorem1"
#: what `nsmc compare` runs with no file: the paper's run beside computed torque
DEFAULT_COMPARISON = "paper_vs_computed_torque"


class Progress:
    """A one-line progress bar on a terminal; elsewhere (``lines``) one line per finished run."""

    def __init__(self, enabled: bool, lines: bool = False) -> None:
        self.enabled, self.lines = enabled, lines
        self.start = time.perf_counter()
        self.finished: str | None = None  # a run's last step is said once, however often it is reported

    def __call__(self, label: str, k: int, total: int) -> None:
        if k < total:
            self.finished = None
        elif self.finished == label:
            return
        else:
            self.finished = label
        if not self.enabled:
            if self.lines and k >= total:
                print(f"  {label}: simulated ({time.perf_counter() - self.start:.1f} s)", file=sys.stderr, flush=True)
            return
        done = k / max(total, 1)
        bar = "#" * int(30 * done)
        sys.stderr.write(f"\r  {label:<24} [{bar:<30}] {100 * done:5.1f} %")
        if k >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def cmd_robots(args: argparse.Namespace) -> int:
    from nsmc.robots.robot import available_robots, load_robot

    print(f"{'robot':<28} {'n':>3} {'nq':>3}  {'source':<20} end-effector frame")
    for name, source in available_robots().items():
        try:
            robot = load_robot(name)
            print(f"{name:<28} {robot.n:>3} {robot.nq:>3}  {source:<20} {robot.ee_frame}")
        except NsmcError as exc:
            print(f"{name:<28}   -   -  {source:<20} cannot load: {exc}")
    print("\nAny URDF path loads too: nsmc check PATH.urdf")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """A report: every problem of the file, one per line (exit 2), else the summary, the visuals
    and the end-effector position at the posture ``nsmc run --robot`` would use."""
    from nsmc.robots.formats import load_keywords
    from nsmc.robots.robot import load_robot, robot_problems
    from nsmc.robots.urdf_report import urdf_report
    from nsmc.robots.validate import refused_meshes

    options = load_keywords(_loading_options(args))
    try:
        robot = load_robot(args.robot, **options)
        problems = refused_meshes(robot.urdf_path, robot.package_dirs) if robot.urdf_path else []
    except (BadRobotFile, FloatingBase) as first:
        options.pop("ee_frame", None)  # the file's problems do not depend on it
        problems = robot_problems(args.robot, **options) or [str(first)]
    if problems:  # run/view draw refused meshes as simple geometry; check fails on them
        for line in problems:
            print(f"nsmc: error: {line}", file=sys.stderr)
        return 2
    print(robot.summary())
    _print_posture(robot)
    looks, complaints = urdf_report(robot.urdf_path) if robot.urdf_path else ([], [])
    print("  visuals (read by yourdfpy):" if looks else "  visuals: none")
    for line in looks:
        print(f"    {line}")
    for warning in complaints:
        print(f"  warning: {warning}")
    print("ok")
    return 0


def _print_posture(robot) -> None:
    """The end-effector position at the default experiment's posture (where a circle is placed)."""
    from nsmc.experiment.default_experiment import posture

    try:
        q = posture(robot)
    except NsmcError as exc:
        print(f"  warning: no default posture: {exc}")
        return
    x, y, z = robot.ee_position(q)
    print(f"  end effector '{robot.ee_frame}' at ({x:.4f}, {y:.4f}, {z:.4f}) m, at the posture nsmc run --robot uses:")
    print(f"    q = [{', '.join(f'{v:.4g}' for v in q)}]")


def cmd_run(args: argparse.Namespace) -> int:
    from nsmc.experiment.cases import parse_cases
    from nsmc.experiment.experiment import find_experiment, parse_experiment, read_toml
    from nsmc.results.claim import check_inside, claim
    from nsmc.results.output import ensure_free
    from nsmc.sim.scenario import with_scenario_preset

    args.started = time.perf_counter()  # the wall time printed at the end is what the user waited for
    if getattr(args, "robot", None):
        if args.experiment:
            raise NsmcError(f"{args.experiment}: give an experiment file or --robot, not both")
        path, doc, text = _default_experiment(args)  # the loading flags are in its [robot]
    else:
        path = find_experiment(args.experiment or (DEFAULT_COMPARISON if args.command == "compare" else DEFAULT_EXPERIMENT))
        doc, text = read_toml(path)
        if args.scenario:  # a preset under the file's own [scenario] keys
            doc = with_scenario_preset(doc, args.scenario)
        _robot_options(doc, args)
    if "ablation" in doc:
        return _run_ablation(path, doc, text, args)
    cases = parse_cases(doc, path, text) if "cases" in doc else None
    experiment = cases[0].experiment if cases else parse_experiment(doc, path, text)
    if args.view and cases:
        raise NsmcError(f"{path}: --view shows one experiment, this file has [[cases]]; run it, then nsmc view the folder")
    if args.command == "compare" and len(experiment.controllers) < 2 and not cases:
        raise NsmcError(f"{path}: nsmc compare needs at least two [[controllers]], the file lists {len(experiment.controllers)}")
    folder = Path(args.out) if args.out else experiment.output
    if not args.out:
        check_inside(folder, args.allow_outside, str(path))
    ensure_free(folder, args.overwrite)
    with claim(folder):  # one writer per folder, held until the folder is written
        return _run_claimed(experiment, cases, folder, args)


def _run_claimed(experiment, cases, folder: Path, args: argparse.Namespace) -> int:
    from nsmc.experiment.cases import run_cases
    from nsmc.experiment.experiment import run_experiment
    from nsmc.results import table

    print(
        f"experiment {experiment.name}: robot {experiment.robot.name} (n = {experiment.robot.n}), "
        f"{experiment.duration:g} s at T = {experiment.dt * 1e3:g} ms, {len(experiment.controllers)} controller(s)"
        + (f" x {len(cases)} cases" if cases else "")
    )
    for warning in experiment.warnings:
        print(f"  warning: {warning}")
    _prepare_native()
    wall = time.perf_counter()
    progress = Progress(sys.stderr.isatty() and not args.quiet, lines=not args.quiet)
    try:
        if args.view:
            from nsmc.experiment.live_view import run_with_view

            runs = run_with_view(experiment, progress, args.rate, out=lambda line: print(line, flush=True))
        else:
            runs = run_cases(cases, progress) if cases else run_experiment(experiment, progress)
    except RunsInterrupted as stop:
        return _save_interrupted(stop, folder, experiment, args)
    wall = time.perf_counter() - wall
    interrupted = _write_results(folder, runs, experiment, args)
    print(table.plain(runs))
    t_start = experiment.metric_options.t_start
    if any(run.metrics and run.metrics["window"][0] < t_start - 1e-9 for run in runs):
        print(
            f"  note: the metrics are over the whole run: it ends before the window's start, [metrics] t_start ="
            f" {t_start:g} s (set t_start below the run's length to measure the end of the run only)"
        )
    for run in runs:
        if run.error:
            print(f"  {run.label}: {run.error}")
        if run.result is not None and run.result.meta.get("gains_from_model"):
            gains = ", ".join(f"{k} = {v}" for k, v in run.result.meta["gains_from_model"].items())
            print(f"  {run.label}: gains from the model: {gains}")
    if interrupted:
        print(
            f"nsmc: interrupted while writing; every finished run is saved in {folder} (figures may be missing)", file=sys.stderr
        )
        return 130
    total = time.perf_counter() - getattr(args, "started", time.perf_counter() - wall)
    print(
        f"\nwall time {total:.2f} s ({wall:.2f} s for the reference, simulation and metrics; the rest building the"
        f" experiment and writing the folder, figures and replay.html); results in {folder}"
    )
    return 0


def _default_experiment(args: argparse.Namespace) -> tuple[Path, dict, str]:
    """``--robot``: the default experiment's document (and ``--write-experiment`` its TOML)."""
    from nsmc.experiment.default_experiment import build_doc, to_toml
    from nsmc.results.output import write_file

    every = args.command == "compare"  # compare: every built-in law, gains from the model
    print(f"building the default experiment for {args.robot} (posture, circle, gains from the model)", flush=True)
    notes: list[str] = []
    doc = build_doc(args.robot, notes=notes, scenario=args.scenario, every_law=every, **_loading_options(args))
    path = Path(args.write_experiment) if args.write_experiment else Path(f"{doc['name']}.toml")
    text = to_toml(doc)  # what the results folder keeps: a robot file by its absolute path (build_doc)
    if args.write_experiment:
        written = text
        if Path(args.robot).is_file() and not Path(args.robot).is_absolute():
            # an experiment file's relative robot path is read relative to that file's folder
            relative = os.path.relpath(Path(args.robot).resolve(), path.resolve().parent)
            written = to_toml({**doc, "robot": {**doc["robot"], "name": relative}})
        try:
            path.parent.mkdir(parents=True, exist_ok=True)  # as --out makes its folder
            write_file(path, lambda tmp: tmp.write_text(written))
        except OSError as exc:
            raise BadParameter(f"--write-experiment {path}: cannot write it ({exc.strerror or exc})") from None
        print(f"experiment written to {path}")
    # the run's folder is the robot's experiment's, whatever the written file is called
    doc = {**doc, "output": {**doc.get("output", {}), "folder": str(Path("results") / doc["name"])}}
    for entry in doc["controllers"]:
        gains = ", ".join(f"{k} = {v}" for k, v in entry.items() if k not in ("name", "label"))
        print(f"  {entry['label']} gains: {gains}")
    for note in notes:
        print(f"  warning: {note}")
    return path, doc, text


def _write_results(folder: Path, runs: list, experiment, args: argparse.Namespace, note: str | None = None) -> bool:
    """The results folder (nsmc.experiment.results_folder) with the command's options; whether a Ctrl-C came
    while it was written (the runs are kept, figures still to come are skipped)."""
    from nsmc.experiment.results_folder import write_results_folder

    overwrite = args.overwrite or note is not None
    _, interrupted = write_results_folder(
        folder, runs, experiment, plots=not args.no_plots, html=not args.no_html, overwrite=overwrite, note=note
    )
    return interrupted


def _prepare_native() -> None:
    """Before simulating: compile the native plant step if this machine has none yet (said on
    stderr: it takes about a minute, once); the library itself never compiles."""
    from nsmc.sim import native_build

    if native_build.enabled() and native_build.built() is None:
        print("nsmc: first run here: building the native plant step (`nsmc build` does it ahead)", file=sys.stderr)
    native_build.prepare()


def cmd_build(args: argparse.Namespace) -> int:
    """``nsmc build [--force]``: compile the native plant step now; one status line."""
    from nsmc.sim import native_build

    if not native_build.enabled():
        print("native plant step: off (NSMC_NATIVE=0); the Python step is used")
        return 0
    had = native_build.built()
    try:
        path = native_build.build(force=args.force)
        native_build.plant_module()  # loads: a damaged file says so here, not in the next run
    except native_build.NativeUnavailable as reason:
        print(f"native plant step: unavailable ({reason}); the Python step is used (same results, slower)")
        return 1
    state = "rebuilt" if args.force and had else ("already built" if had else "built")
    print(f"native plant step: {state}, {path}")
    return 0


def _save_interrupted(stop: RunsInterrupted, folder: Path, experiment, args: argparse.Namespace) -> int:
    """Ctrl-C: the finished runs go to <folder>.interrupted (never over a complete folder)."""
    from nsmc.results import table

    if not stop.runs:
        print("nsmc: interrupted before any run finished; no results folder was written", file=sys.stderr)
        return 130
    partial = folder.with_name(f"{folder.name}.interrupted")
    note = "Interrupted (Ctrl-C): these runs are complete, these were not run:\n" + "".join(f"  {p}\n" for p in stop.pending)
    _write_results(partial, stop.runs, experiment, args, note)
    print(table.plain(stop.runs))
    print(
        f"nsmc: interrupted; {len(stop.runs)} finished run(s) saved in {partial}, not run: {', '.join(stop.pending)}",
        file=sys.stderr,
    )
    return 130


#: the laws ``nsmc drive`` runs when neither --controller nor a file says: (name, label)
DRIVE_LAWS = (("neuro_sliding_mode", "NSMC"), ("computed_torque", "CT"))
#: exit status of a run the safety layer stopped (or whose robot went away)
EXIT_STOPPED = 3
#: |motion_clock_ratio − 1| above which a driven run says its robot's clock and motion disagree
MOTION_CLOCK_TOLERANCE = 0.05


def cmd_drive(args: argparse.Namespace) -> int:
    """``nsmc drive``: the experiment's laws on a robot through a driver, behind the safety layer."""
    from nsmc.drivers.driver import checked_command_delay
    from nsmc.drivers.safety import SafetySettings
    from nsmc.experiment.drive_experiment import connect_driver, plan, prepare_model
    from nsmc.experiment.experiment import find_experiment, parse_experiment, read_toml
    from nsmc.results.claim import check_inside, claim
    from nsmc.results.output import ensure_free

    if args.experiment:
        path = find_experiment(args.experiment)
        doc, text = read_toml(path)
        if args.urdf:  # the laws' model is the URDF the user names
            doc = {**doc, "robot": {**doc.get("robot", {}), "name": str(Path(args.urdf).resolve())}}
    elif args.urdf:
        path, doc, text = _default_drive_experiment(args.urdf, _loading_options(args))
    else:
        raise NsmcError("nsmc drive: give --urdf FILE (the robot's URDF: the model the laws use) or an experiment file")
    _robot_options(doc, args)  # --package-dir, --xacro-arg, ... as [robot] keys
    if args.controller:
        by_label = {entry.get("label", entry.get("name")): entry for entry in doc.get("controllers", [])}
        doc = {
            **doc,
            "controllers": [by_label.get(name, {"name": name, "label": name, "gains": "auto"}) for name in args.controller],
        }
    experiment = parse_experiment(doc, path, text)
    hardware = dict(doc.get("hardware", {}))
    where = f"{path}: [hardware]"
    settings = SafetySettings.from_table(hardware, where)
    host = args.host or hardware.get("host")
    if not host:
        raise NsmcError(f"{path}: nsmc drive needs the robot's address: --host HOST (or host in [hardware])")
    driver_name = args.driver or hardware.get("driver", "franka")
    realtime = args.realtime or hardware.get("realtime", "enforce")
    mass = float(hardware.get("load_mass", 0.0))
    load = (mass, hardware.get("load_centre", [0.0] * 3), hardware.get("load_inertia", [0.0] * 9)) if mass > 0 else None
    folder = Path(args.out) if args.out else experiment.output
    if not args.out:
        check_inside(folder, args.allow_outside, str(path))
    if not args.dry_run:
        ensure_free(folder, args.overwrite)
    print(
        f"experiment {experiment.name}: robot {experiment.robot.name} (n = {experiment.robot.n}) on driver {driver_name} at {host},"
        f" {experiment.duration:g} s, {len(experiment.controllers)} controller(s)"
    )
    armature = args.armature if args.armature is not None else hardware.get("armature", 0.0)
    if args.command_delay is not None:
        delay = checked_command_delay(args.command_delay, "--command-delay")
    else:
        delay = checked_command_delay(hardware.get("command_delay"), f"{where} key 'command_delay'")
    driver = connect_driver(driver_name, host, realtime, load)
    if delay is not None:
        driver.command_delay = delay  # this robot's, told to the gain rule
    prepare_model(experiment, driver, armature, "--armature" if args.armature is not None else where)
    reference, summary = plan(experiment, driver, settings)
    for key, value in summary.items():
        print(f"  {key}: {value}")
    if args.dry_run:
        print("dry run: connected and read the state; nothing moved")
        return 0
    if not _loopback(host) and not args.yes:
        answer = (
            input(f"move the robot at {host} (it will move to the start above, then run)? [y/N] ") if sys.stdin.isatty() else ""
        )
        if answer.strip().lower() not in ("y", "yes"):
            raise NsmcError(f"{host} is not a loopback address: nothing moved (answer y, or pass --yes)")
    with claim(folder):
        return _drive_claimed(experiment, driver, settings, reference, folder, args)


def _default_drive_experiment(urdf: str, robot_keys: dict) -> tuple[Path, dict, str]:
    """The default experiment of ``nsmc run --robot URDF``, its laws' gains left to the model
    (resolved at the start the arm is moved to, on the model the driver's robot needs)."""
    from nsmc.experiment.default_experiment import build_doc, to_toml

    print(f"building the default experiment for {urdf} (posture, circle)", flush=True)
    doc = build_doc(urdf, **robot_keys)
    doc["controllers"] = [{"name": name, "label": label, "gains": "auto"} for name, label in DRIVE_LAWS]
    doc["description"] = f"{doc['name']}: the default experiment driven (nsmc drive), gains from the model"
    return Path(f"{doc['name']}.toml"), doc, to_toml(doc)


def _loopback(host: str) -> bool:
    import ipaddress
    import socket

    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def _drive_claimed(experiment, driver, settings, reference, folder: Path, args: argparse.Namespace) -> int:
    from nsmc.errors import DriveStopped
    from nsmc.experiment.drive_experiment import drive_experiment
    from nsmc.results import table

    def started(label: str, phase: str) -> None:
        print(f"  {label}: {phase}", flush=True)

    try:
        runs = drive_experiment(
            experiment, driver, settings=settings, compare_sim=args.compare_sim, reference=reference, started=started
        )
    except RunsInterrupted as stop:
        return _save_interrupted(stop, folder, experiment, args)
    except DriveStopped as stop:  # at the robot's first state: nothing to keep
        print(f"nsmc: stopped before the first sample: {stop.reason}; nothing was written", file=sys.stderr)
        return EXIT_STOPPED
    interrupted = _write_results(folder, runs, experiment, args)
    print(table.plain(runs))
    for run in runs:
        facts = run.result.meta.get("driver")
        if facts:
            compute = facts["tick_compute_us"]
            print(
                f"  {run.label}: {facts['late_ticks']} late ticks; per-tick compute (law + safety) p50 {compute['p50']:.1f},"
                f" p99 {compute['p99']:.1f}, max {compute['max']:.1f} µs; clipped {sum(facts['clipped_ticks'])},"
                f" rate-limited {sum(facts['rate_limited_ticks'])} joint-ticks"
            )
            ratio = facts.get("motion_clock_ratio", float("nan"))
            if abs(ratio - 1.0) > MOTION_CLOCK_TOLERANCE:  # NaN (too short a run) says nothing
                print(
                    f"  {run.label}: the arm moved {ratio:.2f}x what its velocities say over its clock's ticks: the robot's"
                    " clock is not its motion's (a simulated server behind real time?); the gains assume one period per tick"
                )
        if run.error:
            print(f"  {run.label}: {run.error}")
    if interrupted:
        return 130
    stopped = [run for run in runs if run.metrics.get("stopped")]
    print(f"results in {folder}")
    if stopped:
        print(f"nsmc: {stopped[0].label} stopped: {stopped[0].metrics['stopped']}; every sample is in {folder}", file=sys.stderr)
        return EXIT_STOPPED
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from nsmc.viewer.live import view_folder

    view_folder(Path(args.results), args.rate, args.loops, args.port, out=lambda line: print(line, flush=True))
    return 0


def _run_ablation(path: Path, doc: dict, text: str, args: argparse.Namespace) -> int:
    from nsmc.results.claim import claim
    from nsmc.results.output import ensure_free, write_folder
    from nsmc.studies.ablation import parse_ablation, run_ablation, write_tables

    spec = parse_ablation(doc["ablation"], path)
    folder = Path(args.out) if args.out else Path("results") / path.stem
    ensure_free(folder, args.overwrite)
    _prepare_native()
    wall = time.perf_counter()
    holder: dict[str, Any] = {}

    def fill(tmp: Path) -> None:
        (tmp / "ablation.toml").write_text(text)
        holder["text"] = write_tables(rows, tmp)

    with claim(folder):
        rows = run_ablation(spec, Progress(sys.stderr.isatty() and not args.quiet))
        write_folder(folder, fill, overwrite=args.overwrite)
    print(holder["text"])
    print(f"wall time {time.perf_counter() - wall:.1f} s for {len(rows)} runs; results in {folder}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    import importlib.util

    missing = [name for name in ("dask", "distributed", "pandas", "pyarrow") if importlib.util.find_spec(name) is None]
    if missing:
        raise NsmcError(f"nsmc sweep needs the sweep extra ({', '.join(missing)} not installed): pip install 'nsmc[sweep]'")
    from nsmc.studies.sweep.run import sweep_command

    _prepare_native()  # the workers load the build; none of them compiles
    return sweep_command(args)


def cmd_tune(args: argparse.Namespace) -> int:
    """``nsmc tune FILE``: every law's gains searched with the same budget (nsmc.studies.tune)."""
    import importlib.util

    if importlib.util.find_spec("optuna") is None:
        raise NsmcError("nsmc tune needs the tune extra (optuna is not installed): pip install 'nsmc[tune]'")
    from nsmc.experiment.experiment import find_experiment, read_toml
    from nsmc.results.claim import check_inside, claim
    from nsmc.sim.scenario import with_scenario_preset
    from nsmc.studies import tune as tuning
    from nsmc.studies.sweep.run import check_dask_arguments
    from nsmc.studies.tune_report import write_outputs

    path = find_experiment(args.experiment)
    doc, _ = read_toml(path)
    if args.scenario:
        doc = with_scenario_preset(doc, args.scenario)
    _robot_options(doc, args)
    tune = tuning.parse_tune(doc, path, args.trials, args.seed, Path(args.out) if args.out else None)
    folder = tune.output
    dashboard = check_dask_arguments(args)
    if not args.out:
        check_inside(folder, args.allow_outside, str(tune.path))
    with claim(folder):
        resumed = tuning.prepare_folder(tune, folder, args.overwrite)
        print(
            f"tune {tune.path.name}: robot {tune.base.robot.name}, {len(tune.laws)} law(s) x {tune.trials} trials"
            f" (more where a range widens) x {len(tune.draws)} draw(s) ({len(tune.held_out)} held out), seed {tune.seed}, objective {tune.objective}"
            f" ({tuning.AGGREGATES[tune.aggregate]})" + (f"; resuming the study in {folder}" if resumed else "")
        )
        for warning in tune.base.warnings:
            print(f"  warning: {warning}")
        _prepare_native()
        wall = time.perf_counter()
        tty = sys.stderr.isatty() and not args.quiet

        def progress(label: str, k: int, total: int) -> None:
            if tty:
                sys.stderr.write(f"\r  {label:<24} trial {k}/{total}" + ("\n" if k >= total else ""))
                sys.stderr.flush()
            elif k >= total and not args.quiet:
                print(f"  {label}: {total} trials ({time.perf_counter() - wall:.1f} s)", file=sys.stderr, flush=True)

        try:
            if args.scheduler or args.workers is not None:
                from nsmc.studies.sweep.run import dask_client

                with dask_client(args.scheduler, args.workers, dashboard) as client:
                    workers = len(client.scheduler_info().get("workers", {}))
                    print(f"dask: {args.scheduler or 'local cluster on 127.0.0.1'}, {workers} worker(s); the laws side by side")
                    sys.stdout.flush()
                    evaluate = tuning.dask_evaluator(client, tune, args.engine)
                    results = tuning.run_tune(tune, folder, progress, evaluate, side_by_side=True)
            else:
                results = tuning.run_tune(tune, folder, progress, tuning.engine_evaluator(args.engine))
        except KeyboardInterrupt:
            print(
                f"\nnsmc: interrupted; the finished trials are kept in {folder / tuning.STUDY_FILE}: the same command resumes",
                file=sys.stderr,
            )
            return 130
        write_outputs(tune, results, folder, plots=not args.no_plots, resumed=resumed)
    print((folder / "tune.md").read_text(encoding="utf-8"))
    print(f"wall time {time.perf_counter() - wall:.1f} s; results in {folder} (best gains: {folder / tuning.TUNED_FILE})")
    return 0


def _joints_over(values, bound: float) -> list[int]:
    """The joints (from 1) whose value exceeds ``bound``, not counting the 6-digit rounding of a
    file written at the bound (auto gains write it so)."""
    import numpy as np

    return [int(j) + 1 for j in (np.asarray(values) > bound * (1 + 1e-5)).nonzero()[0]]


def cmd_gains(args: argparse.Namespace) -> int:
    """Matched gains (nsmc.control.gain_rule) for an experiment's robot at its q_d(0), as TOML:
    complete [[controllers]] blocks, the NSMC's K_i and Γ_j included (nsmc.control.auto_gains)."""

    import numpy as np

    from nsmc.control import auto_gains
    from nsmc.control.gain_rule import STABLE_RHO_T, coupling, joint_inertia, matched_gains, velocity_loop_rate
    from nsmc.control.measurement_noise import NOISE_SHARE_MAX
    from nsmc.control.registry import controller_class
    from nsmc.experiment.experiment import find_experiment, parse_experiment, read_toml
    from nsmc.sim.nominal import nominal_robot
    from nsmc.sim.scenario import per_dof

    path = find_experiment(args.experiment)
    doc, text = read_toml(path)
    _robot_options(doc, args)
    experiment = parse_experiment(doc, path, text)
    robot = experiment.robot
    ref = experiment.reference()
    q0, v0 = experiment.initial_state(ref)

    def poles(option: str, text: str):
        values = [float(x) for x in text.split(",")]
        return per_dof(values if len(values) > 1 else values[0], robot.n, option, 0.0)

    if (args.alpha is None) != (args.omega is None):
        raise NsmcError("give both --alpha and --omega, or neither (the poles from the model)")
    lag = experiment.scenario.loop_lag(experiment.dt)  # the sensing and actuation chain's, told to the rule
    rule_rho_t = auto_gains.loop_rate(experiment.dt, lag)
    if lag:
        print(
            f"# the scenario's sensing and actuation add {lag * 1e3:.3g} ms of lag: the rule aims at rho T = {rule_rho_t:.3g}"
            f" (rho (T/2 + lag) <= pi/4; {auto_gains.RHO_T} without lag)"
        )
    if args.alpha is None:
        alpha, omega = (per_dof(x, robot.n, "pole", 0.0) for x in auto_gains.poles(robot, ref.q[0], experiment.dt, rule_rho_t))
        where = f"from the model (rho T = {rule_rho_t:.3g}, omega / alpha = {auto_gains.POLE_RATIO:g})"
    else:
        try:
            alpha, omega = poles("--alpha", args.alpha), poles("--omega", args.omega)
        except ValueError:
            raise NsmcError(f"--alpha and --omega take a number or {robot.n} comma-separated numbers [1/s]") from None
        where = "as given"
    names = [x.strip() for x in args.controllers.split(",")] if args.controllers else None
    print(f"# matched gains for {robot.name} at q_d(0) of {args.experiment}: poles -alpha and -omega per joint, {where}")
    print(f"# alpha = {[round(x, 6) for x in alpha.tolist()]} 1/s, omega = {[round(x, 6) for x in omega.tolist()]} 1/s")
    rho_t = velocity_loop_rate(robot, ref.q[0], omega) * experiment.dt
    print(
        f"# coupled velocity loop: rho T = lambda_max(H^-1 K_d) T = {rho_t:.3g} (runs measured were stable up to {STABLE_RHO_T})"
    )
    if rho_t > STABLE_RHO_T:
        print(
            f"# warning: rho T = {rho_t:.3g} > {STABLE_RHO_T}: the joints' coupling makes this velocity loop faster than any omega; lower omega"
        )
    for spec in experiment.controllers:  # the file's own NSMC learning rates against the sampled loop's bound
        if spec.name != "neuro_sliding_mode" or spec.auto:
            continue
        law = controller_class(spec.name)(**spec.params)
        known = nominal_robot(robot, spec.nominal, experiment.scenario.friction)
        ratio = auto_gains.learning_rate_ratio(law, known, ref.q, ref.v, ref.a, q0, v0, experiment.dt)
        print(
            f"# '{spec.label}': Gamma_j X^2 T / K_d,j = {[float(f'{x:.3g}') for x in ratio]} (the sampled loop is stable below 1)"
        )
        joints = _joints_over(ratio, 1.0)
        if joints:
            print(
                f"# warning: '{spec.label}': Gamma_j X^2 T > K_d,j on joint(s) {joints} at the run's largest |X| (its first"
                " sample): the sampled loop is unstable while |X| stays that large (brief excursions survived in the runs"
                " measured; Gamma sized on the reference alone diverged)"
            )
        gains = law.resolve_gains(law.params, robot.n)
        kappa = coupling(joint_inertia(known, ref.q[0]))
        loop = auto_gains.sign_loop_gain(gains["ki"], gains["lam"], experiment.dt, kappa)
        cutoffs = np.broadcast_to(np.asarray(spec.params.get("velocity_filter", 0.0), dtype=float), (robot.n,))
        own_rho_t = auto_gains.loop_rate(experiment.dt, auto_gains.joint_lag(lag, cutoffs))  # its own filter's lag counted
        sign_bound = float(np.min(auto_gains.sign_loop_bound(own_rho_t)))
        print(
            f"# '{spec.label}': K_i,j lambda_j T kappa = {[float(f'{x:.3g}') for x in loop]}"
            f" (kappa = {kappa:.3g}; the sign integral's tanh path: the rule keeps it <= {sign_bound:.3g})"
        )
        joints = _joints_over(loop, sign_bound)
        if joints:
            print(
                f"# warning: '{spec.label}': K_i lambda T kappa > {sign_bound:.3g} on joint(s) {joints}: the"
                " Adaline's tanh(lambda S_q) path closes a velocity loop too fast for the period (runs chattered at 0.25,"
                " diverged or saturated from 0.30); lower ki or lam"
            )
    for name in matched_gains(robot, ref.q[0], alpha, omega, names):
        # what gains = "auto" runs: K_d ≥ D/2, the NSMC's K_i, Γ_j and anti-windup, and (poles from the model)
        # the effort-limit scale of a law that feeds back the start error
        pole_pair = None if args.alpha is None else (alpha, omega)
        params = auto_gains.resolve(
            name, robot, ref.q, ref.v, ref.a, q0, v0, experiment.dt, pole_pair=pole_pair, lag=lag,
            delay=experiment.scenario.sensing.delay, chain=experiment.scenario.sensing.measurement_chain(robot, experiment.dt),
        )  # fmt: skip
        print(f'\n[[controllers]]\nname = "{name}"')
        if "velocity_filter" in params:
            cutoff = float(np.min(params["velocity_filter"]))
            print(
                f"# the encoders' noise: the law filters its velocity at {cutoff:.3g} Hz (predicted noise share above 25 Hz"
                f" <= {NOISE_SHARE_MAX:g} on the joints that decide the status), its lag {1e3 / (2 * np.pi * cutoff):.3g} ms counted"
            )
        if pole_pair is None:
            scale = auto_gains.law_effort_scale(
                name, robot, ref.q, ref.v, ref.a, q0, v0, *auto_gains.poles(robot, ref.q[0], experiment.dt, rule_rho_t)
            )
            if scale < 1:
                print(f"# poles x {scale:.3g}: its start torque within the effort limits")
        if "friction_gamma" in params:
            t_l = auto_gains.friction_time(robot.n, experiment.dt, rule_rho_t)
            beta = auto_gains.friction_loop_gain(params["friction_gamma"], params["kd"], experiment.dt)
            print(
                f"# friction weights on the joints whose URDF declares friction: Gamma_f = K_d / t_L, t_L = 2nT/(rho T)"
                f" = {t_l:.3g} s; n T Gamma_f / K_d = {float(beta.max()):.3g} (sampled: stable below 1)"
            )
        if params.get("anti_windup"):
            print("# anti_windup: sigma_j and neuron j hold while tau_j is at its effort limit ((28) learns from applied torque)")
        if "a_cont_rate" in params:
            held = [robot.dof_names[j] for j in np.flatnonzero(np.asarray(params["a_cont_rate"]) == 0)]
            print(
                f"# joints their damping holds (D T / H_jj >= {auto_gains.DAMPING_DOMINATED:g}): {', '.join(held)}; the weights on"
                " their q_cont inputs (velocity feedback past the sampled bound K < D) do not learn (a_cont_rate 0)"
            )
        if "v_r_gamma" in params:
            print(
                f"# damping weights: inputs q+v_r+a_cont (v_r carries qd_dot, the damping load D qd_dot is linear in it),"
                f" Gamma_v = {auto_gains.DAMPING_RATE_SHARE:g} (K_d + D) / (T V^2), V^2 the largest |v_r|^2 of the reference"
                " and the ideal start transient"
            )
        for key, value in params.items():
            if isinstance(value, bool):
                print(f"{key} = {str(value).lower()}")
            elif isinstance(value, str):
                print(f'{key} = "{value}"')
            else:
                print(f"{key} = [{', '.join(f'{x:.6g}' for x in value)}]")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from nsmc.studies import bench

    def items(text: str | None) -> tuple[str, ...] | None:
        return tuple(x.strip() for x in text.split(",") if x.strip()) if text else None

    base = bench.QUICK if args.quick else bench.BenchOptions()
    chosen = {
        "robots": items(args.robots),
        "controllers": items(args.controllers),
        "integrators": items(args.integrators),
        "engines": items(args.engines),
        "reps": args.reps,
        "duration": args.duration,
    }
    options = bench.BenchOptions(
        **{**dataclasses.asdict(base), **{k: v for k, v in chosen.items() if v is not None}, "peers": not args.no_peers}
    )
    _prepare_native()
    wall = time.perf_counter()
    rows = bench.run_bench(options)
    paths = bench.write(rows, Path(args.out))
    print()
    print(bench.render_markdown(bench.table(rows)))
    if args.batch:  # whole runs on the batch entry point, after the per-step table
        from nsmc.studies import bench_batch

        batch_rows = bench_batch.run_batch_bench(options)
        paths += bench_batch.write(batch_rows, Path(args.out))
        print()
        print(bench.render_markdown(bench_batch.table(batch_rows)))
    print(f"wall time {time.perf_counter() - wall:.1f} s; written: {', '.join(str(p) for p in paths)}")
    return 0


def _robot_file_arguments(p: argparse.ArgumentParser, *, chosen_robot: bool = True) -> None:
    """How a robot file is loaded, the same flags on every command that loads one: what a URDF may
    read and how big it may be (nsmc.robots.mesh_policy, limits.MAX_BODIES), the inertia repair,
    and (``chosen_robot``: where the command names its robot) the joints, chain and end effector.
    Each flag is the ``[robot]`` key of the same name (``_loading_options``)."""
    from nsmc.robots.limits import MAX_BODIES

    p.add_argument(
        "--package-dir", action="append", default=[], help="a folder package:// paths resolve against and meshes may be read from"
    )
    p.add_argument("--max-bodies", type=int, help=f"refuse URDFs with more links (default {MAX_BODIES}, or [robot] max_bodies)")
    p.add_argument(
        "--xacro-arg", action="append", default=[], metavar="NAME:=VALUE", help="a xacro file's argument ([robot] xacro_args)"
    )
    p.add_argument(
        "--xacro-env",
        action="append",
        default=[],
        metavar="NAME",
        help="let a xacro file's $(env NAME) read it ([robot] xacro_env)",
    )
    p.add_argument(
        "--inertia-from-geometry",
        action="store_true",
        help="give links without <inertial> the mass properties of their geometry ([robot] inertia_from_geometry)",
    )
    p.add_argument("--density", type=float, metavar="RHO", help="with --inertia-from-geometry: density [kg/m³] (default 1000)")
    p.add_argument("--total-mass", type=float, metavar="M", help="with --inertia-from-geometry: M [kg] shared by volume")

    p.add_argument(
        "--balance-inertia",
        action="store_true",
        help="repair inertias: negative principal moments raised to a floor, moments that break the triangle inequality"
        " set to their mean ([robot] balance_inertia)",
    )
    if not chosen_robot:
        return
    p.add_argument("--lock", help="comma-separated joints to lock at neutral (default: the catalogue's; [robot] lock)")
    p.add_argument(
        "--ee-frame",
        help="end-effector frame (default: the catalogue's, to_link of --chain, or chosen by name; [robot] ee_frame)",
    )
    p.add_argument(
        "--chain",
        metavar="FROM..TO",
        help="keep the joints between two links (an arm of a humanoid), lock the rest ([robot] chain)",
    )


def _loading_options(args: argparse.Namespace) -> dict[str, Any]:
    """The one place the command line's loading flags become ``[robot]`` keys (the keys of an
    experiment file; ``nsmc.robots.formats.load_keywords`` makes them ``load_robot``'s arguments).
    Package folders absolute, ``NAME=`` kept (a file's own are taken from its folder, these from the
    working directory). Only the flags given."""
    from nsmc.robots.packages import relative_entry
    from nsmc.robots.xacro_expand import parse_xacro_args

    keys: dict[str, Any] = {}
    if getattr(args, "lock", None):
        keys["lock"] = [j.strip() for j in args.lock.split(",") if j.strip()]
    for key in ("ee_frame", "chain", "max_bodies", "density", "total_mass"):
        if getattr(args, key, None) is not None:
            keys[key] = getattr(args, key)
    for key in ("balance_inertia", "inertia_from_geometry"):
        if getattr(args, key, False):
            keys[key] = True
    if getattr(args, "package_dir", None):
        keys["package_dirs"] = [relative_entry(d, Path.cwd()) for d in args.package_dir]
    if getattr(args, "xacro_arg", None):
        keys["xacro_args"] = parse_xacro_args(args.xacro_arg)
    if getattr(args, "xacro_env", None):
        keys["xacro_env"] = list(args.xacro_env)
    return keys


def _robot_options(doc: dict, args: argparse.Namespace) -> None:
    """The command line's loading flags over an experiment file's ``[robot]`` (package folders added
    to the file's own)."""
    robot = doc.get("robot")
    if not isinstance(robot, dict):
        return  # the file's checks say what is wrong
    options = _loading_options(args)
    existing = robot.get("package_dirs", [])
    if "package_dirs" in options and isinstance(existing, list):
        options["package_dirs"] = [*existing, *(d for d in options["package_dirs"] if d not in existing)]
    robot.update(options)


def build_parser() -> argparse.ArgumentParser:
    from nsmc import __version__

    parser = argparse.ArgumentParser(prog="nsmc", description="Neuro-sliding-mode tracking control on exact Pinocchio dynamics.")
    parser.add_argument("--version", action="version", version=f"nsmc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("robots", help="list the robots that can be loaded by name")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("check", help="validate a robot file or name and print its summary")
    p.add_argument("robot", help="URDF path, a name in urdf/ or an example-robot-data name")
    _robot_file_arguments(p)
    p.set_defaults(func=cmd_check)

    for name, text, default_file, robot_help in (
        (
            "run",
            "run an experiment file (default: the paper's Theorem 1 run)",
            DEFAULT_EXPERIMENT,
            "no file: the default experiment for this robot (a name or a URDF path), the NSMC and CT, gains from the model",
        ),
        (
            "compare",
            "run every controller of an experiment on the same plant: one table, overlay figures"
            " (default: the paper's run against computed torque)",
            DEFAULT_COMPARISON,
            "no file: every built-in law on this robot's default experiment (a name or a URDF path), gains from the model",
        ),
    ):
        p = sub.add_parser(name, help=text)
        p.add_argument(
            "experiment", nargs="?", help=f"experiment TOML path, or a shipped experiment's name (default: {default_file})"
        )
        p.add_argument("--out", help="results folder (default: the file's [output] folder or results/<name>)")
        p.add_argument("--overwrite", action="store_true", help="replace an existing results folder")
        p.add_argument(
            "--allow-outside", action="store_true", help="let the file's [output] folder lie outside the working directory"
        )
        _robot_file_arguments(p)
        p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.add_argument("--no-html", action="store_true", help="skip replay.html (the run as a self-contained 3D animation)")
        p.add_argument("--view", action="store_true", help="show the run in a live browser viewer as it is simulated")
        p.add_argument("--rate", type=float, default=1.0, help="with --view: at most this many times real time (default 1)")
        p.add_argument("--robot", help=robot_help)
        p.add_argument("--write-experiment", metavar="FILE", help="with --robot: save the experiment it builds (TOML)")
        p.add_argument(
            "--scenario",
            metavar="PRESET",
            help="a named scenario (realistic: encoders, filtered velocity, delay, torque noise, current loop, 1.3x friction with a Stribeck term);"
            " the file's own [scenario] keys win; with --robot the gains from the model are told its lag",
        )
        p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "drive", help="run an experiment's laws on a real robot through a driver (Franka), behind the safety layer"
    )
    p.add_argument("experiment", nargs="?", help="experiment TOML (default: the default experiment of --urdf's robot)")
    p.add_argument("--driver", choices=("franka",), help="robot family (default: [hardware] driver, else franka)")
    p.add_argument("--host", help="the robot's address (default: [hardware] host)")
    p.add_argument(
        "--urdf", help="the robot's file (URDF, xacro or MJCF): the model the laws and the gain rule use (replaces [robot] name)"
    )
    _robot_file_arguments(p)
    p.add_argument(
        "--controller", action="append", help="a law (registry name or the file's label), repeatable, each from the same start"
        " (default: the file's, else NSMC then computed torque)",
    )  # fmt: skip
    p.add_argument(
        "--realtime", choices=("enforce", "ignore"), help="real-time scheduling: enforce (default) or ignore (a simulated robot)"
    )
    p.add_argument(
        "--armature", type=float, help="the motors' reflected inertia [kg m²] on every joint, added to the laws' model"
        " (a URDF has none; default: [hardware] armature, else 0)",
    )  # fmt: skip
    p.add_argument(
        "--command-delay", type=int, help="ticks between a state and the first physics step its answer acts on, the worst"
        " case, told to the gain rule (default: [hardware] command_delay, else the driver's: franka 3)",
    )  # fmt: skip
    p.add_argument("--dry-run", action="store_true", help="connect, read the state, print the plan; nothing moves")
    p.add_argument("--yes", action="store_true", help="move a robot that is not on a loopback address without asking")
    p.add_argument("--compare-sim", action="store_true", help="beside each driven run, a simulated run from the same start")
    p.add_argument("--out", help="results folder (default: the file's [output] folder or results/<name>)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing results folder")
    p.add_argument(
        "--allow-outside", action="store_true", help="let the file's [output] folder lie outside the working directory"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-html", action="store_true", help="skip replay.html")
    p.set_defaults(func=cmd_drive)

    p = sub.add_parser("build", help="compile the native C++ plant step now (run and compare do it on first use)")
    p.add_argument("--force", action="store_true", help="compile again even if a build exists")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("view", help="replay a results folder in a live browser 3D viewer (127.0.0.1), until Ctrl-C")
    p.add_argument("results", help="a results folder: one run, or a run/compare folder with one sub-folder per run")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed, times real time (default 1)")
    p.add_argument("--loops", type=int, default=0, help="stop after this many loops (default 0: until Ctrl-C)")
    p.add_argument("--port", type=int, default=7000, help="web port to try first (the next free one is taken)")
    p.set_defaults(func=cmd_view)

    from nsmc.studies.sweep.run import add_arguments as sweep_arguments
    from nsmc.studies.sweep.run import dask_arguments as sweep_dask_arguments

    p = sub.add_parser("sweep", help="many runs on Dask: grids and random draws over any experiment key, one table")
    sweep_arguments(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("tune", help="search every law's gains with the same trial budget (Optuna), on the file's [tune] draws")
    p.add_argument("experiment", help="experiment TOML with a [tune] table, or a shipped experiment's name")
    p.add_argument("--trials", type=int, help="trials per law (default: [tune] trials, else 30)")
    p.add_argument("--seed", type=int, help="the sampler's seed (default: [tune] seed, else 0)")
    p.add_argument(
        "--out", help="folder of the study and results (default: the file's [output] folder or results/<name>, + .tune)"
    )
    p.add_argument("--overwrite", action="store_true", help="start over: replace the folder's study and results")
    p.add_argument(
        "--allow-outside", action="store_true", help="let the file's [output] folder lie outside the working directory"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the convergence figure")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    sweep_dask_arguments(
        p,
        scheduler="run the trials' batches on an existing Dask scheduler, tcp://HOST:PORT (the laws side by side)",
        workers="run them on a local Dask cluster of this many worker processes",
    )
    p.add_argument("--engine", help="the closed loop of every run: auto, python or compiled (default: the file's [simulation])")
    p.add_argument("--scenario", metavar="PRESET", help="a named scenario under the file's own [scenario] keys (realistic)")
    _robot_file_arguments(p, chosen_robot=False)
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("gains", help="matched gains of every controller for an experiment's robot (same nominal poles), as TOML")
    p.add_argument("experiment", help="experiment TOML: its robot, and its reference's start q_d(0) where H(q) is taken")
    p.add_argument("--alpha", help="position-error pole alpha [1/s]: one number or one per joint (default: from the model)")
    p.add_argument("--omega", help="velocity-loop pole omega [1/s]: one number or one per joint (default: from the model)")
    p.add_argument("--controllers", help="comma-separated controller names (default: every registered one)")
    _robot_file_arguments(p, chosen_robot=False)
    p.set_defaults(func=cmd_gains)

    p = sub.add_parser(
        "bench", help="time the closed loop: robot x controller x integrator x plant x engine, a table and a figure"
    )
    p.add_argument("--quick", action="store_true", help="planar2 and two small chains, RK4, 0.5 s, 2 repetitions (seconds)")
    p.add_argument("--reps", type=int, help="repetitions per configuration (default 5; medians are reported)")
    p.add_argument(
        "--robots",
        help="comma-separated: planar2, ur5, panda, xarm7, z1, chain<n> (default: planar2, ur5, panda, chain2..chain32)",
    )
    p.add_argument("--controllers", help="comma-separated: nsmc, ct, cti, pdg, smc, sl (default: nsmc, ct)")
    p.add_argument("--integrators", help="comma-separated: rk4, euler, rosenbrock (default: all three)")
    p.add_argument("--engines", help="comma-separated: python, compiled (default: both; compiled needs the native build)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: each experiment's; chains 2 s)")
    p.add_argument(
        "--no-peers", action="store_true", help="skip the comparison plants: the Python step, MuJoCo and the Robotics Toolbox"
    )
    p.add_argument(
        "--batch",
        action="store_true",
        help="also whole runs on the batch entry point: runs per CPU second (metrics included), batch.csv and batch.md",
    )
    p.add_argument("--out", default="results/bench", help="folder for bench.csv, bench.md, bench_vs_n.png (files replaced)")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    with sticky_interrupts():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    try:
        # inside the try: building the parser imports modules, and a Ctrl-C may land there
        args = build_parser().parse_args(argv)
        code = args.func(args)
        if interrupt_requested() and code == 0:  # a Ctrl-C a library swallowed, after the last checkpoint
            print("nsmc: interrupted", file=sys.stderr)
            return 130
        return code
    except NsmcError as exc:
        print(f"nsmc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("nsmc: interrupted; no results folder was written for the unfinished run", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `nsmc gains ... | head`: the reader is gone, nothing more to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 0


if __name__ == "__main__":
    sys.exit(main())
