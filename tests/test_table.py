"""metrics.csv as numbers (one column per metric and DOF, full precision); metrics.md for display."""

from __future__ import annotations

import csv
import io
import math

import nsmc
from nsmc.experiment.experiment import Run
from nsmc.results import table
from nsmc.sim.reference import PAPER_CIRCLE


def _runs() -> list[Run]:
    robot = nsmc.load_robot("planar2")
    ref = nsmc.circle(robot, duration=0.5, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    runs = []
    for label, law in (("ct", "computed_torque"), ("pd", "pd_gravity")):
        result = nsmc.simulate(robot, nsmc.make_controller(law), ref, ref.q[0] + 0.05)
        runs.append(Run(label, result, nsmc.compute_metrics(result, nsmc.MetricOptions(t_start=0.1))))
    return runs


def test_metrics_csv_has_one_numeric_column_per_metric_and_dof_at_full_precision():
    runs = _runs()
    rows = list(csv.DictReader(io.StringIO(table.to_csv(runs))))
    assert [r["run"] for r in rows] == ["ct", "pd"] and [r["status"] for r in rows] == ["ok", "ok"]
    for row, run in zip(rows, runs):
        m = run.metrics
        assert float(row["rms_joint_error[joint1]"]) == m["rms_joint_error"][0]  # exact: repr round-trips
        assert float(row["rms_joint_error[joint2]"]) == m["rms_joint_error"][1]
        assert float(row["torque_hf_fraction[joint2]"]) == m["torque_hf_fraction"][1]
        assert float(row["rms_cartesian_error"]) == m["rms_cartesian_error"]
        assert (float(row["window[start]"]), float(row["window[end]"])) == tuple(m["window"])
        assert row["partial"] == "0"
        values = {k: v for k, v in row.items() if k not in ("run", "status")}
        assert all(not math.isnan(float(v)) or k == "real_time_factor" for k, v in values.items())
    header = next(csv.reader(io.StringIO(table.to_csv(runs))))
    assert "max_torque[joint1]" in header and "settling_time_joint" in header
    assert not any("[" in h and h.split("[")[0] in ("rms_cartesian_error", "torque_energy") for h in header)


def test_an_infinite_settling_time_reads_back_as_inf():
    runs = _runs()
    runs[0].metrics["settling_time_cartesian"] = float("inf")
    rows = list(csv.DictReader(io.StringIO(table.to_csv(runs))))
    assert float(rows[0]["settling_time_cartesian"]) == math.inf


def test_the_markdown_table_stays_the_rounded_display():
    text = table.markdown(_runs())
    assert text.splitlines()[0].startswith("| run | status | RMS Δq max joint [rad] |")
    assert "e-0" in text  # formatted, not full precision
