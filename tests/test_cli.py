"""The ``nsmc`` command, run as a real process: robots, check, run, and bad input (one line on
stderr, exit 2, no traceback)."""

from __future__ import annotations

import csv
import hashlib
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"
EXPERIMENT = REPO / "experiments" / "paper_computed_torque.toml"
RUN_FOLDER = "computed_torque__exact_"  # slug of the label "computed torque (exact)"
FIGURES = ("torques.png", "path.png", "joint_errors.png", "cartesian_error.png", "phase_plane.png")


def nsmc(*args: str, cwd: Path = REPO, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "nsmc.cli", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    assert proc.returncode == 2, f"exit {proc.returncode}\nstdout: {proc.stdout}\nstderr: {proc.stderr}"
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("nsmc: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], f"{fragment!r} not in {lines[0]!r}"
    return lines[0]


# --- robots and check ----------------------------------------------------------------------
def test_robots_lists_the_arms_with_their_sizes():
    proc = nsmc("robots")
    assert proc.returncode == 0, proc.stderr
    rows = {}
    for line in proc.stdout.splitlines():
        found = re.match(r"(\S+)\s+(\d+)\s+(\d+)\s", line)
        if found:
            rows[found.group(1)] = (int(found.group(2)), int(found.group(3)))
    assert rows["planar2"] == (2, 2)
    assert rows["planar2_vertical"] == (2, 2)
    assert rows["ur5"] == (6, 6)
    assert rows["panda"] == (7, 7)  # fingers locked
    assert rows["double_pendulum_continuous"] == (2, 4)
    assert "cannot load" not in proc.stdout


def test_check_prints_the_summary():
    proc = nsmc("check", "planar2")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "robot planar2" in out and "n = nv = 2, nq = 2" in out and "end-effector frame 'tool'" in out
    assert re.search(r"joint1\s+RZ\s+7\.190", out) and re.search(r"joint2\s+RZ\s+1\.890", out)
    assert "total moving mass 9.080 kg" in out
    assert out.strip().endswith("ok")


def test_check_a_urdf_path_with_continuous_and_prismatic_joints():
    proc = nsmc("check", DATA / "chain_continuous_prismatic.urdf")
    assert proc.returncode == 0, proc.stderr
    assert "n = nv = 3, nq = 4" in proc.stdout


@pytest.mark.parametrize(
    ("fixture", "fragment"),
    [
        ("bad_negative_mass", "link 'link1' has mass -7.19"),
        ("bad_not_xml", "not valid XML"),
        ("bad_inertia_not_pd", "not positive definite"),
        ("floating_base", "floating"),
    ],
)
def test_check_hostile_urdf(fixture, fragment):
    path = DATA / f"{fixture}.urdf"
    assert_one_line_error(nsmc("check", path), fragment, f"{fixture}.urdf")


def test_check_unknown_robot_suggests_a_close_name():
    assert_one_line_error(nsmc("check", "planar3"), "unknown robot 'planar3'", "did you mean planar2")


def test_check_missing_file():
    assert_one_line_error(nsmc("check", "no/such/robot.urdf"), "no such file")


def test_a_folder_named_like_a_robot_does_not_hide_the_robot(tmp_path):
    """A results folder called ``planar2`` in the working directory: the name still means the robot."""
    (tmp_path / "planar2").mkdir()
    (tmp_path / "arms").mkdir()
    done = nsmc("check", "planar2", cwd=tmp_path)
    assert done.returncode == 0 and "planar2" in done.stdout, done.stderr
    assert_one_line_error(nsmc("check", "arms", cwd=tmp_path), "arms: a folder, not a robot file")


# --- bad experiment files ----------------------------------------------------------------------
BASE = EXPERIMENT.read_text().replace("duration = 12.0", "duration = 0.5")


def edited(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


BAD_EXPERIMENTS = {
    "unknown_key": (edited('integrator = "rk4"', 'integrator = "rk4"\nstep = 3'), ["unknown key 'step' in [simulation]"]),
    "unknown_top_key": (BASE + "\n[plots]\nwidth = 3\n", ["unknown key 'plots' in top level"]),
    "wrong_type": (edited("duration = 0.5", 'duration = "long"'), ["key 'duration' in [simulation]", "got 'long'"]),
    "zero_dt": (edited("dt = 0.001", "dt = 0"), ["[simulation] dt and duration must be positive", "dt = 0.0"]),
    "payload_frame": (BASE + '\n[scenario.payload]\nmass = 1.0\nframe = "gripper"\n', ["payload frame 'gripper' does not exist"]),
    "unknown_controller": (
        edited('name = "computed_torque"', 'name = "computed_torqe"'),
        ["unknown controller 'computed_torqe'", "did you mean computed_torque"],
    ),
    "gains_length": (edited("kp = 400.0", "kp = [400.0, 400.0, 400.0]"), ["gain 'kp' needs 1 or 2 values", "got 3"]),
    "negative_gain": (edited("kv = 40.0", "kv = -40.0"), ["gain 'kv' must be positive"]),
    "unknown_controller_param": (edited("kp = 400.0", "kpp = 400.0"), ["no parameter 'kpp'", "did you mean kp"]),
    "unknown_robot": (edited('name = "planar2"', 'name = "planar"'), ["unknown robot 'planar'"]),
    "not_toml": ("[robot\nname = 1\n", ["not valid TOML"]),
    "outside_workspace": (
        edited('preset = "paper"', "centre = [0.85, 0.0, 0.0]\nradius = 0.1\nperiod = 2.5"),
        ["inverse kinematics fails", "leaves the workspace", "point (0.950, 0.000, 0.000) m"],
    ),
    "circle_centre_2d": (
        edited('preset = "paper"', "centre = [0.5, 0.0]\nradius = 0.1\nperiod = 2.5"),
        ["circle centre needs 3"],
    ),
    "actuator_joint": (
        BASE + '\n[[scenario.actuator_faults]]\njoint = "joint3"\nt_on = 0.1\nduration = 0.05\n',
        ["unknown joint 'joint3'", "joints: joint1, joint2"],
    ),
    "torque_limit_length": (BASE + "\n[scenario]\ntorque_limit = [1.0, 2.0, 3.0]\n", ["torque_limit needs 1 or 2 values"]),
    "disturbance_not_table": (
        BASE + "\n[scenario]\ndisturbances = [1.0]\n",
        ["[scenario.disturbances] must be a table, got 1.0"],
    ),
    "negative_friction": (
        BASE + "\n[scenario.friction]\nviscous = -1.0\n",
        ["friction viscous must be finite and >= 0, got [-1.0, -1.0]"],
    ),
    "case_twice": (
        BASE + '\n[[cases]]\nlabel = "a"\n\n[[cases]]\nlabel = "a"\n',
        ["[[cases]] entry 2", "label 'a' is used twice"],
    ),
    "case_key": (
        BASE + '\n[[cases]]\nlabel = "a"\nscenaro = {}\n',
        ["unknown key 'scenaro' in [cases]", "did you mean scenario"],
    ),
}


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory) -> dict[str, tuple[subprocess.CompletedProcess, Path]]:
    """Every bad experiment run by ``nsmc run``, in parallel (each process pays the imports)."""
    started = {}
    for case, (text, _) in BAD_EXPERIMENTS.items():
        folder = tmp_path_factory.mktemp(case)
        (folder / f"{case}.toml").write_text(text)
        command = [sys.executable, "-m", "nsmc.cli", "run", f"{case}.toml", "--out", "out", "--no-plots", "--quiet"]
        started[case] = (subprocess.Popen(command, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), folder)
    done = {}
    for case, (popen, folder) in started.items():
        stdout, stderr = popen.communicate(timeout=120)
        done[case] = (subprocess.CompletedProcess(popen.args, popen.returncode, stdout, stderr), folder)
    return done


@pytest.mark.parametrize("case", list(BAD_EXPERIMENTS))
def test_bad_experiment_exits_2_with_one_line(case, bad_runs):
    proc, folder = bad_runs[case]
    assert_one_line_error(proc, *BAD_EXPERIMENTS[case][1])
    assert not (folder / "out").exists(), "a failed run must not leave a results folder"
    assert [p.name for p in folder.iterdir()] == [f"{case}.toml"]  # nor a half-written temporary


def test_wrong_type_message_names_the_type_once(tmp_path):
    path = tmp_path / "wrong_type.toml"
    path.write_text(BAD_EXPERIMENTS["wrong_type"][0])
    assert_one_line_error(nsmc("run", path, "--out", tmp_path / "out", cwd=tmp_path), "must be number, got 'long'")


@pytest.mark.parametrize("case", ["gains_length", "payload_frame", "unknown_controller"])
def test_experiment_errors_name_the_file_and_come_before_the_run(case, tmp_path):
    from nsmc.errors import NsmcError
    from nsmc.experiment.experiment import load_experiment

    path = tmp_path / f"{case}.toml"
    path.write_text(BAD_EXPERIMENTS[case][0])
    with pytest.raises(NsmcError, match=re.escape(str(path))):
        load_experiment(path)


OLD_SPELLINGS = edited('nominal = "urdf"', 'nominal = "exact"') + (
    '\n[[controllers]]\nname = "sliding_mode"\nlam = 20.0\nkd = [35.0, 2.0]\nk = [30.0, 2.5]\n'
)


def test_an_old_file_still_runs_with_one_deprecation_line_per_old_spelling(tmp_path):
    path = tmp_path / "old.toml"
    path.write_text(OLD_SPELLINGS)
    proc = nsmc("run", path, "--out", tmp_path / "out", "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    notices = [line for line in proc.stderr.splitlines() if "deprecated" in line]
    assert notices == [
        f'nsmc: warning: {path}: [[controllers]] entry 1: nominal = "exact" is deprecated; write nominal = "urdf" (the URDF\'s own model)',
        f"nsmc: warning: {path}: [[controllers]] entry 2: sliding_mode parameter 'lam' is deprecated; write 'surface_rate'",
        f"nsmc: warning: {path}: [[controllers]] entry 2: sliding_mode parameter 'k' is deprecated; write 'switching_gain'",
    ]
    meta = json.loads((tmp_path / "out" / "sliding_mode" / "meta.json").read_text())
    assert meta["controller"]["surface_rate"] == 20.0 and meta["nominal"] == "urdf"
    assert "lam" not in meta["controller"]


def test_an_old_and_a_new_spelling_together_exit_2_naming_the_file_and_key(tmp_path):
    path = tmp_path / "both.toml"
    path.write_text(BASE + '\n[[controllers]]\nname = "sliding_mode"\nlam = 20.0\nsurface_rate = 20.0\n')
    assert_one_line_error(
        nsmc("run", path, "--out", tmp_path / "out", cwd=tmp_path),
        f"{path}: [[controllers]] entry 2: 'lam' is the old name of 'surface_rate'; give only 'surface_rate'",
    )
    assert not (tmp_path / "out").exists()


# --- nsmc run ------------------------------------------------------------------------------------
def snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "results"
    proc = nsmc("run", "experiments/paper_computed_torque.toml", "--out", out)
    return proc, out


def test_run_writes_the_results_folder(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    text = proc.stdout
    assert "experiment paper_computed_torque: robot planar2 (n = 2), 12 s at T = 1 ms, 1 controller(s)" in text
    assert re.search(r"run\s+computed torque \(exact\)", text)
    assert re.search(r"status\s+ok", text)
    rms = re.search(r"RMS\W+Δq\W+max joint \[rad\]\s+(\S+)", text)  # the table's first metric row
    assert rms and float(rms.group(1)) < 1e-3
    assert f"results in {out}" in text

    run = out / RUN_FOLDER
    assert {p.name for p in out.iterdir()} >= {RUN_FOLDER, "metrics.md", "metrics.csv"}
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".partial")]
    names = {p.name for p in run.iterdir()}
    assert names >= {"arrays.npz", "metrics.json", "meta.json", "experiment.toml", *FIGURES}
    for figure in FIGURES:
        assert (run / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (run / figure).stat().st_size > 5000
    assert (run / "experiment.toml").read_text() == EXPERIMENT.read_text()
    assert "computed torque (exact)" in (out / "metrics.md").read_text()
    assert (out / "metrics.csv").read_text().splitlines()[0].startswith("run,status,")

    from nsmc.results.result import Result

    result = Result.load(run)
    assert result.t.size == 12001 and not result.partial
    assert result.meta["label"] == "computed torque (exact)"


def test_run_refuses_an_existing_folder(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr
    before = snapshot(out)
    again = nsmc("run", "experiments/paper_computed_torque.toml", "--out", out)
    assert_one_line_error(again, str(out), "exists", "--overwrite")
    assert snapshot(out) == before


# --- nsmc compare ------------------------------------------------------------------------------
def test_compare_needs_two_controllers(tmp_path):
    proc = nsmc("compare", REPO / "experiments" / "paper_theorem1.toml", "--out", tmp_path / "out", cwd=tmp_path)
    assert_one_line_error(proc, "nsmc compare needs at least two [[controllers]]")
    assert not (tmp_path / "out").exists()


def test_compare_writes_one_table_and_overlays(tmp_path):
    # the shipped payload comparison, cut to 2 s and its first three controllers
    text = (REPO / "experiments" / "compare_planar2_payload.toml").read_text()
    head, *entries = text.split("[[controllers]]")
    short = head.replace("duration = 12.0", "duration = 2.0") + "[[controllers]]".join(["", *entries[:2]])
    short += "[[controllers]]" + entries[2].split("[metrics]")[0] + "[metrics]\nt_start = 1.0\n"
    path = tmp_path / "compare_short.toml"
    path.write_text(short)
    out = tmp_path / "cmp"
    proc = nsmc("compare", path, "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = (out / "metrics.md").read_text().splitlines()
    assert [row.split(" | ")[0].strip("| ") for row in table[2:]] == ["NSMC", "NSMC (leakage)", "NSMC (paper gains)"]
    for name in ("overlay_cartesian_error.png", "overlay_torques.png", "metrics.csv"):
        assert (out / name).stat().st_size > 0


def test_run_a_case_study_writes_one_table_with_a_row_per_case(tmp_path):
    text = BASE + '\n[[cases]]\nlabel = "none"\n\n[[cases]]\nlabel = "dead joint2"\n[cases.scenario]\n'
    text += 'actuator_faults = [{ joint = "joint2", t_on = 0.2, duration = 0.05 }]\n'
    path = tmp_path / "cases.toml"
    path.write_text(text)
    proc = nsmc("run", path, "--out", tmp_path / "out", "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "x 2 cases" in proc.stdout
    table = (tmp_path / "out" / "metrics.md").read_text().splitlines()
    labels = [row.split(" | ")[0].strip("| ") for row in table[2:]]
    assert labels == ["none: computed torque (exact)", "dead joint2: computed torque (exact)"]
    import nsmc as api

    dead = api.Result.load(tmp_path / "out" / "dead_joint2__computed_torque__exact_")
    assert dead.meta["case"] == "dead joint2" and np.all(dead.tau[200:250, 1] == 0.0)


def test_compare_reports_a_diverging_controller_and_saves_its_partial_run(tmp_path):
    unstable = '\n[[controllers]]\nname = "computed_torque"\nlabel = "unstable"\nkp = 4e6\nkv = 4e3\n'
    path = tmp_path / "unstable.toml"
    path.write_text(BASE.replace("[metrics]", unstable + "\n[metrics]"))
    proc = nsmc("compare", path, "--out", tmp_path / "out", "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"unstable: simulation diverged at t = [0-9.]+ s: joint 'joint\d'", proc.stdout)
    rows = {
        row.split(" | ")[0].strip("| "): row.split(" | ")[1]
        for row in (tmp_path / "out" / "metrics.md").read_text().splitlines()[2:]
    }
    assert rows == {"computed torque (exact)": "ok", "unstable": "diverged"}
    import nsmc as api

    partial = api.Result.load(tmp_path / "out" / "unstable")
    assert partial.partial and 1 < partial.t.size < 501


# --- Ctrl-C ----------------------------------------------------------------------------------
def _start(tmp_path: Path, text: str) -> subprocess.Popen:
    (tmp_path / "long.toml").write_text(text)
    command = [sys.executable, "-u", "-m", "nsmc.cli", "compare", "long.toml", "--out", "out", "--no-plots"]
    return subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(stream, fragment: str) -> None:
    for line in stream:
        if fragment in line:
            return
    raise AssertionError(f"{fragment!r} never printed")


LONG = """
[robot]
name = "planar2"
[reference]
kind = "quintic"
goal = [0.5, 0.5]
move_time = 2.0
[simulation]
duration = 30.0
engine = "python"  # seconds per run; the compiled loop is over in 0.1 s, before a signal lands in it
"""
LONG += "".join(f'[[controllers]]\nname = "computed_torque"\nlabel = "{label}"\n' for label in "abc")


def test_ctrl_c_between_runs_keeps_the_finished_ones_in_a_folder_marked_interrupted(tmp_path):
    proc = _start(tmp_path, LONG)
    _wait_for(proc.stderr, "a: simulated")
    time.sleep(0.2)  # let run a's metrics finish; run b (30 s simulated) takes well over a second
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted; 1 finished run(s) saved" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml", "out.interrupted"]  # nothing half-written
    folder = tmp_path / "out.interrupted"
    assert "not run:\n  b\n  c\n" in (folder / "INTERRUPTED.txt").read_text()
    rows = [row.split(" | ")[0].strip("| ") for row in (folder / "metrics.md").read_text().splitlines()[2:]]
    assert rows == ["a"]
    import nsmc as api

    done = api.Result.load(folder / "a")
    assert not done.partial and done.t[-1] == pytest.approx(30.0)


def test_ctrl_c_before_any_run_finishes_writes_nothing(tmp_path):
    proc = _start(tmp_path, LONG)
    _wait_for(proc.stdout, "experiment long")
    proc.send_signal(signal.SIGINT)  # during run a (30 s of simulated time)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err
    assert "no results folder was written" in err
    assert [p.name for p in tmp_path.iterdir()] == ["long.toml"]


def test_gains_prints_matched_gains_as_toml_the_compare_files_use():
    import tomllib

    proc = nsmc("gains", EXPERIMENT, "--alpha", "20", "--omega", "360,690")
    assert proc.returncode == 0, proc.stderr
    entries = {c["name"]: c for c in tomllib.loads(proc.stdout)["controllers"]}
    assert entries["computed_torque"]["kp"] == [7200, 13800] and entries["computed_torque"]["kv"] == [380, 710]
    cti = entries["computed_torque_integral"]  # (s + α)²(s + ω): compare_planar2_*.toml's CT+I rows
    assert cti["kp"] == [14800, 28000] and cti["kv"] == [400, 730] and cti["ki"] == [144000, 276000]
    assert entries["neuro_sliding_mode"]["kd"] == pytest.approx([298.0, 29.82], rel=1e-3)  # compare_planar2_*.toml
    assert_one_line_error(nsmc("gains", EXPERIMENT, "--alpha", "20", "--omega", "1,2,3"), "--omega needs 1 or 2 values")
    assert "# coupled velocity loop: rho T = lambda_max(H^-1 K_d) T = 0.835" in proc.stdout
    assert "warning" not in proc.stdout


def test_gains_warns_when_the_coupled_velocity_loop_is_too_fast():
    """xArm7 at ω = 70: ρT = 1.3, and that run diverged (docs/robots.md, "Other robots")."""
    xarm7 = REPO / "experiments" / "xarm7_circle.toml"
    proc = nsmc("gains", xarm7, "--alpha", "5", "--omega", "70", "--controllers", "neuro_sliding_mode")
    assert proc.returncode == 0, proc.stderr
    assert "# warning: rho T = 1.3 > 0.9" in proc.stdout
    calm = nsmc("gains", xarm7, "--alpha", "5", "--omega", "35").stdout
    assert "warning: rho T" not in calm and "# coupled velocity loop: rho T" in calm
    # the file's own Γ = 10 is over the learning-rate bound on the light wrist at the start
    assert "warning: 'NSMC': Gamma_j X^2 T > K_d,j on joint(s) [5, 6, 7]" in calm


def test_view_refuses_a_case_study_before_running(tmp_path):
    proc = nsmc("run", REPO / "experiments" / "faults.toml", "--view", "--out", tmp_path / "out")
    assert_one_line_error(proc, "faults.toml: --view shows one experiment, this file has [[cases]]")
    assert not (tmp_path / "out").exists()


def test_check_lists_every_problem_one_per_line(tmp_path):
    text = (DATA / "bad_negative_mass.urdf").read_text()
    text = text.replace('<joint name="joint2" type="revolute">', '<joint name="joint2" type="revolute"><dynamics damping="-1"/>')
    path = tmp_path / "two_problems.urdf"
    path.write_text(text)
    proc = nsmc("check", path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith(f"nsmc: error: {path}: joint 'joint2' <dynamics>: damping=-1")
    assert lines[1].startswith(f"nsmc: error: {path}: link 'link1' has mass -7.19")
    assert len(lines) == 2


def test_check_prints_the_end_effector_at_the_default_posture():
    proc = nsmc("check", "planar2")
    found = re.search(
        r"end effector 'tool' at \((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\) m, at the posture nsmc run --robot uses", proc.stdout
    )
    assert found, proc.stdout
    from nsmc.experiment.default_experiment import posture
    from nsmc.robots.robot import load_robot

    robot = load_robot("planar2")
    np.testing.assert_allclose([float(x) for x in found.groups()], robot.ee_position(posture(robot)), atol=1e-4)


def test_check_an_arm_with_chain():
    proc = nsmc("check", "talos", "--chain", "torso_2_link..arm_left_7_link")
    assert proc.returncode == 0, proc.stderr
    assert "n = nv = 7, nq = 7, end-effector frame 'arm_left_7_link'" in proc.stdout
    assert "sub-chain torso_2_link..arm_left_7_link: 7 joints kept, 25 locked" in proc.stdout


def test_run_refuses_with_the_first_problem_and_points_at_check(tmp_path):
    experiment = tmp_path / "bad.toml"
    experiment.write_text(EXPERIMENT.read_text().replace('name = "planar2"', f'name = "{DATA / "bad_negative_mass.urdf"}"', 1))
    line = assert_one_line_error(nsmc("run", experiment, cwd=tmp_path), "link 'link1' has mass -7.19")
    assert line.endswith(f"(nsmc check {DATA / 'bad_negative_mass.urdf'} lists every problem)")


def test_compare_robot_runs_every_built_in_law_on_its_default_experiment(tmp_path):
    from nsmc.control.registry import controller_names

    done = subprocess.run(
        [sys.executable, "-m", "nsmc.cli", "compare", "--robot", "ur5", "--no-plots", "--no-html", "--quiet", "--out", "out"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "out" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(controller_names()) >= 7
    assert {r["run"] for r in rows} >= {"NSMC", "CT", "slotine_li", "pd_gravity", "sliding_mode"}
    assert all(r["status"] in ("ok", "saturated", "chattering") for r in rows), [(r["run"], r["status"]) for r in rows]


def test_compare_without_a_file_is_the_papers_run_against_computed_torque(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "nsmc.cli", "compare", "--no-plots", "--no-html", "--quiet", "--out", "out"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "out" / "metrics.csv") as f:
        assert [r["run"] for r in csv.DictReader(f)] == ["NSMC (Theorem 1)", "computed torque (exact)"]


def test_a_run_shorter_than_the_metrics_window_says_its_metrics_cover_the_whole_run(tmp_path):
    text = (
        (Path(__file__).resolve().parents[1] / "experiments" / "paper_computed_torque.toml")
        .read_text()
        .replace("duration = 12.0", "duration = 2.0")
    )
    (tmp_path / "short.toml").write_text(text)
    done = subprocess.run(
        [sys.executable, "-m", "nsmc.cli", "run", "short.toml", "--no-plots", "--no-html", "--quiet"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "the metrics are over the whole run" in done.stdout and "t_start = 3 s" in done.stdout
    assert re.search(r"wall time \d+\.\d+ s \(\d+\.\d+ s for the reference, simulation and metrics", done.stdout)
