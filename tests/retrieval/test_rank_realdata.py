"""Ranked search on the shared corpus: the same hits as the relational search, only ordered;
scores equal to the brute-force oracle; walks to the top. Run with ``-s`` for the figures."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _rank_reference import rank_scores

from workbench.core.body import ROLE_INDEX
from workbench.core.geometry import femur_length
from workbench.errors import QueryError
from workbench.features.registry import DEFAULT_REGISTRY
from workbench.retrieval.dtw import facing_trajectory
from workbench.retrieval.query import query_from_sets
from workbench.retrieval.rank import DEFAULT_STEP

pytestmark = pytest.mark.realdata

WALK, WALK_FRAMES = "bandai_ds1/dataset-1_walk_normal_001", (3, 51)
PUNCH, PUNCH_FRAMES = "bandai_ds1/dataset-1_punch_normal_002", (40, 120)
KEY = ["clip_id", "start_segment", "end_segment", "start_frame", "end_frame"]


@pytest.fixture(scope="module")
def db(corpus_db):
    return corpus_db


@pytest.fixture(scope="module")
def queries(db):
    return {"walk": db.query_from_clip(WALK, "legs", *WALK_FRAMES),
            "punch": db.query_from_clip(PUNCH, "arms", *PUNCH_FRAMES)}


@pytest.mark.parametrize("name, n_hits", [("walk", 568), ("punch", 42)])
def test_ranked_search_returns_the_same_hits_only_ordered(db, queries, name, n_hits) -> None:
    plain = db.search(queries[name], exclude_clip=True)
    ranked = db.search(queries[name], rank="dtw", exclude_clip=True)
    assert len(plain) == len(ranked) == n_hits
    back = ranked.drop(columns="score").sort_values(["clip_id", "start_frame", "end_frame"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(back, plain.sort_values(["clip_id", "start_frame", "end_frame"])
                                  .reset_index(drop=True))
    score = ranked["score"].to_numpy()
    assert np.all(np.diff(score) >= 0) and np.isfinite(score[:10]).all()


def _oracle(db, query, hits: pd.DataFrame, rows: list[int], step: int = DEFAULT_STEP) -> list[float]:
    """Brute-force scores of hits ``rows`` of the ranked table ``hits``: every hit of the same
    clip counts for the stretch, as the definition says."""
    joints = [ROLE_INDEX[r] for r in DEFAULT_REGISTRY.feature_set(query.feature_set).joints]
    q = (facing_trajectory(query.positions, joints) / float(femur_length(query.positions))).astype(np.float64)
    seg = db.segments(query.feature_set).set_index(["clip_id", "seg_no"])
    wanted = sorted({hits["clip_id"].iloc[r] for r in rows})
    clips, all_hits, index_of = [], [], {}
    for k, cid in enumerate(wanted):
        pos = db.canonical(cid)
        clips.append((facing_trajectory(pos, joints) / float(femur_length(pos))).astype(np.float64).tolist())
        for i in np.flatnonzero(hits["clip_id"].to_numpy() == cid):
            h = hits.iloc[i]
            index_of[int(i)] = len(all_hits)
            all_hits.append((k, int(seg.loc[(cid, h["start_segment"]), "start_frame"]),
                             int(seg.loc[(cid, h["end_segment"]), "end_frame"])))
    return rank_scores(q.tolist(), clips, all_hits, 0.5, step, only=[index_of[r] for r in rows])


@pytest.mark.parametrize("name", ["walk", "punch"])
def test_ranked_scores_equal_the_brute_force_oracle(db, queries, name) -> None:
    ranked = db.search(queries[name], rank="dtw", exclude_clip=True)
    rows = [0, 1, len(ranked) // 2, len(ranked) - 2]
    np.testing.assert_allclose(ranked["score"].to_numpy()[rows], _oracle(db, queries[name], ranked, rows),
                               rtol=1e-4)


def test_ranking_moves_walks_to_the_top(db, queries) -> None:
    plain = db.search(queries["walk"], exclude_clip=True)
    ranked = db.search(queries["walk"], rank="dtw", exclude_clip=True)
    figures = {n: ((plain.head(n)["action_class"] == "walk").mean(), (ranked.head(n)["action_class"] == "walk").mean())
               for n in (10, 20, 50)}
    print("\nwalk query, precision of the first n hits (unranked, ranked):", figures)
    assert figures[10][1] >= 0.9 and figures[20][1] >= 0.9
    assert figures[20][1] > figures[20][0]
    best = db.search(queries["walk"], rank="dtw", exclude_clip=True, one_per_clip=True)
    assert best["clip_id"].is_unique and len(best) == plain["clip_id"].nunique()
    assert (best.head(10)["action_class"] == "walk").all()


def test_rank_needs_the_query_motion(db) -> None:
    with pytest.raises(QueryError, match="needs the query's motion"):
        db.search(query_from_sets([(0, 1), (1, 0), (0, 1)], "legs"), rank="dtw")
