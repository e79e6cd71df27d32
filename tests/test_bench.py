"""nsmc bench: a tiny configuration runs and writes its table and figure; generated chains
have n joints and consistent dynamics; bad options are one-line errors."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from nsmc.errors import BadParameter
from nsmc.robots.chain import chain_robot, chain_urdf
from nsmc.studies import bench

REPO = Path(__file__).resolve().parents[1]
TINY = bench.BenchOptions(
    robots=("planar2", "chain3"), controllers=("nsmc", "ct"), integrators=("rk4",), reps=1, duration=0.05, peers=False
)


@pytest.fixture(scope="module")
def rows():
    return bench.run_bench(TINY, report=lambda line: None)


def test_bench_times_every_configuration(rows):
    assert [(r.robot, r.controller, r.integrator, r.plant, r.engine) for r in rows] == [
        (robot, law, "rk4", "pinocchio", engine)
        for robot in ("planar2", "chain3")
        for law in ("nsmc", "ct")
        for engine in ("python", "compiled")
    ]
    for r in rows:
        assert r.steps == 50 and r.reps == 1
        assert r.total > 0 and r.ctrl > 0 and r.plant_us > 0 and r.floor > 0 and r.peak_mib > 0
        assert r.ctrl + r.plant_us < r.total  # the split never exceeds the whole
        assert r.rtf == pytest.approx(0.05 / (r.total * 1e-6 * 50), rel=0.05)  # CPU time
        assert r.rtf_wall <= 1.05 * r.rtf  # a process never gets more CPU than wall time


def test_the_python_step_row_moves_the_robot_exactly_as_the_native_one():
    options = bench.BenchOptions(robots=("planar2",), controllers=("nsmc",), integrators=("rk4",), reps=1, duration=0.05)
    rows = {r.plant: r for r in bench.run_bench(options, report=lambda line: None) if r.engine == "python"}
    assert {"pinocchio", "pinocchio-py", "mujoco"} <= set(rows)
    assert rows["pinocchio"].dq_vs_pinocchio is None
    assert rows["pinocchio-py"].dq_vs_pinocchio == 0.0  # bit for bit, over the whole closed loop
    assert rows["mujoco"].dq_vs_pinocchio < 1e-12


def test_the_compiled_rows_move_the_robot_as_the_python_loop_and_share_its_floor(rows):
    by_key = {(r.robot, r.controller, r.engine): r for r in rows}
    for robot, law, _ in [k for k in by_key if k[2] == "compiled"]:
        compiled, python = by_key[(robot, law, "compiled")], by_key[(robot, law, "python")]
        assert compiled.dq_vs_pinocchio is not None and compiled.dq_vs_pinocchio < 1e-12
        assert python.dq_vs_pinocchio is None and compiled.substeps == python.substeps
        assert compiled.ctrl + compiled.plant_us < compiled.total


def test_every_bench_law_runs_in_both_engines():
    options = bench.BenchOptions(
        robots=("planar2",), controllers=bench.CONTROLLERS, integrators=("rk4",), reps=1, duration=0.05, peers=False
    )
    rows = bench.run_bench(options, report=lambda line: None)
    assert sorted((r.controller, r.engine) for r in rows) == sorted((c, e) for c in bench.CONTROLLERS for e in bench.ENGINES)
    assert all(r.dq_vs_pinocchio < 1e-12 for r in rows if r.engine == "compiled")


def test_bench_writes_csv_markdown_and_the_figure(rows, tmp_path):
    paths = bench.write(rows, tmp_path / "bench")
    assert [p.name for p in paths] == ["bench.csv", "bench.md", "bench_vs_n.png"]
    with open(paths[0], newline="") as f:
        table = list(csv.reader(f))
    assert tuple(table[0]) == bench.HEADER
    assert len(table) == 1 + len(rows)
    assert {"µs/step" in h for h in table[0]} == {True, False}
    markdown = paths[1].read_text().splitlines()
    assert markdown[0].startswith("| robot | n | controller |") and len(markdown) == 2 + len(rows)
    assert paths[2].stat().st_size > 10_000


@pytest.mark.parametrize("n", [1, 3, 16])
def test_chain_has_n_joints_and_consistent_dynamics(n, tmp_path):
    robot = chain_robot(n, tmp_path)
    assert robot.n == robot.nq == n and robot.ee_frame == "tool" and not robot.warnings
    q = np.random.default_rng(n).uniform(-1, 1, n)
    v = np.random.default_rng(n + 1).uniform(-1, 1, n)
    H = pin.crba(robot.model, robot.data, q)
    H = np.triu(H) + np.triu(H, 1).T
    assert np.all(np.linalg.eigvalsh(H) > 0)
    tau = np.linspace(-1, 1, n)
    a = pin.aba(robot.model, robot.data, q, v, tau)
    np.testing.assert_allclose(H @ a + pin.nonLinearEffects(robot.model, robot.data, q, v), tau, atol=1e-10)
    # stretched out along x: the tool sits at n link lengths
    np.testing.assert_allclose(robot.ee_position(np.zeros(n)), [0.3 * n, 0, 0], atol=1e-12)
    assert np.isclose(sum(robot.masses.values()), n)


def test_bad_chain_and_bench_options_are_errors():
    with pytest.raises(BadParameter, match="1 to 256 joints"):
        chain_urdf(0)
    with pytest.raises(BadParameter, match="unknown robot 'pandaa'.*did you mean panda"):
        bench.BenchOptions(robots=("pandaa",))
    with pytest.raises(BadParameter, match="unknown integrator 'rk45'"):
        bench.BenchOptions(integrators=("rk45",))
    with pytest.raises(BadParameter, match="unknown engine 'jit'"):
        bench.BenchOptions(engines=("jit",))


def test_growth_exponent_of_a_linear_cost_is_one():
    rows = [
        bench.Row(f"chain{n}", n, "nsmc", "rk4", "pinocchio", 1, 1, 1, 1.0, 0.0, 3.0 * n, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0)
        for n in (2, 4, 8)
    ]
    assert [round(e, 12) for _, _, e in bench.growth_exponents(rows)] == [1.0, 1.0]


def test_cli_bench_writes_the_folder_and_rejects_bad_input(tmp_path):
    def run(*args):
        return subprocess.run(
            [sys.executable, "-m", "nsmc.cli", "bench", *args], cwd=REPO, capture_output=True, text=True, timeout=120
        )

    out = tmp_path / "b"
    proc = run(
        "--robots",
        "chain2",
        "--controllers",
        "ct",
        "--integrators",
        "euler",
        "--reps",
        "1",
        "--duration",
        "0.02",
        "--no-peers",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    assert "| chain2 | 2 | ct | euler | pinocchio | python | 1 | 20 | 1 |" in proc.stdout
    assert "| chain2 | 2 | ct | euler | pinocchio | compiled | 1 | 20 | 1 |" in proc.stdout
    assert (out / "bench.csv").is_file() and (out / "bench_vs_n.png").is_file()
    proc = run("--robots", "ur6", "--out", str(out))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()] and "unknown robot 'ur6'" in proc.stderr


def test_batch_rows_time_whole_runs_on_the_batch_entry_point(tmp_path):
    from nsmc.studies import bench_batch
    from nsmc.studies.batch import cores

    options = bench.BenchOptions(robots=("planar2",), controllers=("nsmc", "ct"), integrators=("rk4",), reps=2, duration=0.05)
    rows = bench_batch.run_batch_bench(options, report=lambda line: None)
    assert [(r.robot, r.controller) for r in rows] == [("planar2", "nsmc"), ("planar2", "ct")]
    for r in rows:
        assert r.reps == 2 and r.duration == pytest.approx(0.05) and r.status != "error" and r.engine
        assert r.cpu_s > 0 and r.runs_per_cpu_s == pytest.approx(1 / r.cpu_s) and r.runs_per_wall_s > 0
        assert r.threads == cores()
    paths = bench_batch.write(rows, tmp_path)
    lines = (tmp_path / "batch.md").read_text().splitlines()
    assert [p.name for p in paths] == ["batch.csv", "batch.md"] and len(lines) == 4 and "runs per CPU second" in lines[0]
