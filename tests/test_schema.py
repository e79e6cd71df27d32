"""The typed schema (nsmc.experiment.schema): tables are dataclasses, validated with msgspec,
with the parser's one-line messages; keys the hand-kept dict had lost are settable."""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from pathlib import Path

import pytest

from nsmc.errors import BadExperimentFile
from nsmc.experiment.experiment import parse_experiment
from nsmc.experiment.schema import (
    TABLES,
    SimulationTable,
    check_table,
    may_be_infinite,
    required_keys,
    table_keys,
    toml_types,
)
from nsmc.sim.plant import SimOptions

PATH = Path("e.toml")
DOC = {
    "robot": {"name": "planar2"},
    "reference": {"kind": "quintic", "goal": [0.0, 1.0]},
    "simulation": {"duration": 0.2},
    "controllers": [{"name": "computed_torque"}],
}


def test_every_field_of_the_dataclass_a_table_builds_is_a_key():
    """The drift the hand-kept dict had: SimOptions.divergence_factor could not be set."""
    assert set(table_keys(SimOptions)) <= set(table_keys(TABLES["simulation"]))
    for table in ("scenario.payload", "scenario.friction", "scenario.sensing", "metrics"):
        cls = TABLES[table]
        assert list(table_keys(cls)) == [f.name for f in dataclasses.fields(cls)]


def test_divergence_factor_is_settable_from_toml():
    doc = {**DOC, "simulation": {"duration": 0.2, "divergence_factor": 3.5}}
    assert parse_experiment(doc, PATH).sim.divergence_factor == 3.5
    assert parse_experiment(DOC, PATH).sim.divergence_factor == SimOptions().divergence_factor
    with pytest.raises(
        BadExperimentFile, match=r"e.toml: \[simulation\] friction_smoothing and divergence_factor must be positive"
    ):
        parse_experiment({**DOC, "simulation": {"divergence_factor": -1.0}}, PATH)


@pytest.mark.parametrize(
    ("table", "key", "fragment"),
    [
        ("simulation", "divergence_facter", "unknown key 'divergence_facter' in [simulation] (did you mean divergence_factor?)"),
        ("robot", "balance_inertai", "unknown key 'balance_inertai' in [robot] (did you mean balance_inertia?)"),
        ("metrics", "hf_cutof", "unknown key 'hf_cutof' in [metrics] (did you mean hf_cutoff?)"),
    ],
)
def test_a_misspelt_key_names_the_file_and_the_nearest_key(table, key, fragment):
    doc = {**DOC, table: {**DOC.get(table, {}), key: 1.0}}
    with pytest.raises(BadExperimentFile) as info:
        parse_experiment(doc, PATH)
    assert str(info.value).startswith("e.toml: ") and fragment in str(info.value)


def test_a_misspelt_law_parameter_suggests_the_new_name():
    doc = {**DOC, "controllers": [{"name": "sliding_mode", "surface_rat": 5.0}]}
    with pytest.raises(
        BadExperimentFile, match=r"e.toml: \[\[controllers\]\] entry 1: .*no parameter 'surface_rat' \(did you mean surface_rate"
    ):
        parse_experiment(doc, PATH)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("fast", "key 'divergence_factor' in [simulation] must be number, got 'fast'"),
        (True, "key 'divergence_factor' in [simulation] must be number, got True"),
        ([1.0], "key 'divergence_factor' in [simulation] must be number, got [1.0]"),
    ],
)
def test_a_value_of_the_wrong_toml_type_names_the_key_and_the_type(value, message):
    with pytest.raises(BadExperimentFile, match=r"^e\.toml: ") as info:
        check_table({"divergence_factor": value}, SimulationTable, "[simulation]", PATH)
    assert str(info.value) == f"e.toml: {message}"


def test_toml_types_follow_the_annotations():
    assert toml_types(float) == (float,)
    assert toml_types(float | tuple[float, ...]) == (float, list)
    assert toml_types(tuple[str, ...] | dict[str, float] | None) == (list, dict)
    assert toml_types(int | str) == (int, str)
    assert toml_types(SimOptions | None) == (dict,)
    check_table({"substeps": 4, "saturate": False, "integrator": "rk4"}, SimulationTable, "[simulation]", PATH)
    for bad in ({"substeps": 4.0}, {"substeps": True}, {"saturate": 1}):
        with pytest.raises(BadExperimentFile, match="must be"):
            check_table(bad, SimulationTable, "[simulation]", PATH)


def test_the_required_keys_are_the_fields_without_default():
    assert required_keys(TABLES[""]) == ["robot", "reference", "controllers"]
    with pytest.raises(BadExperimentFile, match=r"e.toml: missing \[reference\]"):
        parse_experiment({k: v for k, v in DOC.items() if k != "reference"}, PATH)


def _numbers(hint) -> bool:
    """A number, or an array of numbers (a tuple[float, ...] field, alone or in a union)."""
    args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return any(arg is float or (typing.get_origin(arg) in (tuple, list) and float in typing.get_args(arg)) for arg in args)


NUMERIC_KEYS = [(table, key) for table, cls in TABLES.items() for key, hint in table_keys(cls).items() if _numbers(hint)]


@pytest.mark.parametrize(("table", "key"), NUMERIC_KEYS, ids=[f"{t or 'top'}.{k}" for t, k in NUMERIC_KEYS])
def test_nan_is_refused_in_every_numeric_key_naming_it(table, key):
    where = f"[{table}]" if table else "top level"
    accepted = toml_types(table_keys(TABLES[table])[key])
    for value in (float("nan"), [0.0, float("nan")]):
        if (list if isinstance(value, list) else float) not in accepted:
            continue  # a scalar where only an array goes is a type error, also naming the key
        with pytest.raises(BadExperimentFile, match=rf"e.toml: key '{key}' in {re.escape(where)} is NaN"):
            check_table({key: value}, TABLES[table], where, PATH)


@pytest.mark.parametrize(("table", "key"), NUMERIC_KEYS, ids=[f"{t or 'top'}.{k}" for t, k in NUMERIC_KEYS])
def test_infinity_is_refused_unless_the_key_means_no_limit_by_it(table, key):
    where = f"[{table}]" if table else "top level"
    cls = TABLES[table]
    scalar = float in toml_types(table_keys(cls)[key])
    check = lambda value: check_table({key: value if scalar else [value]}, cls, where, PATH)  # noqa: E731
    with pytest.raises(BadExperimentFile, match=rf"key '{key}' in {re.escape(where)} must be finite, got -inf"):
        check(float("-inf"))
    if may_be_infinite(cls, key):
        check(float("inf"))  # "no limit" / "never": accepted
    else:
        with pytest.raises(BadExperimentFile, match=rf"key '{key}' in {re.escape(where)} must be finite, got inf"):
            check(float("inf"))


def test_a_nan_metrics_window_is_refused_end_to_end():
    with pytest.raises(BadExperimentFile, match=r"e.toml: key 't_start' in \[metrics\] is NaN"):
        parse_experiment({**DOC, "metrics": {"t_start": float("nan")}}, PATH)
    assert may_be_infinite(TABLES["scenario.disturbances"], "t_off") and may_be_infinite(TABLES["scenario"], "torque_limit")
    assert not may_be_infinite(TABLES["simulation"], "duration")
