"""Ablation of the Adaline's input set: the same experiments rerun with each set and bias.

An ablation file names base experiments (each with a neuro_sliding_mode controller) and the
input sets and bias choices to try; every other setting stays the base's. It writes one
table (robot, set, bias, RMS / max error, chattering) as Markdown and CSV.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from nsmc.errors import BadExperimentFile, close_matches
from nsmc.experiment.experiment import Run, load_experiment, run_experiment
from nsmc.results.status import run_status
from nsmc.results.table import render_csv, render_markdown

KEYS = ("experiments", "inputs", "bias", "controller")


@dataclasses.dataclass
class AblationRow:
    experiment: str
    robot: str
    inputs: str
    bias: bool
    run: Run


def parse_ablation(table: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """Check the [ablation] table; relative experiment paths are taken from the file's folder."""
    for key in table:
        if key not in KEYS:
            raise BadExperimentFile(
                f"{path}: unknown key '{key}' in [ablation]{close_matches(key, KEYS)}; keys: {', '.join(KEYS)}"
            )
    if not table.get("experiments"):
        raise BadExperimentFile(f"{path}: [ablation] needs experiments = [...] (experiment files)")
    return {
        "experiments": [p if Path(p).is_absolute() else path.parent / p for p in table["experiments"]],
        "inputs": list(table.get("inputs", ["eq24", "reference", "state"])),
        "bias": list(table.get("bias", [False, True])),
        "controller": table.get("controller", "neuro_sliding_mode"),
    }


def run_ablation(spec: Mapping[str, Any], progress: Callable[[str, int, int], None] | None = None) -> list[AblationRow]:
    rows = []
    for file in spec["experiments"]:
        experiment = load_experiment(file)
        base = next((c for c in experiment.controllers if c.name == spec["controller"]), None)
        if base is None:
            raise BadExperimentFile(f"{file}: no '{spec['controller']}' controller to ablate")
        reference = experiment.reference()
        for inputs in spec["inputs"]:
            for bias in spec["bias"]:
                label = f"{experiment.robot.name} {inputs}{' +bias' if bias else ''}"
                variant = dataclasses.replace(base, label=label, params={**base.params, "inputs": inputs, "bias": bias})
                experiment.controllers = [variant]
                (run,) = run_experiment(experiment, progress, reference)
                rows.append(AblationRow(experiment.name, experiment.robot.name, inputs, bias, run))
    return rows


HEADER = (
    "experiment",
    "robot",
    "inputs",
    "p",
    "bias",
    "status",
    "RMS Δq max joint [rad]",
    "max abs Δq [rad]",
    "max cart [mm]",
    "τ power >25 Hz max joint",
    "TV(τ)/s max joint [N m/s]",
)


def table_rows(rows: list[AblationRow]) -> list[list[str]]:
    out = [list(HEADER)]
    for r in rows:
        m = r.run.metrics
        size = r.run.result.meta["controller"]["adaline_shape"][0]
        out.append(
            [
                r.experiment,
                r.robot,
                r.inputs,
                str(size),
                "yes" if r.bias else "no",
                run_status(m, r.run.error),
                f"{max(m['rms_joint_error']):.3e}",
                f"{max(m['max_joint_error']):.3e}",
                f"{m['max_cartesian_error'] * 1e3:.3f}",
                f"{max(m['torque_hf_fraction']):.2e}",
                f"{max(m['torque_variation_per_s']):.3g}",
            ]
        )
    return out


def write_tables(rows: list[AblationRow], folder: Path) -> str:
    """ablation.md and ablation.csv into ``folder``; returns the Markdown."""
    table = table_rows(rows)
    text = render_markdown(table)
    (folder / "ablation.md").write_text(text)
    (folder / "ablation.csv").write_text(render_csv(table))
    return text
