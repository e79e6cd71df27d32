"""The typed schema (nsmc.experiment.schema): tables are dataclasses, validated with msgspec,
with the parser's one-line messages; keys the hand-kept dict had lost are settable."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from nsmc.errors import BadExperimentFile
from nsmc.experiment.experiment import parse_experiment
from nsmc.experiment.schema import TABLES, SimulationTable, check_table, required_keys, table_keys, toml_types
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
