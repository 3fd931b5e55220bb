"""Retrieval evaluation and the numerical-similarity baseline (subsequence DTW).

* :func:`precision_by_class` -- how many retrieved results are of the target class (the
  thesis reports e.g. "81 retrieved results, 43 of them punch clips").
* :func:`clip_precision_recall` -- clip-level precision and recall over labelled queries.
* Baseline: subsequence dynamic time warping (open begin and end) of a query trajectory of
  normalised joint positions against every clip's trajectory, :func:`dtw_search`. This is
  the numerical similarity that the thesis's relational features are contrasted with
  (Müller, Röder and Clausen 2005 motivate relational features by DTW's cost on large
  databases and its sensitivity to numerical, not logical, differences).

The trajectories (:func:`facing_trajectory`) and the DTW recursion with its step set
(:func:`subsequence_dtw`) are defined in :mod:`workbench.retrieval.dtw`, one stage lower,
where the ranking of relational hits uses them too; they are re-exported here under the
same names. This module adds the matches per clip and the baseline on a whole database.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..core.body import ROLE_INDEX
from ..core.geometry import analysis_to_native
from ..database.search import excerpt_frames
from ..database.store import MotionStore
from ..errors import TableError
from ..features import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
from ..retrieval.dtw import TRAJECTORY_DEFINITION as _TRAJECTORY_DEFINITION
from ..retrieval.dtw import facing_trajectory, subsequence_dtw
from ..retrieval.index import clip_labels, filter_sort_hits
from ..retrieval.tables import clips_with_body

__all__ = [
    "database_trajectories",
    "dtw_matches",
    "dtw_search",
    "dtw_search_database",
    "facing_trajectory",
    "subsequence_dtw",
]


def dtw_matches(
    cost: np.ndarray,
    start: np.ndarray,
    clip_starts: np.ndarray,
    max_per_clip: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Best non-overlapping matches per clip from :func:`subsequence_dtw` output.

    Repeats ``max_per_clip`` times: in every clip take the end frame of least cost, then
    discard every end frame whose alignment overlaps the chosen ``start .. end``.

    Returns
    -------
    clip (K,), first (K,), last (K,) int64 (clip index and frames within the concatenated
    database, inclusive), cost (K,) float64; ordered by clip, then round.
    """
    cost = np.asarray(cost, dtype=np.float64).copy()
    start = np.asarray(start, dtype=np.int64)
    n = cost.size
    starts = np.asarray(clip_starts, dtype=np.int64).reshape(-1)
    lengths = np.diff(np.concatenate([starts, [n]]))
    clip_of = np.repeat(np.arange(starts.size, dtype=np.int64), lengths)
    frames = np.arange(n, dtype=np.int64)
    found: list[tuple[np.ndarray, ...]] = []
    for _ in range(max_per_clip):           # loop over rounds: few
        finite = np.isfinite(cost)
        if not finite.any():
            break
        j = frames[finite]
        cj = clip_of[finite]
        best = np.full(starts.size, np.inf)
        np.minimum.at(best, cj, cost[finite])
        at_min = j[cost[finite] == best[cj]]
        clips_hit, first_idx = np.unique(clip_of[at_min], return_index=True)
        ends = at_min[first_idx]
        firsts = start[ends]
        found.append((clips_hit, firsts, ends, cost[ends].copy()))
        # drop end frames whose alignment overlaps a chosen match of the same clip
        chosen_first = np.full(starts.size, -1, np.int64)
        chosen_last = np.full(starts.size, -2, np.int64)
        chosen_first[clips_hit] = firsts
        chosen_last[clips_hit] = ends
        overlap = (start <= chosen_last[clip_of]) & (frames >= chosen_first[clip_of])
        cost[overlap] = np.inf
    if not found:
        z = np.zeros(0, np.int64)
        return z, z.copy(), z.copy(), np.zeros(0)
    clip, first, last, c = (np.concatenate(parts) for parts in zip(*found))
    order = np.lexsort((first, clip))
    return clip[order], first[order], last[order], c[order]


def dtw_search(
    query: np.ndarray,
    trajectories: Sequence[np.ndarray],
    clip_ids: Sequence[str],
    clips: pd.DataFrame,
    analysis_fps: float = 30.0,
    threshold: float | None = None,
    top_k: int | None = None,
    max_per_clip: int = 1,
    block_frames: int = 32768,
) -> pd.DataFrame:
    """Numerical baseline: subsequence DTW of ``query`` against a list of clips.

    Parameters
    ----------
    query : (m, d) trajectory at the analysis rate (e.g. :func:`facing_trajectory`).
    trajectories : one (n_c, d) trajectory per clip, at the analysis rate.
    clip_ids : (C,) the clips' ids (rows of ``clips``, which gives fps, frames and labels).
    analysis_fps : rate of the trajectories; matches are mapped to native frames with
        :func:`workbench.segments.analysis_to_native`.
    threshold : keep matches with ``cost <= threshold``.
    top_k : keep the ``top_k`` cheapest matches (after the threshold).
    max_per_clip : non-overlapping matches taken per clip.

    Returns
    -------
    Hits table (clip_id, action_class, style, source, start_segment, end_segment -- always
    <NA>, DTW has no segments --, start_frame, end_frame native inclusive, duration_s) plus
    ``cost``; cheapest first.
    """
    ids = np.asarray([str(c) for c in clip_ids], dtype=object)
    if len(trajectories) != ids.size:
        raise TableError(f"trajectories: {len(trajectories)} trajectories for {ids.size} clip ids")
    q = np.asarray(query)
    d = q.shape[1] if q.ndim == 2 else None
    for cid, t in zip(ids, trajectories):
        if np.ndim(t) != 2 or np.shape(t)[1] != d:
            raise TableError(f"trajectory of clip {cid!r}: expected shape (frames, {d}), got {np.shape(t)}")
    lengths = np.array([np.shape(t)[0] for t in trajectories], dtype=np.int64)
    clip_starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    database = np.concatenate([np.asarray(t) for t in trajectories], axis=0) \
        if ids.size else np.zeros((0, d or 0))
    cost, start = subsequence_dtw(q, database, clip_starts, block_frames)
    clip, first, last, c = dtw_matches(cost, start, clip_starts, max_per_clip)
    keep = np.ones(clip.size, dtype=bool) if threshold is None else c <= threshold
    clip, first, last, c = clip[keep], first[keep], last[keep], c[keep]
    info = clip_labels(ids[clip].astype(str), clips)
    native_frames = None
    if "frames" in clips.columns:
        table = clips.drop_duplicates("clip_id")
        native_frames = (
            table.set_index(table["clip_id"].astype(str))["frames"].reindex(ids[clip].astype(str)).to_numpy()
        )
        if pd.isna(native_frames).any():
            native_frames = None
    s_nat, e_nat = analysis_to_native(first - clip_starts[clip], last - clip_starts[clip], analysis_fps,
                                      info["fps"].to_numpy(np.float64),
                                      None if native_frames is None else native_frames.astype(np.int64))
    df = pd.DataFrame({
        "clip_id": ids[clip],
        "action_class": info["action_class"].to_numpy(),
        "style": info["style"].to_numpy(),
        "source": info["source"].to_numpy(),
        "start_segment": pd.array([pd.NA] * clip.size, dtype="Int64"),
        "end_segment": pd.array([pd.NA] * clip.size, dtype="Int64"),
        "start_frame": s_nat,
        "end_frame": e_nat,
        "duration_s": (e_nat - s_nat + 1) / info["fps"].to_numpy(np.float64),
        "cost": c,
    })
    df = filter_sort_hits(df, None, None, None, ("cost", "clip_id", "start_frame"))
    return df if top_k is None else df.head(int(top_k))



# ----------------------------------------------------------------------------------------
# the numerical baseline on the same database
# ----------------------------------------------------------------------------------------
def database_trajectories(db: MotionStore, joints: Sequence[str]) -> tuple[list[np.ndarray], list[str]]:
    """Facing-frame trajectories (:func:`workbench.evaluate.facing_trajectory`) of the given
    roles for every clip with a body, memoised on ``db``: (list of (F_c, 3 * len(joints))
    float32, clip ids). Computed on the whole canonical array at once -- the trajectory is
    frame by frame, so this equals clip-by-clip evaluation."""
    key = ("dtw_trajectories", tuple(joints), _TRAJECTORY_DEFINITION)
    if key in db.tables:
        return db.tables[key]
    body = clips_with_body(db.clips)
    starts = body["analysis_start"].to_numpy(np.int64)
    lengths = body["analysis_frames"].to_numpy(np.int64)
    traj = facing_trajectory(np.asarray(db.canonical_all), [ROLE_INDEX[r] for r in joints])
    parts = [traj[a:a + n] for a, n in zip(starts, lengths)]
    db.tables[key] = (parts, body["clip_id"].astype(str).tolist())
    return db.tables[key]


def dtw_search_database(
    db: MotionStore,
    clip_id: str,
    feature_set: str | FeatureSet,
    start_frame: int | None = None,
    end_frame: int | None = None,
    *,
    top_k: int | None = None,
    max_per_clip: int = 1,
    threshold: float | None = None,
    exclude_clip: bool = True,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> pd.DataFrame:
    """Subsequence-DTW baseline for the same excerpt a relational query is cut from.

    The query is the facing-frame trajectory (positions relative to the root, heading
    removed, metres) of the feature set's joints over native frames ``start_frame ..
    end_frame`` of ``clip_id``; it is aligned with every clip by
    :func:`workbench.evaluate.dtw_search` (cheapest first, ``max_per_clip`` matches per
    clip, then ``top_k``/``threshold``). ``exclude_clip`` leaves the query's own clip out.
    Returns the hits table of :func:`~workbench.evaluate.dtw_search` (with ``cost``)."""
    fs = registry.feature_set(feature_set)
    pos = db.canonical(clip_id)
    _, _, a, b = excerpt_frames(db, clip_id, start_frame, end_frame, pos.shape[0])
    query = facing_trajectory(pos[a:b + 1], [ROLE_INDEX[r] for r in fs.joints])
    trajectories, ids = database_trajectories(db, fs.joints)
    if exclude_clip:
        keep = [i for i, c in enumerate(ids) if c != clip_id]
        trajectories, ids = [trajectories[i] for i in keep], [ids[i] for i in keep]
    return dtw_search(query, trajectories, ids, db.clips, analysis_fps=db.analysis_fps, threshold=threshold,
                      top_k=top_k, max_per_clip=max_per_clip)
