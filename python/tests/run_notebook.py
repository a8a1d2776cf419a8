"""Executes a notebook with nbclient in this interpreter's own kernel and fails (exit 1)
on the first cell that raised, printing it: how tests/cli/python.rs runs
examples/reproduce.ipynb.

    python run_notebook.py NOTEBOOK [EXECUTED_COPY]
"""

import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError


def main() -> int:
    path = Path(sys.argv[1])
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}})
    try:
        client.execute()
    except CellExecutionError as e:
        print(f"{path}: a cell failed:\n{e}", file=sys.stderr)
        return 1
    finally:
        if len(sys.argv) > 2:
            nbformat.write(nb, sys.argv[2])
    cells = sum(1 for c in nb.cells if c.cell_type == "code")
    print(f"{path}: {cells} code cells ran without error")
    return 0


if __name__ == "__main__":
    sys.exit(main())
