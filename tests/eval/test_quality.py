"""Quality measures of a hit list (workbench.eval.quality), on hand-made tables with
hand-counted expectations."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from workbench.errors import QueryError, TableError
from workbench.eval.quality import QUERIES, list_scores, precision_recall_curve


def hits(rows: list[tuple[str, str]]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["clip_id", "action_class"])


def test_list_scores_counts_by_hand():
    # 12 rows: walk clips a, b, c (a twice), run clips r, s; relevant walks a, b, c, d
    table = hits([("a", "walk"), ("r", "run"), ("a", "walk"), ("b", "walk"), ("s", "run"), ("c", "walk")]
                 + [("r", "run")] * 6)
    got = list_scores(table, {"walk"}, {"a", "b", "c", "d"})
    assert got["p@5"] == 3 / 5 and got["p@10"] == 4 / 10 and got["p@20"] == 4 / 20   # short list: misses
    assert got["clip_prec"] == 3 / 5 and got["recall"] == 3 / 4
    assert (got["hits"], got["clips"]) == (12, 5)
    # the first R = 2 clips only (DTW's R-precision): a, r
    cut = list_scores(table, {"walk"}, {"a", "b", "c", "d"}, clip_cutoff=2)
    assert cut["clip_prec"] == 1 / 2 and cut["recall"] == 1 / 4 and cut["clips"] == 2


def test_list_scores_of_an_empty_list_and_bad_columns():
    got = list_scores(hits([]), {"walk"}, {"a"})
    assert got["p@10"] == 0.0 and got["clip_prec"] == 0.0 and got["recall"] == 0.0
    assert math.isnan(list_scores(hits([]), {"walk"}, set())["recall"])
    with pytest.raises(TableError, match="action_class"):
        list_scores(pd.DataFrame({"clip_id": ["a"]}), {"walk"}, {"a"})


def test_precision_recall_curve_down_the_list():
    table = hits([("a", "walk"), ("a", "walk"), ("r", "run"), ("b", "walk"), ("s", "run")])
    curve = precision_recall_curve(table, {"a", "b", "d"})
    assert curve["clip_id"].tolist() == ["a", "r", "b", "s"] and curve["rank"].tolist() == [1, 2, 3, 4]
    assert curve["relevant"].tolist() == [True, False, True, False]
    np.testing.assert_allclose(curve["precision"], [1, 1 / 2, 2 / 3, 2 / 4])
    np.testing.assert_allclose(curve["recall"], [1 / 3, 1 / 3, 2 / 3, 2 / 3])
    with pytest.raises(QueryError, match="no relevant"):
        precision_recall_curve(table, set())


def test_the_example_queries_cover_the_issues_classes():
    names = {q.name for q in QUERIES}
    assert {"walk", "run", "jog", "punch", "front kick", "jump", "rising block", "elbow strike"} <= names
    assert all(q.part in ("legs", "arms") and q.relevant for q in QUERIES)
