"""Sweeps: file checks, point expansion and hashing, and real runs on a Dask LocalCluster.

The cluster tests use real worker processes on 127.0.0.1 (no dashboard): a small sweep with
every row checked, a worker killed mid-sweep, and the CLI interrupted by SIGINT and resumed.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from nsmc.cli import main
from nsmc.errors import BadExperimentFile
from nsmc.studies.sweep.run import IN_PROCESS_POINTS, MAX_BATCH_POINTS, batches, dask_client, run_point, run_points, run_sweep
from nsmc.studies.sweep.spec import load_sweep, run_hash
from nsmc.studies.sweep.store import PointStore

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"

#: A cheap base: planar2 on a joint-space quintic (no IK), two controllers.
BASE = """
name = "base"
[robot]
name = "planar2"
[reference]
kind = "quintic"
start = [-0.5, 1.5]
goal = [0.0, 1.0]
move_time = 0.5
[simulation]
duration = {duration}
dt = 0.001
[initial]
offset = 0.05
[metrics]
t_start = 0.2

[[controllers]]
name = "neuro_sliding_mode"
label = "NSMC"
kd = [30.0, 1.8]
alpha = 5.0
ki = 0.01
gamma = 10.0
# eq24, the set this base was written with: in this 0.4 s window of a quintic's end the
# default q+a_cont set puts 5-34 % of joint 2's torque power above 25 Hz ("chattering")
inputs = "eq24"
bias = false

[[controllers]]
name = "computed_torque"
label = "CT"
kp = 400.0
kv = 40.0
"""


def write(folder: Path, sweep: str, duration: float = 0.6) -> Path:
    (folder / "base.toml").write_text(BASE.format(duration=duration))
    (folder / "s.toml").write_text('base = "base.toml"\n' + sweep)
    return folder / "s.toml"


def check_table(folder: Path, sweep) -> pd.DataFrame:
    """The table has every point exactly once, in order, and CSV and Parquet agree."""
    table = pd.read_parquet(folder / "sweep.parquet")
    assert list(table["hash"]) == [p.hash for p in sweep.points]
    assert table["hash"].is_unique
    csv = pd.read_csv(folder / "sweep.csv")
    assert list(csv["hash"]) == list(table["hash"])
    assert list(csv["status"]) == list(table["status"])
    assert len(list((folder / "points").glob("*.json"))) == len(sweep.points)
    return table


# --- the file --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[grid]\n"scenario.payload.mass" = [1.0]\n[gird]\n', r"s.toml: unknown key 'gird' in the top level \(did you mean grid"),
        (
            '[grid]\n"scenario.payload.mas" = [1.0]\n',
            r"s.toml: \[grid\] key 'scenario.payload.mas': no 'mas' .*did you mean mass",
        ),
        ('[grid]\n"simulation.dtt" = [1e-3]\n', r"no 'dtt' in \[simulation\] \(did you mean dt"),
        ('[grid]\n"controllers.NSM.kd" = [1.0]\n', r"no controller labelled 'NSM' \(did you mean NSMC"),
        ('[grid]\n"controllers.CT.kpp" = [1.0]\n', r"controller 'CT' has no parameter 'kpp' \(did you mean kp"),
        ('[grid]\n"controllers.CT.nominal.mass_scal" = [1.0]\n', r"no 'mass_scal' in a nominal model \(did you mean mass_scale"),
        ('[grid]\n"scenario.payload.mass" = []\n', r"\[grid\] 'scenario.payload.mass' lists no value"),
        ('[grid]\n"scenario.payload.mass" = 2.0\n', r"must be a list of values or a table"),
        ('[grid]\n"scenario.payload.mass" = { start = 0, stop = 1 }\n', r"needs start, stop and one of num, step"),
        ('[random]\ndraws = "3"\n"initial.offset" = { uniform = [0, 1] }\n', r"\[random\] draws must be an integer, got '3'"),
        ("[random]\ndraws = 3\n", r"\[random\] has draws but no key to draw"),
        ('[random]\ndraws = 3\n"initial.offset" = { uniform = [1, 0] }\n', r"uniform needs low < high"),
        (
            '[random]\ndraws = 3\n"initial.offset" = { unifrom = [0, 1] }\n',
            r"unknown distribution 'unifrom' \(did you mean uniform",
        ),
        (
            '[grid]\n"initial.offset" = [0.1]\n[random]\ndraws = 2\n"initial.offset" = { normal = [0, 1] }\n',
            r"both in \[grid\] and in \[random\]",
        ),
        ('keep = ["CT", "PD"]\n', r"keep names 'PD', which no base controller is labelled"),
        ('[set]\n"scenario.disturbances" = []\n', r"'disturbances' is a list of tables"),
        ('[set]\n"simulation.dt" = -1.0\n', r"s.toml: base base.toml with \[set\]: .*dt and duration must be positive"),
    ],
)
def test_bad_sweep_files_name_the_file_and_key(tmp_path, text, message):
    with pytest.raises(BadExperimentFile, match=message):
        load_sweep(write(tmp_path, text))


def test_cli_prints_one_line_for_a_bad_sweep_file(tmp_path, capsys):
    assert main(["sweep", str(write(tmp_path, '[grid]\n"initial.ofset" = [0.1]\n'))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nsmc: error: ") and "did you mean offset" in err and err.count("\n") == 1


def test_points_are_grid_times_draws_times_controllers(tmp_path):
    sweep = load_sweep(
        write(
            tmp_path,
            '[grid]\n"scenario.payload.mass" = { start = 0.0, stop = 1.0, step = 0.25 }\n'
            '"controllers.CT.kp" = [100.0, 400.0]\n'
            '[random]\ndraws = 3\nseed = 5\n"initial.offset" = { uniform = [0.0, 0.2] }\n',
        )
    )
    assert sweep.axes == ["scenario.payload.mass", "controllers.CT.kp", "initial.offset"]
    # 5 masses x 3 draws x (NSMC once: kp does not apply to it, CT twice)
    assert len(sweep.points) == 5 * 3 * 3
    nsmc = [p for p in sweep.points if p.controller == "NSMC"]
    assert {p.values["controllers.CT.kp"] for p in nsmc} == {None}
    assert sorted({p.values["scenario.payload.mass"] for p in sweep.points}) == [0.0, 0.25, 0.5, 0.75, 1.0]
    ct = next(p for p in sweep.points if p.controller == "CT" and p.values["controllers.CT.kp"] == 100.0)
    assert ct.doc["controllers"] == [{"name": "computed_torque", "label": "CT", "kp": 100.0, "kv": 40.0}]
    assert ct.doc["scenario"]["payload"]["mass"] == ct.values["scenario.payload.mass"]
    assert ct.doc["initial"]["offset"] == ct.values["initial.offset"]
    # the same draws for every grid point and controller (common random numbers)
    offsets = {p.draw: p.values["initial.offset"] for p in sweep.points}
    assert all(p.values["initial.offset"] == offsets[p.draw] for p in sweep.points)
    assert len(set(offsets.values())) == 3 and all(0.0 <= v <= 0.2 for v in offsets.values())
    assert len({p.hash for p in sweep.points}) == len(sweep.points)
    json.dumps([p.task() for p in sweep.points])  # plain data for the workers


def test_draws_follow_the_seed_and_hashes_the_resolved_run(tmp_path):
    draw = '[random]\ndraws = 4\nseed = {seed}\n"initial.offset" = {{ uniform = [0.0, 0.2] }}\n'
    a = load_sweep(write(tmp_path, draw.format(seed=1)))
    b = load_sweep(write(tmp_path, 'name = "other"\n' + draw.format(seed=1)))
    c = load_sweep(write(tmp_path, draw.format(seed=2)))
    assert [p.hash for p in a.points] == [p.hash for p in b.points]  # the sweep's name is not part of a run
    assert {p.hash for p in a.points}.isdisjoint(p.hash for p in c.points)
    assert run_hash(a.points[0].doc) == a.points[0].hash
    changed = json.loads(json.dumps(a.points[0].doc))
    changed["simulation"]["dt"] = 0.0005
    assert run_hash(changed) != a.points[0].hash


def test_added_controllers_and_the_shipped_studies_expand(tmp_path):
    sweep = load_sweep(
        write(
            tmp_path,
            'keep = ["CT", "SL"]\n[[controllers]]\nname = "slotine_li"\nlabel = "SL"\n[grid]\n"controllers.SL.gamma" = [0.0, 0.01]\n',
        )
    )
    assert [(p.controller, p.values["controllers.SL.gamma"]) for p in sweep.points] == [("CT", None), ("SL", 0.0), ("SL", 0.01)]
    payload = load_sweep(EXPERIMENTS / "sweep_payload.toml")
    assert len(payload.points) == 13 * 4 * 5
    assert {p.controller for p in payload.points} == {
        "NSMC",
        "NSMC (paper gains)",
        "CT nominal model",
        "CT+I nominal model",
        "Slotine-Li",
    }
    uncertainty = load_sweep(EXPERIMENTS / "sweep_uncertainty.toml")
    assert len(uncertainty.points) == 2 * 100 * 4
    cti = next(p for p in uncertainty.points if p.base == "compare_planar2_payload" and p.controller == "CT+I nominal model")
    assert cti.doc["controllers"][0]["nominal"]["random_error"] == 0.3
    gamma = load_sweep(EXPERIMENTS / "sweep_slotine_li_gamma.toml")
    assert len(gamma.points) == 8 * 2 * 2 and {p.controller for p in gamma.points} == {"Slotine-Li"}
    ct = next(p for p in uncertainty.points if p.base == "compare_ur5_payload" and p.controller == "CT nominal model")
    assert ct.doc["controllers"][0]["nominal"]["random_error"] == 0.3 and "seed" in ct.doc["controllers"][0]["nominal"]


def test_old_spellings_in_a_sweep_give_the_points_of_the_new_ones(tmp_path, capfd, monkeypatch):
    """lam/k of sliding mode and nominal = "exact": a notice naming the sweep file and key, and
    the points (documents and hashes) of the file written with the new spellings."""
    monkeypatch.setattr("nsmc.errors._SAID", set())
    smc = '[[controllers]]\nname = "sliding_mode"\nlabel = "SMC"\n{keys}\n'
    sweep = '[set]\n"controllers.CT.nominal" = "{nominal}"\n[grid]\n"controllers.SMC.{name}" = [10.0, 20.0]\n'
    old = load_sweep(write(tmp_path, smc.format(keys="k = 5.0") + sweep.format(nominal="exact", name="lam")))
    err = capfd.readouterr().err
    new = load_sweep(write(tmp_path, smc.format(keys="switching_gain = 5.0") + sweep.format(nominal="urdf", name="surface_rate")))
    assert [p.hash for p in old.points] == [p.hash for p in new.points]
    smc_doc = next(p.doc for p in new.points if p.controller == "SMC")["controllers"][0]
    assert smc_doc == {"name": "sliding_mode", "label": "SMC", "switching_gain": 5.0, "surface_rate": 10.0}
    s = tmp_path / "s.toml"
    assert err.splitlines() == [
        f"nsmc: warning: {s}: [[controllers]] entry 1: sliding_mode parameter 'k' is deprecated; write 'switching_gain'",
        f'nsmc: warning: {s}: [set] key \'controllers.CT.nominal\': "exact" is deprecated; write "urdf" (the URDF\'s own model)',
        f"nsmc: warning: {s}: [grid] key 'controllers.SMC.lam': sliding_mode parameter 'lam' is deprecated; write 'surface_rate'",
    ]
    with pytest.raises(BadExperimentFile, match="entry 1: 'k' is the old name of 'switching_gain'; give only 'switching_gain'"):
        load_sweep(write(tmp_path, smc.format(keys="k = 5.0\nswitching_gain = 5.0") + sweep.format(nominal="urdf", name="kd")))
    both = sweep.format(nominal="urdf", name="lam") + '"controllers.SMC.surface_rate" = [1.0]\n'
    with pytest.raises(
        BadExperimentFile, match=r"\[grid\] key 'controllers.SMC.surface_rate' and 'controllers.SMC.lam' name the same"
    ):
        load_sweep(write(tmp_path, smc.format(keys="") + both))


# --- one point, in this process ----------------------------------------------------------


def test_failed_points_come_back_as_rows(tmp_path):
    sweep = load_sweep(
        write(
            tmp_path, '[set]\n"simulation.saturate" = false\n[grid]\n"controllers.CT.kv" = [40.0, 5000.0, -1.0]\n', duration=0.3
        )
    )
    rows = {p.values["controllers.CT.kv"]: run_point(p.task()) for p in sweep.points if p.controller == "CT"}
    assert rows[40.0]["status"] == "ok" and rows[40.0]["metrics"]["rms_joint_error"][0] < 1e-2
    assert (
        rows[5000.0]["status"] == "diverged" and "diverg" in rows[5000.0]["error"]
    )  # kv T > 2, no saturation: the sampled loop is unstable
    assert rows[-1.0]["status"] == "error" and rows[-1.0]["metrics"] is None
    assert "base.toml: [[controllers]] 'CT': controller 'computed_torque': gain 'kv' must be positive" in rows[-1.0]["error"]


def test_a_batch_of_points_gives_the_rows_of_single_points(tmp_path):
    sweep = load_sweep(
        write(
            tmp_path,
            '[set]\n"simulation.saturate" = false\n[grid]\n"controllers.CT.kv" = [40.0, 5000.0, -1.0]\n'
            '"scenario.payload.mass" = [0.0, 0.5]\n',
            duration=0.3,
        )
    )
    tasks = [p.task() for p in sweep.points]
    arrived = []
    together = run_points(tasks, threads=2, done=arrived.append)
    alone = [run_point(task) for task in tasks]
    assert [r["hash"] for r in together] == [p.hash for p in sweep.points] and sorted(map(id, arrived)) == sorted(
        map(id, together)
    )
    timing = ("wall_s", "cpu_s", "reference_cached")
    for a, b in zip(together, alone):
        assert {k: v for k, v in a.items() if k not in (*timing, "metrics")} == {
            k: v for k, v in b.items() if k not in (*timing, "metrics")
        }
        if b["metrics"] is None:
            assert a["metrics"] is None
        else:
            drop = ("controller_us_per_step", "real_time_factor")  # the machine's, not the run's
            assert {k: v for k, v in a["metrics"].items() if k not in drop} == {
                k: v for k, v in b["metrics"].items() if k not in drop
            }
    assert {r["status"] for r in together} == {"ok", "diverged", "error"}


def test_points_go_out_in_batches():
    points = list(range(24))
    assert [len(b) for b in batches(points, 2)] == [3] * 8  # about four per worker thread
    assert sum(batches(list(range(1000)), 2), []) == list(range(1000))
    assert max(len(b) for b in batches(list(range(1000)), 2)) == MAX_BATCH_POINTS
    assert batches([], 2) == [] and batches([1], 8) == [[1]]


def test_a_few_points_run_in_this_process(tmp_path, capsys):
    file = write(tmp_path, '[grid]\n"scenario.payload.mass" = [0.0, 0.5]\n', duration=0.3)
    assert len(load_sweep(file).points) <= IN_PROCESS_POINTS
    assert main(["sweep", str(file), "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "in this process:" in out and "dask:" not in out
    assert "4 points: 0 already done (skipped), 4 run now, 0 failed" in out
    table = check_table(tmp_path / "out", load_sweep(file))
    assert set(table.status) == {"ok"} and table.worker.nunique() == 1
    assert main(["sweep", str(file), "--in-process", "--workers", "2"]) == 2
    assert "--in-process runs without Dask" in capsys.readouterr().err


# --- on a real LocalCluster --------------------------------------------------------------


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2, dashboard=None) as c:
        yield c


def test_a_small_sweep_on_a_local_cluster(tmp_path, client):
    assert len(client.scheduler_info()["workers"]) == 2
    assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
    sweep = load_sweep(
        write(
            tmp_path,
            '[grid]\n"scenario.payload.mass" = [0.0, 1.0]\n"controllers.CT.kp" = [400.0, -5.0]\n'
            '[random]\ndraws = 2\nseed = 3\n"initial.offset" = { uniform = [0.02, 0.08] }\n',
        )
    )
    outcome = run_sweep(sweep, tmp_path / "out", client)
    assert (outcome.total, outcome.skipped, outcome.ran) == (len(sweep.points), 0, len(sweep.points)) == (12, 0, 12)
    table = check_table(tmp_path / "out", sweep)
    for point, row in zip(sweep.points, table.itertuples()):
        assert (row.base, row.controller, row.draw, row.robot) == ("base", point.controller, point.draw, "planar2")
        assert row._7 == point.values["scenario.payload.mass"]  # column 'scenario.payload.mass'
        assert row._9 == pytest.approx(point.values["initial.offset"])
        if point.values["controllers.CT.kp"] == -5.0:
            assert row.status == "error" and "kp" in row.error
        else:
            assert row.status == "ok", row.error
            assert math.isfinite(row.rms_cartesian_error) and row.rms_joint_error_max < 0.05
            assert list(row.rms_joint_error) and row.rms_joint_error_max == max(row.rms_joint_error)
    assert outcome.failed == 4
    # the payload hurts the model-based law that does not know it
    ct = table[(table.controller == "CT") & (table.status == "ok")]
    assert (
        ct[ct["scenario.payload.mass"] == 1.0].rms_joint_error_max.min()
        > ct[ct["scenario.payload.mass"] == 0.0].rms_joint_error_max.max()
    )
    # a second run finds everything stored and runs nothing
    again = run_sweep(sweep, tmp_path / "out", client)
    assert (again.skipped, again.ran) == (12, 0)
    check_table(tmp_path / "out", sweep)


def test_the_cli_runs_on_an_existing_scheduler(tmp_path, client, capsys):
    file = write(tmp_path, '[grid]\n"scenario.payload.mass" = [0.0, 0.5]\n')
    address = client.scheduler.address
    assert main(["sweep", str(file), "--out", str(tmp_path / "out"), "--scheduler", address, "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"dask: {address}, 2 worker(s)" in out and "4 points: 0 already done (skipped), 4 run now, 0 failed" in out
    assert (tmp_path / "out" / "s_vs_mass.png").is_file() and (tmp_path / "out" / "sweep.toml").read_text() == file.read_text()
    check_table(tmp_path / "out", load_sweep(file))
    assert main(["sweep", str(file), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in capsys.readouterr().err


def test_a_killed_worker_loses_no_point_and_repeats_none(tmp_path):
    sweep = load_sweep(
        write(tmp_path, '[random]\ndraws = 12\nseed = 1\n"initial.offset" = { uniform = [0.02, 0.1] }\n', duration=1.5)
    )
    killed = {}
    with dask_client(workers=2, dashboard=None) as client:

        def kill_one(done, total, failed, ran, todo):
            if ran >= 2 and not killed:
                busy = {w: keys for w, keys in client.processing().items() if keys}
                worker = next(iter(busy))
                pids = client.run(os.getpid, workers=[worker])
                os.kill(pids[worker], signal.SIGKILL)  # no clean shutdown: the process just dies
                killed.update(worker=worker, keys=list(busy[worker]))

        outcome = run_sweep(sweep, tmp_path / "out", client, kill_one)
    assert killed["keys"], "the killed worker was running a point"
    assert outcome.ran == len(sweep.points) == 24 and outcome.failed == 0
    table = check_table(tmp_path / "out", sweep)
    assert set(table.status) == {"ok"}
    # every point once: the killed worker's batch ran again elsewhere, nothing it finished twice
    # (with batches the surviving worker may have run all 24, so which workers ran them is not asked)
    assert len(table) == 24 and table.point.is_unique and sorted(table.point) == list(range(24))


def test_the_records_a_ctrl_c_races_into_the_logs_are_dropped_and_nothing_else():
    """Two races a Ctrl-C can leave in the logs (seen in CI): a worker's heartbeat fails because
    its own connection pool is closing (or, once the Ctrl-C has reached it, any closed comm);
    distributed's sync() cancel callback reads its future before it is assigned. Those records
    are dropped; the same messages for any other cause, and every other record, are kept."""
    import logging

    from distributed.comm.core import CommClosedError

    from nsmc.studies.sweep.run import ShutdownRaces

    def record(message: str, cause: BaseException | None) -> logging.LogRecord:
        info = (type(cause), cause, None) if cause else None
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, message, None, info)

    heartbeat = "Failed to communicate with scheduler during heartbeat."
    keep = ShutdownRaces().filter
    assert not keep(record(heartbeat, CommClosedError("ConnectionPool closing.")))
    assert keep(record(heartbeat, CommClosedError("in <TCP (closed)>: Stream is closed")))
    assert keep(record(heartbeat, OSError("connection refused")))
    assert keep(record("Compute Failed", CommClosedError("ConnectionPool closing.")))
    assert keep(record(heartbeat, None))
    cancel = "Exception in callback functools.partial(<function sync.<locals>.cancel at 0x7f1fa84cb1a0>)"
    unbound = NameError("cannot access free variable 'future' where it is not associated with a value in enclosing scope")
    assert not keep(record(cancel, unbound))
    assert keep(record(cancel, RuntimeError("IOLoop is closed")))
    assert keep(record("Exception in callback functools.partial(<function other at 0x1>)", unbound))
    # once the Ctrl-C has reached the worker, a heartbeat whose stream the shutdown closed is its race too
    from nsmc.studies.sweep import run

    run._INTERRUPTED.set()
    try:
        assert not keep(record(heartbeat, CommClosedError("in <TCP (closed)>: Stream is closed")))
        assert keep(record(heartbeat, OSError("connection refused")))
    finally:
        run._INTERRUPTED.clear()


def test_an_interrupted_sweep_resumes(tmp_path):
    file = write(tmp_path, '[random]\ndraws = 20\nseed = 2\n"initial.offset" = { uniform = [0.02, 0.1] }\n', duration=1.5)
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "nsmc.cli",
        "sweep",
        str(file),
        "--out",
        str(out),
        "--workers",
        "2",
        "--dashboard",
        "none",
        "--no-plots",
    ]
    # A session of its own, so SIGINT can go to the whole process group as a terminal's Ctrl-C does.
    proc = subprocess.Popen(
        command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 90
    while len(list((out / "points").glob("*.json"))) < 4 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # driver and worker processes alike
    stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr  # the workers ignore it; the driver shuts the cluster down
    stored = len(list((out / "points").glob("*.json")))
    sweep = load_sweep(file)
    assert 4 <= stored < len(sweep.points) == 40
    assert f"interrupted: {stored} of 40 points stored" in stdout
    partial = pd.read_parquet(out / "sweep.parquet")  # the table of what is done, written on the way out
    assert len(partial) == stored and partial["hash"].is_unique
    before = PointStore(out).done()

    command[command.index("none")] = "127.0.0.1:0"  # this time with the dashboard, on a free loopback port
    rerun = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert re.search(r"dask: local cluster on 127.0.0.1, 2 worker\(s\), dashboard http://127.0.0.1:\d+/status", rerun.stdout)
    assert f"40 points: {stored} already done (skipped), {40 - stored} run now, 0 failed" in rerun.stdout
    table = check_table(out, sweep)
    assert set(table.status) == {"ok"}
    # the points done before the interrupt were not run again: their stored rows are unchanged
    rows = PointStore(out).done()
    assert all(rows[h] == row for h, row in before.items())


def test_an_interrupted_in_process_sweep_keeps_its_finished_points(tmp_path):
    file = write(tmp_path, '[random]\ndraws = 20\nseed = 2\n"initial.offset" = { uniform = [0.02, 0.1] }\n', duration=1.5)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "nsmc.cli", "sweep", str(file), "--out", str(out), "--in-process", "--no-plots"]
    proc = subprocess.Popen(
        command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 90
    while len(list((out / "points").glob("*.json"))) < 4 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "in this process: " in stdout
    stored = len(list((out / "points").glob("*.json")))
    assert 4 <= stored < 40 and f"interrupted: {stored} of 40 points stored" in stdout
    assert len(pd.read_parquet(out / "sweep.parquet")) == stored
    rerun = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"40 points: {stored} already done (skipped), {40 - stored} run now, 0 failed" in rerun.stdout
    assert set(check_table(out, load_sweep(file)).status) == {"ok"}
