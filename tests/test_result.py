"""Results: the save/load round trip, and clear BadResults for broken results folders."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import nsmc
from nsmc.errors import BadResults
from nsmc.results.result import ARRAYS, FORMAT_VERSION, Result
from nsmc.sim.reference import PAPER_CIRCLE


@pytest.fixture(scope="module")
def run() -> tuple[Result, dict]:
    robot = nsmc.load_robot("planar2")
    ref = nsmc.circle(robot, duration=1.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    q0 = ref.q[0] + 0.1
    result = nsmc.simulate(robot, nsmc.make_controller("computed_torque", kp=100.0), ref, q0)
    return result, nsmc.compute_metrics(result, nsmc.MetricOptions(t_start=0.5))


@pytest.fixture()
def saved(run, tmp_path) -> Path:
    result, metrics = run
    folder = tmp_path / "run"
    result.save(folder, metrics, experiment_text="# the resolved experiment\n")
    return folder


def test_round_trip(run, saved):
    result, metrics = run
    assert {p.name for p in saved.iterdir()} == {"arrays.npz", "meta.json", "metrics.json", "experiment.toml"}
    loaded = Result.load(saved)
    for name in ARRAYS:
        original, back = getattr(result, name), getattr(loaded, name)
        assert back.dtype == original.dtype and back.shape == original.shape, name
        np.testing.assert_array_equal(back, original, err_msg=name)
    # meta is plain JSON: it comes back equal (the format version is the file's, not the run's)
    assert loaded.meta == json.loads(json.dumps(result.meta))
    assert loaded.meta["controller"]["name"] == "computed_torque" and loaded.meta["controller"]["kp"] == 100.0
    assert loaded.meta["robot"]["name"] == "planar2" and loaded.partial is False
    on_disk = json.loads((saved / "meta.json").read_text())
    assert on_disk["format_version"] == FORMAT_VERSION
    assert json.loads((saved / "metrics.json").read_text()) == json.loads(json.dumps(metrics))
    assert (saved / "experiment.toml").read_text() == "# the resolved experiment\n"
    # Metrics are a function of the Result only: the same from the loaded copy.
    again = nsmc.compute_metrics(loaded, nsmc.MetricOptions(t_start=0.5))
    for key in ("rms_joint_error", "max_joint_error", "rms_cartesian_error", "torque_energy", "torque_hf_fraction"):
        assert again[key] == metrics[key], key


def test_partial_result_round_trips_as_partial(run, tmp_path):
    result, _ = run
    part = result.truncated(100)
    part.save(tmp_path / "part")
    loaded = Result.load(tmp_path / "part")
    assert loaded.partial and loaded.t.size == 100
    assert not (tmp_path / "part" / "metrics.json").exists()


def test_corrupted_arrays(saved):
    (saved / "arrays.npz").write_bytes(b"PK\x03\x04 this is not a zip archive at all")
    with pytest.raises(BadResults, match=r"arrays\.npz: corrupted") as info:
        Result.load(saved)
    assert str(saved) in str(info.value)


def test_truncated_arrays(saved):
    data = (saved / "arrays.npz").read_bytes()
    (saved / "arrays.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(BadResults, match=r"arrays\.npz: corrupted"):
        Result.load(saved)


def test_missing_array(run, saved):
    result, _ = run
    arrays = {name: getattr(result, name) for name in ARRAYS if name != "tau_cmd"}
    np.savez_compressed(saved / "arrays.npz", **arrays)
    with pytest.raises(BadResults, match=r"arrays\.npz: array 'tau_cmd' is missing"):
        Result.load(saved)


def test_arrays_of_different_lengths(run, saved):
    result, _ = run
    arrays = {name: getattr(result, name) for name in ARRAYS}
    arrays["tau"] = arrays["tau"][:-5]
    np.savez_compressed(saved / "arrays.npz", **arrays)
    with pytest.raises(BadResults, match=r"array 'tau' has shape \(\d+, 2\), expected \(\d+, 2\)"):
        Result.load(saved)


def test_missing_arrays_file(saved):
    (saved / "arrays.npz").unlink()
    with pytest.raises(BadResults, match=r"arrays\.npz is missing"):
        Result.load(saved)


def test_missing_meta(saved):
    (saved / "meta.json").unlink()
    with pytest.raises(BadResults, match=r"not a results folder \(no meta\.json\)") as info:
        Result.load(saved)
    assert str(saved) in str(info.value)


def test_corrupted_meta(saved):
    (saved / "meta.json").write_text('{"format_version": 1, "robot": ')
    with pytest.raises(BadResults, match=r"meta\.json: corrupted"):
        Result.load(saved)


def test_meta_that_is_not_an_object(saved):
    (saved / "meta.json").write_text("[1, 2, 3]")
    with pytest.raises(BadResults, match=r"meta\.json: corrupted \(a JSON object expected, got list\)"):
        Result.load(saved)


@pytest.mark.parametrize("version", [FORMAT_VERSION + 1, 0, "1", None])
def test_wrong_format_version(saved, version):
    meta = json.loads((saved / "meta.json").read_text())
    if version is None:
        del meta["format_version"]
    else:
        meta["format_version"] = version
    (saved / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(BadResults, match=rf"results format version {version!s}, this nsmc reads version {FORMAT_VERSION}"):
        Result.load(saved)


def test_not_a_folder(tmp_path):
    with pytest.raises(BadResults, match="no meta.json"):
        Result.load(tmp_path / "nowhere")


def test_errors_are_nsmc_errors(saved, tmp_path):
    """The CLI turns NsmcError into one line and exit 2: BadResults must be one."""
    shutil.rmtree(saved)
    with pytest.raises(nsmc.NsmcError):
        Result.load(saved)
