"""Inverted-list index, queries and hits (thesis 3.1.2) on synthetic segment sequences."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.retrieval.index import (
    HITS_COLUMNS,
    InvertedIndex,
    Query,
    counts_by_class,
    hits_table,
    search,
    search_positions,
    search_reference,
)
from workbench.retrieval.segments import encode_vectors, segments_from_clips

# Thesis 3.1.2 worked example: walking motion D and query (1,0),(0,0),(0,1) over (F1, F2)
THESIS_D = [(1, 0), (0, 0), (0, 1), (0, 0), (1, 0), (0, 0), (0, 1), (1, 0)]
THESIS_QUERY = [(1, 0), (0, 0), (0, 1)]
CARD2 = [2, 2]


def clips_table(ids: list[str], classes: list[str], fps: list[float]) -> pd.DataFrame:
    n = len(ids)
    return pd.DataFrame({
        "clip_id": ids, "source": ["synthetic"] * n, "path": [f"{i}.bvh" for i in ids],
        "action_class": classes, "content": classes, "style": ["normal"] * n, "side": [""] * n,
        "subject": ["s"] * n, "fps": fps, "frames": [1000] * n, "duration_s": [1000 / f for f in fps],
        "joints": [22] * n, "skeleton": ["synthetic"] * n, "licence": ["none"] * n,
    })


def frames_from_segments(vectors: list[tuple[int, ...]], lengths: list[int]) -> np.ndarray:
    return np.repeat(np.array(vectors, dtype=np.int8), lengths, axis=0)


@pytest.fixture
def thesis_db() -> tuple[pd.DataFrame, InvertedIndex]:
    values = frames_from_segments(THESIS_D, [3, 4, 5, 3, 2, 6, 3, 4])
    segs = segments_from_clips(["walk"], "legs", [values], CARD2, ["F1", "F2"], 30.0, [120.0])
    return segs, InvertedIndex.from_segments(segs, CARD2)


def test_thesis_inverted_lists(thesis_db: tuple[pd.DataFrame, InvertedIndex]) -> None:
    _, index = thesis_db
    assert index.n_segments == 8 and index.feature_set == "legs"
    # thesis counts segments from 1
    assert (index.postings((1, 0)) + 1).tolist() == [1, 5, 8]
    assert (index.postings((0, 0)) + 1).tolist() == [2, 4, 6]
    assert (index.postings((0, 1)) + 1).tolist() == [3, 7]
    assert index.postings((1, 1)).tolist() == []


def test_thesis_worked_example_hits(thesis_db: tuple[pd.DataFrame, InvertedIndex]) -> None:
    _, index = thesis_db
    query = Query.from_vectors(THESIS_QUERY, CARD2)
    for hits in (search(index, query), search_reference(index, query)):
        assert hits.positions.tolist() == [0, 4]                  # 0-based
        assert (hits.start_segment + 1).tolist() == [1, 5]        # thesis: {1, 5}
        assert hits.end_segment.tolist() == [2, 6]
        assert hits.clip_id.tolist() == ["walk", "walk"]


def test_thesis_hits_table(thesis_db: tuple[pd.DataFrame, InvertedIndex]) -> None:
    segs, index = thesis_db
    hits = search(index, Query.from_vectors(THESIS_QUERY, CARD2))
    table = hits_table(hits, segs, clips_table(["walk"], ["walk"], [120.0]))
    assert list(table.columns) == list(HITS_COLUMNS)
    # segments 0..2 cover analysis frames 0..11 -> native 0..47; segments 4..6 frames 15..25 -> 60..103
    assert table["start_frame"].tolist() == [0, 60]
    assert table["end_frame"].tolist() == [47, 103]
    assert table["duration_s"].tolist() == pytest.approx([48 / 120, 44 / 120])
    assert table["start_segment"].tolist() == [0, 4] and table["end_segment"].tolist() == [2, 6]
    assert table["action_class"].tolist() == ["walk", "walk"]
    long_only = hits_table(hits, segs, clips_table(["walk"], ["walk"], [120.0]), min_duration_s=0.38)
    assert long_only["start_frame"].tolist() == [0]
    short_only = hits_table(hits, segs, clips_table(["walk"], ["walk"], [120.0]), max_duration_s=0.38)
    assert short_only["start_frame"].tolist() == [60]
    assert len(hits_table(hits, segs, clips_table(["walk"], ["walk"], [120.0]), max_hits=1)) == 1


def test_masked_feature_expands_set() -> None:
    q = Query.from_vectors([(1, None), (0, -1)], CARD2)
    assert [s.tolist() for s in q.sets] == [[2, 3], [0, 1]]
    q3 = Query.from_vectors([(None, 1)], [3, 2])
    assert q3.sets[0].tolist() == [1, 3, 5]
    assert q3.vectors(0).tolist() == [[0, 1], [1, 1], [2, 1]]
    both = Query.from_vectors([(None, None)], [3, 2])
    assert both.sets[0].tolist() == [0, 1, 2, 3, 4, 5]
    # an explicit group of vectors is their union
    group = Query.from_vectors([[(0, 0), (1, 1)], (0, 1)], CARD2)
    assert [s.tolist() for s in group.sets] == [[0, 3], [1]]


def test_masked_query_finds_more(thesis_db: tuple[pd.DataFrame, InvertedIndex]) -> None:
    _, index = thesis_db
    # (1,*),(0,0): positions 0 and 4 (the (1,0) at 7 is the clip's last segment)
    hits = search(index, Query.from_vectors([(1, None), (0, 0)], CARD2))
    assert hits.positions.tolist() == [0, 4]
    # (0,*) then (1,0): (0,0)@3 -> (1,0)@4 and (0,1)@6 -> (1,0)@7 (0-based positions)
    hits = search(index, Query.from_vectors([(0, None), (1, 0)], CARD2))
    assert hits.positions.tolist() == [3, 6]


def test_overlapping_sets_raise_or_merge() -> None:
    with pytest.raises(ValueError, match=r"V_1 and V_2 share vectors \[\(1, 0\)\]"):
        Query.from_vectors([(1, None), (1, 0)], CARD2)
    merged = Query.from_vectors([(1, None), (1, 0), (0, 0)], CARD2, overlap="merge")
    assert [s.tolist() for s in merged.sets] == [[2, 3], [0]]
    with pytest.raises(ValueError, match="empty"):
        Query([[1], []], CARD2)
    with pytest.raises(ValueError, match="outside"):
        Query.from_vectors([(2, 0)], CARD2)


def test_from_segments_mask_merges_equal_neighbours() -> None:
    vectors = np.array([(1, 0), (1, 1), (0, 1), (0, 0)])
    exact = Query.from_segments(vectors, CARD2)
    assert [s.tolist() for s in exact.sets] == [[2], [3], [1], [0]]
    fuzzy = Query.from_segments(vectors, CARD2, mask=[1])
    assert [s.tolist() for s in fuzzy.sets] == [[2, 3], [0, 1]]
    by_name = Query.from_segments(vectors, CARD2, mask=["F2"], feature_names=["F1", "F2"])
    assert [s.tolist() for s in by_name.sets] == [[2, 3], [0, 1]]
    per_segment = Query.from_segments(vectors, CARD2, mask=np.array([[0, 0], [0, 0], [1, 0], [0, 0]], bool))
    # (1,0) (1,1) {(0,1),(1,1)} (0,0): V_2 and V_3 overlap in (1,1) -> merged into their union
    assert [s.tolist() for s in per_segment.sets] == [[2], [1, 3], [0]]
    with pytest.raises(ValueError, match="unknown feature"):
        Query.from_segments(vectors, CARD2, mask=["F9"], feature_names=["F1", "F2"])


def test_from_values_run_length_merges_query_motion() -> None:
    values = frames_from_segments([(1, 0), (0, 0), (0, 1)], [5, 2, 7])
    q = Query.from_values(values, CARD2)
    assert [s.tolist() for s in q.sets] == [[2], [0], [1]]


def test_hits_never_straddle_clips() -> None:
    # clip a ends with (1,0),(0,0); clip b starts with (0,1): the query must not match across
    a = frames_from_segments([(0, 1), (1, 0), (0, 0)], [2, 2, 2])
    b = frames_from_segments([(0, 1), (1, 0), (0, 0), (0, 1)], [2, 2, 2, 2])
    segs = segments_from_clips(["a", "b"], "legs", [a, b], CARD2, ["F1", "F2"], 30.0, 30.0)
    index = InvertedIndex.from_segments(segs, CARD2)
    q = Query.from_vectors(THESIS_QUERY, CARD2)
    for hits in (search(index, q), search_reference(index, q)):
        assert hits.clip_id.tolist() == ["b"]
        assert hits.start_segment.tolist() == [1]
    # a query longer than clip a's remaining segments from any start position
    q2 = Query.from_vectors([(0, 0), (0, 1)], CARD2)
    assert search(index, q2).clip_id.tolist() == ["b"]


def random_database(rng: np.random.Generator, n_clips: int, max_segments: int, card: list[int]) -> InvertedIndex:
    size = int(np.prod(card))
    codes, clip_index, seg_no = [], [], []
    for c in range(n_clips):
        m = int(rng.integers(0, max_segments + 1))
        seq = [int(rng.integers(size))]
        for _ in range(m - 1):  # consecutive segments differ, as after run-length merging
            seq.append(int((seq[-1] + rng.integers(1, size)) % size))
        codes += seq[:m]
        clip_index += [c] * m
        seg_no += list(range(m))
    perm = rng.permutation(len(codes))  # from_arrays must not depend on row order
    return InvertedIndex.from_arrays(np.array(codes, np.int64)[perm], np.array(clip_index, np.int64)[perm],
                                     np.array(seg_no, np.int64)[perm], [f"c{i}" for i in range(n_clips)], card)


def random_query(rng: np.random.Generator, card: list[int], length: int) -> Query:
    vecs = (rng.integers(0, 100, size=(length, len(card))) % np.array(card)).astype(np.int64)
    vecs[rng.random(vecs.shape) < 0.3] = -1
    return Query.from_vectors([tuple(v) for v in vecs], card, overlap="merge")


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([[2, 2], [2, 2, 2], [3, 2], [2, 2, 2, 2], [3] * 12]),
       st.integers(1, 12), st.integers(1, 6))
def test_fast_search_equals_literal_intersection(seed: int, card: list[int], n_clips: int, length: int) -> None:
    rng = np.random.default_rng(seed)
    index = random_database(rng, n_clips, 30, card)
    for _ in range(5):
        if rng.random() < 0.5 and index.n_segments:
            # an excerpt of the database itself, exact or with one feature masked
            start = int(rng.integers(index.n_segments))
            n = int(min(length, index.seg_left[start] + 1))
            mask = None if rng.random() < 0.5 else [int(rng.integers(len(card)))]
            query = Query.from_index(index, start, n, mask=mask)
        else:
            query = random_query(rng, card, length)
        fast, ref = search(index, query), search_reference(index, query)
        assert np.array_equal(fast.positions, ref.positions)
        assert np.array_equal(fast.clip_index, ref.clip_index)
        assert np.array_equal(fast.start_segment, ref.start_segment)
        # every hit's window lies in one clip and matches every set
        last = fast.positions + len(query) - 1
        assert np.all(index.seg_clip[fast.positions] == index.seg_clip[last])
        for l, allowed in enumerate(query.sets):
            assert np.all(np.isin(index.seg_code[fast.positions + l], allowed))


def test_code_rank_lookup_dense_and_sparse_agree() -> None:
    rng = np.random.default_rng(11)
    small = random_database(rng, 10, 30, [3, 2, 2])            # dense code -> rank table
    big = random_database(rng, 10, 30, [3] * 12)               # 531,441 codes: binary search
    for index in (small, big):
        size = int(np.prod(index.cardinalities))
        codes = np.concatenate([index.list_codes, rng.integers(0, size, 200)])
        ranks = index.ranks_of(codes)
        known = np.isin(codes, index.list_codes)
        assert np.array_equal(ranks >= 0, known)
        assert np.array_equal(index.list_codes[ranks[known]], codes[known])
    assert small._code_rank is not None and big._code_rank is None


def test_search_never_hands_out_the_index_arrays() -> None:
    rng = np.random.default_rng(5)
    index = random_database(rng, 8, 30, [2, 2])
    q = Query.from_vectors([(1, 0)], [2, 2])                   # one set: the inverted list itself
    first = search(index, q).positions
    expected = first.copy()
    first[:] = -1
    assert np.array_equal(search(index, q).positions, expected)
    assert np.array_equal(index.postings((1, 0)), expected)


def test_excerpt_query_finds_itself() -> None:
    rng = np.random.default_rng(7)
    index = random_database(rng, 20, 40, [2, 2, 2, 2])
    for pos in rng.integers(0, index.n_segments, size=20):
        n = int(min(4, index.seg_left[pos] + 1))
        hits = search(index, Query.from_index(index, int(pos), n))
        assert int(pos) in hits.positions.tolist()


def test_save_load_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    index = random_database(rng, 15, 40, [3, 2, 2])
    path = index.save(tmp_path / "legs.index.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["legs.index.npz"]  # no temp file left
    loaded = InvertedIndex.load(path)
    for name in ("cardinalities", "clip_ids", "clip_offsets", "seg_code", "list_codes", "list_offsets",
                 "list_positions", "seg_rank", "seg_clip", "seg_no", "seg_left"):
        assert np.array_equal(getattr(index, name), getattr(loaded, name)), name
    assert loaded.feature_set == index.feature_set and loaded.feature_names == index.feature_names
    q = random_query(rng, [3, 2, 2], 3)
    assert np.array_equal(search(index, q).positions, search(loaded, q).positions)
    # overwriting keeps one file
    index.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["legs.index.npz"]


def test_load_rejects_damaged_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="bad.npz: cannot read index"):
        InvertedIndex.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.arange(3))
    with pytest.raises(ValueError, match="other.npz: not a workbench index"):
        InvertedIndex.load(other)
    index = random_database(np.random.default_rng(1), 3, 10, [2, 2])
    path = index.save(tmp_path / "ok.npz")
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files}
    fields["list_positions"] = fields["list_positions"][::-1].copy()
    np.savez(tmp_path / "shuffled.npz", **fields)
    with pytest.raises(ValueError, match="shuffled.npz: list_positions"):
        InvertedIndex.load(tmp_path / "shuffled.npz")


def test_from_segments_validates() -> None:
    values = frames_from_segments([(1, 0), (0, 0)], [2, 2])
    segs = segments_from_clips(["a"], "legs", [values], CARD2, ["F1", "F2"], 30.0, 30.0)
    broken = segs.copy()
    broken.loc[1, "code"] = 3
    with pytest.raises(ValueError, match="code 3 does not encode"):
        InvertedIndex.from_segments(broken, CARD2)
    gap = segs.copy()
    gap.loc[1, "seg_no"] = 5
    with pytest.raises(ValueError, match="seg_no of clip 'a'"):
        InvertedIndex.from_segments(gap, CARD2)
    two = pd.concat([segs, segs.assign(feature_set="arms")], ignore_index=True)
    with pytest.raises(ValueError, match="pass feature_set"):
        InvertedIndex.from_segments(two, CARD2)
    assert InvertedIndex.from_segments(two, CARD2, feature_set="arms").n_segments == 2


def test_query_must_match_index() -> None:
    index = random_database(np.random.default_rng(2), 3, 10, [2, 2])
    with pytest.raises(ValueError, match="cardinalities"):
        search(index, Query.from_vectors([(1, 0, 1)], [2, 2, 2]))
    legs = InvertedIndex.from_arrays(index.seg_code, index.seg_clip, index.seg_no, index.clip_ids, [2, 2],
                                     feature_set="legs")
    with pytest.raises(ValueError, match="feature set 'arms'"):
        search(legs, Query.from_vectors([(1, 0)], [2, 2], feature_set="arms"))


def test_counts_by_class_and_sorting() -> None:
    a = frames_from_segments([(1, 0), (0, 0), (1, 0), (0, 0)], [1, 1, 1, 1])
    b = frames_from_segments([(1, 0), (0, 0)], [2, 2])
    c = frames_from_segments([(0, 1), (1, 0), (0, 0)], [1, 1, 1])
    segs = segments_from_clips(["z_punch", "a_walk", "m_punch"], "legs", [a, b, c], CARD2, ["F1", "F2"],
                               30.0, [30.0, 30.0, 60.0])
    index = InvertedIndex.from_segments(segs, CARD2)
    clips = clips_table(["z_punch", "a_walk", "m_punch"], ["punch", "walk", "punch"], [30.0, 30.0, 60.0])
    table = hits_table(search(index, Query.from_vectors([(1, 0), (0, 0)], CARD2)), segs, clips)
    assert table["clip_id"].tolist() == ["a_walk", "m_punch", "z_punch", "z_punch"]
    assert table["start_frame"].tolist() == [0, 2, 0, 2]
    assert table["end_frame"].tolist() == [3, 5, 1, 3]
    counts = counts_by_class(table)
    assert counts.to_dict("list") == {"action_class": ["punch", "walk"], "hits": [3, 1], "clips": [2, 1]}
    missing = clips[clips["clip_id"] != "m_punch"]
    with pytest.raises(ValueError, match="no row for clip_id \\['m_punch'\\]"):
        hits_table(search(index, Query.from_vectors([(1, 0), (0, 0)], CARD2)), segs, missing)


def test_empty_and_absent_codes() -> None:
    index = random_database(np.random.default_rng(5), 2, 0, [2, 2])  # no segments at all
    assert index.n_segments == 0
    assert len(search(index, Query.from_vectors([(1, 0)], CARD2))) == 0
    values = frames_from_segments([(1, 0), (0, 0)], [2, 2])
    segs = segments_from_clips(["a"], "legs", [values], CARD2, ["F1", "F2"], 30.0, 30.0)
    index = InvertedIndex.from_segments(segs, CARD2)
    assert len(search(index, Query.from_vectors([(1, 1), (0, 0)], CARD2))) == 0
    assert encode_vectors(np.array([[1, 1]]), CARD2)[0] not in index.list_codes


def test_excerpt_positions_and_errors(thesis_db: tuple[pd.DataFrame, InvertedIndex]) -> None:
    _, index = thesis_db
    assert index.position("walk", 4) == 4
    q = Query.from_index(index, index.position("walk", 4), 3)
    assert [s.tolist() for s in q.sets] == [[2], [0], [1]] and q.feature_set == "legs"
    with pytest.raises(IndexError, match="runs past the end of clip 'walk'"):
        Query.from_index(index, 6, 3)
    with pytest.raises(KeyError, match="'run' is not in the index"):
        index.position("run", 0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([[2, 2], [3, 2], [2, 2, 2, 2], [3] * 12]), st.integers(1, 12),
       st.integers(2, 6))
def test_run_code_lists_give_the_set_by_set_search(seed: int, card: list[int], n_clips: int, length: int) -> None:
    """Queries of one vector per set are answered from the lists of runs of L segments
    (GramLists): the same positions as the set-by-set test with the lists switched off, and
    as the literal intersection; with the codes kept as lists or as an array alike."""
    import workbench.retrieval.index as index_module

    rng = np.random.default_rng(seed)
    index = random_database(rng, n_clips, 30, card)
    queries = []
    for _ in range(6):                                   # excerpts of the database: one vector per set
        if index.n_segments:
            start = int(rng.integers(index.n_segments))
            n = int(min(length, index.seg_left[start] + 1))
            queries.append(Query.from_index(index, start, n))
    size = int(np.prod(card))
    vecs = [int(c) for c in rng.integers(0, size, length)]
    if all(a != b for a, b in zip(vecs, vecs[1:])):
        queries.append(Query([[c] for c in vecs], card))   # random codes, maybe absent from the index
    got = [search_positions(index, q) for q in queries]
    saved = index_module._GRAM_LIST_CODES, index_module._MAX_GRAM_POSITIONS
    try:
        index_module._GRAM_LIST_CODES = 0                # the codes as an array: searchsorted
        with_arrays = random_database(np.random.default_rng(seed), n_clips, 30, card)
        arrays = [search_positions(with_arrays, q) for q in queries]
        index_module._MAX_GRAM_POSITIONS = 0             # no run lists: the set-by-set test
        plain = random_database(np.random.default_rng(seed), n_clips, 30, card)
        expected = [search_positions(plain, q) for q in queries]
        assert all(plain.gram_lists(len(q)) is None for q in queries)
    finally:
        index_module._GRAM_LIST_CODES, index_module._MAX_GRAM_POSITIONS = saved
    assert any(index.gram_lists(len(q)) is not None for q in queries if len(q) > 1) or not queries
    for q, fast, by_array, slow in zip(queries, got, arrays, expected):
        assert fast.dtype == np.int64 and np.array_equal(fast, slow) and np.array_equal(by_array, slow)
        assert np.array_equal(fast, search_reference(index, q).positions)
    if got and got[0].size:                              # a fresh array: the index's lists stay as they are
        again = got[0].copy()
        got[0][:] = -1
        assert np.array_equal(search_positions(index, queries[0]), again)
