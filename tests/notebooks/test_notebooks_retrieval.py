"""Execute notebooks/03_retrieval.ipynb headless and check what it shows, not only that it ran."""
from __future__ import annotations

import re

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, images, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_retrieval_notebook_shows_the_acceptance_hits_and_the_dtw_table() -> None:
    nb = execute_notebook("03_retrieval.ipynb")
    assert_ran_cleanly(nb)
    assert images(nb) == 7                                   # every plotting cell left a PNG
    # the walk query's hit count as printed (the acceptance figure, also in test_retrieval_realdata)
    walk = re.search(r"^(\d+) hits in (\d+) clips", printed(nb), re.M)
    assert walk is not None and int(walk.group(1)) == 568
    # the comparison table has a relational and a DTW row per query
    table = next(t for t in plain_texts(nb) if "DTW" in t and "precision (hits)" in t)
    assert table.count("relational") == 2 and table.count("DTW") == 2
    rows = {(m.group(1), m.group(2)): int(m.group(3))
            for m in re.finditer(r"^\d+\s+(walk|punch)\s+(relational|DTW)\s+(\d+)\s", table, re.M)}
    # relational hits are the acceptance counts; DTW is asked for as many as the relational search found
    assert rows == {("walk", "relational"): 568, ("walk", "DTW"): 568, ("punch", "relational"): 42, ("punch", "DTW"): 42}
    # ranked: the same hits, walks first; the extended leg set's clips are walks
    out = printed(nb)
    assert "ranked: 568 hits, the same set as unranked: True" in out
    assert "walks among the first 10: unranked 0, ranked 10" in out
    ext = re.search(r"^legs_extended: (\d+) hits in (\d+) clips, ([\d.]+) of them walks", out, re.M)
    assert ext is not None and float(ext.group(3)) >= 0.8
    # the quality table: nine queries, four methods, a mean row
    quality = next(t for t in plain_texts(nb) if "precision at 10" in t)
    for name in ("relational_thesis", "relational_extended", "dtw", "ranked", "(mean)", "elbow strike", "jog"):
        assert name in quality
