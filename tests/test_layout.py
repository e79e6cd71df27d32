"""The wings of nsmc import one way only: each wing imports only the wings below it.

The order follows the data flow of a run (robots -> control -> sim -> studies -> viewer ->
workflow -> cli), with results below sim because the simulator fills a Result. Lazy imports
inside functions count too.

The laws (the repository's ``controllers/``, installed as ``nsmc.controllers``) are a wing of
their own above sim: they may import errors, robots, control, results and sim, and nothing in
nsmc imports them by module name (the registry finds them through entry points). ``urdf/`` and
``experiments/`` (installed as ``nsmc.urdf``, ``nsmc.experiments``) hold files, no code.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

NSMC = Path(__file__).resolve().parents[1] / "nsmc"
LAWS = Path(__file__).resolve().parents[1] / "controllers"

#: bottom to top; a module may import its own wing and any wing below it
WINGS = ("errors", "robots", "control", "results", "sim", "studies", "viewer", "workflow", "cli")
#: the highest wing a law may import
LAWS_MAY_IMPORT = "sim"


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def rank(module: str) -> int:
    """``nsmc.sim.plant`` -> the rank of ``sim``; the package root re-exports and ``python -m
    nsmc`` runs the command line, so both sit on top."""
    parts = module.split(".")
    return WINGS.index(parts[1]) if len(parts) > 1 and parts[1] != "__main__" else len(WINGS)


def is_law(module: str) -> bool:
    return module.split(".")[:2] == ["nsmc", "controllers"] or module.split(".")[0] == "controllers"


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
            # `from nsmc import sim` imports a wing; `from nsmc import __version__` the root
            names = [f"{base}.{a.name}" if a.name in WINGS else base for a in node.names] if base == "nsmc" else [base]
            found += [(node.lineno, name) for name in names]
    return [(line, name) for line, name in found if name.split(".")[0] in ("nsmc", "controllers")]


def violations(path: Path, root: Path = NSMC) -> list[str]:
    own = rank(module_name(path, root))
    wrong = []
    for line, imported in imports(path, root):
        if is_law(imported):
            wrong.append(f"{path}:{line}: nsmc imports the laws' package ({imported})")
        elif imported != "nsmc" and rank(imported) > own:
            wrong.append(f"{path}:{line}: imports {imported}, a higher wing")
    return wrong


def law_violations(path: Path) -> list[str]:
    """A law imports wings up to sim, never the command line, studies or the viewer, and
    another law only through its installed name (``nsmc.controllers.x``)."""
    wrong = []
    for line, imported in imports(path, path.parent):
        if imported.split(".")[0] == "controllers":
            wrong.append(f"{path}:{line}: imports {imported}; a law's installed name is nsmc.controllers")
        elif not is_law(imported) and (imported == "nsmc" or rank(imported) > WINGS.index(LAWS_MAY_IMPORT)):
            wrong.append(f"{path}:{line}: a law imports {imported}, above {LAWS_MAY_IMPORT}")
    return wrong


MODULES = sorted(NSMC.rglob("*.py"))
LAW_MODULES = sorted(LAWS.glob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(NSMC.parent)))
def test_no_wing_imports_a_higher_one(path: Path):
    assert rank(module_name(path, NSMC)) <= len(WINGS), f"{path}: in no wing of {WINGS}"
    assert violations(path) == []


@pytest.mark.parametrize("path", LAW_MODULES, ids=lambda p: p.name)
def test_a_law_imports_only_up_to_sim(path: Path):
    assert law_violations(path) == []


def test_a_law_importing_the_studies_or_the_top_level_is_caught(tmp_path):
    probe = tmp_path / "controllers" / "probe.py"
    probe.parent.mkdir()
    probe.write_text(
        "import nsmc\nfrom nsmc.sim.plant import Plant\nfrom nsmc.studies import bench\nimport controllers.pd_gravity\n"
    )
    assert [message.split(": ", 1)[1] for message in law_violations(probe)] == [
        "a law imports nsmc, above sim",
        "a law imports nsmc.studies, above sim",
        "imports controllers.pd_gravity; a law's installed name is nsmc.controllers",
    ]


def test_a_lazy_or_relative_import_upwards_is_caught(tmp_path):
    root = tmp_path / "nsmc"
    (root / "robots").mkdir(parents=True)
    probe = root / "robots" / "probe.py"
    probe.write_text(
        "from nsmc.errors import NsmcError\nfrom . import robot\n\ndef f():\n    from ..viewer import scene\n    import controllers.pd_gravity\n"
        "    from nsmc.controllers import slotine_li\n"
    )
    found = violations(probe, root)
    assert [message.split(": ", 1)[1] for message in found] == [
        "imports nsmc.viewer, a higher wing",
        "nsmc imports the laws' package (controllers.pd_gravity)",
        "nsmc imports the laws' package (nsmc.controllers)",
    ]
