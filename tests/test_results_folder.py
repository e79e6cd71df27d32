"""nsmc.write_results: the results folder as `nsmc run` writes it, from Python; shipped
experiments by name; replay.html of a robot built in memory."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pinocchio as pin
import pytest

import nsmc
from nsmc.errors import BadExperimentFile
from nsmc.experiment.experiment import EXPERIMENTS_DIR, find_experiment, shipped_experiments
from nsmc.results.output import slug
from nsmc.viewer.replay import write_replay
from nsmc.viewer.scene import robot_of, tracks_for


def test_shipped_experiments_are_found_by_name_and_user_files_by_path(tmp_path, monkeypatch):
    assert find_experiment("paper_theorem1") == EXPERIMENTS_DIR / "paper_theorem1.toml"
    assert find_experiment("paper_theorem1.toml") == EXPERIMENTS_DIR / "paper_theorem1.toml"
    assert "compare_planar2_payload" in shipped_experiments()
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "paper_theorem1.toml"
    mine.write_text("")
    assert find_experiment("paper_theorem1.toml") == Path("paper_theorem1.toml")  # the user's file wins
    with pytest.raises(BadExperimentFile, match=r"paper_theorm1: no such file, and no shipped experiment .*paper_theorem1"):
        find_experiment("paper_theorm1")


def test_write_results_writes_the_folder_nsmc_run_writes(tmp_path):
    experiment = nsmc.load_experiment("paper_computed_torque")
    experiment = dataclasses.replace(experiment, duration=0.3)
    runs = nsmc.run_experiment(experiment)
    folder = nsmc.write_results(tmp_path / "out", runs, experiment)
    run_folder = folder / slug(runs[0].label)
    assert {p.name for p in folder.iterdir()} >= {"metrics.csv", "metrics.md", "experiment.toml", "replay.html"}
    assert (run_folder / "torques.png").is_file() and (run_folder / "meta.json").is_file()
    with pytest.raises(nsmc.NsmcError, match="exists"):
        nsmc.write_results(tmp_path / "out", runs, experiment)
    nsmc.write_results(tmp_path / "out", runs, experiment, plots=False, html=False, overwrite=True)
    assert not (folder / "replay.html").exists() and not list(folder.glob("*/torques.png"))


def test_replay_of_a_robot_in_memory_draws_its_simple_geometry(tmp_path):
    robot = nsmc.Robot.from_model(pin.buildSampleModelManipulator(), "effector_body")
    q0 = robot.neutral()
    ref = nsmc.quintic(robot, q0, q0 + 0.2, 0.1, 0.2, 1e-3)
    result = nsmc.simulate(robot, nsmc.make_controller("computed_torque"), ref, q0, options=nsmc.SimOptions(saturate=False))
    path, warnings = write_replay(tmp_path / "replay.html", tracks_for([("ct", result)], [robot]), "in memory")
    assert warnings == [] and path.stat().st_size > 10_000
    result.save(tmp_path / "run")
    assert json.loads((tmp_path / "run" / "meta.json").read_text())["robot"]["urdf"] == "in-memory model"
    with pytest.raises(nsmc.NsmcError, match="was a model in memory"):  # nsmc view of it: said, not guessed
        robot_of(nsmc.Result.load(tmp_path / "run"))
