"""The ``nsmc`` command: robots, check, run, compare, view, sweep, gains, bench.

Bad input prints one line ``nsmc: error: ...`` and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from nsmc.errors import NsmcError, RunsInterrupted

#: What ``nsmc run`` runs with no file: the paper's Theorem 1 experiment.
DEFAULT_EXPERIMENT = Path(__file__).resolve().parents[1] / "experiments" / "paper_theorem1.toml"


class Progress:
    """A one-line progress bar on a terminal; elsewhere (``lines``) one line per finished run."""

    def __init__(self, enabled: bool, lines: bool = False) -> None:
        self.enabled, self.lines = enabled, lines
        self.start = time.perf_counter()
        self.finished: str | None = None  # simulate reports a run's last step twice: say it once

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
    from nsmc.robots.robot import load_robot

    lock = args.lock.split(",") if args.lock else None
    robot = load_robot(args.robot, lock=lock, ee_frame=args.ee_frame)
    print(robot.summary())
    print("ok")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from nsmc.results import table
    from nsmc.results.output import ensure_free
    from nsmc.studies.cases import parse_cases, run_cases
    from nsmc.studies.experiment import parse_experiment, read_toml, run_experiment

    path = Path(args.experiment) if args.experiment else DEFAULT_EXPERIMENT
    doc, text = read_toml(path)
    if "ablation" in doc:
        return _run_ablation(path, doc, text, args)
    cases = parse_cases(doc, path, text) if "cases" in doc else None
    experiment = cases[0].experiment if cases else parse_experiment(doc, path, text)
    if args.view and cases:
        raise NsmcError(f"{path}: --view shows one experiment, this file has [[cases]]; run it, then nsmc view the folder")
    if args.command == "compare" and len(experiment.controllers) < 2 and not cases:
        raise NsmcError(f"{path}: nsmc compare needs at least two [[controllers]], the file lists {len(experiment.controllers)}")
    folder = Path(args.out) if args.out else experiment.output
    ensure_free(folder, args.overwrite)
    print(
        f"experiment {experiment.name}: robot {experiment.robot.name} (n = {experiment.robot.n}), "
        f"{experiment.duration:g} s at T = {experiment.dt * 1e3:g} ms, {len(experiment.controllers)} controller(s)"
        + (f" x {len(cases)} cases" if cases else "")
    )
    wall = time.perf_counter()
    progress = Progress(sys.stderr.isatty() and not args.quiet, lines=not args.quiet)
    try:
        if args.view:
            from nsmc.viewer.live import run_with_view

            runs = run_with_view(experiment, progress, args.rate, out=lambda line: print(line, flush=True))
        else:
            runs = run_cases(cases, progress) if cases else run_experiment(experiment, progress)
    except RunsInterrupted as stop:
        return _save_interrupted(stop, folder, experiment, args)
    wall = time.perf_counter() - wall
    _write_results(folder, runs, experiment, args)
    print(table.plain(runs))
    for run in runs:
        if run.error:
            print(f"  {run.label}: {run.error}")
    print(f"\nwall time {wall:.2f} s (reference, simulation and metrics); results in {folder}")
    return 0


def _write_results(folder: Path, runs: list, experiment, args: argparse.Namespace, note: str | None = None) -> None:
    """The results folder, written atomically: runs, tables, figures, replay.html (and a note)."""
    from nsmc.results import plots
    from nsmc.results.output import save_runs, slug, write_folder
    from nsmc.viewer.replay import write_run_replay

    def fill(tmp: Path) -> None:
        save_runs(tmp, runs, experiment.text)
        if note:
            (tmp / "INTERRUPTED.txt").write_text(note)
        if not args.no_plots:
            for run in runs:
                plots.run_figures(run.result, tmp / slug(run.label))
            if len(runs) > 1:
                plots.overlay_figures([r.result for r in runs], tmp)
        if not args.no_html:
            for warning in write_run_replay(tmp / "replay.html", runs, experiment):
                print(f"  viewer warning: {warning}")

    write_folder(folder, fill, overwrite=args.overwrite or note is not None)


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


def cmd_view(args: argparse.Namespace) -> int:
    from nsmc.viewer.live import view_folder

    view_folder(Path(args.results), args.rate, args.loops, args.port, out=lambda line: print(line, flush=True))
    return 0


def _run_ablation(path: Path, doc: dict, text: str, args: argparse.Namespace) -> int:
    from nsmc.results.output import ensure_free, write_folder
    from nsmc.studies.ablation import parse_ablation, run_ablation, write_tables

    spec = parse_ablation(doc["ablation"], path)
    folder = Path(args.out) if args.out else Path("results") / path.stem
    ensure_free(folder, args.overwrite)
    wall = time.perf_counter()
    rows = run_ablation(spec, Progress(sys.stderr.isatty() and not args.quiet))
    holder = {}

    def fill(tmp: Path) -> None:
        (tmp / "ablation.toml").write_text(text)
        holder["text"] = write_tables(rows, tmp)

    write_folder(folder, fill, overwrite=args.overwrite)
    print(holder["text"])
    print(f"wall time {time.perf_counter() - wall:.1f} s for {len(rows)} runs; results in {folder}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from nsmc.studies.sweep.run import sweep_command

    return sweep_command(args)


def cmd_gains(args: argparse.Namespace) -> int:
    """Matched gains (nsmc.control.gain_rule) for an experiment's robot at its q_d(0), as TOML."""
    from nsmc.control.gain_rule import STABLE_RHO_T, matched_gains, velocity_loop_rate
    from nsmc.sim.scenario import per_dof
    from nsmc.studies.experiment import load_experiment

    experiment = load_experiment(Path(args.experiment))
    robot = experiment.robot

    def poles(option: str, text: str):
        values = [float(x) for x in text.split(",")]
        return per_dof(values if len(values) > 1 else values[0], robot.n, option, 0.0)

    try:
        alpha, omega = poles("--alpha", args.alpha), poles("--omega", args.omega)
    except ValueError:
        raise NsmcError(f"--alpha and --omega take a number or {robot.n} comma-separated numbers [1/s]") from None
    # q_d(0) alone: two periods of reference give it without the whole circle's IK
    q0 = dataclasses.replace(experiment, duration=2 * experiment.dt).reference().q[0]
    names = [x.strip() for x in args.controllers.split(",")] if args.controllers else None
    print(f"# matched gains for {robot.name} at q_d(0) of {args.experiment}: poles -alpha and -omega per joint")
    print(f"# alpha = {alpha.tolist()} 1/s, omega = {omega.tolist()} 1/s (omega T should stay <= 0.7)")
    rho_t = velocity_loop_rate(robot, q0, omega) * experiment.dt
    print(
        f"# coupled velocity loop: rho T = lambda_max(H^-1 K_d) T = {rho_t:.3g} (runs measured were stable up to {STABLE_RHO_T})"
    )
    if rho_t > STABLE_RHO_T:
        print(
            f"# warning: rho T = {rho_t:.3g} > {STABLE_RHO_T}: the joints' coupling makes this velocity loop faster than any omega; lower omega"
        )
    for name, params in matched_gains(robot, q0, alpha, omega, names).items():
        print(f'\n[[controllers]]\nname = "{name}"')
        for key, value in params.items():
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
        "reps": args.reps,
        "duration": args.duration,
    }
    options = bench.BenchOptions(
        **{**dataclasses.asdict(base), **{k: v for k, v in chosen.items() if v is not None}, "peers": not args.no_peers}
    )
    wall = time.perf_counter()
    rows = bench.run_bench(options)
    paths = bench.write(rows, Path(args.out))
    print()
    print(bench.render_markdown(bench.table(rows)))
    print(f"wall time {time.perf_counter() - wall:.1f} s; written: {', '.join(str(p) for p in paths)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nsmc", description="Neuro-sliding-mode tracking control on exact Pinocchio dynamics.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("robots", help="list the robots that can be loaded by name")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("check", help="validate a robot file or name and print its summary")
    p.add_argument("robot", help="URDF path, a name in urdf/ or an example-robot-data name")
    p.add_argument("--lock", help="comma-separated joints to lock (default: the catalogue's)")
    p.add_argument("--ee-frame", help="end-effector frame (default: the catalogue's or the deepest)")
    p.set_defaults(func=cmd_check)

    for name, text in (
        ("run", "run an experiment file (default: the paper's Theorem 1 run)"),
        ("compare", "run every controller of an experiment on the same plant: one table, overlay figures"),
    ):
        p = sub.add_parser(name, help=text)
        p.add_argument(
            "experiment",
            nargs="?" if name == "run" else None,
            help="experiment TOML (run's default: experiments/paper_theorem1.toml)",
        )
        p.add_argument("--out", help="results folder (default: the file's [output] folder or results/<name>)")
        p.add_argument("--overwrite", action="store_true", help="replace an existing results folder")
        p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.add_argument("--no-html", action="store_true", help="skip replay.html (the run as a self-contained 3D animation)")
        p.add_argument("--view", action="store_true", help="show the run in a live browser viewer as it is simulated")
        p.add_argument("--rate", type=float, default=1.0, help="with --view: at most this many times real time (default 1)")
        p.set_defaults(func=cmd_run)

    p = sub.add_parser("view", help="replay a results folder in a live browser 3D viewer (127.0.0.1), until Ctrl-C")
    p.add_argument("results", help="a results folder: one run, or a run/compare folder with one sub-folder per run")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed, times real time (default 1)")
    p.add_argument("--loops", type=int, default=0, help="stop after this many loops (default 0: until Ctrl-C)")
    p.add_argument("--port", type=int, default=7000, help="web port to try first (the next free one is taken)")
    p.set_defaults(func=cmd_view)

    from nsmc.studies.sweep.run import add_arguments as sweep_arguments

    p = sub.add_parser("sweep", help="many runs on Dask: grids and random draws over any experiment key, one table")
    sweep_arguments(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("gains", help="matched gains of every controller for an experiment's robot (same nominal poles), as TOML")
    p.add_argument("experiment", help="experiment TOML: its robot, and its reference's start q_d(0) where H(q) is taken")
    p.add_argument("--alpha", required=True, help="position-error pole alpha [1/s]: one number or one per joint (a,b,...)")
    p.add_argument("--omega", required=True, help="velocity-loop pole omega [1/s]: one number or one per joint")
    p.add_argument("--controllers", help="comma-separated controller names (default: every registered one)")
    p.set_defaults(func=cmd_gains)

    p = sub.add_parser("bench", help="time the closed loop: robot x controller x integrator x plant, a table and a figure")
    p.add_argument("--quick", action="store_true", help="planar2 and two small chains, RK4, 0.5 s, 2 repetitions (seconds)")
    p.add_argument("--reps", type=int, help="repetitions per configuration (default 5; medians are reported)")
    p.add_argument(
        "--robots",
        help="comma-separated: planar2, ur5, panda, xarm7, z1, chain<n> (default: planar2, ur5, panda, chain2..chain32)",
    )
    p.add_argument("--controllers", help="comma-separated: nsmc, ct (default: both)")
    p.add_argument("--integrators", help="comma-separated: rk4, euler, rosenbrock (default: all three)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: each experiment's; chains 2 s)")
    p.add_argument(
        "--no-peers", action="store_true", help="skip the comparison plants: the Python step, MuJoCo and the Robotics Toolbox"
    )
    p.add_argument("--out", default="results/bench", help="folder for bench.csv, bench.md, bench_vs_n.png (files replaced)")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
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
