"""docs/experiment-files.md is what tools/experiment_reference.py makes from the parser's typed schema."""

from __future__ import annotations

import runpy
from pathlib import Path

from nsmc.control.registry import controller_class, controller_names
from nsmc.experiment.schema import TABLES, table_keys

TOOL = Path(__file__).resolve().parent.parent / "tools" / "experiment_reference.py"


def _generator() -> dict:
    return runpy.run_path(str(TOOL))


def test_the_page_is_what_the_code_gives():
    gen = _generator()
    assert gen["PAGE"].read_text(encoding="utf-8") == gen["page"](), "run python tools/experiment_reference.py"


def _section(text: str, title: str) -> str:
    return text.split(f"\n## {title}\n")[1].split("\n## ")[0]


def test_every_key_of_every_table_is_on_the_page():
    gen = _generator()
    text = gen["page"]()
    for table, cls in TABLES.items():
        section = _section(text, gen["_table_title"](table))
        for key in table_keys(cls):
            assert f"| `{key}` |" in section, (table, key)


def test_every_law_parameter_and_old_spelling_is_on_the_page():
    text = _generator()["page"]()
    for name in controller_names():
        law = controller_class(name)
        section = text.split(f"\n### `{name}`\n")[1].split("\n## ")[0].split("\n### ")[0]
        for key in table_keys(law.Params):
            assert f"| `{key}` |" in section, (name, key)
        for old, new in law.renamed.items():
            assert f"`{old}` (now `{new}`)" in section


def test_divergence_factor_is_a_key_of_simulation():
    simulation = _section(_generator()["page"](), "`[simulation]`")
    assert "| `divergence_factor` | number | `10.0` |" in simulation


def test_a_dataclass_default_is_shown():
    payload = _section(_generator()["page"](), "`[scenario.payload]`")
    assert "| `mass` | number | required |" in payload and "| `t_on` | number | `0.0` |" in payload
