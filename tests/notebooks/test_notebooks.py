"""Execute the notebooks headless, as nbmake would: every cell runs without an error."""
from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"


def execute_notebook(path: Path, timeout: int = 600) -> nbformat.NotebookNode:
    """Run every cell of ``path`` with its folder as the working directory; return the notebook."""
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    return nb


def outputs_of(nb, kind: str) -> list:
    return [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])
            if o.get("output_type") == kind]


@pytest.mark.notebook
@pytest.mark.realdata
def test_01_database_notebook_runs():
    nb = execute_notebook(NOTEBOOKS / "01_database.ipynb")
    assert outputs_of(nb, "error") == []
    shown = "\n".join(str(o["data"].get("text/plain", "")) for o in outputs_of(nb, "execute_result"))
    assert "MotionDatabase(" in shown and "609 clips" in shown
    assert "thesis_table2" in shown                  # the class table beside the thesis's
    widgets = [o for o in outputs_of(nb, "execute_result") + outputs_of(nb, "display_data")
               if "application/vnd.jupyter.widget-view+json" in o["data"]]
    assert len(widgets) >= 2                         # the filter and the player
