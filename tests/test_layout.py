"""The wings of nsmc import one way only: each wing imports only the wings below it.

The order follows the data flow of a run (robots -> control -> sim -> viewer -> experiment ->
studies -> cli), with results below sim because the simulator fills a Result, and the viewer
below the experiment wing, whose results folder holds replay.html. Lazy imports inside
functions count too, and no two modules may import each other, directly or through others.

The laws (the repository's ``controllers/``, installed as ``nsmc.controllers``) are a wing of
their own above sim: they may import errors, robots, control, results and sim, and nothing in
nsmc imports them by module name (the registry finds them through entry points). ``urdf/`` and
``experiments/`` (installed as ``nsmc.urdf``, ``nsmc.experiments``) hold files, no code.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

NSMC = Path(__file__).resolve().parents[1] / "nsmc"
LAWS = Path(__file__).resolve().parents[1] / "controllers"

#: bottom to top; a module may import its own wing and any wing below it
WINGS = ("errors", "robots", "control", "results", "sim", "drivers", "viewer", "experiment", "studies", "cli")
#: the highest wing a law may import
LAWS_MAY_IMPORT = "sim"


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def rank(module: str) -> int:
    """``nsmc.sim.plant`` -> the rank of ``sim``; the package root re-exports, and ``python -m
    nsmc`` and the console script's entry point (``nsmc.command``) run the command line, so they
    sit on top."""
    parts = module.split(".")
    return WINGS.index(parts[1]) if len(parts) > 1 and parts[1] not in ("__main__", "command") else len(WINGS)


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


def module_graph(root: Path = NSMC) -> dict[str, set[str]]:
    """Each nsmc module -> the nsmc modules it imports (``from nsmc.sim import plant`` is the
    module nsmc.sim.plant; a package's ``__init__`` counts as the package)."""
    modules = {module_name(path, root): path for path in root.rglob("*.py")}

    def resolve(name: str) -> str:
        while name not in modules and "." in name:
            name = name.rsplit(".", 1)[0]
        return name

    graph = {}
    for module, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
                base = node.module or ""
                if node.level:
                    parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parent + ([base] if base else []))
                found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
        graph[module] = {resolve(name) for name in found if name.split(".")[0] == root.name} - {module, root.name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: strongly connected groups of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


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


def test_no_two_modules_import_each_other():
    assert circles(module_graph()) == []


def test_an_import_circle_is_caught(tmp_path):
    root = tmp_path / "nsmc"
    (root / "sim").mkdir(parents=True)
    (root / "sim" / "__init__.py").write_text("")
    (root / "sim" / "a.py").write_text("def f():\n    from nsmc.sim import b\n")
    (root / "sim" / "b.py").write_text("from nsmc.sim.c import x\n")
    (root / "sim" / "c.py").write_text("from . import a\nx = 1\n")
    assert circles(module_graph(root)) == [["nsmc.sim.a", "nsmc.sim.b", "nsmc.sim.c"]]


def test_the_developer_page_lists_the_imports_the_code_has():
    tool = Path(__file__).resolve().parents[1] / "tools" / "import_graph.py"
    done = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
