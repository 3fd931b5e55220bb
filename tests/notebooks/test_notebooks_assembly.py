"""Execute notebooks/04_assembly.ipynb headless and check what it shows."""
from __future__ import annotations

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, images, outputs_of, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_assembly_notebook_shows_figures_metrics_and_exports() -> None:
    nb = execute_notebook("04_assembly.ipynb")
    assert_ran_cleanly(nb)
    assert images(nb) == 2                                   # Fig. 20 and Fig. 24
    # the metrics table has results and sources of both queries
    table = next(t for t in plain_texts(nb) if "foot_skate_m_s" in t)
    assert all(word in table for word in ("punch", "walk", "base", "donor", "result", "source_step_deg"))
    assert "border jumps above the sources' largest step: 0 of 12" in printed(nb)
    # two 3D players: Fig. 24 (directly vs adjusted) and base / donor / result
    views = [o for kind in ("display_data", "execute_result") for o in outputs_of(nb, kind)
             if "application/vnd.jupyter.widget-view+json" in o.get("data", {})]
    assert len(views) == 2
    fig24 = next(c for c in nb.cells if c.cell_type == "code" and "fig24 = wb.play(direct, result" in c.source)
    assert "'assembled directly', 'with statistical adjustment'" in fig24.source
    assert "punch_assembly.bvh" in printed(nb)
