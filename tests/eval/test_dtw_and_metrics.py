"""Evaluation tables and the subsequence-DTW baseline on synthetic data."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from workbench.core.body import ROLE_INDEX, ROLES
from workbench.eval.dtw import dtw_matches, dtw_search, facing_trajectory, subsequence_dtw
from workbench.eval.metrics import clip_precision_recall, precision_by_class


def clips_table(ids: list[str], classes: list[str], fps: list[float], frames: list[int]) -> pd.DataFrame:
    n = len(ids)
    return pd.DataFrame({
        "clip_id": ids, "source": ["synthetic"] * n, "path": [f"{i}.bvh" for i in ids],
        "action_class": classes, "content": classes, "style": ["normal"] * n, "side": [""] * n,
        "subject": ["s"] * n, "fps": fps, "frames": frames,
        "duration_s": [f / r for f, r in zip(frames, fps)], "joints": [22] * n,
        "skeleton": ["synthetic"] * n, "licence": ["none"] * n,
    })


def test_precision_by_class_thesis_figures() -> None:
    # thesis-style figure: 81 retrieved results, 43 of them punch clips (43 distinct punch clips,
    # 38 results spread over 19 walk clips)
    hits = pd.DataFrame({
        "clip_id": [f"punch{i}" for i in range(43)] + [f"walk{i % 19}" for i in range(38)],
        "action_class": ["punch"] * 43 + ["walk"] * 38,
    })
    table = precision_by_class(hits, "punch")
    assert table["level"].tolist() == ["hits", "clips"]
    assert table["retrieved"].tolist() == [81, 62]
    assert table["of_target"].tolist() == [43, 43]
    assert table["precision"].tolist() == pytest.approx([43 / 81, 43 / 62])
    empty = precision_by_class(hits.iloc[:0], "punch")
    assert empty["retrieved"].tolist() == [0, 0] and empty["precision"].isna().all()


def test_clip_precision_recall() -> None:
    clips = clips_table(["p1", "p2", "p3", "w1", "w2"], ["punch", "punch", "punch", "walk", "walk"],
                        [30.0] * 5, [100] * 5)
    results = {
        "q_punch": pd.DataFrame({"clip_id": ["p1", "p1", "p2", "w1"]}),
        "q_walk": pd.DataFrame({"clip_id": ["w1", "w2", "p3"]}),
        "q_none": pd.DataFrame({"clip_id": pd.Series([], dtype=object)}),
    }
    labels = {"q_punch": "punch", "q_walk": "walk", "q_none": "walk"}
    table = clip_precision_recall(results, labels, clips, exclude={"q_walk": ["w2"]})
    assert table["query"].tolist() == ["q_punch", "q_walk", "q_none", "(mean)"]
    assert table["retrieved"].tolist() == [3, 2, 0, 5]
    assert table["relevant"].tolist() == [3, 1, 2, 6]
    assert table["true_positives"].tolist() == [2, 1, 0, 3]
    assert table["precision"].iloc[:2].tolist() == pytest.approx([2 / 3, 1 / 2])
    assert np.isnan(table["precision"].iloc[2])
    assert table["recall"].iloc[:3].tolist() == pytest.approx([2 / 3, 1.0, 0.0])
    assert table["precision"].iloc[3] == pytest.approx((2 / 3 + 1 / 2) / 2)
    assert table["recall"].iloc[3] == pytest.approx((2 / 3 + 1.0 + 0.0) / 3)
    with pytest.raises(ValueError, match="no label"):
        clip_precision_recall(results, {"q_punch": "punch"}, clips)


def pose(rng: np.random.Generator, frames: int) -> np.ndarray:
    """Random body positions (frames, roles, 3) with hips and shoulders across the X axis
    (facing +Z: the facing direction is left x up, left from hips and shoulders)."""
    pos = rng.normal(scale=0.3, size=(frames, len(ROLES), 3))
    pos[:, ROLE_INDEX["root"]] = 0.0
    pos[:, ROLE_INDEX["l_hip"]] = [0.1, 0.0, 0.0]
    pos[:, ROLE_INDEX["r_hip"]] = [-0.1, 0.0, 0.0]
    pos[:, ROLE_INDEX["l_shoulder"]] = [0.18, 0.5, 0.0]
    pos[:, ROLE_INDEX["r_shoulder"]] = [-0.18, 0.5, 0.0]
    return pos


def test_facing_trajectory_removes_position_and_heading() -> None:
    rng = np.random.default_rng(0)
    base = pose(rng, 5)
    # canonical pose already faces +Z at the origin: trajectory = positions relative to root
    expected = (base - base[:, :1]).reshape(5, -1)
    np.testing.assert_allclose(facing_trajectory(base), expected, atol=1e-6)
    # turn each frame about +Y by a different angle and move it: trajectory unchanged
    yaw = np.array([0.3, -1.2, 2.9, 1.5707963, -3.0])
    turned = np.einsum("fij,fkj->fki", Rotation.from_euler("y", yaw[:, None]).as_matrix(), base)
    moved = turned + np.array([1.0, 0.2, -4.0])
    np.testing.assert_allclose(facing_trajectory(moved), expected, atol=1e-5)
    # joint selection keeps the listed roles in order
    sel = [ROLE_INDEX["l_wrist"], ROLE_INDEX["r_wrist"]]
    out = facing_trajectory(moved, joints=sel)
    assert out.shape == (5, 6) and out.dtype == np.float32
    np.testing.assert_allclose(out, expected.reshape(5, -1, 3)[:, sel].reshape(5, -1), atol=1e-5)


def naive_subsequence_dtw(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Per-cell reference of the documented recurrence for one clip (cost / m per end frame)."""
    m, n = len(q), len(x)
    c = np.linalg.norm(q[:, None, :] - x[None, :, :], axis=2)
    D = np.full((m, n), np.inf)
    D[0] = c[0]
    for i in range(1, m):
        for j in range(n):
            options = []
            if j >= 1:
                options.append(D[i - 1, j - 1])
                if i >= 2:
                    options.append(D[i - 2, j - 1] + c[i - 1, j])
            if j >= 2:
                options.append(D[i - 1, j - 2] + c[i, j - 1])
            D[i, j] = c[i, j] + min(options) if options else np.inf
    return D[m - 1] / m


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 7), st.lists(st.integers(0, 14), min_size=1, max_size=4))
def test_vectorised_dtw_equals_naive_recurrence(seed: int, m: int, lengths: list[int]) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(m, 3))
    clips = [rng.normal(size=(n, 3)) for n in lengths]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    cost, start = subsequence_dtw(q, np.concatenate(clips), starts, block_frames=int(rng.integers(1, 40)))
    expected = np.concatenate([naive_subsequence_dtw(q, x) if len(x) else np.zeros(0) for x in clips])
    np.testing.assert_allclose(cost, expected, rtol=1e-9, atol=1e-9)
    finite = np.isfinite(cost)
    clip_of = np.repeat(np.arange(len(lengths)), lengths)
    frames = np.arange(cost.size)
    # every alignment starts inside its own clip, at or before its end
    assert np.all(start[finite] >= starts[clip_of[finite]])
    assert np.all(start[finite] <= frames[finite])


def random_walks(rng: np.random.Generator, lengths: list[int], d: int = 6) -> list[np.ndarray]:
    return [np.cumsum(rng.normal(size=(n, d)), axis=0).astype(np.float32) for n in lengths]


def test_dtw_finds_planted_subsequence_exactly() -> None:
    rng = np.random.default_rng(11)
    trajs = random_walks(rng, [200, 300, 150, 400])
    query = trajs[2][40:100]
    starts = np.array([0, 200, 500, 650])
    cost, start = subsequence_dtw(query, np.concatenate(trajs), starts)
    best = int(np.argmin(cost))
    assert best == 500 + 99 and start[best] == 500 + 40
    assert cost[best] < 1e-6
    clip, first, last, c = dtw_matches(cost, start, starts, max_per_clip=1)
    assert clip.tolist() == [0, 1, 2, 3]
    assert (first[2], last[2]) == (540, 599)
    assert c[2] < 1e-6 and np.all(c[[0, 1, 3]] > 1.0)


def test_dtw_finds_time_stretched_query() -> None:
    rng = np.random.default_rng(12)
    trajs = random_walks(rng, [250, 250])
    excerpt = trajs[1][100:140]
    stretched = np.repeat(excerpt, np.tile([1, 2], 20), axis=0)  # 60 frames, tempo x1.5 slower
    cost, start = subsequence_dtw(stretched, np.concatenate(trajs), np.array([0, 250]))
    best = int(np.argmin(cost))
    assert (start[best], best) == (350, 389)
    assert cost[best] < 1e-6


def test_dtw_search_hits_table() -> None:
    rng = np.random.default_rng(13)
    trajs = random_walks(rng, [200, 120, 20])
    trajs[1][60:90] = trajs[0][10:40]       # the query appears twice
    query = trajs[0][10:40]
    clips = clips_table(["a", "b", "tiny"], ["punch", "walk", "walk"], [120.0, 30.0, 60.0], [800, 120, 40])
    table = dtw_search(query, trajs, ["a", "b", "tiny"], clips, threshold=1e-6)
    assert table["clip_id"].tolist() == ["a", "b"]
    # analysis frames 10..39 at 30 fps -> native 120 fps frames 40..159; clip b is native 30 fps
    assert table["start_frame"].tolist() == [40, 60]
    assert table["end_frame"].tolist() == [159, 89]
    assert table["duration_s"].tolist() == pytest.approx([1.0, 1.0])
    assert table["start_segment"].isna().all()
    assert list(table.columns)[:9] == ["clip_id", "action_class", "style", "source", "start_segment",
                                       "end_segment", "start_frame", "end_frame", "duration_s"]
    # a clip shorter than half the query has no alignment at all
    everything = dtw_search(query, trajs, ["a", "b", "tiny"], clips)
    # 30 query frames need at least 16 database frames (15 steps of (2,1) + one diagonal): tiny has 20
    assert sorted(everything["clip_id"]) == ["a", "b", "tiny"]
    top = dtw_search(query, trajs, ["a", "b", "tiny"], clips, top_k=1, max_per_clip=3)
    assert len(top) == 1 and top["cost"].iloc[0] < 1e-6
    several = dtw_search(query, trajs, ["a", "b", "tiny"], clips, max_per_clip=3)
    per_clip = several[several["clip_id"] == "a"].sort_values("start_frame")
    assert len(per_clip) == 3
    # matches within a clip do not overlap
    assert np.all(per_clip["start_frame"].to_numpy()[1:] > per_clip["end_frame"].to_numpy()[:-1])
    assert several["cost"].is_monotonic_increasing


def test_dtw_too_short_clip_has_no_match() -> None:
    rng = np.random.default_rng(14)
    trajs = random_walks(rng, [100, 10])
    cost, _ = subsequence_dtw(trajs[0][:40], np.concatenate(trajs), np.array([0, 100]))
    # 40 query frames need at least 21 database frames (19 steps of (2,1) + one diagonal)
    assert np.all(np.isinf(cost[100:]))
    assert np.flatnonzero(np.isfinite(cost)).tolist() == list(range(20, 100))
    clips = clips_table(["a", "b"], ["x", "y"], [30.0, 30.0], [100, 10])
    table = dtw_search(trajs[0][:40], trajs, ["a", "b"], clips)
    assert table["clip_id"].tolist() == ["a"]
