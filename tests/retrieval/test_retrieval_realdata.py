"""Relational retrieval on the shared corpus (../shared/mocap): acceptance of issue 4.

A leg query from a Bandai normal walk must return walks (any style, any source) as the
majority of its hits; an arm query from a Bandai punch must find the CMU boxing takes. Both
are compared with the subsequence-DTW baseline on the same excerpt. Run with ``-s`` to see
the precision-by-class tables.
"""
from __future__ import annotations

import time

import numpy as np
import pandas as pd
import pytest
from _retrieval_reference import as_rows, reference_hits

import workbench as wb
from workbench.eval.dtw import dtw_search_database
from workbench.eval.metrics import precision_by_class
from workbench.features.registry import compute_features
from workbench.retrieval.index import counts_by_class
from workbench.retrieval.query import infer_body_map, query_from_motion

pytestmark = pytest.mark.realdata

WALK = "bandai_ds1/dataset-1_walk_normal_001"
WALK_FRAMES = (3, 51)           # one gait cycle: (0,1) (1,0) (0,1), no transition inside
PUNCH = "bandai_ds1/dataset-1_punch_normal_002"
PUNCH_FRAMES = (40, 120)        # two right jabs, guard to guard: (1,1) (0,1) (1,1) (0,1) (1,1)
# one gait cycle with each step's passing poses allowed after it (hand-written sets)
PASSING_SETS = [[(0, 1), (1, 1)], [(1, 0), (0, 0)], [(0, 1), (1, 1)]]
BOXING = {"cmu_bfa_m21/content_box-1", "cmu_bfa_m21/content_box-2", "cmu_bfa_m21/content_box-3"}


@pytest.fixture(scope="module")
def db(corpus_db):
    """The session's database of the whole shared corpus (conftest.corpus_db)."""
    return corpus_db


def _report(title: str, hits: pd.DataFrame, target: str) -> pd.DataFrame:
    table = precision_by_class(hits, target)
    print(f"\n{title}: {len(hits)} hits in {hits['clip_id'].nunique()} clips")
    print(counts_by_class(hits).to_string(index=False))
    print(table.to_string(index=False))
    return table


def test_stored_segments_equal_features_recomputed(db) -> None:
    for clip_id in (WALK, "cmu_style_walks/120_05_EDIT_LOOP", "hachaj_karate/sr3_mae_geri_left_00"):
        for name in ("legs", "arms", "catalogue"):
            assert (
                db.features(clip_id, name).tolist()
                == compute_features(db.canonical(clip_id), db.analysis_fps, name).tolist()
            )
    report = (db.generation / "retrieval.json")
    assert report.exists()
    body = db.clips[db.clips["has_body"]]
    assert set(db.segments("legs")["clip_id"]) == set(body["clip_id"])


def test_walk_query_returns_walks_of_every_source(db) -> None:
    q = db.query_from_clip(WALK, "legs", *WALK_FRAMES)
    assert [s.tolist() for s in q.sets] == [[1], [2], [1]]
    t0 = time.perf_counter()
    hits = db.search(q, exclude_clip=True)
    seconds = time.perf_counter() - t0
    table = _report(f"legs query {WALK} {WALK_FRAMES} (fuzzy, {seconds * 1000:.0f} ms)", hits, "walk")
    assert table.set_index("level").loc["hits", "precision"] > 0.5
    assert table.set_index("level").loc["clips", "precision"] > 0.5
    walks = hits[hits["action_class"] == "walk"]
    assert walks["style"].nunique() >= 10
    # fuzzy matching reaches the CMU walks, whose steps pass through 1-frame (1,1) vectors
    assert {"bandai_ds1", "cmu_bfa_m21", "cmu_style_walks"} <= set(walks["source"])
    exact_query = db.query_from_clip(WALK, "legs", *WALK_FRAMES, fuzzy=False)
    assert [s.tolist() for s in exact_query.sets] == [s.tolist() for s in q.sets]
    exact = db.search(exact_query, exclude_clip=True)
    _report("the same query matched against the exact segments", exact, "walk")

    def cmu_walk_clips(h: pd.DataFrame) -> int:
        return h[(h["action_class"] == "walk") & h["source"].str.startswith("cmu")]["clip_id"].nunique()

    # dropping the 1-frame (1,1) steps reaches CMU walks the exact segments hide
    assert cmu_walk_clips(hits) > cmu_walk_clips(exact)


def test_punch_query_finds_the_boxing_takes(db) -> None:
    q = db.query_from_clip(PUNCH, "arms", *PUNCH_FRAMES)
    assert [s.tolist() for s in q.sets] == [[3], [1], [3], [1], [3]]
    hits = db.search(q, exclude_clip=True)
    table = _report(f"arms query {PUNCH} {PUNCH_FRAMES} (fuzzy)", hits, "shadowbox")
    assert BOXING <= set(hits["clip_id"])
    assert counts_by_class(hits)["action_class"].iloc[0] == "shadowbox"
    assert table.set_index("level").loc["hits", "precision"] > 0.5


@pytest.mark.parametrize("clip_id, frames, feature_set", [(WALK, WALK_FRAMES, "legs"), (PUNCH, PUNCH_FRAMES, "arms")])
def test_search_table_equals_the_general_join(db, clip_id, frames, feature_set) -> None:
    """db.search's gathers (HitMapper) give the rows hits_table's joins give, in its order."""
    from workbench.database.search import database_index
    from workbench.retrieval.index import hits_table, search

    q = db.query_from_clip(clip_id, feature_set, *frames)
    index, table = database_index(db, feature_set, q.features, q.min_frames)
    assert list(index.clip_ids) == sorted(index.clip_ids)      # laid out in hits-table order
    general = hits_table(search(index, q), table, db.clips)
    fast = db.search(q)
    assert len(fast) > 10
    columns = ["clip_id", "action_class", "style", "source", "start_frame", "end_frame", "duration_s"]
    pd.testing.assert_frame_equal(fast[columns], general[columns], check_dtype=False)


@pytest.mark.parametrize("clip_id, frames, feature_set, target", [
    (WALK, WALK_FRAMES, "legs", "walk"),
    (PUNCH, PUNCH_FRAMES, "arms", "shadowbox"),
])
def test_relational_beats_the_dtw_baseline(db, clip_id, frames, feature_set, target) -> None:
    rel = db.search(db.query_from_clip(clip_id, feature_set, *frames), exclude_clip=True)
    t0 = time.perf_counter()
    dtw = dtw_search_database(db, clip_id, feature_set, *frames, top_k=len(rel), max_per_clip=len(rel))
    seconds = time.perf_counter() - t0
    rel_p = _report(f"relational {feature_set}", rel, target).set_index("level")
    dtw_p = _report(f"DTW baseline, same excerpt, top {len(rel)} ({seconds:.2f} s)", dtw, target).set_index("level")
    assert len(dtw) == len(rel)
    assert np.all(np.diff(dtw["cost"].to_numpy()) >= 0)
    assert rel_p.loc["hits", "precision"] > dtw_p.loc["hits", "precision"]


DASH = "bandai_ds1/dataset-1_dash_active_001"
DASH_FRAMES = (1, 44)           # one stride, (0,1) (1,0) (0,1) of F1/F2 like the walk excerpt


def test_legs_extended_tells_walks_from_runs(db) -> None:
    """Issue 12: F1/F2 cannot tell a walk from a run (the walk query's 182 hit clips hold 28
    runs); legs_extended (flight phase, root at rest) keeps the walks and drops the runs and
    the karate stepping on the spot -- and its run query finds runs, not walks."""
    thesis = db.search(db.query_from_clip(WALK, "legs", *WALK_FRAMES), exclude_clip=True)
    q = db.query_from_clip(WALK, "legs_extended", *WALK_FRAMES)
    assert [s.tolist() for s in q.sets] == [[4], [8], [4]]          # F1/F2 as before, no flight, not at rest
    hits = db.search(q, exclude_clip=True)
    table = _report("legs_extended walk query", hits, "walk").set_index("level")
    walk_clips = {c for c, k in zip(hits["clip_id"], hits["action_class"]) if k == "walk"}
    thesis_walk_clips = set(thesis.loc[thesis["action_class"] == "walk", "clip_id"])
    assert table.loc["clips", "precision"] >= 0.8                   # acceptance of issue 12
    assert (len(hits), hits["clip_id"].nunique(), len(walk_clips)) == (384, 95, 91)   # measured
    assert (hits["action_class"] == "run").sum() == 0 and len(walk_clips & thesis_walk_clips) >= 85
    assert {"bandai_ds1", "cmu_bfa_m21", "cmu_style_walks"} <= set(hits.loc[hits["action_class"] == "walk", "source"])
    run_thesis = db.search(db.query_from_clip(DASH, "legs", *DASH_FRAMES), exclude_clip=True)
    runs = db.search(db.query_from_clip(DASH, "legs_extended", *DASH_FRAMES), exclude_clip=True)
    run_table = _report("legs_extended run query", runs, "run").set_index("level")
    assert precision_by_class(run_thesis, "run").set_index("level").loc["clips", "precision"] < 0.2
    assert run_table.loc["clips", "precision"] >= 0.8 and (runs["action_class"] == "walk").sum() == 0
    assert runs.loc[runs["action_class"] == "run", "clip_id"].nunique() >= 25


def test_arms_extended_punch_query_keeps_the_boxing_takes(db) -> None:
    hits = db.search(db.query_from_clip(PUNCH, "arms_extended", *PUNCH_FRAMES), exclude_clip=True)
    _report("arms_extended punch query", hits, "shadowbox")
    assert BOXING <= set(hits["clip_id"])
    # a stretched arm: no karate block or elbow strike among the hits
    assert not hits["action_class"].isin(["defense", "strike"]).any()


def test_query_from_motion_infers_the_body_map(db, mocap_dir) -> None:
    motion = wb.load_motion(mocap_dir / f"{WALK}.bvh")
    assert infer_body_map(motion).name == "bandai_ds1"
    from_file = query_from_motion(motion, "legs")
    from_db = db.query_from_clip(WALK, "legs")
    assert [s.tolist() for s in from_file.sets] == [s.tolist() for s in from_db.sets]
    # CMU BVH and ASF skeletons share joint names but not units: the thigh decides
    assert infer_body_map(wb.load_motion(mocap_dir / "cmu_style_walks/120_05_EDIT_LOOP.bvh")).unit_to_metres == 0.01
    style = infer_body_map(wb.load_motion(mocap_dir / "cmu_bfa_m21/style_HAPPY.bvh"))
    assert style.name == "cmu_bfa_m21" and style.unit_to_metres == pytest.approx(0.0564444, rel=1e-5)
    amc = infer_body_map(wb.load_motion(mocap_dir / "cmu_asfamc/07_05.amc"))
    assert amc.name == "cmu_asfamc"
    hits = db.search(query_from_motion(motion, "legs"), exclude_clip=WALK)
    assert (hits["action_class"] == "walk").mean() > 0.5


@pytest.mark.parametrize("clip_id, frames, feature_set, expected", [
    (WALK, WALK_FRAMES, "legs", 568),       # the acceptance counts, measured before the modes existed
    (PUNCH, PUNCH_FRAMES, "arms", 42),
])
def test_fuzzy_modes_on_the_corpus(db, clip_id, frames, feature_set, expected) -> None:
    default = db.search(db.query_from_clip(clip_id, feature_set, *frames), exclude_clip=True)
    assert len(default) == expected
    for fuzzy in (True, "transitions"):
        q = db.query_from_clip(clip_id, feature_set, *frames, fuzzy=fuzzy)
        pd.testing.assert_frame_equal(db.search(q, exclude_clip=True), default)
    counts = {"transitions": len(default)}
    for mode in ("sets", "adaptive", "exact"):
        q = db.query_from_clip(clip_id, feature_set, *frames, fuzzy=mode)
        hits = db.search(q, exclude_clip=True)
        counts[mode] = len(hits)
        if mode != "exact":
            assert as_rows(hits) == reference_hits(db, feature_set, q.sets, mode == "adaptive", exclude=clip_id)
    print(f"\n{feature_set} query {clip_id} {frames}: hits by mode {counts}")


def test_hand_written_sets_on_the_corpus(db) -> None:
    from workbench.retrieval.query import query_from_sets

    counts = {}
    for mode in ("sets", "adaptive"):
        q = query_from_sets(PASSING_SETS, "legs", mode)
        hits = db.search(q, exclude_clip=WALK)
        assert as_rows(hits) == reference_hits(db, "legs", q.sets, mode == "adaptive", exclude=WALK)
        counts[mode] = (len(hits), int((hits["action_class"] == "walk").sum()))
    print(f"\nhand-written passing-pose sets, (hits, walk hits) by mode: {counts}")


def test_query_from_motion_excerpt_of_a_file(db, mocap_dir) -> None:
    """The thesis walk excerpt (native frames 3..51) from the file: the same as slicing the
    Motion, m[3:52]."""
    motion = wb.load_motion(mocap_dir / f"{WALK}.bvh")
    q = query_from_motion(motion, "legs", start_frame=3, end_frame=51)
    sliced = query_from_motion(motion.slice(3, 52), "legs")
    assert [s.tolist() for s in q.sets] == [s.tolist() for s in sliced.sets]
    assert [s.tolist() for s in q.sets] != [s.tolist() for s in query_from_motion(motion, "legs").sets]
    with pytest.raises(wb.QueryError, match=rf"frames 3\.\.{motion.n_frames} outside"):
        query_from_motion(motion, "legs", start_frame=3, end_frame=motion.n_frames)
