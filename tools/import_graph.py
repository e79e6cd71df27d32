"""docs/developer.md's listing of imports: every wing of nsmc and what it imports, from the code.

The graph is ``tests/test_layout.py``'s (the same AST walk that checks no wing imports a higher
one and no two modules import each other); this script writes it between the page's markers.

    python tools/import_graph.py          rewrite the listing in docs/developer.md
    python tools/import_graph.py --check  exit 1 if the page is not what the code gives
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_layout import WINGS, module_graph  # noqa: E402 - the suite's own graph

PAGE = ROOT / "docs" / "developer.md"
BEGIN, END = "<!-- imports: begin (python tools/import_graph.py) -->", "<!-- imports: end -->"


def wing(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in WINGS else "nsmc"


def listing() -> str:
    graph = module_graph()
    by_wing: dict[str, dict[str, set[str]]] = defaultdict(dict)
    for module, imported in graph.items():
        by_wing[wing(module)][module] = imported
    lines = []
    for name in [*WINGS, "nsmc"]:
        modules = by_wing.get(name, {})
        if not modules:
            continue
        below = sorted({wing(m) for imported in modules.values() for m in imported} - {name}, key=[*WINGS, "nsmc"].index)
        lines += [f"### `{name}` imports: {', '.join(f'`{w}`' for w in below) or 'nothing of nsmc'}", ""]
        for module in sorted(modules):
            imported = ", ".join(f"`{m}`" for m in sorted(modules[module])) or "—"
            lines.append(f"- `{module}`: {imported}")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if docs/developer.md is out of date")
    args = parser.parse_args()
    text = PAGE.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{BEGIN}\n\n{listing()}\n{END}{tail}"
    if args.check:
        if new != text:
            print(f"{PAGE}: the import listing is out of date; run python tools/import_graph.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
