"""Execute notebooks/04_assembly.ipynb headless and check what it shows."""
from __future__ import annotations

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, images, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_assembly_notebook_shows_figures_metrics_and_exports() -> None:
    nb = execute_notebook("04_assembly.ipynb")
    assert_ran_cleanly(nb)
    assert images(nb) == 2                                   # Fig. 20 and Fig. 24
    # the metrics table has results and sources of both queries
    table = next(t for t in plain_texts(nb) if "foot_skate_m_s" in t)
    assert all(word in table for word in ("punch", "walk", "base", "donor", "result"))
    assert "punch_assembly.bvh" in printed(nb)
