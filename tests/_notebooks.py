"""Running the project's notebooks headless (nbclient), as JupyterLab's "Run all" would.

The notebooks open the project's database through ``workbench.notebook.notebook_database``
(``$WORKBENCH_DB`` or ``<repo>/db``, built from the data or ``../shared/mocap`` when
missing); the kernel runs with the notebooks folder as cwd.
"""
from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def execute_notebook(name: str, timeout: int = 600) -> nbformat.NotebookNode:
    """Run every cell of ``notebooks/<name>`` with its folder as the working directory."""
    path = NOTEBOOKS / name
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    return nb


def outputs_of(nb: nbformat.NotebookNode, kind: str) -> list:
    """Every output of the code cells whose ``output_type`` is ``kind``."""
    return [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])
            if o.get("output_type") == kind]


def assert_ran_cleanly(nb: nbformat.NotebookNode) -> None:
    """No cell raised, and nothing reached stderr with a traceback or a warning."""
    errors = [(o.get("ename"), o.get("evalue")) for o in outputs_of(nb, "error")]
    assert errors == []
    stderr = [o.get("text", "") for o in outputs_of(nb, "stream") if o.get("name") == "stderr"]
    assert not any("Traceback" in s or "Warning" in s for s in stderr), stderr


def printed(nb: nbformat.NotebookNode) -> str:
    """Everything the cells printed to stdout."""
    return "".join(o.get("text", "") for o in outputs_of(nb, "stream") if o.get("name") == "stdout")


def images(nb: nbformat.NotebookNode) -> int:
    """Number of PNG outputs."""
    return sum(1 for kind in ("display_data", "execute_result") for o in outputs_of(nb, kind)
               if "image/png" in o.get("data", {}))


def plain_texts(nb: nbformat.NotebookNode) -> list[str]:
    """The text/plain form of every rich output (tables, reprs)."""
    return [str(o["data"].get("text/plain", "")) for kind in ("display_data", "execute_result")
            for o in outputs_of(nb, kind)]
