"""Run statuses: diverged > saturated > chattering > ok, from real closed-loop runs."""

from __future__ import annotations

import numpy as np
import pytest

import nsmc
from nsmc.results.metrics import compute_metrics
from nsmc.results.status import (
    CHATTERING_SHARE,
    DECIDING_TORQUE_SHARE,
    SATURATED_SHARE,
    STATUSES,
    deciding_hf_fractions,
    run_status,
    status_kind,
)
from nsmc.sim.reference import PAPER_CIRCLE, circle
from nsmc.sim.scenario import Scenario


@pytest.fixture(scope="module")
def paper():
    robot = nsmc.load_robot("planar2")
    return robot, circle(robot, duration=2.0, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)


def _run(paper, law, scenario=None):
    robot, ref = paper
    result = nsmc.simulate(robot, law, ref, ref.q[0] + 0.05, scenario=scenario)
    return result, compute_metrics(result, nsmc.MetricOptions(t_start=0.5))


def test_a_smooth_run_is_ok_and_records_the_limit_in_force(paper):
    result, m = _run(paper, nsmc.make_controller("computed_torque", kp=400.0, kv=40.0))
    assert result.meta["torque_limit"] == list(paper[0].effort_limit)  # the URDF's effort limits
    assert m["saturated_fraction"] == [0.0, 0.0]
    assert run_status(m) == "ok"
    robot, ref = paper
    free = nsmc.simulate(robot, nsmc.make_controller("computed_torque"), ref, ref.q[0], options=nsmc.SimOptions(saturate=False))
    assert free.meta["torque_limit"] == [None, None]  # no limit in force: none recorded


def test_a_weak_actuator_saturates(paper):
    scenario = Scenario(torque_limit=(0.5, 50.0))  # joint 1 needs several N m on the circle
    result, m = _run(paper, nsmc.make_controller("computed_torque", kp=400.0, kv=40.0), scenario)
    assert result.meta["torque_limit"] == [0.5, 50.0]  # the weaker of the URDF and the scenario
    window = result.t >= 0.5 - 1e-12
    counted = np.mean(np.abs(result.tau_cmd[window, 0]) >= 0.5)
    assert m["saturated_fraction"][0] == pytest.approx(counted) and counted > SATURATED_SHARE
    assert m["saturated_fraction"][1] == 0.0
    assert run_status(m) == "saturated"


def test_the_sign_law_chatters(paper):
    law = nsmc.make_controller("sliding_mode", kd=5.0, k=20.0, phi=0.0)  # φ = 0: sign(s), no boundary layer
    _, m = _run(paper, law)
    assert max(m["torque_hf_fraction"]) > CHATTERING_SHARE
    assert run_status(m) == "chattering"


def test_precedence_and_divergence():
    ok = {"partial": False, "saturated_fraction": [0.0], "torque_hf_fraction": [0.0]}
    both = {**ok, "saturated_fraction": [0.5], "torque_hf_fraction": [0.5]}
    assert run_status(both) == "saturated"
    assert run_status(both, "diverged at t = 0.3 s") == "diverged"
    assert run_status({**ok, "partial": True}) == "diverged"
    assert run_status(None, "no result") == "diverged"
    # the thresholds are strict: exactly 5 % at the limit, exactly 10 % above 25 Hz is still ok
    assert run_status({**ok, "saturated_fraction": [SATURATED_SHARE], "torque_hf_fraction": [CHATTERING_SHARE]}) == "ok"
    stopped = run_status({**both, "partial": True, "stopped": "joint velocity guard"})
    assert stopped == "stopped: joint velocity guard"  # above diverged and saturated
    # every status a run can get is one of STATUSES, in precedence order
    said = [stopped, run_status(both, "x"), run_status(both), run_status({**ok, "torque_hf_fraction": [0.5]}), run_status(ok)]
    assert [status_kind(s) for s in said] == list(STATUSES)


def test_a_light_joints_chattering_does_not_decide_the_status():
    ok = {"partial": False, "saturated_fraction": [0.0, 0.0], "torque_hf_fraction": [0.001, 0.5]}
    # joint 2's torque is 1 % of joint 1's: its 50 % HF share stays in the table, the run is ok
    assert run_status({**ok, "rms_torque": [10.0, 0.1]}) == "ok"
    assert deciding_hf_fractions({**ok, "rms_torque": [10.0, 0.1]}) == [0.001]
    # at 2 % of the largest it decides again
    assert run_status({**ok, "rms_torque": [10.0, DECIDING_TORQUE_SHARE * 10.0]}) == "chattering"
    # metrics without RMS torques: every joint decides
    assert run_status(ok) == "chattering"


def test_metrics_csv_says_the_status_the_screen_says(paper, tmp_path):
    from nsmc.experiment.experiment import Run
    from nsmc.results import table

    robot, ref = paper
    runs = []
    for label, law, scenario in (
        ("sign", nsmc.make_controller("sliding_mode", kd=5.0, k=20.0, phi=0.0), None),
        ("weak", nsmc.make_controller("computed_torque", kp=400.0, kv=40.0), Scenario(torque_limit=(0.5, 50.0))),
    ):
        result, m = _run(paper, law, scenario)
        runs.append(Run(label, result, m))
    shown = {row[0]: row[1] for row in table.rows(runs)[1:]}
    written = {row[0]: row[1] for row in table.numeric_rows(runs)[1:]}
    assert shown == written == {"sign": "chattering", "weak": "saturated"}
