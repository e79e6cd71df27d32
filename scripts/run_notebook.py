"""Execute a notebook in a fresh Jupyter kernel, from a given working directory (scripts/test.sh).

    python scripts/run_notebook.py NOTEBOOK WORKDIR

A real kernel (ipykernel, through nbclient), as a user's Jupyter runs it: a cell that raises
fails the run with the cell's traceback. The notebook file itself is not rewritten.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbclient
import nbformat


def main() -> int:
    notebook, workdir = Path(sys.argv[1]), Path(sys.argv[2])
    nb = nbformat.read(notebook, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(workdir)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        print(f"{notebook}: a cell failed:\n{exc}", file=sys.stderr)
        return 1
    print(f"{notebook}: {sum(c.cell_type == 'code' for c in nb.cells)} code cells ran")
    return 0


if __name__ == "__main__":
    sys.exit(main())
