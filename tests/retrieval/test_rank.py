"""Ranked search on synthetic data: the DTW scores against a brute-force oracle, the hit-list
options (one hit per clip, overlapping hits merged or grouped), and the errors."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _rank_reference import rank_scores
from test_retrieval import make_database, standing

from workbench.core.body import ROLE_INDEX
from workbench.core.geometry import femur_length
from workbench.errors import QueryError
from workbench.features.synthetic import synthetic_walk
from workbench.retrieval.dtw import accumulated_costs, dtw_recursion, facing_trajectory
from workbench.retrieval.hits import first_per_clip, merge_groups, order_by_score, overlap_groups
from workbench.retrieval.query import query_from_motion, query_from_sets
from workbench.retrieval.rank import (
    DEFAULT_STEP,
    body_trajectory,
    dtw_scores,
    hit_windows,
    packed_window_scores,
    packed_windows,
    row_windows,
    stacked_body_trajectories,
    stepped_query,
    stepped_rows,
    window_groups,
    window_scores,
)


# ----------------------------------------------------------------------------------------
# scores against the oracle
# ----------------------------------------------------------------------------------------
def _random_case(seed: int):
    rng = np.random.default_rng(seed)
    lengths = [int(rng.integers(5, 40)) for _ in range(3)]
    d = 4
    clips = [rng.normal(size=(n, d)).astype(np.float32) for n in lengths]
    query = rng.normal(size=(int(rng.integers(1, 12)), d)).astype(np.float32)
    hits = []
    for _ in range(int(rng.integers(1, 9))):
        c = int(rng.integers(0, 3))
        s = int(rng.integers(0, lengths[c]))
        e = int(rng.integers(s, min(lengths[c], s + 15)))
        hits.append((c, s, e))
    return query, clips, hits


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("margin, step", [(0.5, 1), (0.5, 2), (0.0, 3), (1.3, 2)])
def test_dtw_scores_equal_the_brute_force_oracle(seed: int, margin: float, step: int) -> None:
    query, clips, hits = _random_case(seed)
    starts = np.cumsum([0] + [len(c) for c in clips])[:-1]
    stacked = np.concatenate(clips)
    clip = np.array([h[0] for h in hits])
    got = dtw_scores(query, stacked, starts[clip], np.array([len(c) for c in clips])[clip],
                     np.array([h[1] for h in hits]), np.array([h[2] for h in hits]), margin=margin, step=step)
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips],
                           hits, margin, step)
    assert got.dtype == np.float64 and got.shape == (len(hits),)
    np.testing.assert_allclose(got, expected, rtol=2e-5, atol=2e-6)


def test_dtw_scores_in_chunks(monkeypatch) -> None:
    """A recursion cut into many chunks gives the same scores."""
    import workbench.retrieval.rank as rank

    query, clips, hits = _random_case(3)
    hits = hits + [(2, 0, 4), (0, 1, 2), (1, 3, 3)]
    stacked = np.concatenate(clips)
    starts = np.cumsum([0] + [len(c) for c in clips])[:-1]
    args = (query, stacked, starts[[h[0] for h in hits]], np.array([len(clips[h[0]]) for h in hits]),
            np.array([h[1] for h in hits]), np.array([h[2] for h in hits]))
    whole = dtw_scores(*args)
    monkeypatch.setattr(rank, "_MAX_CELLS", 1)           # one stretch per chunk
    np.testing.assert_allclose(dtw_scores(*args), whole, rtol=1e-6)
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips], hits,
                           0.5, DEFAULT_STEP)
    np.testing.assert_allclose(whole, expected, rtol=2e-5, atol=2e-6)


def test_exact_copy_scores_zero_and_short_windows_inf() -> None:
    rng = np.random.default_rng(7)
    clip = rng.normal(size=(60, 6)).astype(np.float32)
    query = clip[20:40]
    scores = dtw_scores(query, clip, np.zeros(3, np.int64), np.full(3, 60), np.array([20, 0, 50]),
                        np.array([39, 3, 52]), margin=0.0, step=1)
    assert scores[0] == pytest.approx(0.0, abs=5e-4)     # float32 distances: ~sqrt(eps) |x - mean| near 0
    assert scores[1] == np.inf and scores[2] == np.inf      # 4 and 3 frames cannot hold 20 (tempo x2 at most)


def test_windows_and_groups() -> None:
    w0, w1 = hit_windows(np.array([10, 0, 30]), np.array([19, 3, 39]), np.array([45, 45, 45]), 0.5)
    assert w0.tolist() == [5, 0, 25] and w1.tolist() == [24, 5, 44]
    # clip 7: [0,5] and [6,9] touch, [11,12] is apart; clip 3 on its own
    group, g0, g1 = window_groups(np.array([7, 7, 3, 7]), np.array([6, 0, 2, 11]), np.array([9, 5, 4, 12]))
    assert group.tolist() == [1, 1, 0, 2]
    assert g0.tolist() == [2, 0, 11] and g1.tolist() == [4, 9, 12]
    with pytest.raises(QueryError, match="margin"):
        hit_windows(np.array([1]), np.array([2]), np.array([5]), -0.1)


def test_body_trajectory_is_facing_trajectory_in_femur_units() -> None:
    walk = synthetic_walk(50).astype(np.float64)
    joints = [ROLE_INDEX[r] for r in ("l_hip", "l_knee", "r_ankle")]
    femur = float(femur_length(walk))
    np.testing.assert_allclose(body_trajectory(walk, joints), facing_trajectory(walk, joints) / femur, rtol=1e-6)
    big = walk * 2.0                                  # twice the size: the same trajectory in femur units
    np.testing.assert_allclose(body_trajectory(big, joints), body_trajectory(walk, joints), rtol=1e-5, atol=1e-6)
    stacked = stacked_body_trajectories(np.concatenate([walk, big[:30]]), np.array([0, 50]), joints)
    each = np.concatenate([body_trajectory(walk, joints), body_trajectory(big[:30], joints)])
    np.testing.assert_allclose(stacked, each, rtol=1e-5, atol=1e-6)
    with pytest.raises(QueryError, match="femur"):
        body_trajectory(np.zeros((5, len(ROLE_INDEX), 3)), joints)


# ----------------------------------------------------------------------------------------
# hit-list options on arrays
# ----------------------------------------------------------------------------------------
def test_overlap_groups_merge_and_first_per_clip_exact() -> None:
    from workbench.retrieval.hits import HitRows

    # clip 0: 10-20, 15-30 overlap, 31-40 touches 15-30; 50-60 apart; clip 1: 10-20 alone
    clip = np.array([0, 0, 1, 0, 0])
    start = np.array([15, 10, 10, 50, 31])
    end = np.array([30, 20, 20, 60, 40])
    group = overlap_groups(clip, start, end)
    assert group.tolist() == [0, 0, 1, 2, 0]                  # numbered in the given order
    ints = np.stack([start // 5, start, end // 5, end])
    rows = HitRows(np.arange(5), np.arange(5) + 2, clip, ints, (end - start + 1) / 10.0)
    score = np.array([0.5, 0.2, np.nan, 0.9, 0.7])
    merged, n_merged, merged_score = merge_groups(rows, group, np.array([10.0, 20.0]), score)
    assert merged.clip.tolist() == [0, 1, 0]
    assert merged.start_frame.tolist() == [10, 10, 50] and merged.end_frame.tolist() == [40, 20, 60]
    assert merged.ints[0].tolist() == [2, 2, 10] and merged.ints[2].tolist() == [8, 4, 12]
    assert merged.duration.tolist() == [3.1, 11 / 20.0, 1.1]
    assert n_merged.tolist() == [3, 1, 1]
    assert merged_score.tolist() == [0.2, np.inf, 0.9]       # NaN: no score, ranks last
    assert first_per_clip(np.array([4, 2, 4, 9, 2])).tolist() == [0, 1, 3]


# ----------------------------------------------------------------------------------------
# db.search(rank=..., one_per_clip=..., overlaps=...) on a synthetic database
# ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gait_db(tmp_path_factory):
    """Three walks of different gait (one twice as big), a stand."""
    root = tmp_path_factory.mktemp("rankdb") / "db"
    db, _, _, _ = make_database(root, [
        ("walk_a", "walk", synthetic_walk(150), 30.0),
        ("walk_b", "walk", synthetic_walk(150, stride_hz=0.8, heading_deg=90.0), 60.0),
        ("walk_big", "walk", synthetic_walk(150, stride_hz=1.1) * 1.6, 30.0),
        ("stand", "stand", standing(60), 30.0),
    ])
    return db


def _key(table: pd.DataFrame) -> list[tuple]:
    return sorted(map(tuple, table[["clip_id", "start_frame", "end_frame", "start_segment", "end_segment"]]
                      .to_numpy().tolist()))


def test_ranked_search_has_the_same_hits_ordered_by_score(gait_db) -> None:
    q = gait_db.query_from_clip("walk_a", "legs", 10, 80)
    plain = gait_db.search(q)
    ranked = gait_db.search(q, rank="dtw")
    assert len(plain) > 5 and plain["clip_id"].nunique() == 3
    assert list(ranked.columns) == [*plain.columns, "score"] and ranked["score"].dtype == np.float64
    assert _key(ranked) == _key(plain)
    pd.testing.assert_frame_equal(ranked.drop(columns="score").sort_values(["clip_id", "start_frame"])
                                  .reset_index(drop=True), plain)
    order = ranked.sort_values(["score", "clip_id", "start_frame"], kind="stable").index
    assert order.tolist() == list(range(len(ranked)))
    # at the full rate the query's own place (a hit of its own clip) scores (almost) nothing;
    # on the default step, the stretch's frames may fall between the query's: a frame's offset
    full = gait_db.search(q, rank="dtw", rank_step=1)
    own = full[(full["clip_id"] == "walk_a") & (full["start_frame"] <= 10) & (full["end_frame"] >= 80)]
    assert len(own) and own["score"].min() < 0.02 and full["score"].iloc[0] < 0.02
    # max_hits keeps the best
    pd.testing.assert_frame_equal(gait_db.search(q, rank="dtw", max_hits=3), ranked.head(3))


def test_hits_tables_by_blocks_directly_equal_the_block_constructor(gait_db) -> None:
    """The hits tables assembled from pandas' block classes directly, their labels taken in
    one 2-D gather (the fast paths, taken on this pandas), equal create_dataframe_from_blocks'
    tables with labels taken column by column: ranked, merged, grouped, cut."""
    q = gait_db.query_from_clip("walk_a", "legs", 10, 80)
    options = [{}, {"rank": "dtw"}, {"rank": "dtw", "overlaps": "merge"}, {"overlaps": "group"},
               {"rank": "dtw", "one_per_clip": True, "max_hits": 2}, {"rank": "dtw", "exclude_clip": True}]
    fast = [gait_db.search(q, **kw) for kw in options]
    mappers = [v for k, v in gait_db.tables.items() if k[0] == "hit_mapper"]
    assert mappers and all(m._label_blocks is not None and m._label_matrix is not None for m in mappers)
    saved = [(m._label_blocks, m._label_matrix) for m in mappers]
    try:
        for m in mappers:                                # labels by column, create_dataframe_from_blocks
            m._label_blocks = m._label_matrix = None
        for kw, got in zip(options, fast):
            expected = gait_db.search(q, **kw)
            assert len(expected)
            pd.testing.assert_frame_equal(got, expected)
    finally:
        for m, (blocks, matrix) in zip(mappers, saved):
            m._label_blocks, m._label_matrix = blocks, matrix


def test_ranked_scores_equal_the_oracle_on_the_database(gait_db) -> None:
    q = gait_db.query_from_clip("walk_a", "legs", 10, 80)
    ranked = gait_db.search(q, rank="dtw", exclude_clip=True)
    joints = [ROLE_INDEX[r] for r in ("l_hip", "l_knee", "l_ankle", "l_toes", "r_hip", "r_knee", "r_ankle", "r_toes")]
    query = (facing_trajectory(q.positions, joints) / float(femur_length(q.positions))).astype(np.float64)
    seg = gait_db.segments("legs").set_index(["clip_id", "seg_no"])
    ids = sorted(ranked["clip_id"].unique())
    clips = []
    for cid in ids:
        pos = gait_db.canonical(cid)
        clips.append((facing_trajectory(pos, joints) / float(femur_length(pos))).astype(np.float64).tolist())
    hits = [(ids.index(r.clip_id), int(seg.loc[(r.clip_id, r.start_segment), "start_frame"]),
             int(seg.loc[(r.clip_id, r.end_segment), "end_frame"])) for r in ranked.itertuples()]
    np.testing.assert_allclose(ranked["score"], rank_scores(query.tolist(), clips, hits, 0.5, DEFAULT_STEP),
                               rtol=1e-4, atol=1e-5)


def test_one_per_clip(gait_db) -> None:
    q = gait_db.query_from_clip("walk_a", "legs", 10, 80)
    plain, ranked = gait_db.search(q), gait_db.search(q, rank="dtw")
    first = gait_db.search(q, one_per_clip=True)
    pd.testing.assert_frame_equal(first, plain.drop_duplicates("clip_id").reset_index(drop=True))
    best = gait_db.search(q, rank="dtw", one_per_clip=True)
    pd.testing.assert_frame_equal(best, ranked.drop_duplicates("clip_id").reset_index(drop=True))
    assert best["score"].tolist() == sorted(best["score"]) and best["clip_id"].is_unique


def _groups_by_hand(table: pd.DataFrame) -> list[int]:
    """Group of each row: chains of overlapping or touching ranges of one clip, numbered in
    order of first appearance (plain loops)."""
    n = len(table)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    rows = table[["clip_id", "start_frame", "end_frame"]].to_numpy().tolist()
    for i in range(n):
        for j in range(n):
            if rows[i][0] == rows[j][0] and rows[i][1] <= rows[j][2] + 1 and rows[j][1] <= rows[i][2] + 1:
                parent[find(i)] = find(j)
    ids: dict[int, int] = {}
    return [ids.setdefault(find(i), len(ids)) for i in range(n)]


@pytest.mark.parametrize("rank", [None, "dtw"])
def test_overlaps_group_and_merge(gait_db, rank) -> None:
    q = gait_db.query_from_clip("walk_a", "legs", 10, 80)
    kept = gait_db.search(q, rank=rank)
    grouped = gait_db.search(q, rank=rank, overlaps="group")
    pd.testing.assert_frame_equal(grouped.drop(columns="group"), kept)
    assert grouped["group"].tolist() == _groups_by_hand(kept)
    assert grouped["group"].nunique() < len(grouped)           # the walks' hits overlap
    merged = gait_db.search(q, rank=rank, overlaps="merge")
    by_hand = kept.assign(group=grouped["group"]).groupby("group", sort=False).agg(
        clip_id=("clip_id", "first"), start_frame=("start_frame", "min"), end_frame=("end_frame", "max"),
        n_merged=("clip_id", "size"), **({"score": ("score", "min")} if rank else {}))
    if rank:
        by_hand = by_hand.sort_values(["score", "clip_id", "start_frame"], kind="stable")
    for col in by_hand.columns:
        assert merged[col].tolist() == by_hand[col].tolist(), col
    fps = gait_db.clips.set_index("clip_id")["fps"]
    frames = merged["end_frame"] - merged["start_frame"] + 1
    np.testing.assert_allclose(merged["duration_s"], frames / fps.reindex(merged["clip_id"]).to_numpy())
    assert list(merged.columns[-1:]) == ["n_merged"]


def test_rank_errors(gait_db) -> None:
    hand = query_from_sets([(1, 0), (0, 1)], "legs")
    assert hand.positions is None
    with pytest.raises(QueryError, match="needs the query's motion"):
        gait_db.search(hand, rank="dtw")
    with pytest.raises(QueryError, match="rank='cosine'"):
        gait_db.search(gait_db.query_from_clip("walk_a", "legs", 10, 80), rank="cosine")
    with pytest.raises(QueryError, match="overlaps='join'"):
        gait_db.search(hand, overlaps="join")
    assert len(gait_db.search(hand, overlaps="merge")) > 0  # the options need no motion


def test_query_positions() -> None:
    walk = synthetic_walk(90)
    q = query_from_motion(walk, "legs", start_frame=10, end_frame=59)
    assert q.positions.shape == (50, len(ROLE_INDEX), 3) and q.positions.dtype == np.float32
    np.testing.assert_array_equal(q.positions, walk[10:60].astype(np.float32))
    assert not q.positions.flags.writeable and walk.flags.writeable


def test_query_from_clip_positions(gait_db) -> None:
    q = gait_db.query_from_clip("walk_b", "legs", 20, 100)      # 60 fps native: analysis 10 .. 50
    np.testing.assert_array_equal(q.positions, gait_db.canonical("walk_b")[10:51])


def test_dtw_scores_on_a_centred_cache() -> None:
    """Trajectories shifted by an origin, with their squared norms: the same scores."""
    query, clips, hits = _random_case(5)
    stacked = np.concatenate(clips) + 40.0               # far from the origin: float32 needs the centring
    starts = np.cumsum([0] + [len(c) for c in clips])[:-1]
    args = (starts[[h[0] for h in hits]], np.array([len(clips[h[0]]) for h in hits]),
            np.array([h[1] for h in hits]), np.array([h[2] for h in hits]))
    origin = stacked.mean(axis=0)
    centred = stacked - origin
    norms = np.einsum("ij,ij->i", centred, centred)
    cached = dtw_scores(query + 40.0, centred, *args, origin=origin, squared_norms=norms)
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips], hits,
                           0.5, DEFAULT_STEP)
    np.testing.assert_allclose(cached, expected, rtol=2e-5, atol=2e-6)
    np.testing.assert_allclose(dtw_scores(query + 40.0, stacked, *args), expected, rtol=2e-5, atol=2e-6)


def test_a_clip_without_body_size_scores_inf_and_leaves_the_others_alone() -> None:
    query, clips, hits = _random_case(9)
    stacked = np.concatenate(clips)
    starts = np.cumsum([0] + [len(c) for c in clips])[:-1]
    spoilt = stacked.copy()
    spoilt[starts[0]:starts[1]] = np.nan                 # clip 0: NaN rows (no femur length)
    hits = hits + [(0, 0, 2), (1, 0, 3)]
    args = (starts[[h[0] for h in hits]], np.array([len(clips[h[0]]) for h in hits]),
            np.array([h[1] for h in hits]), np.array([h[2] for h in hits]))
    good = dtw_scores(query, stacked, *args)
    bad = dtw_scores(query, spoilt, *args)
    in_clip0 = np.array([h[0] == 0 for h in hits])
    assert np.all(bad[in_clip0] == np.inf)
    np.testing.assert_array_equal(bad[~in_clip0], good[~in_clip0])


def test_a_clip_without_body_size_does_not_spoil_the_next_clips_stretches() -> None:
    """Stretches lie side by side in one recursion: a clip of NaN rows just before another
    clip's stretches leaves their scores as they are (its NaN used to spread through the
    padding columns' minima into them), on both paths."""
    rng = np.random.default_rng(0)
    clips = [rng.normal(size=(30, 4)).astype(np.float32) for _ in range(3)]
    stacked = np.concatenate(clips)
    starts = np.array([0, 30, 60])
    spoilt = stacked.copy()
    spoilt[0:30] = np.nan
    query = rng.normal(size=(8, 4)).astype(np.float32)
    hits = [(0, 5, 12), (0, 20, 28), (1, 0, 6), (1, 10, 20), (2, 3, 9)]
    clip = np.array([h[0] for h in hits])
    args = (starts[clip], np.full(5, 30), np.array([h[1] for h in hits]), np.array([h[2] for h in hits]))
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips],
                           hits, 0.5, 1)
    for step in (1, 2):
        good = dtw_scores(query, stacked, *args, step=step)
        bad = dtw_scores(query, spoilt, *args, step=step)
        assert np.all(bad[:2] == np.inf) and np.all(np.isfinite(good))
        np.testing.assert_array_equal(bad[2:], good[2:])
        origin = stacked.mean(axis=0)
        centred = spoilt - origin
        norms = np.einsum("ij,ij->i", centred, centred)
        first = starts[clip]
        r0, r1 = row_windows(first + args[2], first + args[3], first, first + 29, 0.5)
        tabled = window_scores(query, centred, first, r0, r1, step=step, origin=origin, squared_norms=norms,
                               table=stepped_rows(centred, norms, step))
        assert np.all(tabled[:2] == np.inf)
        np.testing.assert_allclose(tabled[2:], good[2:], rtol=1e-5)
    np.testing.assert_allclose(dtw_scores(query, spoilt, *args, step=1)[2:], expected[2:], rtol=2e-5, atol=2e-6)


# ----------------------------------------------------------------------------------------
# the fast paths: the stepped table, the recursion without start tracking, table order
# ----------------------------------------------------------------------------------------
def test_stepped_rows_lay_out_each_phase_in_consecutive_rows() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(11, 4)).astype(np.float32)
    norms = rng.random(11).astype(np.float32)
    for step in (1, 3, 4):
        table = stepped_rows(x, norms, step)
        assert table.rows.shape == (12, 6) and table.step == step and table.row_of.shape == (11,)
        assert table.rows[0].tolist() == [0.0] * 4 + [float(np.float32(1e30)), 1.0]   # the padding frame
        # phase by phase: rows p, p + step, ... of x, each [x, |x|^2, 1], from table row 1 on
        expected = [r for p in range(step) for r in range(p, 11, step)]
        assert sorted(table.row_of.tolist()) == list(range(1, 12))
        for k, r in enumerate(expected):
            assert table.row_of[r] == 1 + k
            assert table.rows[1 + k].tolist() == x[r].tolist() + [float(norms[r]), 1.0]
    spoilt = x.copy()
    spoilt[5] = np.nan                                   # a frame without body size: the padding frame
    table = stepped_rows(spoilt, norms, 3)
    assert table.rows[table.row_of[5]].tolist() == table.rows[0].tolist()
    assert table.rows[table.row_of[4]].tolist() == x[4].tolist() + [float(norms[4]), 1.0]


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("step", [1, 2, 3, 4])
def test_window_scores_on_the_stepped_table_equal_the_oracle(seed: int, step: int, monkeypatch) -> None:
    """The database's path (windows as rows, the stepped table) against the brute-force
    oracle, in one pass and cut into chunks; and bit for bit dtw_scores' path, also with a
    clip of NaN rows among the others."""
    import workbench.retrieval.rank as rank

    query, clips, hits = _random_case(seed)
    hits = hits + [(0, 0, 1), (2, 1, 3)]
    stacked = np.concatenate(clips)
    starts = np.cumsum([0] + [len(c) for c in clips])[:-1]
    first = starts[[h[0] for h in hits]]
    n = np.array([len(clips[h[0]]) for h in hits])
    start, end = np.array([h[1] for h in hits]), np.array([h[2] for h in hits])
    r0, r1 = row_windows(first + start, first + end, first, first + n - 1, 0.5)
    origin = stacked.mean(axis=0)
    spoilt = stacked.copy()
    spoilt[starts[1]:starts[2]] = np.nan                 # clip 1: no body size
    for x in (stacked, spoilt):
        centred = x - origin
        norms = np.einsum("ij,ij->i", centred, centred)
        table = stepped_rows(centred, norms, step)
        got = window_scores(query, centred, first, r0, r1, step=step, origin=origin, squared_norms=norms,
                            table=table)
        plain = dtw_scores(query, centred, first, n, start, end, step=step, origin=origin, squared_norms=norms)
        np.testing.assert_array_equal(got, plain)        # the same operations on the same values
    centred = stacked - origin
    norms = np.einsum("ij,ij->i", centred, centred)
    table = stepped_rows(centred, norms, step)
    got = window_scores(query, centred, first, r0, r1, step=step, origin=origin, squared_norms=norms, table=table)
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips], hits,
                           0.5, step)
    np.testing.assert_allclose(got, expected, rtol=2e-5, atol=2e-6)
    monkeypatch.setattr(rank, "_MAX_CELLS", 1)           # one stretch per chunk
    chunked = window_scores(query, centred, first, r0, r1, step=step, origin=origin, squared_norms=norms, table=table)
    np.testing.assert_allclose(chunked, got, rtol=1e-6)
    with pytest.raises(QueryError, match="table for step"):
        window_scores(query, centred, first, r0, r1, step=step + 1, origin=origin, squared_norms=norms, table=table)


def test_row_windows_are_hit_windows_shifted() -> None:
    rng = np.random.default_rng(4)
    n = rng.integers(1, 60, 50)
    s = rng.integers(0, n)
    e = np.minimum(s + rng.integers(0, 20, 50), n - 1)
    for margin in (0.0, 0.5, 1.3):
        w0, w1 = hit_windows(s, e, n, margin)
        r0, r1 = row_windows(s + 100, e + 100, 100, n + 99, margin)
        assert (r0 - 100).tolist() == w0.tolist() and (r1 - 100).tolist() == w1.tolist()
    with pytest.raises(QueryError, match="margin"):
        row_windows(s, e, 0, n - 1, np.nan)


@pytest.mark.parametrize("m, width", [(2, 3), (5, 40), (9, 301)])
def test_recursion_without_start_tracking_is_the_tracked_one(m: int, width: int) -> None:
    """The ranking's recursion (no start tracking) gives the baseline's costs bit for bit."""
    rng = np.random.default_rng(m)
    local = rng.random((m, width)).astype(np.float32)
    local[:, [0, 1, width // 2, width // 2 + 1]] = np.inf           # padding before two stretches
    plain, none = dtw_recursion(local, track_start=False)
    tracked, _ = dtw_recursion(local, track_start=True)
    assert none is None
    np.testing.assert_array_equal(plain, tracked)
    with_tail = accumulated_costs(local, tail=2)                    # the ranking's: an inf sentinel after
    np.testing.assert_array_equal(with_tail, np.r_[tracked, np.inf, np.inf].astype(np.float32))
    np.testing.assert_array_equal(accumulated_costs(local[:1], tail=1), np.r_[local[0], np.inf].astype(np.float32))


def test_order_by_score_in_table_order_is_the_lexsort() -> None:
    rng = np.random.default_rng(5)
    clip_rank = np.sort(rng.integers(0, 6, 80))
    start = rng.integers(0, 30, 80)
    table = np.lexsort((start, clip_rank))
    clip_rank, start = clip_rank[table], start[table]
    score = rng.choice([0.5, 1.0, 2.0, np.inf, np.nan], 80)         # many ties
    expected = np.lexsort((start, clip_rank, np.where(np.isnan(score), np.inf, score)))
    assert order_by_score(score, clip_rank, start).tolist() == expected.tolist()
    assert order_by_score(score, clip_rank, start, in_table_order=True).tolist() == expected.tolist()


def test_local_costs_in_column_blocks_are_the_distances(monkeypatch) -> None:
    """float32 local costs made in blocks of columns (one BLAS thread each) against the
    distances summed in float64 by hand."""
    import workbench.retrieval.dtw as dtw

    rng = np.random.default_rng(6)
    q = rng.normal(size=(5, 4)).astype(np.float32)
    x = rng.normal(size=(23, 4)).astype(np.float32)
    expected = np.sqrt(((q[:, None, :].astype(np.float64) - x[None, :, :]) ** 2).sum(axis=2))
    whole = dtw.local_costs(q, x, np.float32)
    monkeypatch.setattr(dtw, "_SERIAL_PRODUCT_CELLS", 5 * 4 * 3)   # blocks of 3 columns, the last of 2
    monkeypatch.setattr(dtw, "_ONE_BLAS_THREAD", False)            # (blocks only when BLAS may use threads)
    blocks = dtw.local_costs(q, x, np.float32)
    assert blocks.shape == (5, 23) and blocks.dtype == np.float32
    np.testing.assert_allclose(blocks, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(whole, expected, rtol=1e-5, atol=1e-5)
    # the ranking's: the sums inside one product of augmented rows [-2q, 1, |q|^2] . [x, |x|^2, 1]
    rows = np.c_[x, (x * x).sum(axis=1), np.ones(23)].astype(np.float32)
    monkeypatch.setattr(dtw, "_SERIAL_PRODUCT_CELLS", 5 * 6 * 3)
    aug_blocks = dtw.augmented_costs(dtw.augmented_query(q), rows)
    assert aug_blocks.shape == (5, 23) and aug_blocks.dtype == np.float32
    np.testing.assert_allclose(aug_blocks, expected, rtol=1e-5, atol=1e-5)
    monkeypatch.undo()
    np.testing.assert_allclose(dtw.augmented_costs(dtw.augmented_query(q), rows), expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("step", [1, 3, 4])
def test_packed_window_scores_in_any_hit_order_and_across_touching_clips(seed: int, step: int) -> None:
    """packed_window_scores (the database's path) on hits given in a random order, with
    windows that touch across the border of two clips stacked back to back (they must not
    chain), equals the brute-force oracle hit by hit."""
    rng = np.random.default_rng(100 + seed)
    lengths = [int(rng.integers(8, 40)) for _ in range(3)]
    clips = [rng.normal(size=(n, 4)).astype(np.float32) for n in lengths]
    query = rng.normal(size=(int(rng.integers(2, 10)), 4)).astype(np.float32)
    hits = [(0, lengths[0] - 3, lengths[0] - 1), (1, 0, 2), (1, 1, 4), (2, 0, lengths[2] - 1)]   # 0|1 touch
    for _ in range(int(rng.integers(2, 8))):
        c = int(rng.integers(0, 3))
        s = int(rng.integers(0, lengths[c]))
        hits.append((c, s, int(rng.integers(s, min(lengths[c], s + 12)))))
    hits = [hits[k] for k in rng.permutation(len(hits))]
    stacked = np.concatenate(clips)
    starts = np.cumsum([0] + lengths)[:-1]
    first = starts[[h[0] for h in hits]]
    n = np.array([lengths[h[0]] for h in hits])
    r0, r1 = row_windows(first + np.array([h[1] for h in hits]), first + np.array([h[2] for h in hits]), first,
                         first + n - 1, 0.5)
    origin = stacked.mean(axis=0)
    centred = stacked - origin
    table = stepped_rows(centred, np.einsum("ij,ij->i", centred, centred), step)
    got = packed_window_scores(packed_windows(first, r0, r1, step), table, stepped_query(query, step, origin))
    expected = rank_scores(query.astype(np.float64).tolist(), [c.astype(np.float64).tolist() for c in clips], hits,
                           0.5, step)
    np.testing.assert_allclose(got, expected, rtol=2e-5, atol=2e-6)
    assert packed_window_scores(np.zeros((5, 0), np.int64), table, stepped_query(query, step, origin)).size == 0
