"""The default experiment of ``nsmc run --robot`` and the gains from the model behind it."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import nsmc
from nsmc.control import auto_gains
from nsmc.results.status import run_status
from nsmc.studies import default_experiment as dx
from nsmc.studies.experiment import load_experiment, parse_experiment, run_experiment


def _jury_growth(a: float, b: float, steps: int = 4000) -> float:
    """|state| after ``steps`` of the sampled joint loop with the Adaline (the module's model)."""
    M = np.array([[1 - a, 1.0], [-b, 1.0]])
    return float(np.linalg.norm(np.linalg.matrix_power(M, steps) @ np.array([1.0, 0.0])))


@pytest.mark.parametrize("a", [0.035, 0.35, 0.7])
def test_the_learning_rate_bound_is_the_sampled_loops_stability_edge(a):
    """b < a (Γ X² T < K_d) is where the sampled loop stops being stable, as derived."""
    assert _jury_growth(a, 0.9 * a) < 1e-3
    assert _jury_growth(a, 1.1 * a) > 1e3
    kd = np.array([30.0, 1.8])
    gamma = auto_gains.learning_rate(kd, x2=250.0, dt=1e-3, margin=1.0)
    np.testing.assert_allclose(gamma * 250.0 * 1e-3, kd)  # exactly at b = a for X² = 250


def test_poles_keep_the_coupled_velocity_loop_at_the_target_rate():
    robot = nsmc.load_robot("ur5")
    q = robot.neutral() + 0.4
    alpha, omega = auto_gains.poles(robot, q, 1e-3)
    H = auto_gains.joint_inertia(robot, q)
    rho = np.max(np.real(np.linalg.eigvals(np.linalg.solve(H, omega * np.diag(np.diag(H))))))
    assert rho * 1e-3 == pytest.approx(auto_gains.RHO_T)
    assert omega / alpha == pytest.approx(auto_gains.POLE_RATIO)


def test_the_planar_arm_gets_a_circle_through_its_end_effector_and_the_file_runs_what_was_run(tmp_path):
    doc = dx.build_doc("planar2", duration=2.0)
    spec = doc["reference"]
    assert spec["kind"] == "circle" and spec["radius"] >= dx.RADIUS_MIN and spec["plane"] == "xy"
    robot = nsmc.load_robot("planar2")
    start = np.array(spec["centre"]) + [spec["radius"], 0.0, 0.0]
    np.testing.assert_allclose(dx.ee_position(robot, np.array(spec["posture"])), start, atol=1e-6)
    nsmc_gains = doc["controllers"][0]
    assert nsmc_gains["name"] == "neuro_sliding_mode" and {"kd", "alpha", "ki", "gamma"} <= set(nsmc_gains)
    assert tomllib.loads(dx.to_toml(doc)) == doc  # what --write-experiment saves is the document that runs
    runs = run_experiment(parse_experiment(doc, tmp_path / "x.toml"))
    assert [run_status(r.metrics, r.error) for r in runs] == ["ok", "ok"]


def test_an_arm_that_cannot_move_horizontally_gets_a_multisine():
    spec = dx.reference_spec(nsmc.load_robot("planar2_vertical"), duration=1.0)  # moves in the x-z plane
    assert spec["kind"] == "multisine" and spec["frequencies"] == [1 / dx.PERIOD]


def test_nsmc_run_robot_writes_the_experiment_and_the_file_reproduces_the_run(tmp_path):
    written = tmp_path / "planar2_default.toml"
    cmd = [sys.executable, "-m", "nsmc.cli", "run", "--robot", "planar2", "--no-plots", "--no-html", "--quiet"]
    first = subprocess.run(
        [*cmd, "--write-experiment", str(written), "--out", str(tmp_path / "a")], capture_output=True, text=True
    )
    assert first.returncode == 0, first.stderr
    assert "NSMC gains: alpha = " in first.stdout and "gamma = " in first.stdout
    again = subprocess.run(
        [
            sys.executable,
            "-m",
            "nsmc.cli",
            "run",
            str(written),
            "--no-plots",
            "--no-html",
            "--quiet",
            "--out",
            str(tmp_path / "b"),
        ],
        capture_output=True,
        text=True,
    )
    assert again.returncode == 0, again.stderr
    for label in ("NSMC", "CT"):
        a, b = (json.loads((tmp_path / d / label / "metrics.json").read_text()) for d in "ab")
        for timing in ("controller_us_per_step", "real_time_factor"):  # wall-clock
            a.pop(timing), b.pop(timing)
        assert a == b
    both = subprocess.run([*cmd, str(written)], capture_output=True, text=True)
    assert both.returncode == 2 and "not both" in both.stderr


#: example-robot-data arms by name, each loaded and run 1 s with gains from the model
ARMS = ["ur3", "ur5", "ur10", "panda", "kinova", "double_pendulum", "double_pendulum_continuous"]


@pytest.mark.parametrize("name", ARMS)
def test_every_catalogue_arm_runs_with_gains_from_the_model(name, tmp_path):
    doc = dx.build_doc(name, duration=1.0)
    doc["metrics"] = {"t_start": 0.5}
    runs = run_experiment(parse_experiment(doc, tmp_path / "x.toml"))
    assert [(r.label, run_status(r.metrics, r.error)) for r in runs] == [("NSMC", "ok"), ("CT", "ok")]


def test_load_experiment_reads_a_written_default(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text(dx.to_toml(dx.build_doc("planar2", duration=0.5)))
    assert load_experiment(path).robot.name == "planar2"


def test_a_sub_chain_default_experiment_keeps_its_chain(tmp_path):
    """--robot with --chain: the document's [robot] carries the chain, so the written file
    (and a sweep worker) rebuilds the same 7-joint arm."""
    chain = "torso..left_wrist"
    doc = dx.build_doc("baxter", chain=chain, duration=1.0)
    assert doc["robot"] == {"name": "baxter", "chain": chain} and doc["name"] == "baxter_left_wrist_default"
    path = tmp_path / "baxter_arm.toml"
    path.write_text(dx.to_toml(doc))
    experiment = load_experiment(path)
    assert experiment.robot.n == 7 and experiment.robot.ee_frame == "left_wrist" and experiment.robot.chain == chain
