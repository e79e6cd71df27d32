"""nsmc tune's search box (nsmc.studies.tune_box): a range grows where the best sits at a bound,
the box is replayed from the trials alone, and a real tune whose first box is too small widens."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

pytest.importorskip("optuna")

from nsmc.cli import main
from nsmc.studies.tune_box import EDGE, at_edges, best_trial, law_box, widened

TUNE = SimpleNamespace(trials=4, low=0.1, high=10.0, widenings=2)


def _trial(number: int, value: float, not_ok: int = 0, **params: float):
    return SimpleNamespace(number=number, value=value, params=params, user_attrs={"not_ok": not_ok})


def test_a_multiplier_is_at_a_bound_within_the_edge_share_of_the_log_span():
    ranges = {"kp": (0.1, 10.0), "kv": (0.1, 10.0), "k": (0.1, 10.0)}
    near = math.exp(EDGE * math.log(100.0))  # the edge's width as a factor: 100^0.05
    edges = at_edges({"kp": 10.0 / near * 1.001, "kv": 0.1 * near / 1.001, "k": 1.0}, ranges)
    assert edges == {"kp": "high", "kv": "low"}
    assert at_edges({"kp": 10.0 / near / 1.01, "kv": 1.0, "k": 1.0}, ranges) == {}


def test_widening_moves_only_the_side_at_the_bound_by_the_step():
    out = widened({"kp": (0.1, 10.0), "kv": (0.1, 10.0), "k": (0.1, 10.0)}, {"kp": "high", "kv": "low"}, 10.0)
    assert out == {"kp": (0.1, 100.0), "kv": (0.01, 10.0), "k": (0.1, 10.0)}


def test_the_best_is_the_lowest_feasible_trial_then_the_least_infeasible():
    trials = [_trial(0, 1.0, 1, kp=1.0), _trial(1, 5.0, 0, kp=1.0), _trial(2, 3.0, 0, kp=1.0)]
    assert best_trial(trials).number == 2
    assert best_trial([_trial(0, 1.0, 2, kp=1.0), _trial(1, 5.0, 1, kp=1.0)]).number == 1
    assert best_trial([]) is None


def test_the_box_is_replayed_from_the_trials():
    first = [_trial(k, 1.0 + k, kp=1.0) for k in range(3)]
    box = law_box(first, ["kp"], TUNE)
    assert (box.budget, box.widened, box.stopped, box.ranges) == (4, 0, None, {"kp": (0.1, 10.0)})  # trials still due
    at_high = first + [_trial(3, 0.5, kp=9.9)]  # the best (0.5) at the high bound: widen, 2 trials more
    box = law_box(at_high, ["kp"], TUNE)
    assert (box.budget, box.widened, box.stopped, box.ranges) == (6, 1, None, {"kp": (0.1, 100.0)})
    inside = at_high + [_trial(4, 0.2, kp=20.0), _trial(5, 9.0, 1, kp=90.0)]  # best inside the widened range
    box = law_box(inside, ["kp"], TUNE)
    assert (box.budget, box.widened, box.stopped) == (6, 1, "inside after 1 widening(s)")
    assert box.describe(inside, (0.1, 10.0))["kp"] == "×0.1–×100 (beyond ×0.1–×10: 1 of 2 trials ok)"


def test_the_box_stops_growing_at_the_widening_limit():
    trials = [_trial(0, 1.0, kp=9.9), _trial(1, 2.0, kp=1.0), _trial(2, 3.0, kp=1.0), _trial(3, 4.0, kp=1.0)]
    trials += [_trial(4, 0.5, kp=99.0), _trial(5, 2.0, kp=1.0), _trial(6, 0.1, kp=990.0), _trial(7, 2.0, kp=1.0)]
    box = law_box(trials, ["kp"], TUNE)
    assert (box.budget, box.widened, box.ranges) == (8, 2, {"kp": (0.1, 1000.0)})
    assert box.stopped is not None and "limit" in box.stopped
    never = law_box(trials[:4], ["kp"], SimpleNamespace(**{**vars(TUNE), "widenings": 0}))
    assert (never.budget, never.widened) == (4, 0) and "limit" in never.stopped


SMALL = """
name = "small_box"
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
offset = 0.05
[metrics]
t_start = 0.5
[tune]
trials = 3
seed = 1
low = 0.25
high = 1.0
widenings = 2
[[controllers]]
name = "pd_gravity"
label = "PD + g"
"""


def test_a_tune_whose_best_sits_at_a_bound_widens_that_range_and_resumes(tmp_path: Path):
    """PD + gravity on the exact model tracks better the stiffer it is: in a box ×0.25 to ×1 its
    best (trial 0, at ×1) sits at the high bound, the ranges grow and every trial lies in the box
    it was drawn in."""
    path = tmp_path / "small_box.toml"
    path.write_text(SMALL)
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out), "--quiet", "--no-plots"]) == 0
    law = json.loads((out / "meta.json").read_text())["laws"]["PD + g"]
    assert law["widenings"] >= 1 and law["ranges"]["kp"][1] > 1.0
    assert law["trials"] == 3 + 2 * law["widenings"]
    rows = [line.split(",") for line in (out / "trials.csv").read_text().splitlines()]
    header, rows = rows[0], rows[1:]
    kp = [float(row[header.index("x kp")]) for row in rows]
    assert len(kp) == law["trials"] and all(0.25 <= x <= 1.0 for x in kp[:3]) and max(kp) > 1.0
    assert all(x <= law["ranges"]["kp"][1] for x in kp)
    table = (out / "tune.md").read_text()
    assert "beyond ×0.25–×1" in table and "widening(s)" in table
