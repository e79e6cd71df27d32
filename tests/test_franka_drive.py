"""nsmc drive against a simulated FR3 (franka-sim on 127.0.0.1:1337, a real pylibfranka client).

Marked ``slow``: pytest's default run leaves them out; scripts/test.sh runs them after the
suite, one at a time (the server's port is fixed). Every test starts its own server (about a
second) so that none inherits another's arm state.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from franka_server import ARMATURE, FrankaServer, served_urdf, server_venv

from nsmc.cli import MOTION_CLOCK_TOLERANCE
from nsmc.control.controller import Controller, RefSample
from nsmc.drivers.drive import drive, ramped
from nsmc.drivers.franka import FrankaDriver
from nsmc.drivers.safety import SafetyLayer, SafetySettings
from nsmc.errors import DriveStopped
from nsmc.experiment.default_experiment import build_doc
from nsmc.experiment.experiment import parse_experiment
from nsmc.results.output import slug
from nsmc.robots.robot import Robot

pytestmark = pytest.mark.slow

#: |motion/clock − 1| up to which franka-sim's ticks are one period each often enough for the
#: floors to be asked of a law sized for one period per tick. Measured with the NSMC on this test
#: (a quiet machine, 2026-12-23/24): every run at 1.004–1.0123 met them (0.43–1.66 mm, 23 runs),
#: at 1.019–1.053 three of four missed (2.01 mm at 1.019, 2.55 at 1.024, 3.19 at 1.053; 1.33 mm
#: at 1.022), the posture weights' rate on or off alike (0.46–1.45 mm over 10 runs with it,
#: 0.60–2.55 mm over 10 without, the miss at 1.024).
#: Nsmc drive warns a user only past MOTION_CLOCK_TOLERANCE; this is the stricter bar of the floors.
FAITHFUL_CLOCK = 0.015

#: the issue's floors over the last 70 % of the run
FLOOR_JOINT_RMS, FLOOR_CARTESIAN_MAX = 1.5e-3, 2e-3
#: a short experiment for the trips (2 s ramped in and out over 0.5 s each... see ramped)
SHORT = 3.0


@pytest.fixture(scope="module")
def urdf() -> str:
    return str(served_urdf(server_venv()))


@pytest.fixture
def server(tmp_path):
    with FrankaServer(tmp_path / "franka-sim.log") as running:
        yield running


@pytest.fixture(scope="module")
def short(urdf):
    """The default experiment of the served FR3, SHORT seconds, its reference ramped."""
    doc = build_doc(urdf, duration=SHORT)
    doc["controllers"] = [{"name": "computed_torque", "label": "CT", "gains": "auto"}]
    experiment = parse_experiment(doc, Path("fr3_short.toml"))
    experiment.robot.model.gravity.setZero()  # what prepare_model does for a Franka
    return experiment, ramped(experiment.reference(), experiment.robot, 0.5)


def nsmc(*args: str, cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nsmc", *args], cwd=cwd, capture_output=True, text=True, timeout=600, **kw)


def meta(folder: Path, label: str) -> dict:
    return json.loads((folder / slug(label) / "meta.json").read_text())


def metrics(folder: Path, label: str) -> dict:
    return json.loads((folder / slug(label) / "metrics.json").read_text())


class Scripted(Controller):
    """A test law: τ from a function of (t, q, v, ref) (NaN, a step beyond the limits, a slow tick)."""

    name = "scripted_test_law"

    @dataclasses.dataclass(frozen=True)
    class Params:
        pass

    def __init__(self, law) -> None:
        super().__init__()
        self.law = law

    def _reset(self, robot: Robot, t0, q0, v0, ref0: RefSample) -> None:
        self.kp, self.kv = 60.0, 6.0

    def compute(self, t, q, v, ref):
        hold = -self.kp * (q - ref.q) - self.kv * (v - ref.v)  # a soft PD on the reference
        return self.law(t, hold)


#: the watchdog of the tests of the other trips: wide enough that a loaded machine's stall of the
#: server (89 ms measured under two busy loops) cannot fire before the trip under test; the
#: watchdog's own test keeps the default gap and asks for 5 late ticks
PATIENT = {"max_gap": 1.0, "late_ticks": 1000}


def trip(**keys) -> SafetySettings:
    """The settings of one trip's test: its keys, and the patient watchdog."""
    return SafetySettings(**{**PATIENT, **keys})


def driven(experiment, reference, law, settings: SafetySettings | None = None, host="127.0.0.1"):
    """(driver, layer, result or DriveStopped) of one law on the running server (no settings:
    the defaults with the patient watchdog)."""
    driver = FrankaDriver(host, realtime="ignore")
    layer = SafetyLayer(experiment.robot, driver, settings if settings is not None else trip())
    try:
        return driver, layer, drive(driver, layer, experiment.robot, law, reference)
    except DriveStopped as stop:
        return driver, layer, stop


def assert_stopped(driver, outcome, reason: str) -> None:
    """The trip fired with that reason, kept its samples, and the arm is stopped (idle)."""
    assert isinstance(outcome, DriveStopped), outcome
    assert outcome.reason.startswith(reason), outcome.reason
    result = outcome.result
    assert result is not None and result.t.size >= 1 and result.meta["stopped"] == outcome.reason
    assert np.all(np.isfinite(result.q))
    state = driver.robot.read_once()
    assert "Idle" in str(state.robot_mode), state.robot_mode


# --- no server: a refused start -----------------------------------------------------------


def test_no_server_is_one_line_and_exit_2(urdf, tmp_path):
    done = nsmc("drive", "--urdf", urdf, "--host", "127.0.0.1", "--realtime", "ignore", "--out", "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nsmc: error: 127.0.0.1: no Franka answers"), done.stderr
    assert not (tmp_path / "out").exists()


def test_dry_run_reads_and_plans_without_moving(server, urdf, tmp_path):
    before, _ = FrankaDriver("127.0.0.1", realtime="ignore").state()
    done = nsmc("drive", "--urdf", urdf, "--host", "127.0.0.1", "--realtime", "ignore", "--dry-run", "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "dry run: connected and read the state; nothing moved" in done.stdout
    for line in ("robot state q [rad]", "start q_d(0) [rad]", "move to the start [s]", "end-effector box [m]"):
        assert f"  {line}: " in done.stdout
    after, _ = FrankaDriver("127.0.0.1", realtime="ignore").state()
    np.testing.assert_allclose(after, before, atol=1e-3)  # the server's idle hold: nothing commanded
    assert not (tmp_path / "out").exists()


# --- the laws on the simulated FR3 ----------------------------------------------------------


def test_nsmc_tracks_the_default_circle_to_the_floors(server, urdf, tmp_path):
    """The NSMC with gains from the model, told the driver's ticks of command delay, meets
    the issue's floors on the served FR3, status ok; when the server's clock is off its physics'
    (a loaded machine: the ratio is measured in the run), the floors cannot be asked and the
    test says so with the ratio."""
    done = nsmc(
        "drive", "--urdf", urdf, "--host", "127.0.0.1", "--realtime", "ignore", "--controller", "NSMC", "--compare-sim",
        "--armature", str(ARMATURE), "--out", "out", "--no-html", cwd=tmp_path,
    )  # fmt: skip
    folder = tmp_path / "out"
    driver = meta(folder, "NSMC")["driver"]
    assert driver["command_delay"] == FrankaDriver.command_delay
    # franka-sim keeps one clock (motion/clock 1.004-1.012 on a quiet machine) only while its state
    # stream keeps 1 kHz; loaded, each 1 ms of state.time carries 1.25-1.6 ms of physics, jittering,
    # and no gain made for 1 ms tracks (docs/hardware.md); the floors hold within FAITHFUL_CLOCK
    ratio = driver["motion_clock_ratio"]
    if abs(ratio - 1) > FAITHFUL_CLOCK:
        pytest.xfail(f"franka-sim's clock is off its physics' here (motion/clock {ratio:.3f}): the machine is too loaded")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    m = metrics(folder, "NSMC")
    assert m["window"][0] == pytest.approx(0.3 * 12.0, abs=2e-3)
    assert max(m["rms_joint_error"]) <= FLOOR_JOINT_RMS and m["max_cartesian_error"] <= FLOOR_CARTESIAN_MAX
    assert "status                     ok" in done.stdout.split("run                        NSMC")[1].splitlines()[1]


def test_a_command_delay_that_is_not_a_whole_number_of_ticks_is_refused(urdf, tmp_path):
    done = nsmc("drive", "--urdf", urdf, "--host", "127.0.0.1", "--command-delay", "-1", "--out", "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines == ["nsmc: error: --command-delay must be a whole number of ticks from 0 to 10, got -1"], lines
    assert not (tmp_path / "out").exists()


def test_computed_torque_beside_its_simulated_run(server, urdf, tmp_path):
    done = nsmc(
        "drive", "--urdf", urdf, "--host", "127.0.0.1", "--realtime", "ignore", "--controller", "CT", "--compare-sim",
        "--out", "out", "--no-html", cwd=tmp_path,
    )  # fmt: skip
    folder = tmp_path / "out"
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    assert "run                        CT\n" in done.stdout and "run                        CT (sim)\n" in done.stdout
    driver = meta(folder, "CT")["driver"]
    assert driver["name"] == "franka" and driver["host"] == "127.0.0.1" and driver["realtime"] == "ignore"
    compute = driver["tick_compute_us"]
    assert compute["ticks"] >= 11_000 and 0 < compute["p50"] <= compute["p99"] <= compute["max"]
    assert isinstance(driver["late_ticks"], int)
    ratio = driver["motion_clock_ratio"]  # about 1 on a robot with one clock; franka-sim under load 1.25-1.6
    assert ratio > 0.5 and ("the robot's clock is not its motion's" in done.stdout) == (abs(ratio - 1) > MOTION_CLOCK_TOLERANCE)
    driven_run, simulated = metrics(folder, "CT"), metrics(folder, "CT (sim)")
    assert "stopped" not in driven_run and not driven_run["partial"]
    # the same start: the simulated run begins at the driven run's first sample
    q_driven = np.load(folder / "CT" / "arrays.npz")["q"][0]
    np.testing.assert_array_equal(np.load(folder / slug("CT (sim)") / "arrays.npz")["q"][0], q_driven)
    assert max(simulated["rms_joint_error"]) < 1e-3  # the exact model in the simulator
    assert "per-tick compute (law + safety)" in done.stdout


# --- every trip stops the arm with the data kept -----------------------------------------


def test_joint_position_guard(server, short):
    experiment, reference = short
    q, robot = reference.q, experiment.robot
    room = np.minimum(q - robot.model.lowerPositionLimit, robot.model.upperPositionLimit - q)  # per sample, per joint
    start, closest = room[0].min(), room.min()
    assert closest < start - 0.01  # the path comes closer to a limit than its start
    settings = trip(position_margin=float((start + closest) / 2))
    driver, _, outcome = driven(experiment, reference, Scripted(lambda t, hold: hold), settings)
    assert_stopped(driver, outcome, "joint position guard")


def test_joint_velocity_guard(server, short):
    experiment, reference = short
    push = np.zeros(7)
    push[0] = 15.0  # joint 1 pushed past its guard (the divergence trip set wide, so this one fires first)
    law = Scripted(lambda t, hold: push if t > 0.3 else hold)
    driver, _, outcome = driven(experiment, reference, law, trip(max_tracking_error=2.0))
    assert_stopped(driver, outcome, "joint velocity guard: 'joint1'")


def test_workspace_box(server, short):
    experiment, reference = short
    p = reference.p
    low, high = p.min(axis=0) - 0.3, p.max(axis=0) + 0.3
    high[2] = p[0, 2] + 0.005  # a ceiling just above the start: a push up crosses it
    settings = trip(workspace=(tuple(low), tuple(high)))
    lift = np.zeros(7)
    lift[1], lift[3] = -8.0, 8.0
    driver, _, outcome = driven(experiment, reference, Scripted(lambda t, hold: hold + (lift if t > 0.3 else 0.0)), settings)
    assert_stopped(driver, outcome, "workspace box")


def test_watchdog_on_late_ticks(server, short):
    experiment, reference = short

    def slow(t, hold):
        if t > 0.3:
            time.sleep(0.006)  # this law answers late: the robot's clock moves on without it
        return hold

    driver, layer, outcome = driven(experiment, reference, Scripted(slow), SafetySettings(late_ticks=5))
    assert_stopped(driver, outcome, "watchdog")
    assert layer.late >= 5


def test_divergence(server, short):
    experiment, reference = short
    drift = np.zeros(7)
    drift[6] = 1.0  # joint 7 pushed off its reference, within its speed guard
    settings = trip(max_tracking_error=0.05)
    driver, _, outcome = driven(experiment, reference, Scripted(lambda t, hold: drift if t > 0.3 else hold), settings)
    assert_stopped(driver, outcome, "divergence: 'joint7'")


def test_nan_torque(server, short):
    experiment, reference = short
    driver, layer, outcome = driven(experiment, reference, Scripted(lambda t, hold: hold * np.nan if t > 0.3 else hold))
    assert_stopped(driver, outcome, "non-finite torque (NaN)")
    assert np.all(np.isfinite(outcome.result.tau[:-1]))  # the NaN never reached the robot


def test_clipping_and_rate_limiting_are_counted(server, short):
    experiment, reference = short
    kick = np.zeros(7)
    kick[6] = 15.0  # beyond joint 7's 12 N m, its sign flipped every tick: clipped and rate-limited at once
    count = {"k": 0}

    def chatter(t, hold):
        count["k"] += 1
        return hold + (kick * (-1) ** count["k"] if 0.5 < t < 1.5 else 0.0)

    driver, layer, result = driven(experiment, reference, Scripted(chatter))
    assert not isinstance(result, DriveStopped), result
    counts = result.meta["driver"]
    assert counts["clipped_ticks"][6] > 500 and counts["rate_limited_ticks"][6] > 500
    assert sum(counts["clipped_ticks"][:6]) == 0
    tau = result.tau
    assert np.abs(tau).max(axis=0)[6] <= 12.0
    assert np.abs(np.diff(tau, axis=0)).max() <= 1.0 + 1e-9  # 1000 N m/s at 1 ms
    from nsmc.results.metrics import compute_metrics
    from nsmc.results.status import run_status

    m = compute_metrics(result, experiment.metric_options)
    assert m["saturated_fraction"][6] > 0.05 and run_status(m) == "saturated"


# --- Ctrl-C and a robot that goes away --------------------------------------------------------


def _drive_until_running(urdf: str, cwd: Path) -> tuple[subprocess.Popen, list[str]]:
    command = [sys.executable, "-m", "nsmc", "drive", "--urdf", urdf, "--host", "127.0.0.1", "--realtime", "ignore"]
    process = subprocess.Popen(
        [*command, "--controller", "CT", "--out", "out", "--no-html", "--no-plots"],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    lines: list[str] = []
    assert process.stdout is not None
    for line in process.stdout:
        lines.append(line)
        if line.strip() == "CT: run":
            return process, lines
    raise AssertionError("".join(lines) + process.stderr.read())


def _wait_ticks(seconds: float) -> None:
    """Let the run go on for a while (the robot's ticks, which this process cannot observe)."""
    done = threading.Event()
    done.wait(seconds)


def test_ctrl_c_stops_the_arm_and_keeps_the_data(server, urdf, tmp_path):
    process, lines = _drive_until_running(urdf, tmp_path)
    _wait_ticks(1.0)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130, "".join(lines) + out + err
    kept = tmp_path / "out.interrupted" / "CT"
    arrays = np.load(kept / "arrays.npz")
    assert arrays["t"].size > 100
    assert metrics(tmp_path / "out.interrupted", "CT")["stopped"] == "interrupted (Ctrl-C)"
    state = FrankaDriver("127.0.0.1", realtime="ignore").robot.read_once()
    assert "Idle" in str(state.robot_mode)


def test_a_server_that_dies_mid_run_keeps_the_data_and_exits_3(server, urdf, tmp_path):
    process, lines = _drive_until_running(urdf, tmp_path)
    _wait_ticks(1.0)
    server.kill()
    _assert_lost_with_the_data_kept(process, lines, tmp_path)


def _assert_lost_with_the_data_kept(process, lines: list[str], folder: Path, why: str = "") -> None:
    """The drive ends 'stopped: robot lost' (``why`` in the reason), exit 3, its samples kept."""
    out, err = process.communicate(timeout=120)
    assert process.returncode == 3, "".join(lines) + out + err
    m = metrics(folder / "out", "CT")
    assert m["stopped"].startswith("robot lost") and why in m["stopped"], m["stopped"]
    assert np.load(folder / "out" / "CT" / "arrays.npz")["t"].size > 100
    assert err.strip().splitlines()[-1].startswith("nsmc: CT stopped: robot lost")


# --- a peer that stalls or sends garbage (issue 28 item 3): the driver's rule, exit 3 ---------


def test_a_server_that_stalls_mid_run_keeps_the_data_and_exits_3(server, urdf, tmp_path):
    """The server stops publishing states (SIGSTOP: its socket stays open, nothing comes):
    libfranka's receive times out inside readOnce, the driver reports the robot lost."""
    process, lines = _drive_until_running(urdf, tmp_path)
    _wait_ticks(1.0)
    server.pause()
    try:
        _assert_lost_with_the_data_kept(process, lines, tmp_path, "Timeout")
    finally:
        server.resume()


@pytest.mark.parametrize(("garbage_q", "reason"), [(float("nan"), "non-finite state (NaN)"), (10.0, "joint position guard")])
def test_a_server_that_sends_garbage_mid_run_keeps_the_data_and_exits_3(urdf, tmp_path, garbage_q, reason):
    """The server's published joint positions turn to garbage mid-run (NaN, or 10 rad on every
    joint, past every limit) while its physics goes on: the safety layer's check of every state
    trips on the first one, the arm is stopped and every sample before it kept."""
    with FrankaServer(tmp_path / "franka-sim.log", garbage_q=garbage_q) as server:
        process, lines = _drive_until_running(urdf, tmp_path)
        _wait_ticks(1.0)
        server.send_garbage()
        out, err = process.communicate(timeout=120)
    assert process.returncode == 3, "".join(lines) + out + err
    m = metrics(tmp_path / "out", "CT")
    assert m["stopped"].startswith(reason), m["stopped"]
    q = np.load(tmp_path / "out" / "CT" / "arrays.npz")["q"]
    assert q.shape[0] > 100 and np.all(np.isfinite(q)) and np.all(np.abs(q) < 5.0)  # the garbage state is not a sample
    assert err.strip().splitlines()[-1].startswith(f"nsmc: CT stopped: {reason}")
