"""Execute notebooks/02_keyframe_editor.ipynb headless and check what it shows."""
from __future__ import annotations

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, outputs_of, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]

WIDGET = "application/vnd.jupyter.widget-view+json"


def test_keyframe_editor_notebook_builds_searches_and_shows_the_editor() -> None:
    nb = execute_notebook("02_keyframe_editor.ipynb")
    assert_ran_cleanly(nb)
    out = printed(nb)
    assert "keys at frames [0, 14, 30, 66, 85]" in out
    assert "right elbow = LowerArm_R" in out and "on below 110°" in out
    # the punch and walk queries find hits, shown by class
    punch_hits = int(out.split(" punch hits")[0].split()[-1])
    walk_hits = int(out.split(" walk hits")[0].split()[-1])
    assert punch_hits > 0 and walk_hits > 0
    counts = [t for t in plain_texts(nb) if "action_class" in t and "clips" in t]
    assert len(counts) == 4 and "walk" in counts[1] and "walk" in counts[3]
    for name in ("punch", "walk"):                       # the shipped Fig. 21 / 22 queries find hits
        assert int(out.split(f"shipped {name}: ")[1].split(" hits")[0].split()[-1]) > 0
    # the hit player and the editor are widgets
    widgets = [o for kind in ("display_data", "execute_result") for o in outputs_of(nb, kind) if WIDGET in o.get("data", {})]
    assert len(widgets) >= 2
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    assert any(WIDGET in o.get("data", {}) for o in last.outputs)
