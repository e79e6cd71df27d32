"""The wings of nsmc import one way only: each wing imports only the wings below it.

The order follows the data flow of a run (robots -> control -> sim -> studies -> viewer ->
cli), with results below sim because the simulator fills a Result. Lazy imports inside
functions count too, and nsmc never imports the laws' package (``controllers``): the
registry finds them through entry points.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

NSMC = Path(__file__).resolve().parents[1] / "nsmc"

#: bottom to top; a module may import its own wing and any wing below it
WINGS = ("errors", "robots", "control", "results", "sim", "studies", "viewer", "cli")


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def rank(module: str) -> int:
    """``nsmc.sim.plant`` -> the rank of ``sim``; the package root re-exports, so it sits on top."""
    parts = module.split(".")
    return WINGS.index(parts[1]) if len(parts) > 1 else len(WINGS)


def imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """Every nsmc or controllers module the file imports, at any depth, with its line."""
    module = module_name(path, root)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names] if base == "nsmc" else [base]
            found += [(node.lineno, name) for name in names]
    return [(line, name) for line, name in found if name.split(".")[0] in ("nsmc", "controllers")]


def violations(path: Path, root: Path = NSMC) -> list[str]:
    own = rank(module_name(path, root))
    wrong = []
    for line, imported in imports(path, root):
        if imported.startswith("controllers"):
            wrong.append(f"{path}:{line}: nsmc imports the laws' package ({imported})")
        elif imported != "nsmc" and rank(imported) > own:
            wrong.append(f"{path}:{line}: imports {imported}, a higher wing")
    return wrong


MODULES = sorted(NSMC.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(NSMC.parent)))
def test_no_wing_imports_a_higher_one(path: Path):
    assert rank(module_name(path, NSMC)) <= len(WINGS), f"{path}: in no wing of {WINGS}"
    assert violations(path) == []


def test_a_lazy_or_relative_import_upwards_is_caught(tmp_path):
    root = tmp_path / "nsmc"
    (root / "robots").mkdir(parents=True)
    probe = root / "robots" / "probe.py"
    probe.write_text(
        "from nsmc.errors import NsmcError\nfrom . import robot\n\ndef f():\n    from ..viewer import scene\n    import controllers.pd_gravity\n"
    )
    found = violations(probe, root)
    assert [message.split(": ", 1)[1] for message in found] == [
        "imports nsmc.viewer, a higher wing",
        "nsmc imports the laws' package (controllers.pd_gravity)",
    ]
