"""The input-set ablation: variants of a base experiment, one row each, sized from n."""

from __future__ import annotations

from pathlib import Path

import pytest

from nsmc.errors import BadExperimentFile
from nsmc.studies.ablation import parse_ablation, run_ablation, table_rows

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def test_ablation_reruns_the_base_with_each_input_set():
    spec = parse_ablation(
        {"experiments": ["paper_theorem1.toml"], "inputs": ["eq24", "state"], "bias": [False, True]}, EXPERIMENTS / "x.toml"
    )
    rows = run_ablation(spec)
    assert [(r.inputs, r.bias) for r in rows] == [("eq24", False), ("eq24", True), ("state", False), ("state", True)]
    table = table_rows(rows)
    assert [row[3] for row in table[1:]] == ["8", "9", "4", "5"]  # p = blocks * n + bias, n = 2
    # everything but the input set is the base file's: eq24 without bias is the Theorem 1 run
    assert rows[0].run.metrics["max_cartesian_error"] < 2e-3
    assert {r.run.result.meta["controller"]["kd"] == [30.0, 1.8] for r in rows} == {True}


def test_unknown_ablation_key_names_the_nearest():
    with pytest.raises(BadExperimentFile, match="did you mean inputs"):
        parse_ablation({"experiments": ["a.toml"], "input": ["eq24"]}, Path("abl.toml"))
