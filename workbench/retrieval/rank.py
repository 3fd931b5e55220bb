"""Ranking relational hits by a numerical distance (Müller and Röder's motion templates, 2006,
score relational matches by DTW; here the distance is on joint positions).

The relational search (:mod:`.index`) decides WHICH stretches match; this module only orders
them. Each candidate hit is scored by subsequence DTW (:mod:`.dtw`, the step set and local
cost of the numerical baseline) of the query's trajectory against the hit's window:

* **trajectories** -- :func:`body_trajectory`: positions of the feature set's joints relative
  to the root, in the body's facing frame (:func:`.dtw.facing_trajectory`: no global
  position, no heading), divided by the body's femur length
  (:func:`workbench.core.geometry.femur_length`; the clip's for a database clip, the query
  motion's own for the query), so bodies of different size compare: femur units.
* **window** -- :func:`hit_windows`: the hit's analysis frames ``a .. b`` widened by
  ``floor(margin * (b - a + 1))`` frames on each side (default margin
  :data:`DEFAULT_MARGIN` = 0.5), clipped to the clip. Windows of one clip that overlap or
  touch, chained, form an overlap group whose **stretch** runs from the group's least first
  to its greatest last frame (:func:`window_groups`); the recursion runs once per stretch,
  and a hit's alignments lie inside its stretch and END inside its own window (open begin
  and end). A hit alone in its clip: alignments inside its window.
* **temporal step** -- the recursion runs on every ``step``-th frame of the query (from its
  first frame) and of each stretch (from the stretch's first frame) (default
  :data:`DEFAULT_STEP` = 4: 7.5 fps for the 30 fps analysis rate). A DTW costs query frames
  x stretch frames cells, so step 4 costs a sixteenth of full resolution; a gait cycle
  (~1 s) still spans ~7 frames. Measured on the corpus against the order at full rate
  (Spearman rank correlation of the scores; walks / punches shared by the first 50 hits):
  walk query (legs) 0.999 / 47 at step 2, 0.997 / 48 at step 3, 0.993 / 46 at step 4,
  0.987 / 45 at step 5; punch query (arms) >= 0.998 / 42 at every step 2-5. Precision at
  10 of the nine example queries (:mod:`workbench.eval.quality`) is 0.833 at each step 3-6.
  ``step=1`` is the full analysis rate.
* **score** -- the least accumulated local cost (Euclidean distance of the stacked joint
  vectors, femur units) of such an alignment of the whole (stepped) query, divided by the
  number of (stepped) query frames: mean distance per query frame, femur units. 0 for an
  exact copy; inf when no alignment fits (a window shorter than about half the query: the
  step set allows tempo x0.5 .. x2).

Speed: the stretches of all hits are laid side by side (two padding columns of infinite cost
between stretches, :func:`.dtw.dtw_recursion`) and the recursion makes one pass over the
query frames, each row a few vector operations over every stretch frame at once, in float32
(the distances computed centred on the query's mean frame, so float32 keeps ~1e-6 relative
accuracy). Sharing one stretch among overlapping hits halves the frames on the corpus's
walk query (568 hits: 57,000 window frames, 31,000 stretch frames).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.geometry import femur_length
from ..errors import QueryError, TableError
from .dtw import TRAJECTORY_DEFINITION, dtw_recursion, facing_trajectory, local_costs

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_STEP",
    "RANK_METHODS",
    "RANK_TRAJECTORY_DEFINITION",
    "body_trajectory",
    "check_rank",
    "dtw_scores",
    "hit_windows",
    "stacked_body_trajectories",
    "window_groups",
]

#: Ranking methods of ``db.search(..., rank=)``.
RANK_METHODS: tuple[str, ...] = ("dtw",)

#: Each side of a hit's window, as a fraction of the hit's length in analysis frames.
DEFAULT_MARGIN = 0.5

#: The DTW runs on every ``DEFAULT_STEP``-th analysis frame (module doc): 7.5 fps.
DEFAULT_STEP = 4

#: Names the ranking trajectories in cache keys: change it when :func:`body_trajectory` changes.
RANK_TRAJECTORY_DEFINITION = f"{TRAJECTORY_DEFINITION}; divided by core.geometry.femur_length of the clip"

#: Cells (query frames x window columns) of one pass of the recursion: bounds memory
#: (float32: 16 MiB of local costs) for very many or very long hits.
_MAX_CELLS = 1 << 22


def check_rank(rank: str | None) -> str | None:
    """``rank`` if it is None or one of :data:`RANK_METHODS`, else QueryError naming them."""
    if rank is not None and rank not in RANK_METHODS:
        raise QueryError(f"rank={rank!r}: expected None or one of {list(RANK_METHODS)}")
    return rank


def body_trajectory(positions: np.ndarray, joints: Sequence[int], body_size: float | None = None) -> np.ndarray:
    """The ranking trajectory of one motion: :func:`.dtw.facing_trajectory` / body size.

    Parameters
    ----------
    positions : (F, len(ROLES), 3) canonical positions, Y-up, metres.
    joints : role indices of the feature set's joints.
    body_size : metres; default the femur length of ``positions``
        (:func:`workbench.core.geometry.femur_length`).

    Returns
    -------
    (F, 3 * len(joints)) float32, femur units. Raises QueryError when the body size is not
    a positive number (e.g. no frames, or hips and knees at one point).
    """
    size = float(femur_length(positions)) if body_size is None else float(body_size)
    if not np.isfinite(size) or size <= 0:
        raise QueryError(f"ranking: the motion's femur length is {size} m; it needs a body with hips and knees apart")
    return facing_trajectory(positions, joints) / np.float32(size)


def stacked_body_trajectories(canonical: np.ndarray, clip_starts: np.ndarray, joints: Sequence[int]) -> np.ndarray:
    """:func:`body_trajectory` of every clip of a stacked canonical array, at once.

    canonical : (N, len(ROLES), 3) the clips' positions stacked (clip ``c`` at rows
    ``clip_starts[c] .. clip_starts[c + 1] - 1``); clip_starts : (C,) int64 ascending, 0 first.

    Returns (N, 3 * len(joints)) float32, each clip divided by its own femur length (a clip
    whose femur length is not positive gets NaN rows, which score inf). For
    :func:`dtw_scores`' ``origin``, centre it: ``traj - origin`` with ``origin`` its mean row.
    """
    starts = np.asarray(clip_starts, dtype=np.int64)
    n = canonical.shape[0]
    sizes = np.asarray(femur_length(canonical, starts), dtype=np.float64).reshape(-1)
    sizes = np.where(np.isfinite(sizes) & (sizes > 0), sizes, np.nan)
    per_frame = np.repeat(sizes, np.diff(np.concatenate([starts, [n]]))).astype(np.float32)
    return facing_trajectory(canonical, joints) / per_frame[:, None]


def hit_windows(start: np.ndarray, end: np.ndarray, n_frames: np.ndarray,
                margin: float = DEFAULT_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Windows ``w0 .. w1`` (inclusive analysis frames of the clip) of hits ``start .. end``.

    start, end : (H,) int analysis frames of each hit, inclusive; n_frames : (H,) int
    analysis frames of each hit's clip; margin : each side's widening as a fraction of the
    hit's length ``end - start + 1`` (floored to whole frames), >= 0.

    Returns (H,) int64 ``w0 = max(start - pad, 0)``, ``w1 = min(end + pad, n_frames - 1)``.
    """
    if not np.isfinite(margin) or margin < 0:
        raise QueryError(f"margin={margin}: must be a number >= 0")
    s = np.asarray(start, dtype=np.int64)
    e = np.asarray(end, dtype=np.int64)
    n = np.asarray(n_frames, dtype=np.int64)
    if s.size and ((e < s) | (s < 0) | (e >= n)).any():
        raise TableError("hit windows: every hit needs 0 <= start <= end < its clip's frames")
    pad = np.floor(margin * (e - s + 1)).astype(np.int64)
    return np.maximum(s - pad, 0), np.minimum(e + pad, n - 1)


def window_groups(clip: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlap groups of hit windows: windows of one clip that overlap or touch, chained.

    clip, w0, w1 : (H,) int clip (any integer id) and inclusive window frames of each hit.

    Returns group (H,) int64 (numbered 0, 1, ... by clip, then first frame) and each group's
    stretch g0, g1 (G,) int64: the least first and the greatest last frame of its windows.
    """
    clip = np.asarray(clip, dtype=np.int64)
    w0 = np.asarray(w0, dtype=np.int64)
    w1 = np.asarray(w1, dtype=np.int64)
    if clip.size == 0:
        z = np.zeros(0, np.int64)
        return z, z.copy(), z.copy()
    order = np.lexsort((w0, clip))
    c, s, e = clip[order], w0[order], w1[order]
    # one running maximum of the last frames over all clips: offsetting each clip by more
    # than any frame keeps a clip's maximum from reaching into the next clip
    span = int(e.max()) + 2
    reach = np.maximum.accumulate((c - c[0]) * span + e)
    new = np.ones(c.size, dtype=bool)
    new[1:] = (c[1:] != c[:-1]) | ((c[1:] - c[0]) * span + s[1:] > reach[:-1] + 1)
    group = np.empty(c.size, np.int64)
    group[order] = np.cumsum(new) - 1
    opens = np.flatnonzero(new)                       # sorted by first frame: a group's first
    return group, s[opens], np.maximum.reduceat(e, opens)


def dtw_scores(
    query: np.ndarray,
    trajectories: np.ndarray,
    first_row: np.ndarray,
    n_frames: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    *,
    margin: float = DEFAULT_MARGIN,
    step: int = DEFAULT_STEP,
    origin: np.ndarray | None = None,
    squared_norms: np.ndarray | None = None,
) -> np.ndarray:
    """Score of each hit: subsequence DTW of ``query`` in the hit's window (module doc).

    Parameters
    ----------
    query : (m, d) float trajectory of the query (:func:`body_trajectory`), analysis rate.
    trajectories : (N, d) float trajectories of the stacked clips
        (:func:`stacked_body_trajectories`), analysis rate.
    first_row : (H,) int row of ``trajectories`` where each hit's clip begins (hits with
        the same first row are of one clip).
    n_frames : (H,) int analysis frames of each hit's clip.
    start, end : (H,) int the hit's analysis frames within its clip, inclusive.
    margin : window widening (:func:`hit_windows`).
    step : the recursion runs on every ``step``-th frame of the query (from its first) and
        of each overlap group's stretch (from the stretch's first frame), >= 1.
    origin, squared_norms : for a cache of ``trajectories`` already centred: the (d,) vector
        subtracted from every row (the query is shifted by it too; distances do not change)
        and the (N,) squared norms of the centred rows. Default: the gathered frames are
        centred on the query's mean frame, call by call.

    Returns
    -------
    (H,) float64: over alignments of the whole (stepped) query that lie inside the hit's
    overlap-group stretch (:func:`window_groups`) and end inside the hit's own window, the
    least accumulated local cost divided by the number of stepped query frames; in the
    trajectories' units; inf where none fits.
    """
    q = np.asarray(query, dtype=np.float32)
    x = np.asarray(trajectories)
    if q.ndim != 2 or x.ndim != 2 or q.shape[1] != x.shape[1] or q.shape[0] == 0:
        raise QueryError(f"query {q.shape} and trajectories {x.shape} must be (frames >= 1, d) with the same d")
    if int(step) != step or step < 1:
        raise QueryError(f"step={step}: must be a whole number >= 1")
    step = int(step)
    first_row = np.asarray(first_row, dtype=np.int64)
    w0, w1 = hit_windows(start, end, n_frames, margin)
    h = w0.size
    scores = np.full(h, np.inf)
    if h == 0:
        return scores
    # distances by |q|^2 + |x|^2 - 2 q.x in float32 lose ~eps |x|^2 / d: centred (on the
    # query's mean frame, or the cache's origin), |x|^2 is of the order of the distances
    centre = q.mean(axis=0) if origin is None else np.asarray(origin, dtype=np.float32)
    q = q[::step] - centre
    m = q.shape[0]
    group, g0, g1 = window_groups(first_row, w0, w1)
    g_row = np.empty(g0.size, np.int64)
    g_row[group] = first_row
    counts = (g1 - g0) // step + 1                       # stepped frames of each stretch
    # each hit's end frames as stepped frames of its stretch: ceil / floor of the offsets
    hit_first = -((g0[group] - w0) // step)
    hit_last = (w1 - g0[group]) // step
    # chunks of whole stretches of at most _MAX_CELLS cells each (one on typical queries)
    chunk = np.cumsum((counts + 2) * m) // _MAX_CELLS
    bounds = np.flatnonzero(np.r_[True, chunk[1:] != chunk[:-1], True])
    for lo, hi in zip(bounds[:-1], bounds[1:]):          # loop over chunks: few
        cnt = counts[lo:hi] + 2
        # columns: each stretch is two padding columns, then its stepped frames; column c of
        # stretch k reads row base_k + step * (c - first real column of k)
        col0 = np.cumsum(cnt) - cnt + 2                  # first real column of each stretch
        width = int(cnt.sum())
        rows = np.repeat((g_row + g0)[lo:hi] - step * col0, cnt) + step * np.arange(width, dtype=np.int64)
        rows[rows < 0] = 0                               # padding before the first frame
        frames = np.take(x, rows, axis=0).astype(np.float32, copy=False)   # take: faster than x[rows]
        if origin is None:
            frames -= centre
            norms = np.einsum("ij,ij->i", frames, frames)
        else:
            norms = np.einsum("ij,ij->i", frames, frames) if squared_norms is None else squared_norms[rows]
        local = local_costs(q, frames, np.float32, norms)
        # padding costs infinity (set after the fact: a padding column reads some row, which may be NaN)
        local[:, np.concatenate([col0 - 2, col0 - 1])] = np.inf
        acc, _ = dtw_recursion(local, track_start=False)
        acc = np.append(acc, np.inf)                     # the end sentinel for reduceat
        mine = np.flatnonzero((group >= lo) & (group < hi))
        a = col0[group[mine] - lo] + hit_first[mine]
        b = col0[group[mine] - lo] + hit_last[mine] + 1
        ok = b > a                                       # the window holds a stepped frame
        ranges = np.stack([a, b], axis=1).reshape(-1)    # min over acc[a:b] at even entries
        best = np.minimum.reduceat(acc, ranges)[0::2]
        scores[mine] = np.where(ok, best.astype(np.float64) / m, np.inf)
    scores[~np.isfinite(scores)] = np.inf                # NaN (a body without size) ranks last too
    return scores
