"""Retrieval evaluation and the numerical-similarity baseline (subsequence DTW).

* :func:`precision_by_class` -- how many retrieved results are of the target class (the
  thesis reports e.g. "81 retrieved results, 43 of them punch clips").
* :func:`clip_precision_recall` -- clip-level precision and recall over labelled queries.
* Baseline: subsequence dynamic time warping (open begin and end) of a query trajectory of
  normalised joint positions against every clip's trajectory, :func:`dtw_search`. This is
  the numerical similarity that the thesis's relational features are contrasted with
  (Müller, Röder and Clausen 2005 motivate relational features by DTW's cost on large
  databases and its sensitivity to numerical, not logical, differences).

DTW step set (query index i, database index j): steps (1,1), (2,1) and (1,2), i.e. the
local tempo may vary between x0.5 and x2 (Sakoe-Chiba slope constraint P = 1). The cell
skipped by a (2,1) or (1,2) step is charged as well, so every query frame contributes to the
cost and skipping query frames earns no discount. Local cost is the Euclidean distance of
two frames' feature vectors; the reported ``cost`` is the accumulated cost divided by the
query length m (mean distance per query frame, in the trajectory's units -- metres for
:func:`facing_trajectory`). Open begin and end: a match may start and end at any frame of
one clip, never across clips.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from ..core.body import ROLE_INDEX
from ..core.geometry import analysis_to_native, facing_direction
from ..database.search import excerpt_frames
from ..database.store import MotionStore
from ..errors import MotionError, QueryError, TableError
from ..features import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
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


# --------------------------------------------------------------------------------------
# precision / recall
# --------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------
# trajectories
# --------------------------------------------------------------------------------------

#: Names the trajectory definition in cache keys: change it when facing_trajectory changes.
_TRAJECTORY_DEFINITION = "root-relative, heading from core.geometry.facing_direction, metres"


def facing_trajectory(positions: np.ndarray, joints: Sequence[int] | None = None) -> np.ndarray:
    """Joint positions relative to the root, rotated into the body's facing frame.

    Parameters
    ----------
    positions : (F, len(ROLES), 3) float canonical positions (Y-up, metres;
        :func:`workbench.core.body.canonical_positions`).
    joints : role indices to keep (default: all).

    Returns
    -------
    (F, len(joints) * 3) float32. Per frame the heading is
    :func:`workbench.core.geometry.facing_direction` (hips and shoulders); the frame is
    rotated about +Y so that it points along +Z, which removes the global position and
    heading.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(ROLE_INDEX):
        raise MotionError(f"positions: expected shape (frames, {len(ROLE_INDEX)}, 3), got {pos.shape}")
    sel = np.arange(pos.shape[1]) if joints is None else np.asarray(joints, dtype=np.int64)
    forward = facing_direction(pos)                                  # (F, 2): (fx, fz)
    yaw = np.arctan2(forward[:, 0], forward[:, 1])                   # angle from +Z towards +X
    to_facing = Rotation.from_euler("y", -yaw[:, None]).as_matrix()  # (F, 3, 3)
    root = ROLE_INDEX["root"]
    rel = pos[:, sel] - pos[:, root:root + 1]
    out = np.einsum("fij,fkj->fki", to_facing, rel)
    return out.reshape(pos.shape[0], -1).astype(np.float32)


# --------------------------------------------------------------------------------------
# subsequence DTW
# --------------------------------------------------------------------------------------

def _dtw_block(query: np.ndarray, block: np.ndarray, clip_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DTW over one block of whole clips.

    query (m, d) float64; block (nb, d); clip_starts (c,) ascending local first frames (0 first).
    Returns cost (nb,) float64 and start (nb,) int64 local to the block.
    """
    m = query.shape[0]
    nb = block.shape[0]
    # Lay the clips out with two padding columns of infinite local cost before each clip:
    # every shift by one or two columns from a clip start then reads infinity, so no
    # alignment can cross a clip border and the row updates below are plain slices.
    lengths = np.diff(np.concatenate([clip_starts, [nb]]))
    pad_before = 2 * (np.repeat(np.arange(clip_starts.size, dtype=np.int64), lengths) + 1)
    dest = np.arange(nb, dtype=np.int64) + pad_before          # column of each real frame
    width = nb + 2 * clip_starts.size
    x = np.asarray(block, dtype=np.float64)
    q2 = np.einsum("ij,ij->i", query, query)
    x2 = np.einsum("ij,ij->i", x, x)
    local = np.full((m, width), np.inf)
    gram = query @ x.T                                          # (m, nb)
    local[:, dest] = np.sqrt(np.maximum(q2[:, None] + x2[None, :] - 2.0 * gram, 0.0))
    del gram
    inner = slice(2, width)                                     # columns j >= 2
    d_prev2 = np.full(width, np.inf)                            # D[i-2]
    d_prev1 = local[0].copy()                                   # D[0]: open begin
    d_new = np.full(width, np.inf)
    s_prev2 = np.zeros(width, dtype=np.int64)
    s_prev1 = np.arange(width, dtype=np.int64)                  # start column of D[0, j] is j
    s_new = np.zeros(width, dtype=np.int64)
    skip_q = np.empty(width - 2)
    skip_x = np.empty(width - 2)
    best = np.empty(width - 2)
    pick = np.empty(width - 2, dtype=bool)
    for i in range(1, m):                    # loop over query frames; vector ops over the database
        diag = d_prev1[1:-1]                                    # from (i-1, j-1)
        np.add(d_prev2[1:-1], local[i - 1, 2:], out=skip_q)     # from (i-2, j-1) via (i-1, j)
        np.add(d_prev1[:-2], local[i, 1:-1], out=skip_x)        # from (i-1, j-2) via (i, j-1)
        np.minimum(skip_q, skip_x, out=best)
        np.minimum(best, diag, out=best)
        s_new[inner] = s_prev1[:-2]
        np.equal(best, skip_q, out=pick)
        np.copyto(s_new[inner], s_prev2[1:-1], where=pick)
        np.equal(best, diag, out=pick)                          # ties go to the diagonal
        np.copyto(s_new[inner], s_prev1[1:-1], where=pick)
        np.add(local[i, 2:], best, out=d_new[inner])
        d_prev2, d_prev1, d_new = d_prev1, d_new, d_prev2
        s_prev2, s_prev1, s_new = s_prev1, s_new, s_prev2
    cost = d_prev1[dest] / m
    # start columns back to block frames (a finite cost always starts on a real frame)
    start_col = s_prev1[dest]
    start = start_col - pad_before
    return cost, start


def subsequence_dtw(
    query: np.ndarray,
    database: np.ndarray,
    clip_starts: np.ndarray | None = None,
    block_frames: int = 32768,
) -> tuple[np.ndarray, np.ndarray]:
    """Subsequence DTW of ``query`` against every end frame of ``database``.

    Parameters
    ----------
    query : (m, d) float trajectory.
    database : (n, d) float trajectories of one or more clips, concatenated.
    clip_starts : (C,) ascending first frame of each clip in ``database`` (default: one clip).
        No alignment crosses a clip start.
    block_frames : whole clips are grouped into blocks of about this many frames, which
        bounds the (m, block) cost matrix held in memory.

    Returns
    -------
    cost : (n,) float64, ``cost[j]`` = least accumulated cost / m of aligning the whole query
        with ``database[start[j] .. j]`` (inf when no alignment fits, e.g. a clip shorter
        than about m / 2 frames).
    start : (n,) int64 first database frame of that alignment.
    """
    q = np.asarray(query, dtype=np.float64)
    x = np.asarray(database)  # converted to float64 block by block
    if q.ndim != 2 or x.ndim != 2 or q.shape[1] != x.shape[1]:
        raise QueryError(f"query {q.shape} and database {x.shape} must be (frames, d) with the same d")
    if q.shape[0] == 0:
        raise QueryError("query: needs at least one frame")
    n = x.shape[0]
    starts = np.zeros(1, np.int64) if clip_starts is None else np.asarray(clip_starts, dtype=np.int64).reshape(-1)
    if n and (starts.size == 0 or starts[0] != 0 or np.any(np.diff(starts) < 0) or starts[-1] > n):
        raise TableError("clip_starts: must start at 0 and ascend within the database's frames")
    cost = np.full(n, np.inf)
    start = np.zeros(n, dtype=np.int64)
    bounds = np.unique(np.concatenate([starts, [n]]))  # empty clips add nothing
    # blocks of whole clips: cut at the clip start nearest below each multiple of block_frames
    cuts = np.unique(bounds[np.searchsorted(bounds, np.arange(0, n, max(int(block_frames), 1)), side="right") - 1])
    cuts = np.concatenate([cuts, [n]])
    for a, b in zip(cuts[:-1], cuts[1:]):   # loop over blocks: few
        local_starts = bounds[(bounds >= a) & (bounds < b)] - a
        c, s = _dtw_block(q, x[a:b], local_starts)
        cost[a:b] = c
        start[a:b] = s + a
    return cost, start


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
    from .dtw import facing_trajectory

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
    from .dtw import dtw_search, facing_trajectory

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
