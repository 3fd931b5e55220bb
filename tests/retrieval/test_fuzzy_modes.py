"""The fuzzy modes of a query (issue 8.6): "sets" (thesis 3.1.2), "adaptive" (Müller et al.
2005's adaptive fuzzy hits), "transitions" (the workbench default), "exact".

Every mode's hits are checked against the brute-force references of
``tests/_retrieval_reference.py``: a loop over clips and positions testing ``w in V_l``
literally for "sets", and for "adaptive" an enumeration of every (first, last) segment pair
with a search over all ways of cutting it into L runs, run l inside V_l (no use of the
disjointness the implementation relies on), and a run-merging walk (used on the real corpus).
"""
from __future__ import annotations

import numpy as np
import pytest
from _retrieval_reference import adaptive_hits_by_cuts, adaptive_hits_by_runs, sets_hits
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.retrieval.index import InvertedIndex, Query, search_adaptive_positions, search_positions
from workbench.retrieval.query import (
    FUZZY_MODES,
    THESIS_FUZZY_MODE,
    derive_sets,
    fuzzy_mode,
    query_from_sets,
    query_from_values,
)

CARD = [2, 2]     # codes: (0,0) -> 0, (0,1) -> 1, (1,0) -> 2, (1,1) -> 3


def index_of(clips: list[list[int]], card=CARD) -> InvertedIndex:
    codes = np.concatenate([np.asarray(w, np.int64) for w in clips]) if clips else np.zeros(0, np.int64)
    clip_index = np.repeat(np.arange(len(clips)), [len(w) for w in clips])
    seg_no = np.concatenate([np.arange(len(w)) for w in clips]) if clips else np.zeros(0, np.int64)
    return InvertedIndex.from_arrays(codes, clip_index, seg_no, [f"c{i}" for i in range(len(clips))], card)


def as_triples(index: InvertedIndex, first: np.ndarray, last: np.ndarray) -> list[tuple[int, int, int]]:
    assert np.array_equal(index.seg_clip[first], index.seg_clip[last])      # a hit stays in its clip
    return [(int(c), int(a), int(b)) for c, a, b in
            zip(index.seg_clip[first], index.seg_no[first], index.seg_no[last])]


# ----------------------------------------------------------------------------------------
# synthetic segment tables
# ----------------------------------------------------------------------------------------
# two clips: a walk whose steps pass through (0,0) once, and one through (1,1)
WALK_00 = [2, 0, 1, 2, 1, 0, 2]       # (1,0) (0,0) (0,1) (1,0) (0,1) (0,0) (1,0)
WALK_11 = [1, 3, 2, 3, 1, 2]          # (0,1) (1,1) (1,0) (1,1) (0,1) (1,0)


def test_sets_and_adaptive_on_a_synthetic_table() -> None:
    clips = [WALK_00, WALK_11]
    index = index_of(clips)
    # one step each, the passing poses allowed after the step: V = {(1,0),(0,0)}, {(0,1),(1,1)}
    sets = [{2, 0}, {1, 3}]
    q = Query([sorted(s) for s in sets], CARD)
    first = search_positions(index, q)
    assert as_triples(index, first, first + 1) == sets_hits(clips, sets) == [
        (0, 1, 2), (0, 3, 4), (1, 2, 3)]
    # adaptive: (1,0)(0,0) is one run of V_1, (1,1)(0,1) one run of V_2
    a, b = search_adaptive_positions(index, q)
    assert as_triples(index, a, b) == adaptive_hits_by_cuts(clips, sets) == [
        (0, 0, 2), (0, 3, 4), (1, 2, 4)]


def test_adaptive_with_singleton_sets_equals_sets() -> None:
    clips = [WALK_00, WALK_11, [0, 1, 0, 1]]
    index = index_of(clips)
    q = Query([[2], [1]], CARD)
    a, b = search_adaptive_positions(index, q)
    first = search_positions(index, q)
    assert a.tolist() == first.tolist() and b.tolist() == (first + 1).tolist()


def test_adaptive_hits_stop_at_clip_ends() -> None:
    clips = [[2, 0], [1, 3], [2, 1]]              # V_1 run ends a clip; V_2 run opens the next
    index = index_of(clips)
    q = Query([[0, 2], [1, 3]], CARD)
    a, b = search_adaptive_positions(index, q)
    assert as_triples(index, a, b) == adaptive_hits_by_cuts(clips, [{0, 2}, {1, 3}]) == [(2, 0, 1)]
    assert search_adaptive_positions(index_of([]), q)[0].size == 0
    assert search_adaptive_positions(index, Query([[0], [3]], CARD))[0].size == 0   # absent pair


@st.composite
def clips_and_sets(draw):
    n_codes = draw(st.sampled_from([4, 6]))
    card = [2, 2] if n_codes == 4 else [3, 2]
    clips = []
    for _ in range(draw(st.integers(1, 4))):
        n = draw(st.integers(0, 12))
        w = [draw(st.integers(0, n_codes - 1))] if n else []
        for _ in range(n - 1):                    # exact segments: neighbours differ
            w.append((w[-1] + draw(st.integers(1, n_codes - 1))) % n_codes)
        clips.append(w)
    L = draw(st.integers(1, 4))
    sets: list[set[int]] = []
    for _ in range(L):                            # consecutive sets disjoint (thesis 3.1.2)
        allowed = [c for c in range(n_codes) if not sets or c not in sets[-1]]
        sets.append(set(draw(st.lists(st.sampled_from(allowed), min_size=1, max_size=3))))
    return clips, sets, card


@settings(max_examples=200, deadline=None)
@given(clips_and_sets())
def test_random_sets_and_adaptive_equal_brute_force(case) -> None:
    clips, sets, card = case
    clips = [w for w in clips if w] or [[0]]
    index = index_of(clips, card)
    q = Query([sorted(s) for s in sets], card)
    first = search_positions(index, q)
    assert as_triples(index, first, first + len(sets) - 1) == sets_hits(clips, sets)
    a, b = search_adaptive_positions(index, q)
    assert as_triples(index, a, b) == adaptive_hits_by_cuts(clips, sets) == adaptive_hits_by_runs(clips, sets)


# ----------------------------------------------------------------------------------------
# sets derived from the query
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("codes, lengths, expected", [
    # the thesis's walk: (1,0) (0,0)x1 (0,1) (1,1)x2 (1,0): each transition joins the pose before it
    ([2, 0, 1, 3, 2], [6, 1, 6, 2, 5], [[0, 2], [1, 3], [2]]),
    # a transition that is the next pose stays the next pose's: (1,0) (0,1)x1 (0,0)x1 (0,1)
    ([2, 1, 0, 1], [6, 1, 1, 6], [[0, 2], [1]]),
    # one transition vector after two consecutive poses: only the earlier set allows it
    ([2, 0, 1, 0, 3], [5, 1, 5, 1, 5], [[0, 2], [1], [3]]),
    # a transition that is the previous pose stays that pose's
    ([2, 1, 2, 3], [5, 5, 1, 5], [[2], [1], [3]]),
    # leading transitions join the first pose; a flicker inside one pose joins it
    ([0, 2, 1], [1, 5, 5], [[0, 2], [1]]),
    ([2, 0, 2, 1], [5, 1, 5, 5], [[0, 2], [1]]),
])
def test_derive_sets_by_hand(codes, lengths, expected) -> None:
    _, _, _, sets = derive_sets(codes, lengths, 2)
    assert [s.tolist() for s in sets] == expected


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(1, 6)), min_size=1, max_size=15),
       st.integers(0, 4))
def test_derived_sets_are_disjoint_and_hold_only_what_the_query_shows(rows, min_frames) -> None:
    codes, lengths = [], []
    for c, n in rows:                               # exact segments: neighbours differ
        if codes and codes[-1] == c:
            lengths[-1] += n
        else:
            codes.append(c)
            lengths.append(n)
    first, last, stable, sets = derive_sets(codes, lengths, min_frames)
    for l, s in enumerate(sets):
        shown = {codes[r] for r in range(first[l], last[l] + 1) if lengths[r] <= min_frames}
        assert int(stable[l]) in s.tolist() and set(s.tolist()) <= shown | {int(stable[l])}
        if l + 1 < len(sets):
            assert not set(s.tolist()) & set(sets[l + 1].tolist())
    if min_frames == 0:
        assert [s.tolist() for s in sets] == [[c] for c in codes]


# ----------------------------------------------------------------------------------------
# queries under each mode
# ----------------------------------------------------------------------------------------
THESIS_WALK = np.array([(1, 0)] * 6 + [(0, 0)] + [(0, 1)] * 6 + [(1, 1)] * 2 + [(1, 0)] * 5, dtype=np.int8)


def test_mode_names() -> None:
    assert FUZZY_MODES == ("transitions", "sets", "adaptive", "exact") and THESIS_FUZZY_MODE == "sets"
    assert fuzzy_mode(True) == "transitions" and fuzzy_mode(False) == "exact"
    assert [fuzzy_mode(m) for m in FUZZY_MODES] == list(FUZZY_MODES)
    with pytest.raises(ValueError, match="expected one of"):
        fuzzy_mode("fuzzy")
    with pytest.raises(ValueError, match="expected one of"):
        query_from_values(THESIS_WALK, "legs", fuzzy=1)


def test_query_from_values_under_each_mode() -> None:
    old = query_from_values(THESIS_WALK, "legs")
    for q in (old, query_from_values(THESIS_WALK, "legs", True), query_from_values(THESIS_WALK, "legs", "transitions")):
        assert q.fuzzy == "transitions" and q.min_frames == 2
        assert [s.tolist() for s in q.sets] == [[2], [1], [2]]
    exact = query_from_values(THESIS_WALK, "legs", "exact")
    assert exact.fuzzy == "exact" and exact.min_frames == 0
    assert [s.tolist() for s in exact.sets] == [[2], [0], [1], [3], [2]]
    assert [s.tolist() for s in query_from_values(THESIS_WALK, "legs", False).sets] == [[2], [0], [1], [3], [2]]
    for mode in ("sets", "adaptive"):
        q = query_from_values(THESIS_WALK, "legs", mode)
        assert q.fuzzy == mode and q.on_exact_segments
        assert [s.tolist() for s in q.sets] == [[0, 2], [1, 3], [2]]
        assert q.segments["frames"].tolist() == old.segments["frames"].tolist()   # the same stable segments
        # without transitions the sets are singletons: the exact query
        q0 = query_from_values(THESIS_WALK, "legs", mode, min_frames=0)
        assert [s.tolist() for s in q0.sets] == [s.tolist() for s in exact.sets]


def test_derived_sets_with_a_mask_expand_the_masked_feature() -> None:
    q = query_from_values(THESIS_WALK, "legs", "sets", mask=["F2"])
    # F1 alone: 1x6, 0x7, 1x7 -- sets over (F1, F2) with F2 free
    assert q.features == ("F1", "F2") and q.mask == ("F2",)
    assert [s.tolist() for s in q.sets] == [[2, 3], [0, 1], [2, 3]]


def test_query_from_sets() -> None:
    q = query_from_sets([[(1, 0), (0, 0)], (0, 1), (1, None)], "legs", "adaptive")
    assert q.fuzzy == "adaptive" and q.segments is None and q.min_frames == 0
    assert [s.tolist() for s in q.sets] == [[0, 2], [1], [2, 3]]
    with pytest.raises(ValueError, match="disjoint"):
        query_from_sets([(1, 0), [(1, 0), (0, 1)]], "legs")
    with pytest.raises(ValueError, match="'sets' or 'adaptive'"):
        query_from_sets([(1, 0)], "legs", "transitions")


def test_repr_names_the_mode_and_the_thesis() -> None:
    text = {m: repr(query_from_values(THESIS_WALK, "legs", m)) for m in FUZZY_MODES}
    assert "fuzzy='transitions' (workbench default; not the thesis's)" in text["transitions"]
    assert "fuzzy='sets' (thesis 3.1.2)" in text["sets"]
    assert "fuzzy='adaptive' (Müller et al. 2005 adaptive fuzzy hits; not the thesis's)" in text["adaptive"]
    assert "fuzzy='exact'" in text["exact"]
    assert "thesis 3.1.2" not in text["transitions"] + text["adaptive"] + text["exact"]
    assert "sets given" in repr(query_from_sets([(1, 0)], "legs"))
