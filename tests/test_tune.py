"""nsmc tune (nsmc.studies.tune): a small tune end to end, its reproduction by `nsmc run`,
resuming after Ctrl-C, the same budget for every law, and refusals of bad [tune] keys."""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytest.importorskip("optuna")

from nsmc.cli import main
from nsmc.control.gain_rule import matched_gains
from nsmc.experiment.experiment import EXPERIMENTS_DIR
from nsmc.studies import tune as tuning

ROOT = Path(__file__).resolve().parent.parent

#: planar2 on the paper circle for 1 s: two laws, two tuning draws and one held out (with a
#: disturbance list: tuned.toml writes it, and CT's table-valued nominal model, as TOML)
SMALL = """
name = "small"
[robot]
name = "planar2"
[reference]
kind = "circle"
preset = "paper"
posture = [-0.5, 1.5]
[simulation]
duration = 1.0
dt = 0.001
[initial]
offset = 0.1
[scenario.payload]
mass = 1.0
[scenario.sensing]
q_noise = 1e-6
seed = 1
[metrics]
t_start = 0.5
[tune]
trials = 5
seed = 3
# the first box only: a law whose best sits at a bound would widen and take more trials than the
# counts below (widening has its own tests, tests/test_tune_box.py)
widenings = 0
[[tune.draws]]
label = "1 kg"
[[tune.draws]]
label = "2 kg"
scenario = { payload = { mass = 2.0 }, sensing = { seed = 2 } }
[[tune.held_out]]
label = "3 kg"
scenario = { payload = { mass = 3.0 }, sensing = { seed = 7 }, disturbances = [{ magnitude = [0.5, 0.1], t_on = 0.7 }] }
[[controllers]]
name = "computed_torque"
label = "CT"
nominal = { payload = { mass = 1.5 } }
[[controllers]]
name = "pd_gravity"
label = "PD + g"
"""
LAWS = ("CT", "PD + g")


def _write(folder: Path, text: str = SMALL, name: str = "small.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _worst_joint(row: dict[str, str], metric: str = "rms_joint_error") -> float:
    return max(float(v) for k, v in row.items() if k.startswith(f"{metric}["))


@pytest.fixture(scope="module")
def small_tune(tmp_path_factory):
    """The small tune, run once by the command line: (its file, its results folder)."""
    here = tmp_path_factory.mktemp("tune")
    path = _write(here)
    out = here / "out"
    assert main(["tune", str(path), "--out", str(out), "--quiet"]) == 0
    return path, out


def test_a_small_tune_writes_every_output(small_tune):
    _, out = small_tune
    for name in ("study.journal", "tuned.toml", "tune.md", "tune.csv", "runs.md", "trials.csv", "convergence.png", "meta.json"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "meta.json").read_text())
    assert meta["objective"] == "rms_joint_error" and "worst joint" in meta["objective_text"]
    assert meta["wall_s"] > 0 and meta["trials_wall_s"] > 0
    table = (out / "tune.md").read_text()
    assert "| law |" in table and "tuned tune status" in table and "Objective: worst joint's RMS" in table
    runs = (out / "runs.md").read_text()
    assert "| run | status |" in runs and "held-out: 3 kg: CT" in runs


def test_every_law_gets_the_same_number_of_trials(small_tune):
    _, out = small_tune
    trials = _csv(out / "trials.csv")
    counts = {law: sum(row["law"] == law for row in trials) for law in LAWS}
    assert counts == dict.fromkeys(LAWS, 5)
    meta = json.loads((out / "meta.json").read_text())
    assert {law: meta["laws"][law]["trials"] for law in LAWS} == dict.fromkeys(LAWS, 5)
    first = [row for row in trials if row["trial"] == "0"]  # trial 0 of every law: the matched gains
    assert all(float(v) == 1.0 for row in first for k, v in row.items() if k.startswith("x ") and v)


def test_nsmc_run_of_the_written_file_reproduces_the_best_trial(small_tune, tmp_path):
    _, out = small_tune
    tuned = out / "tuned.toml"
    doc = tomllib.loads(tuned.read_text())
    assert doc["output"]["folder"] == "results/small_tuned"
    assert "tune" not in doc and [c["label"] for c in doc["cases"]] == ["tune: 1 kg", "tune: 2 kg", "held-out: 3 kg"]
    assert main(["run", str(tuned), "--out", str(tmp_path / "run"), "--no-plots", "--no-html", "--quiet"]) == 0
    runs = {row["run"]: row for row in _csv(tmp_path / "run" / "metrics.csv")}
    trials = _csv(out / "trials.csv")
    summary = {row["law"]: row for row in _csv(out / "tune.csv")}
    for law in LAWS:
        best = int(summary[law]["best trial"])
        trial = next(row for row in trials if row["law"] == law and int(row["trial"]) == best)
        tuned_value = max(_worst_joint(runs[f"tune: {d}: {law}"]) for d in ("1 kg", "2 kg"))
        assert tuned_value == float(trial["value"]) == float(summary[law]["tuned tune"])  # bit for bit
        assert _worst_joint(runs[f"held-out: 3 kg: {law}"]) == float(summary[law]["tuned held-out"])
        assert summary[law]["tuned tune status"] == "ok" and trial["feasible"] == "1"


def test_the_best_trial_is_feasible_and_no_worse_than_the_matched_gains(small_tune):
    _, out = small_tune
    for row in _csv(out / "tune.csv"):
        if row["matched tune status"] == "ok":
            assert float(row["tuned tune"]) <= float(row["matched tune"])


def _trial_values(out: Path) -> list[tuple[str, str, str]]:
    return [(row["law"], row["trial"], row["value"]) for row in _csv(out / "trials.csv")]


def test_an_interrupted_tune_resumes_to_the_budget_and_the_same_result(small_tune, tmp_path, monkeypatch, capsys):
    path, uninterrupted = small_tune
    out = tmp_path / "out"
    real = tuning._evaluate
    calls = {"n": 0}

    def ctrl_c_at_the_seventh_call(cases, reference):  # CT's 5 trials, PD + g's first, then Ctrl-C
        calls["n"] += 1
        if calls["n"] == 7:
            raise KeyboardInterrupt
        return real(cases, reference)

    monkeypatch.setattr(tuning, "_evaluate", ctrl_c_at_the_seventh_call)
    assert main(["tune", str(path), "--out", str(out), "--quiet"]) == 130
    assert "the same command resumes" in capsys.readouterr().err
    assert not (out / "tuned.toml").exists()
    monkeypatch.setattr(tuning, "_evaluate", real)

    optuna = pytest.importorskip("optuna")
    storage = tuning.open_storage(out)
    done = {law: len(tuning._complete(optuna.load_study(study_name=law, storage=storage))) for law in LAWS}
    assert done == {"CT": 5, "PD + g": 1}

    assert main(["tune", str(path), "--out", str(out), "--quiet"]) == 0
    assert "resuming the study" in capsys.readouterr().out
    meta = json.loads((out / "meta.json").read_text())
    assert meta["resumed"] and {law: meta["laws"][law]["trials"] for law in LAWS} == dict.fromkeys(LAWS, 5)
    # the trial cut short is not counted, and every trial is the one an uninterrupted tune made
    assert _trial_values(out) == _trial_values(uninterrupted)
    assert (out / "tuned.toml").read_text() == (uninterrupted / "tuned.toml").read_text()


def test_a_tune_on_a_dask_cluster_gives_the_same_gains_and_tables(small_tune, tmp_path, capsys):
    """--workers: each trial's batch is a task on a local cluster, the laws side by side; every
    law's trials stay in order, so the study, the best gains and the tables are the ones of the
    in-process tune."""
    path, here = small_tune
    out = tmp_path / "dask"
    assert main(["tune", str(path), "--out", str(out), "--quiet", "--workers", "1", "--dashboard", "none"]) == 0
    assert "dask: local cluster on 127.0.0.1, 1 worker(s)" in capsys.readouterr().out
    assert (out / "tuned.toml").read_text() == (here / "tuned.toml").read_text()
    timing = {"wall_s", "cpu_s"}
    strip = [{k: v for k, v in row.items() if k not in timing} for row in _csv(here / "trials.csv")]
    assert [{k: v for k, v in row.items() if k not in timing} for row in _csv(out / "trials.csv")] == strip
    assert (out / "tune.md").read_text() == (here / "tune.md").read_text()


def test_a_smaller_budget_on_a_stored_study_reports_its_first_trials(small_tune, tmp_path):
    path, out = small_tune
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    assert main(["tune", str(path), "--out", str(copy), "--trials", "3", "--quiet", "--no-plots"]) == 0
    trials = _csv(copy / "trials.csv")
    assert [(row["law"], row["trial"]) for row in trials] == [(law, str(k)) for law in LAWS for k in range(3)]
    assert _trial_values(copy) == [row for row in _trial_values(out) if int(row[1]) < 3]
    assert all(int(row["best trial"]) < 3 for row in _csv(copy / "tune.csv"))


def test_a_folder_holding_another_tune_is_refused(small_tune, capsys):
    path, out = small_tune
    before = (out / "trials.csv").read_text()
    assert main(["tune", str(path), "--out", str(out), "--seed", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "another tune" in err[0] and "--overwrite" in err[0]
    assert (out / "trials.csv").read_text() == before


@pytest.mark.parametrize(
    "change, words",
    [
        (("trials = 5", "trails = 5"), ("unknown key 'trails' in [tune]", "did you mean")),
        (("trials = 5", 'trials = "five"'), ("key 'trials' in [tune] must be int",)),
        (("trials = 5", "trials = 0"), ("key 'trials' in [tune]",)),
        (("seed = 3", 'seed = 3\nobjective = "speed"'), ("key 'objective' in [tune]", "rms_joint_error")),
        (("seed = 3", 'seed = 3\naggregate = "median"'), ("key 'aggregate' in [tune]",)),
        (("seed = 3", "seed = 3\nlow = 10"), ("'low' and 'high' in [tune]",)),
        (("widenings = 0", "widenings = -1"), ("key 'widenings' in [tune]", "from 0 to 10")),
        (("widenings = 0", "widenings = true"), ("key 'widenings' in [tune]",)),
        (('label = "1 kg"', 'label = "1 kg"\npayload = 1.0'), ("unknown key 'payload' in [tune.draws]",)),
        (('label = "3 kg"', 'label = "1 kg"'), ("draw label '1 kg' is used twice",)),
        (("{ mass = 3.0 }", "{ mass = -3.0 }"), ("payload mass must be >= 0", "[[tune.held_out]] '3 kg'")),
        (('label = "PD + g"', 'label = "PD + g"\nkp = 100.0'), ("entry 2 ('PD + g') gives its gains",)),
        (("[tune]\n", "[tune_]\n"), ("unknown key 'tune_'",)),
        (("seed = 3", 'seed = 3\nalso = { "CT" = ["kp"] }'), ("key 'CT' in [tune.also]", "'kp' is tuned already")),
        (("seed = 3", 'seed = 3\nalso = { "CT" = ["speed"] }'), ("key 'CT' in [tune.also]", "'speed' is not a positive number")),
        (("seed = 3", 'seed = 3\nalso = { "XX" = ["kp"] }'), ("key 'XX' in [tune.also] is no [[controllers]] label",)),
    ],
)
def test_bad_tune_keys_are_one_line_naming_the_file_and_key(tmp_path, capsys, change, words):
    old, new = change
    text = SMALL.replace(old, new, 1)
    assert text != SMALL
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"nsmc: error: {path}"), err
    for word in words:
        assert word in err[0], (word, err[0])
    assert not out.exists()  # nothing written


def test_a_file_without_a_tune_table_is_refused(tmp_path, capsys):
    path = _write(tmp_path, SMALL.split("[tune]")[0] + '[[controllers]]\nname = "computed_torque"\n')
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "no [tune] table" in capsys.readouterr().err


def test_a_draw_replaces_only_the_keys_it_gives():
    base = {"payload": {"mass": 1.0, "t_on": 0.5}, "sensing": {"q_noise": 1e-5, "seed": 1}}
    merged = tuning._merge(base, {"payload": {"mass": 2.0}, "torque_limit": 5.0})
    assert merged == {"payload": {"mass": 2.0, "t_on": 0.5}, "sensing": {"q_noise": 1e-5, "seed": 1}, "torque_limit": 5.0}
    assert base["payload"]["mass"] == 1.0


def test_the_tuned_names_are_each_laws_matched_gains(tmp_path):
    """The names come from each law's gain rule (auto gains), not from a list in the tune."""
    tune = tuning.load_tune(EXPERIMENTS_DIR / "tune_planar2_payload.toml")
    assert [law.spec.name for law in tune.laws] == [
        "neuro_sliding_mode",
        "computed_torque",
        "computed_torque_integral",
        "pd_gravity",
        "sliding_mode",
        "slotine_li",
    ]
    assert len({d.label for d in tune.draws}) == 3 and len(tune.held_out) == 3
    ref = tune.reference
    rule = matched_gains(tune.base.robot, ref.q[0], 1.0, 7.0, [law.spec.name for law in tune.laws])
    for law in tune.laws:
        assert set(rule[law.spec.name]) <= set(law.names), law.spec.name
        scaled = law.gains(dict.fromkeys(law.names, 2.0))
        for name in law.names:
            value = law.centre[name]
            assert scaled[name] == pytest.approx([2 * x for x in value] if isinstance(value, list) else 2 * value)


def test_the_box_is_centred_on_the_unscaled_poles_and_matched_is_what_run_gives():
    """CT on the tune file starts 0.3 rad off: its matched poles are scaled down (effort_scale)
    so that its start torque stays inside the limits; the box is centred on the unscaled ones
    (kp = αω, ×s²), the NSMC's (zero start torque) on its matched gains."""
    from nsmc.control.auto_gains import resolve

    tune = tuning.load_tune(EXPERIMENTS_DIR / "tune_planar2_payload.toml")
    laws = {law.spec.label: law for law in tune.laws}
    ref, robot = tune.reference, tune.base.robot
    q0, v0 = tune.base.initial_state(ref)
    ct = laws["CT"]
    matched = resolve("computed_torque", robot, ref.q, ref.v, ref.a, q0, v0, tune.base.dt)
    assert ct.matched_spec().params["kp"] == pytest.approx(matched["kp"])
    s = math.sqrt(ct.matched["kp"][0] / ct.centre["kp"][0])
    assert 0 < s < 0.5  # this start needs the scaling: the test means something
    assert ct.matched["kv"] == pytest.approx([s * x for x in ct.centre["kv"]])
    assert laws["NSMC"].centre == laws["NSMC"].matched


def test_also_adds_a_parameter_at_the_entrys_value(tmp_path):
    text = (
        SMALL.replace("seed = 3", 'seed = 3\nalso = { SMC = ["phi"] }')
        + '[[controllers]]\nname = "sliding_mode"\nlabel = "SMC"\nphi = 0.2\n'
    )
    tune = tuning.load_tune(_write(tmp_path, text))
    smc = tune.laws[-1]
    assert smc.names[-1] == "phi" and smc.matched["phi"] == 0.2
    assert smc.gains({**dict.fromkeys(smc.names, 1.0), "phi": 0.5})["phi"] == 0.1


def test_the_docs_list_the_tuned_names_of_every_law():
    tune = tuning.load_tune(EXPERIMENTS_DIR / "tune_planar2_payload.toml")
    page = (ROOT / "docs" / "tune.md").read_text()
    for law in tune.laws:
        row = re.search(rf"^\| `{law.spec.name}` \| (.*?) \|$", page, re.M)
        assert row, law.spec.name
        assert row.group(1).replace("`", "").split(", ") == law.names, law.spec.name


def test_score_penalises_divergence_and_counts_draws_not_ok(small_tune):
    path, _ = small_tune
    tune = tuning.load_tune(path)
    ok = {"rms_joint_error": [1e-4, 3e-4]}
    assert tuning.score([("ok", ok, None), ("ok", {"rms_joint_error": [2e-4, 1e-4]}, None)], tune) == (3e-4, 0, [3e-4, 2e-4])
    value, bad, _ = tuning.score([("ok", ok, None), ("chattering", ok, None)], tune)
    assert (value, bad) == (3e-4, 1)
    value, bad, values = tuning.score([("ok", ok, None), ("diverged", None, "boom")], tune)
    assert (value, bad) == (tuning.PENALTY, 1) and math.isinf(values[1])


def test_ctrl_c_in_a_real_process_exits_130_and_the_same_command_resumes(tmp_path):
    """SIGINT (a terminal's Ctrl-C) while the second law's trials run: exit 130, no results yet,
    the finished trials kept; the same command then completes every law's budget."""
    path = _write(tmp_path, SMALL.replace("duration = 1.0", "duration = 3.0").replace("trials = 5", "trials = 3"))
    command = [sys.executable, "-u", "-m", "nsmc.cli", "tune", str(path), "--out", "out", "--no-plots"]
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:
        if "CT: 3 trials" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "the same command resumes" in err
    assert not (tmp_path / "out" / "tuned.toml").exists() and (tmp_path / "out" / tuning.STUDY_FILE).is_file()
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resuming the study" in done.stdout
    trials = _csv(tmp_path / "out" / "trials.csv")
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    counts = {law: sum(row["law"] == law for row in trials) for law in LAWS}
    assert counts == {law: meta["laws"][law]["trials"] for law in LAWS}  # each law's whole box budget
    assert all(count >= 3 for count in counts.values())


def test_a_law_without_a_gain_rule_is_refused_naming_its_entry(tmp_path, monkeypatch, capsys):
    from laws import ZeroTorque

    from nsmc.control import registry

    monkeypatch.setitem(registry._REGISTERED, "zero_torque", ZeroTorque)  # this test only
    text = SMALL.replace('name = "pd_gravity"\nlabel = "PD + g"', 'name = "zero_torque"\nlabel = "free"')
    path = _write(tmp_path, text)
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: [[controllers]] entry 2 ('free')" in err[0] and "no pole-matching gain rule" in err[0]


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--trials", "0"], "--trials must be between 1 and"),
        (["--seed", "-1"], "--seed must be between 0 and"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--engine", "fast"], "engine"),
        (["--scheduler", "tcp://example.com:8786"], "example.com"),
    ],
)
def test_bad_options_are_one_line_naming_the_option(tmp_path, capsys, argv, fragment):
    path = _write(tmp_path)
    assert main(["tune", str(path), "--out", str(tmp_path / "out"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]
    assert not (tmp_path / "out").exists()


def test_a_folder_that_is_not_a_results_folder_is_never_taken(tmp_path, capsys):
    path = _write(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for extra in ([], ["--overwrite"]):
        assert main(["tune", str(path), "--out", str(mine), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(mine) in err[0]
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
