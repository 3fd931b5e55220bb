"""Execute notebooks/04_assembly.ipynb headless (nbclient) and check it ran cleanly.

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
NOTEBOOK = REPO / "notebooks" / "04_assembly.ipynb"

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_assembly_notebook_runs_without_errors() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [(i, o.get("ename"), o.get("evalue")) for i, c in enumerate(code) for o in c.outputs
              if o.output_type == "error"]
    assert errors == []
    stderr = [o.get("text", "") for c in code for o in c.outputs
              if o.output_type == "stream" and o.get("name") == "stderr"]
    assert not any("Traceback" in s or "Warning" in s for s in stderr), stderr
    # Fig. 20 and Fig. 24 left a PNG each; the metrics table has results and sources of both queries
    images = sum(1 for c in code for o in c.outputs if "image/png" in o.get("data", {}))
    assert images == 2
    table = next(o["data"]["text/plain"] for c in code for o in c.outputs
                 if "foot_skate_m_s" in o.get("data", {}).get("text/plain", ""))
    assert all(word in table for word in ("punch", "walk", "base", "donor", "result"))
    printed = "".join(o.get("text", "") for c in code for o in c.outputs if o.output_type == "stream")
    assert "punch_assembly.bvh" in printed
