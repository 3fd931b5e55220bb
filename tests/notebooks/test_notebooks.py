"""Execute the notebooks headless, as nbmake would: every cell runs without an error."""
from __future__ import annotations

from pathlib import Path

import pytest
from _notebooks import execute_notebook, outputs_of

@pytest.mark.notebook
@pytest.mark.realdata
def test_01_database_notebook_runs():
    nb = execute_notebook("01_database.ipynb")
    assert outputs_of(nb, "error") == []
    shown = "\n".join(str(o["data"].get("text/plain", "")) for o in outputs_of(nb, "execute_result"))
    assert "MotionDatabase(" in shown and "609 clips" in shown
    assert "thesis_table2" in shown                  # the class table beside the thesis's
    widgets = [o for o in outputs_of(nb, "execute_result") + outputs_of(nb, "display_data")
               if "application/vnd.jupyter.widget-view+json" in o["data"]]
    assert len(widgets) >= 2                         # the filter and the player
