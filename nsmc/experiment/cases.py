"""Case studies: one experiment run under several scenarios, in one table.

An experiment file with ``[[cases]]`` is the base experiment (robot, reference, controllers,
metrics) plus a list of cases; each case has a ``label`` and its own ``[cases.scenario]``,
which replaces the base's ``[scenario]`` (an empty or missing one is the nominal plant).
Every controller runs in every case on the same reference, built once; run labels are
"case: controller". ``experiments/faults.toml`` is the shipped example.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from nsmc.errors import BadExperimentFile, NsmcError, RunsInterrupted
from nsmc.experiment.experiment import Experiment, Run, parse_experiment, run_experiment
from nsmc.experiment.schema import check_experiment_table
from nsmc.results.output import check_run_names


@dataclasses.dataclass
class Case:
    """One scenario of a case study, parsed into its own Experiment."""

    label: str
    experiment: Experiment


def parse_cases(doc: Mapping[str, Any], path: Path, text: str = "") -> list[Case]:
    """The cases of a file with ``[[cases]]``, each checked as a whole experiment."""
    entries = doc["cases"]
    if not isinstance(entries, list) or not entries:
        raise BadExperimentFile(f"{path}: [[cases]] must list at least one case")
    base = {key: value for key, value in doc.items() if key != "cases"}
    cases, labels = [], set()
    for i, entry in enumerate(entries):
        where = f"{path}: [[cases]] entry {i + 1}"
        if not isinstance(entry, Mapping):
            raise BadExperimentFile(f"{where} must be a table")
        check_experiment_table(entry, "cases", path)
        label = entry.get("label")
        if not label:
            raise BadExperimentFile(f"{where} needs a label")
        if label in labels:
            raise BadExperimentFile(f"{where}: label '{label}' is used twice")
        labels.add(label)
        case_doc = copy.deepcopy(base)
        case_doc["scenario"] = copy.deepcopy(entry.get("scenario", {}))
        cases.append(Case(label, parse_experiment(case_doc, path, text)))
    names = [f"{case.label}: {spec.label}" for case in cases for spec in case.experiment.controllers]
    try:
        check_run_names(names, f"{path}: [[cases]]")
    except NsmcError as exc:
        raise BadExperimentFile(str(exc)) from None
    return cases


def run_cases(cases: list[Case], progress: Callable[[str, int, int], None] | None = None) -> list[Run]:
    """Every controller in every case; the reference is built once (same robot and reference)."""
    reference = cases[0].experiment.reference()
    runs: list[Run] = []
    for i, case in enumerate(cases):
        step = (lambda label, k, total, case=case.label: progress(f"{case}: {label}", k, total)) if progress else None
        try:
            done = run_experiment(case.experiment, step, reference)
        except RunsInterrupted as stop:
            pending = [f"{case.label}: {label}" for label in stop.pending]
            pending += [f"{later.label}: {c.label}" for later in cases[i + 1 :] for c in later.experiment.controllers]
            raise RunsInterrupted(runs + _labelled(stop.runs, case.label), pending) from None
        runs += _labelled(done, case.label)
    return runs


def _labelled(runs: list[Run], case: str) -> list[Run]:
    for run in runs:
        run.label = f"{case}: {run.label}"
        run.result.meta["label"] = run.label
        run.result.meta["case"] = case
    return runs
