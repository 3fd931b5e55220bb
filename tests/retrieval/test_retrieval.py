"""Relational retrieval on synthetic data: the fuzzy rule, build-time tables, the feature
cache, and MotionDatabase.segments/search/query_from_clip on a synthetic database folder."""
from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from _retrieval_reference import as_rows, reference_hits

from workbench.core.geometry import native_to_analysis
from workbench.database import open_database
from workbench.database.search import database_segments
from workbench.errors import QueryError
from workbench.features.catalogue import F1, F2
from workbench.features.registry import DEFAULT_REGISTRY, compute_features
from workbench.features.synthetic import synthetic_walk
from workbench.retrieval.cache import feature_digest, feature_set_digest
from workbench.retrieval.index import Query, hits_table, search
from workbench.retrieval.query import (
    FUZZY_MIN_FRAMES,
    RetrievalQuery,
    query_from_motion,
    query_from_values,
    smooth_runs,
    smooth_segments,
)
from workbench.retrieval.segments import segments_from_clips
from workbench.retrieval.tables import (
    build_retrieval_tables,
    clip_features,
    compute_clip_features,
    index_for_set,
    retrieval_tables,
    segments_for_set,
)


# ----------------------------------------------------------------------------------------
# a synthetic database folder (no motion files: clips table + canonical array + tables)
# ----------------------------------------------------------------------------------------
def make_database(root: Path, specs, registry=DEFAULT_REGISTRY, cache: bool = True):
    """specs: (clip_id, action_class, canonical positions at 30 fps, native fps)."""
    gen = root / "gen-000001"
    gen.mkdir(parents=True)
    (root / "cache").mkdir()
    rows, arrays, start = [], [], 0
    for clip_id, action, pos, fps in specs:
        n = pos.shape[0]
        frames = int(round(n * fps / 30.0))
        rows.append(dict(clip_id=clip_id, source="synthetic", path=f"{clip_id}.bvh", action_class=action,
                         content=action, style=None, side=None, subject=None, fps=float(fps), frames=frames,
                         duration_s=frames / fps, joints=19, skeleton="canonical", licence=None,
                         sha256=clip_id, analysis_frames=n, has_body=n > 0, analysis_start=start))
        arrays.append(np.asarray(pos, dtype=np.float32))
        start += n
    clips = pd.DataFrame(rows)
    canonical = np.concatenate(arrays)
    clips.to_parquet(gen / "clips.parquet", index=False)
    np.save(gen / "canonical.npy", canonical)
    (gen / "meta.json").write_text(json.dumps({"analysis_fps": 30.0}))
    report = build_retrieval_tables(gen, clips, canonical, 30.0, cache_dir=True if cache else None, registry=registry)
    (root / "CURRENT").write_text("gen-000001")
    return open_database(root), report, clips, canonical


def standing(n: int = 60) -> np.ndarray:
    """One pose held still: a single (1, 0) legs segment."""
    return np.repeat(synthetic_walk(1), n, axis=0)


@pytest.fixture(scope="module")
def walk_db(tmp_path_factory):
    """walk_a: 0.9 Hz gait, exact (1,0)/(0,1) alternation, 30 fps native;
    walk_b: 0.8 Hz gait facing +X whose steps pass through 1-frame (1,1) transitions, 60 fps native;
    stand: one held pose."""
    root = tmp_path_factory.mktemp("walkdb") / "db"
    db, report, _, _ = make_database(root, [
        ("walk_a", "walk", synthetic_walk(120), 30.0),
        ("walk_b", "walk", synthetic_walk(120, stride_hz=0.8, heading_deg=90.0), 60.0),
        ("stand", "stand", standing(60), 30.0),
    ])
    return db


# ----------------------------------------------------------------------------------------
# the fuzzy rule on arrays
# ----------------------------------------------------------------------------------------
def test_smooth_runs_drops_transitions_and_tiles_the_rows() -> None:
    # one clip: (0,1)x2 (1,0)x16 (0,0)x1 (1,0)x16 (0,1)x3 as codes 1, 2, 0, 2, 1
    first, last, code = smooth_runs([1, 2, 0, 2, 1], [2, 16, 1, 16, 3], [0, 0, 0, 0, 0], 2)
    assert first.tolist() == [0, 4]       # leading transition joins the first stable segment
    assert last.tolist() == [3, 4]        # (1,0) (0,0) (1,0) merge into one
    assert code.tolist() == [2, 1]


def test_smooth_runs_clip_of_transitions_only_has_no_segments() -> None:
    first, last, code = smooth_runs([0, 3, 1, 2, 0], [5, 1, 1, 2, 4], [0, 0, 1, 1, 2], 2)
    assert first.tolist() == [0, 4]
    assert last.tolist() == [1, 4]        # clip 1 (rows 2, 3) vanishes entirely
    assert code.tolist() == [0, 0]        # equal codes in different clips stay apart


def test_smooth_runs_zero_keeps_exact_segments_and_checks_order() -> None:
    first, last, code = smooth_runs([3, 1, 3], [1, 1, 1], [0, 0, 1], 0)
    assert first.tolist() == [0, 1, 2] and last.tolist() == [0, 1, 2] and code.tolist() == [3, 1, 3]
    with pytest.raises(ValueError, match="ordered by clip"):
        smooth_runs([1, 2], [3, 3], [1, 0], 2)


def _legs_table() -> pd.DataFrame:
    v = np.array([(1, 0)] * 5 + [(1, 1)] + [(0, 1)] * 6 + [(0, 0)] * 2 + [(1, 0)] * 4, dtype=np.int8)
    return segments_from_clips(["a", "b"], "legs", [v, v[:4]], [2, 2], ["F1", "F2"], 30.0, [30.0, 60.0])


def test_smooth_segments_fuzzy() -> None:
    out = smooth_segments(_legs_table(), ["F1", "F2"], [2, 2], 2)
    a = out[out["clip_id"] == "a"]
    assert a["seg_no"].tolist() == [0, 1, 2]
    assert a[["F1", "F2"]].to_numpy().tolist() == [[1, 0], [0, 1], [1, 0]]
    assert a["start_frame"].tolist() == [0, 6, 14] and a["end_frame"].tolist() == [5, 13, 17]
    assert a["first_seg"].tolist() == [0, 2, 4] and a["last_seg"].tolist() == [1, 3, 4]
    b = out[out["clip_id"] == "b"]  # 4 frames of (1,0) at 60 fps native
    assert b[["start_frame", "end_frame", "start_frame_native", "end_frame_native"]].to_numpy().tolist() == [
        [0, 3, 0, 7]
    ]
    assert out["code"].tolist() == [2, 1, 2, 2]


def test_smooth_segments_masked_feature_segments_on_the_rest() -> None:
    out = smooth_segments(_legs_table(), ["F1", "F2"], [2, 2], 2, features=["F1"])
    a = out[out["clip_id"] == "a"]
    assert list(out.columns[-3:]) == ["F1", "first_seg", "last_seg"]
    assert a["F1"].tolist() == [1, 0, 1]
    # F1 alone: 1x6 (segments 0-1), 0x8 (segments 2-3), 1x4 -- no transition is short any more
    assert a["start_frame"].tolist() == [0, 6, 14] and a["end_frame"].tolist() == [5, 13, 17]
    assert a["first_seg"].tolist() == [0, 2, 4] and a["last_seg"].tolist() == [1, 3, 4]
    with pytest.raises(ValueError, match="subset"):
        smooth_segments(_legs_table(), ["F1", "F2"], [2, 2], 2, features=["F9"])


def test_query_from_values_exact_and_fuzzy() -> None:
    # the thesis's walk of 3.1.2 with a one-frame (0,0) passing phase
    v = np.array([(1, 0)] * 6 + [(0, 0)] + [(0, 1)] * 6 + [(1, 1)] * 2 + [(1, 0)] * 5, dtype=np.int8)
    exact = query_from_values(v, "legs", fuzzy=False)
    assert isinstance(exact, RetrievalQuery) and exact.min_frames == 0
    assert [s.tolist() for s in exact.sets] == [[2], [0], [1], [3], [2]]
    fuzzy = query_from_values(v, "legs")
    assert fuzzy.min_frames == FUZZY_MIN_FRAMES
    assert [s.tolist() for s in fuzzy.sets] == [[2], [1], [2]]
    assert fuzzy.segments[["start_frame", "end_frame", "frames"]].to_numpy().tolist() == [
        [0, 6, 7],
        [7, 14, 8],
        [15, 19, 5],
    ]
    assert fuzzy.features == ("F1", "F2") and fuzzy.feature_set == "legs"
    # a longer transition rule swallows the 5-frame tail as well
    assert [s.tolist() for s in query_from_values(v, "legs", min_frames=5).sets] == [[2], [1]]


def test_query_from_values_mask_and_errors() -> None:
    v = np.array([(1, 0)] * 4 + [(1, 1)] * 4 + [(0, 1)] * 4, dtype=np.int8)
    q = query_from_values(v, "legs", mask=["F2"])
    assert q.features == ("F1",) and q.cardinalities.tolist() == [2]
    assert [s.tolist() for s in q.sets] == [[1], [0]]
    assert q.segments["frames"].tolist() == [8, 4]
    with pytest.raises(ValueError, match="masks every feature"):
        query_from_values(v, "legs", mask=[0, 1])
    with pytest.raises(ValueError, match="not a feature of set"):
        query_from_values(v, "legs", mask="F3")
    with pytest.raises(ValueError, match="nothing stable"):
        query_from_values(np.array([(1, 0), (0, 1), (0, 1), (1, 1)], np.int8), "legs")
    with pytest.raises(ValueError, match="expected shape"):
        query_from_values(np.zeros((5, 3), np.int8), "legs")


def test_query_from_motion_on_positions_equals_features() -> None:
    pos = synthetic_walk(90)
    q = query_from_motion(pos, "legs")
    assert [s.tolist() for s in q.sets] == [
        s.tolist() for s in query_from_values(compute_features(pos, 30.0, "legs"), "legs").sets
    ]
    # the same walk at 60 fps is resampled to the analysis rate first
    q60 = query_from_motion(synthetic_walk(180, fps=60.0), "legs", fps=60.0)
    assert [s.tolist() for s in q60.sets] == [s.tolist() for s in q.sets]
    with pytest.raises(ValueError, match="canonical positions"):
        query_from_motion(np.zeros((10, 5, 3)), "legs")


def test_query_from_motion_excerpt_is_native_frames_inclusive() -> None:
    pos = synthetic_walk(90)
    q = query_from_motion(pos, "legs", start_frame=10, end_frame=59)
    excerpt = query_from_values(compute_features(pos[10:60], 30.0, "legs"), "legs")
    assert [s.tolist() for s in q.sets] == [s.tolist() for s in excerpt.sets]
    whole = query_from_motion(pos, "legs")
    assert [s.tolist() for s in q.sets] != [s.tolist() for s in whole.sets]
    for start, end in ((0, None), (None, 89)):
        same = query_from_motion(pos, "legs", start_frame=start, end_frame=end)
        assert [s.tolist() for s in same.sets] == [s.tolist() for s in whole.sets]
    with pytest.raises(QueryError, match=r"^motion: frames 0\.\.90 outside its native frames 0\.\.89"):
        query_from_motion(pos, "legs", end_frame=90)
    with pytest.raises(QueryError, match=r"frames 50\.\.10 .*\(or start after end\)"):
        query_from_motion(pos, "legs", start_frame=50, end_frame=10)


def test_native_to_analysis_covers_the_native_range() -> None:
    assert native_to_analysis(0, 239, 60.0, 30.0, 120) == (0, 119)
    assert native_to_analysis(9, 10, 60.0, 30.0, 120) == (4, 5)
    assert native_to_analysis(3, 53, 30.0, 30.0, 120) == (3, 53)
    assert native_to_analysis(10, 19, 100.0, 30.0, 40) == (3, 5)


# ----------------------------------------------------------------------------------------
# build-time tables and the feature cache
# ----------------------------------------------------------------------------------------
def test_build_writes_every_set_and_matches_direct_computation(tmp_path) -> None:
    walks = [synthetic_walk(90), synthetic_walk(70, stride_hz=0.8)]
    db, report, clips, canonical = make_database(tmp_path / "db", [
        ("w0", "walk", walks[0], 30.0), ("w1", "walk", walks[1], 120.0)])
    gen = db.generation
    assert set(report["sets"]) == set(DEFAULT_REGISTRY.feature_sets())
    for name in DEFAULT_REGISTRY.feature_sets():
        fs = DEFAULT_REGISTRY.feature_set(name)
        stored = pd.read_parquet(gen / "segments" / f"{name}.parquet")
        direct = segments_from_clips(["w0", "w1"], name, [compute_features(w, 30.0, name) for w in walks],
                                     fs.cardinalities, fs.features, 30.0, [30.0, 120.0], [90, 280])
        pd.testing.assert_frame_equal(stored, direct, check_dtype=False)
        assert (gen / "index" / f"{name}.npz").exists()
        assert report["sets"][name]["segments"] == len(direct)
        assert report["sets"][name]["digest"] == feature_set_digest(fs)
    assert report["frames"] == 160
    assert db.index("legs").n_segments == len(db.segments("legs"))
    assert db.features("w1", "legs").tolist() == compute_features(walks[1], 30.0, "legs").tolist()


def test_build_tables_equal_each_sets_segments_table_and_index(tmp_path) -> None:
    """A build makes each set's arrow table and inverted lists from the segment columns
    directly; they equal the route through the segments DataFrame (its arrow table, as
    written to parquet, and index_for_set) that sets defined after a build take. Clip ids
    out of sorted order and a clip without frames check the index's clip order."""
    specs = [("zz_walk", "walk", synthetic_walk(60), 30.0), ("b_empty", "none", np.zeros((0, 19, 3)), 30.0),
             ("a_walk", "walk", synthetic_walk(50, stride_hz=0.7), 25.0), ("m_stand", "stand", standing(40), 120.0)]
    _, _, clips, canonical = make_database(tmp_path / "db", specs, cache=False)
    tables = retrieval_tables(clips, canonical, 30.0)
    sets = [DEFAULT_REGISTRY.feature_set(s) for s in DEFAULT_REGISTRY.feature_sets()]
    union = list(dict.fromkeys(f for fs in sets for f in fs.features))
    feats = clip_features(clips, canonical, 30.0, union)
    assert sorted(tables.segments) == sorted(DEFAULT_REGISTRY.feature_sets())
    for name in DEFAULT_REGISTRY.feature_sets():
        fs = DEFAULT_REGISTRY.feature_set(name)
        seg = segments_for_set(fs, feats, clips, 30.0)
        expected = pa.Table.from_pandas(seg, preserve_index=False)
        assert tables.segments[name].equals(expected, check_metadata=True), name
        assert tables.report["sets"][name]["segments"] == len(seg)
        theirs = index_for_set(fs, seg, clips["clip_id"])
        ours = tables.indexes[name]
        assert (ours.feature_set, ours.feature_names) == (theirs.feature_set, theirs.feature_names)
        for field in ("clip_ids", "clip_offsets", "seg_code", "list_codes", "list_offsets", "list_positions"):
            np.testing.assert_array_equal(getattr(ours, field), getattr(theirs, field), err_msg=f"{name} {field}")


def test_feature_cache_reuses_and_recomputes_only_what_changed(tmp_path) -> None:
    walks = [synthetic_walk(60), synthetic_walk(50, stride_hz=0.7)]
    root = tmp_path / "db"
    db, first, clips, canonical = make_database(root, [("w0", "walk", walks[0], 30.0), ("w1", "walk", walks[1], 30.0)])
    n_features = len({f for s in DEFAULT_REGISTRY.feature_sets() for f in DEFAULT_REGISTRY.feature_set(s).features})
    assert first["feature_columns_computed"] == 2 * n_features and first["feature_columns_reused"] == 0
    assert len(list((root / "cache" / "features").glob("*.npz"))) == n_features
    gen2 = root / "gen-000002"
    gen2.mkdir()
    again = build_retrieval_tables(gen2, clips, canonical, 30.0)
    assert again["feature_columns_computed"] == 0 and again["feature_columns_reused"] == 2 * n_features
    for name in ("legs", "catalogue"):
        pd.testing.assert_frame_equal(pd.read_parquet(gen2 / "segments" / f"{name}.parquet"),
                                      pd.read_parquet(db.generation / "segments" / f"{name}.parquet"))
    # one clip's positions change: only its columns are recomputed
    moved = canonical.copy()
    moved[60:] += np.float32(0.01)
    gen3 = root / "gen-000003"
    gen3.mkdir()
    third = build_retrieval_tables(gen3, clips, moved, 30.0)
    assert third["feature_columns_computed"] == n_features and third["feature_columns_reused"] == n_features
    # a redefined feature (other thresholds) recomputes its own column only, and replaces its file
    reg = DEFAULT_REGISTRY.copy()
    reg.register_feature("F1", functools.partial(F1, on=0.3, off=0.1), joints=DEFAULT_REGISTRY.feature("F1").joints,
                         replace=True)
    gen4 = root / "gen-000004"
    gen4.mkdir()
    fourth = build_retrieval_tables(gen4, clips, moved, 30.0, registry=reg)
    assert fourth["feature_columns_computed"] == 2
    assert len(list((root / "cache" / "features").glob("F1-*.npz"))) == 1
    assert fourth["sets"]["legs"]["digest"] != third["sets"]["legs"]["digest"]
    assert fourth["sets"]["arms"]["digest"] == third["sets"]["arms"]["digest"]


def test_build_without_bodies_writes_empty_tables(tmp_path) -> None:
    gen = tmp_path / "gen"
    gen.mkdir()
    clips = pd.DataFrame({"clip_id": ["unmapped"], "fps": [30.0], "frames": [10], "analysis_start": [0],
                          "analysis_frames": [0], "has_body": [False]})
    report = build_retrieval_tables(gen, clips, np.zeros((0, 19, 3), np.float32), 30.0, cache_dir=None)
    assert report["frames"] == 0 and report["sets"]["legs"]["segments"] == 0
    assert pd.read_parquet(gen / "segments" / "legs.parquet").empty


def test_feature_digest_pins_code_and_partial_arguments() -> None:
    # A digest names a definition, not an object: 32 hex characters, the same in a copy of the
    # registry, different for another feature and for F1 re-registered with F2's function.
    f1 = feature_digest("F1")
    assert isinstance(f1, str) and len(f1) == 32 and int(f1, 16) >= 0
    assert f1 != feature_digest("F2")
    reg = DEFAULT_REGISTRY.copy()
    assert feature_digest("F1", reg) == f1
    other = DEFAULT_REGISTRY.copy()
    other.register_feature("F1", F2, joints=DEFAULT_REGISTRY.feature("F1").joints, replace=True)
    assert feature_digest("F1", other) not in (None, f1)
    reg.register_feature("F1_tight", functools.partial(F1, on=0.3, off=0.1), joints=("root",))
    reg.register_feature("F1_loose", functools.partial(F1, on=0.05, off=0.0), joints=("root",))
    assert None not in (feature_digest("F1_tight", reg), feature_digest("F1_loose", reg))
    assert feature_digest("F1_tight", reg) != feature_digest("F1_loose", reg)
    namespace: dict = {}
    exec(compile("def cell_feature(pos, fps):\n    return (pos[:, 0, 1] > 1).astype('int8')\n",
                 "<notebook cell>", "exec"), namespace)
    reg.register_feature("cell_feature", namespace["cell_feature"], joints=("root",))
    assert feature_digest("cell_feature", reg) is None      # no source file: never cached


def test_compute_clip_features_slices_clips() -> None:
    walks = [synthetic_walk(40), synthetic_walk(25, heading_deg=45.0)]
    canonical = np.concatenate(walks)
    out = compute_clip_features(canonical, np.array([0, 40]), np.array([40, 25]), 30.0, ["F1", "F3"])
    assert out.shape == (65, 2) and out.dtype == np.int8
    assert out[40:, 0].tolist() == compute_features(walks[1], 30.0, "legs")[:, 0].tolist()


# ----------------------------------------------------------------------------------------
# MotionDatabase retrieval methods
# ----------------------------------------------------------------------------------------
def test_fuzzy_query_finds_the_walk_with_transitions_exact_does_not(walk_db) -> None:
    exact = walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy=False)
    assert [s.tolist() for s in exact.sets] == [[1], [2], [1], [2]]    # frame 53 opens a (1,0)
    hits = walk_db.search(exact)
    assert hits["clip_id"].tolist() == ["walk_a", "walk_a"]
    assert hits[["start_segment", "end_segment", "start_frame", "end_frame"]].to_numpy().tolist() == [
        [1, 4, 3, 69],
        [3, 6, 37, 102],
    ]

    fuzzy = walk_db.query_from_clip("walk_a", "legs", 3, 53)
    assert [s.tolist() for s in fuzzy.sets] == [[1], [2], [1]]          # the 1-frame tail is dropped
    hits = walk_db.search(fuzzy, exclude_clip=True)
    assert set(hits.columns) >= {"clip_id", "action_class", "style", "source", "start_segment", "end_segment",
                                 "start_frame", "end_frame", "duration_s"}
    assert hits["clip_id"].tolist() == ["walk_b"] * 3
    # stored segment numbers and NATIVE (60 fps) frames, the (1,1) transitions inside the hits
    assert hits[["start_segment", "end_segment", "start_frame", "end_frame"]].to_numpy().tolist() == [
        [1, 4, 8, 119], [4, 7, 82, 195], [6, 9, 158, 239]]
    assert hits["duration_s"].tolist() == pytest.approx([112 / 60, 114 / 60, 82 / 60])
    assert walk_db.search(fuzzy)["clip_id"].tolist() == ["walk_a"] * 3 + ["walk_b"] * 3
    # min_frames=0 matches the same query against the exact segments: walk_b's (1,1) splits two hits
    assert walk_db.search(fuzzy, exclude_clip="walk_a", min_frames=0)["start_frame"].tolist() == [82]


def test_search_equals_the_general_hits_table(walk_db) -> None:
    q = Query.from_vectors([(0, 1), (1, 0)], [2, 2], feature_set="legs")
    general = hits_table(search(walk_db.index("legs"), q), walk_db.segments("legs"), walk_db.clips)
    pd.testing.assert_frame_equal(walk_db.search(q), general, check_dtype=False)
    assert general["clip_id"].tolist() == ["walk_a"] * 3 + ["walk_b"]   # walk_b: (0,1)(1,1)(1,0) is no hit


def test_hit_mapper_sorts_when_the_index_is_not_in_id_order(walk_db) -> None:
    """A database index lists clips in id order, so its hits need no sort; an index laid
    out otherwise (an older generation, a hand-made one) gives the same table, sorted."""
    from workbench.retrieval.hits import HitMapper
    from workbench.retrieval.index import InvertedIndex

    assert list(walk_db.index("legs").clip_ids) == sorted(walk_db.clips["clip_id"])
    seg = walk_db.segments("legs")
    shuffled = InvertedIndex.from_segments(seg, [2, 2], feature_set="legs", clip_ids=["walk_b", "stand", "walk_a"])
    mapper = HitMapper(shuffled, seg, walk_db.clips)
    assert not mapper.position_order_is_table_order
    for q in (Query.from_vectors([(0, 1), (1, 0)], [2, 2], feature_set="legs"),
              Query.from_vectors([[(1, 0), (0, 1)]], [2, 2], feature_set="legs")):
        hits = search(shuffled, q)
        general = hits_table(hits, seg, walk_db.clips)
        assert len(general) > 1 and general["clip_id"].nunique() > 1
        pd.testing.assert_frame_equal(mapper.frame(hits.positions, len(q)), general, check_dtype=False)
        pd.testing.assert_frame_equal(
            mapper.frame(hits.positions, len(q), max_hits=2), general.head(2), check_dtype=False
        )
        pd.testing.assert_frame_equal(walk_db.search(q), general, check_dtype=False)


def test_hits_frame_without_the_block_constructor(walk_db, monkeypatch) -> None:
    """On a pandas without pandas.api.internals the plain constructor gives the same table."""
    import workbench.retrieval.hits as retrieval

    q = walk_db.query_from_clip("walk_a", "legs", 3, 53)
    fast = walk_db.search(q)
    monkeypatch.setattr(retrieval, "_frame_from_blocks", None)
    plain = walk_db.search(q)
    assert len(plain) > 2
    pd.testing.assert_frame_equal(fast, plain)


def test_every_excerpt_finds_its_own_place(walk_db) -> None:
    """A fuzzy query cut anywhere from a clip hits that clip over the excerpt (both sides smooth alike)."""
    for clip_id, step in (("walk_b", 13), ("walk_a", 7)):
        n = int(walk_db.clip(clip_id)["frames"])
        for start in range(0, n - 40, step):
            end = start + 40 + (start % 30)
            if end >= n:
                continue
            try:
                q = walk_db.query_from_clip(clip_id, "legs", start, end)
            except ValueError:          # nothing stable in the excerpt
                continue
            hits = walk_db.search(q)
            mine = hits[
                (hits["clip_id"] == clip_id) & (hits["start_frame"] <= start + 5) & (hits["end_frame"] >= end - 5)
            ]
            assert len(mine) >= 1, (clip_id, start, end, q)


def test_search_filters(walk_db) -> None:
    q = walk_db.query_from_clip("walk_a", "legs", 3, 53)
    all_hits = walk_db.search(q)
    assert len(walk_db.search(q, max_hits=2)) == 2
    assert walk_db.search(q, max_hits=2)["start_frame"].tolist() == all_hits["start_frame"].tolist()[:2]
    longer = walk_db.search(q, min_duration_s=1.8)
    assert longer["clip_id"].tolist() == ["walk_b", "walk_b"]
    assert walk_db.search(q, max_duration_s=1.7)["clip_id"].tolist() == ["walk_a"] * 3 + ["walk_b"]
    assert walk_db.search(q, exclude_clip=["walk_a", "walk_b"]).empty


def test_search_accepts_plain_queries_and_checks_the_set(walk_db) -> None:
    # the thesis's hand-written query (3.1.2): exact matching on the stored segments
    hits = walk_db.search(Query.from_vectors([(0, 1), (1, 1), (1, 0)], [2, 2], feature_set="legs"))
    assert hits[["clip_id", "start_segment", "end_segment"]].to_numpy().tolist() == [["walk_b", 1, 3], ["walk_b", 6, 8]]
    assert (
        walk_db.search(Query.from_vectors([(1, 0)], [2, 2]), feature_set="legs")["clip_id"].tolist().count("stand") == 1
    )
    q = walk_db.query_from_clip("walk_a", "legs")
    with pytest.raises(ValueError, match="built for 'legs'"):
        walk_db.search(q, feature_set="arms")
    with pytest.raises(ValueError, match="names no feature set"):
        walk_db.search(Query.from_vectors([(1, 0)], [2, 2]))
    # a motion (here canonical positions) is turned into a fuzzy query of the given set
    assert walk_db.search(synthetic_walk(60), feature_set="legs")["clip_id"].nunique() == 2


def test_query_from_clip_frames_are_native(walk_db) -> None:
    q = walk_db.query_from_clip("walk_b", "legs", 8, 119)       # native 60 fps = analysis 4..59
    assert q.clip_id == "walk_b" and q.description == "walk_b frames 8..119"
    assert [s.tolist() for s in q.sets] == [[1], [2], [1]]
    assert q.segments["frames"].tolist() == [19, 18, 19]
    with pytest.raises(ValueError, match="outside its native frames"):
        walk_db.query_from_clip("walk_b", "legs", 0, 240)
    with pytest.raises(KeyError, match="no clip"):
        walk_db.query_from_clip("walk_c", "legs")


def test_set_registered_after_the_build_is_segmented_on_first_use(walk_db) -> None:
    reg = DEFAULT_REGISTRY.copy()
    reg.register_feature_set("right_side", ["F1", "F3"])
    seg = database_segments(walk_db, "right_side", registry=reg)
    direct = compute_features(walk_db.canonical("walk_a"), 30.0, reg.feature_set("right_side"))
    a = seg[seg["clip_id"] == "walk_a"]
    assert (a["end_frame"] - a["start_frame"] + 1).sum() == 120
    assert (
        np.repeat(a[["F1", "F3"]].to_numpy(), a["end_frame"] - a["start_frame"] + 1, axis=0).tolist() == direct.tolist()
    )
    assert not (walk_db.generation / "segments" / "right_side.parquet").exists()


# ----------------------------------------------------------------------------------------
# fuzzy modes on a database (issue 8.6): each against a brute-force reference
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["sets", "adaptive"])
def test_sets_modes_on_a_database_equal_brute_force(walk_db, mode) -> None:
    from workbench.retrieval.query import query_from_sets

    # derived from walk_b, whose steps pass through (1,1): the sets allow it after a step
    derived = walk_db.query_from_clip("walk_b", "legs", 0, 150, fuzzy=mode)
    assert any(s.size > 1 for s in derived.sets)
    # and hand-written: each step with its passing poses
    given_ = query_from_sets([[(0, 1), (1, 1)], [(1, 0), (0, 0)], [(0, 1), (1, 1)]], "legs", mode)
    for q in (derived, given_):
        hits = walk_db.search(q)
        assert as_rows(hits) == reference_hits(walk_db, "legs", q.sets, mode == "adaptive")
        assert len(hits) > 0
        excluded = walk_db.search(q, exclude_clip="walk_b")
        assert as_rows(excluded) == reference_hits(walk_db, "legs", q.sets, mode == "adaptive", exclude="walk_b")
    # adaptive: a step and its (1,1) count as one segment, so hits cover whole cycles
    if mode == "adaptive":
        ends = walk_db.search(given_)
        assert (ends["end_segment"] - ends["start_segment"] + 1 > len(given_)).any()


def test_sets_with_singleton_sets_equal_exact(walk_db) -> None:
    from workbench.retrieval.query import query_from_sets

    exact = walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy="exact")
    expected = as_rows(walk_db.search(exact))
    vectors = [tuple(int(x) for x in exact.vectors(l)[0]) for l in range(len(exact))]
    for mode in ("sets", "adaptive"):
        assert as_rows(walk_db.search(query_from_sets(vectors, "legs", mode))) == expected
        # derived without transitions: singleton sets too
        q0 = walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy=mode, min_frames=0)
        assert as_rows(walk_db.search(q0)) == expected
    # a plain Query is matched as "sets": the thesis's formula on exact segments
    assert as_rows(walk_db.search(Query(exact.sets, exact.cardinalities, feature_set="legs"))) == expected


def test_true_means_transitions(walk_db) -> None:
    old = walk_db.search(walk_db.query_from_clip("walk_a", "legs", 3, 53), exclude_clip=True)
    for fuzzy in (True, "transitions"):
        q = walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy=fuzzy)
        assert q.fuzzy == "transitions"
        pd.testing.assert_frame_equal(walk_db.search(q, exclude_clip=True), old)
    assert walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy=False).fuzzy == "exact"


def test_adaptive_with_a_mask_equals_masked_exact(walk_db) -> None:
    """Merging runs of one set is what segmenting the database on the unmasked features does."""
    masked_exact = walk_db.query_from_clip("walk_b", "legs", 0, 150, fuzzy="exact", mask=["F2"])
    adaptive = walk_db.query_from_clip("walk_b", "legs", 0, 150, fuzzy="adaptive", mask=["F2"], min_frames=0)
    assert masked_exact.features == ("F1",) and adaptive.features == ("F1", "F2")
    expected = as_rows(walk_db.search(masked_exact))
    assert len(expected) > 0 and as_rows(walk_db.search(adaptive)) == expected


def test_each_mode_has_its_own_index(walk_db) -> None:
    from workbench.retrieval.query import FUZZY_MODES

    for mode in FUZZY_MODES:
        walk_db.search(walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy=mode))
    keys = [k for k in walk_db.tables if k[0] == "index"]
    modes = {k[2] for k in keys}
    assert set(FUZZY_MODES) <= modes
    objects = {mode: walk_db.tables[next(k for k in keys if k[2] == mode)][0] for mode in FUZZY_MODES}
    assert len({id(o) for o in objects.values()}) == len(FUZZY_MODES)
    with pytest.raises(ValueError, match="exact"):
        walk_db.search(walk_db.query_from_clip("walk_a", "legs", 3, 53, fuzzy="sets"), min_frames=2)
