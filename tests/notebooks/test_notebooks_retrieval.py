"""Execute notebooks/03_retrieval.ipynb headless and check what it shows, not only that it ran."""
from __future__ import annotations

import re

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, images, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_retrieval_notebook_shows_the_acceptance_hits_and_the_dtw_table() -> None:
    nb = execute_notebook("03_retrieval.ipynb")
    assert_ran_cleanly(nb)
    assert images(nb) == 5                                   # every plotting cell left a PNG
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
