"""Execute notebooks/03_retrieval.ipynb headless (nbclient) and check it ran cleanly.

The notebook opens the project's database through ``workbench.notebook.notebook_database``
(``$WORKBENCH_DB`` or ``<repo>/db``, built from the data or ``../shared/mocap`` when
missing), exactly as in JupyterLab; the kernel runs with the notebooks folder as cwd.
"""
from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = REPO / "notebooks" / "03_retrieval.ipynb"

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_retrieval_notebook_runs_without_errors() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [(i, o.get("ename"), o.get("evalue")) for i, c in enumerate(code) for o in c.outputs
              if o.output_type == "error"]
    assert errors == []
    stderr = [o.get("text", "") for c in code for o in c.outputs if o.output_type == "stream" and o.get("name") == "stderr"]
    assert not any("Traceback" in s or "Warning" in s for s in stderr), stderr
    # every plotting cell left a PNG; the comparison table has a relational and a DTW row per query
    images = sum(1 for c in code for o in c.outputs if "image/png" in o.get("data", {}))
    assert images == 5
    table = next(o["data"]["text/plain"] for c in code for o in c.outputs
                 if "DTW" in o.get("data", {}).get("text/plain", "") and "precision (hits)" in o["data"]["text/plain"])
    assert table.count("relational") == 2 and table.count("DTW") == 2
