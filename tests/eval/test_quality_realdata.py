"""Issue 12's quality acceptance on the corpus (no timing: that is bench_quality's): filter +
rank has precision at 10 >= DTW's and >= 0.8 on average over the example queries, and the
walk query's clips on legs_extended are >= 0.8 walks."""
from __future__ import annotations

import pytest

from workbench.eval.quality import QUERIES, quality_table

pytestmark = pytest.mark.realdata


def test_ranked_precision_and_walk_clip_precision(corpus_db):
    table = quality_table(corpus_db)
    assert len(table) == 4 * len(QUERIES)
    p10 = table.groupby("method")["p@10"].mean()
    assert p10["ranked"] >= 0.8 and p10["ranked"] >= p10["dtw"], p10.to_dict()
    walk = table[(table["query"] == "walk") & (table["method"] == "relational_extended")].iloc[0]
    assert walk["clip_prec"] >= 0.8 and walk["clips"] == 95
    # the ranked list holds the same hits as the extended filter, only ordered
    same = table[table["method"].isin(["ranked", "relational_extended"])].pivot(index="query", columns="method",
                                                                                  values="hits")
    assert (same["ranked"] == same["relational_extended"]).all()
