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
walk query (568 hits: 57,000 window frames, 31,000 stretch frames). The database keeps, per
generation and step, the trajectories regrouped so that each stretch's stepped frames are
consecutive rows ``[x, |x|^2, 1]`` (:func:`stepped_rows`); the query, stepped and centred,
becomes rows ``[-2 q, 1, |q|^2]`` (:func:`stepped_query`, cached on the query), so every
local cost's sum ``|q|^2 + |x|^2 - 2 q.x`` comes out of one matrix product
(:func:`.dtw.augmented_costs`), and the windows are cut from per-position rows laid out once
(:func:`window_scores`, :func:`row_windows`), packed five rows per hit as the scoring reads
them (:func:`packed_windows`, :func:`packed_window_scores`: the hits scored in the order of
their windows, so that an overlap group is a slice and its stretch's length comes off the
running maximum that chains the groups). On typical queries (10-600 hits) a call is a
hundred or so numpy calls on small arrays, so their per-call overhead, not arithmetic, is
most of its time -- and, right after other work has emptied the CPU caches (the benchmark's
case), fetching their code and data: each distinct kind of array operation (a reduction, a
fancy index, a cast) costs tens of microseconds the first time, so the scoring sticks to a
few kinds (``take``, plain ufuncs, one sort).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.geometry import femur_length
from ..errors import QueryError, TableError
from .dtw import TRAJECTORY_DEFINITION, accumulated_costs, augmented_costs, augmented_query, facing_trajectory

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_STEP",
    "RANK_METHODS",
    "RANK_TRAJECTORY_DEFINITION",
    "SteppedRows",
    "body_trajectory",
    "check_rank",
    "dtw_scores",
    "hit_windows",
    "packed_window_scores",
    "packed_windows",
    "row_windows",
    "stacked_body_trajectories",
    "stepped_query",
    "stepped_rows",
    "window_groups",
    "window_scores",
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

#: Multiplies the (H, 2) columns (shift - r0, r1 - shift) of :func:`window_scores`, and
#: then moves each window's end one past its last column.
_SIGNS = np.array([-1, 1], dtype=np.int64)
_END_AFTER = np.array([0, 1], dtype=np.int64)

#: A stretch's padding columns, before its first column col0: col0 - 2 and col0 - 1.
_PAD_BEFORE = np.array([2, 1], dtype=np.int64)

#: The squared norm of the padding frame (zeros otherwise): its local cost is ~1e15, finite
#: (an infinity inside the BLAS product raises numpy's invalid-value warning), far above
#: any real alignment's (femur units: a few per frame), so an alignment through padding --
#: or through a frame without body size, which :func:`stepped_rows` makes padding too --
#: never wins over a real one; a least accumulated cost of at least :data:`_NO_FIT` is
#: "no alignment fits" (inf).
_PAD_NORM = np.float32(1e30)
_NO_FIT = np.float32(1e14)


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
    if not math.isfinite(margin) or margin < 0:
        raise QueryError(f"margin={margin}: must be a number >= 0")
    s = np.asarray(start, dtype=np.int64)
    e = np.asarray(end, dtype=np.int64)
    n = np.asarray(n_frames, dtype=np.int64)
    if s.size and ((e < s) | (s < 0) | (e >= n)).any():
        raise TableError("hit windows: every hit needs 0 <= start <= end < its clip's frames")
    return row_windows(s, e, 0, n - 1, margin)


def row_windows(start: np.ndarray, end: np.ndarray, first: np.ndarray | int, last: np.ndarray | int,
                margin: float = DEFAULT_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hit_windows` on any frame axis, unchecked: hits ``start .. end`` (H,) int64
    (inclusive, ``start <= end``) widened by ``floor(margin * (end - start + 1))`` on each
    side and clipped to ``first .. last`` (their clip's first and last frame or row, (H,) or
    scalars). margin >= 0. Returns (H,) int64 ``w0``, ``w1``."""
    if not math.isfinite(margin) or margin < 0:
        raise QueryError(f"margin={margin}: must be a number >= 0")
    pad = end - start
    pad += 1
    pad = np.multiply(pad, margin).astype(np.int64)      # >= 0: truncation is the floor
    w0 = np.subtract(start, pad)
    w1 = np.add(end, pad, out=pad)
    return np.maximum(w0, first, out=w0), np.minimum(w1, last, out=w1)


def window_groups(clip: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlap groups of hit windows: windows of one clip that overlap or touch, chained.

    clip, w0, w1 : (H,) int clip (any integer id) and inclusive window frames of each hit
        (``w0 <= w1``).

    Returns group (H,) int64 (numbered 0, 1, ... by clip, then first frame) and each group's
    stretch g0, g1 (G,) int64: the least first and the greatest last frame of its windows.
    """
    clip = np.asarray(clip, dtype=np.int64)
    w0 = np.asarray(w0, dtype=np.int64)
    w1 = np.asarray(w1, dtype=np.int64)
    if clip.size == 0:
        z = np.zeros(0, np.int64)
        return z, z.copy(), z.copy()
    # one axis for all clips: offsetting each clip by more than any frame span (two frames
    # more) keeps windows of two clips from chaining
    low = min(int(w0.min()), 0)
    offset = (clip - int(clip.min())) * (int(w1.max()) - low + 2) - low
    order, group, opens = _chain(offset + w0, offset + w1)
    return group, w0[order[opens]], np.maximum.reduceat(w1[order], opens)


def _chain(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows ``first .. last`` (H,) int64, inclusive, on one axis, chained when they
    overlap or touch: ``order`` (H,) sorting them by first (stable, ties in the given order),
    ``group`` (H,) of each (numbered by first), ``opens`` (G,) the positions in ``order``
    where a group begins. ``first`` may be overwritten."""
    order = first.argsort(kind="stable")
    first -= 1                                            # a window opens a group when first - 1 > reach
    s = first.take(order)
    reach = np.maximum.accumulate(last.take(order))      # running maximum of the last frames
    new = np.empty(s.size, dtype=bool)
    np.greater(s[1:], reach[:-1], out=new[1:])
    new[0] = False                                        # group numbers from 0: count the opens after the first
    group = np.empty(s.size, np.int64)
    group[order] = np.add.accumulate(new, dtype=np.int64)
    new[0] = True
    return order, group, new.nonzero()[0]


@dataclass(frozen=True)
class SteppedRows:
    """The rows of centred trajectories regrouped for one temporal step (:func:`stepped_rows`).

    step : the step; rows : (1 + N, d + 2) float32, row 0 the padding frame ``[0, ..., 0,
    1e30, 1]`` (:data:`_PAD_NORM`), then phase by phase (p = 0 .. step - 1) the rows p,
    p + step, p + 2 step, ... of the trajectories, each as ``[x, |x|^2, 1]`` (its squared
    norm and a one beside it: the frames side of :func:`.dtw.augmented_costs`), a row with
    a NaN (a clip without body size) as the padding frame; row_of : (N,) int64, the ``rows`` row of
    each trajectory row (``1 + (start of phase r % step) + r // step``), so that every
    stretch's stepped frames are the consecutive rows from ``row_of[first frame]``.
    """

    step: int
    rows: np.ndarray
    row_of: np.ndarray


def stepped_rows(trajectories: np.ndarray, squared_norms: np.ndarray, step: int) -> SteppedRows:
    """:class:`SteppedRows` of ``trajectories`` (N, d) float32 (centred, as :func:`dtw_scores`'
    ``origin`` says) and their ``squared_norms`` (N,), for ``step`` >= 1: every stretch's
    stepped frames become one run of consecutive rows (one per generation and step: the
    database caches it)."""
    x = np.asarray(trajectories, dtype=np.float32)
    n, d = x.shape
    step = int(step)
    out = np.empty((1 + n, d + 2), np.float32)
    out[:, d + 1] = 1.0
    sizes = [len(range(p, n, step)) for p in range(step)]
    phase_start = 1 + np.concatenate([[0], np.cumsum(sizes[:-1])]).astype(np.int64)
    for p in range(step):                                 # loop over phases: a few
        part = out[phase_start[p]:phase_start[p] + sizes[p]]
        part[:, :d] = x[p::step]
        part[:, d] = squared_norms[p::step]
    _as_padding(out, d, slice(0, 1))                     # row 0, and rows without body size
    r = np.arange(n, dtype=np.int64)
    return SteppedRows(step, out, phase_start[r % step] + r // step)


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
    w0, w1 = hit_windows(start, end, n_frames, margin)
    first_row = np.asarray(first_row, dtype=np.int64)
    return window_scores(q, x, first_row, first_row + w0, first_row + w1, step=step, origin=origin,
                         squared_norms=squared_norms)


def _as_padding(frames: np.ndarray, d: int, which: np.ndarray | slice | None = None) -> None:
    """Rows ``which`` (default: none) of ``frames`` (W, d + 2) float32 ``[x, |x|^2, 1]``, and
    every row holding a NaN (a frame without body size, whose NaN would spread through the
    recursion's minima into the next stretch), become the padding frame (:data:`_PAD_NORM`),
    in place."""
    bad = np.isnan(frames[:, :d + 1]).any(axis=1)
    if which is not None:
        bad[which] = True
    frames[bad, :d] = 0.0
    frames[bad, d] = _PAD_NORM
    frames[bad, d + 1] = 1.0


def stepped_query(query: np.ndarray, step: int, centre: np.ndarray) -> np.ndarray:
    """The query side of the ranking's local costs: every ``step``-th frame of ``query``
    (m, d) float32 from its first, minus ``centre`` (d,) float32, as
    :func:`.dtw.augmented_query` rows (ceil(m / step), d + 2) float32."""
    return augmented_query(query[::step] - centre)


def window_scores(query: np.ndarray, trajectories: np.ndarray, first_row: np.ndarray, r0: np.ndarray,
                  r1: np.ndarray, *, step: int = DEFAULT_STEP, origin: np.ndarray | None = None,
                  squared_norms: np.ndarray | None = None, table: SteppedRows | None = None,
                  augmented: np.ndarray | None = None) -> np.ndarray:
    """:func:`dtw_scores` of hits whose windows are given, unchecked: rows ``r0 .. r1`` (H,)
    int64 (inclusive) of ``trajectories`` inside the clip that begins at row ``first_row``
    (H,) int64; the clips are disjoint row ranges (as stacked). ``query`` (m, d) float32
    (not yet stepped), ``step`` an int >= 1; the rest as :func:`dtw_scores`. (For a caller
    that keeps the windows' rows at hand: :func:`workbench.database.search.search_database`
    with :func:`row_windows`.) ``table``: :func:`stepped_rows` of the centred ``trajectories``
    and ``squared_norms`` for this ``step`` (the same scores, bit for bit; the frames are read
    in runs of consecutive rows with their squared norms beside them). ``augmented``:
    :func:`stepped_query` of ``query`` for this ``step`` and ``origin`` (a caller's cache)."""
    if table is not None and table.step != step:
        raise QueryError(f"window_scores: a table for step {table.step}, asked for step {step}")
    x = trajectories
    h = r0.size
    if h == 0:
        return np.full(0, np.inf)
    # distances by |q|^2 + |x|^2 - 2 q.x in float32 lose ~eps |x|^2 / d: centred (on the
    # query's mean frame, or the cache's origin), |x|^2 is of the order of the distances
    centre = query.mean(axis=0) if origin is None else np.asarray(origin, dtype=np.float32)
    qa = stepped_query(query, step, centre) if augmented is None else augmented
    if table is not None:
        return packed_window_scores(packed_windows(first_row, r0, r1, step), table, qa)
    m, d = qa.shape[0], qa.shape[1] - 2
    # the windows' overlap groups (:func:`window_groups` of the hits' clips): on the axis
    # row + first_row (= 2 first_row + frame) the clips, disjoint row ranges, lie apart by
    # more than one, so no window chains into another clip's, and within a clip the order
    # and overlaps are its frames'
    order, group, opens = _chain(r0 + first_row, r1 + first_row)
    g0 = r0[order[opens]]                                # each stretch's first and last row
    g1 = np.maximum.reduceat(r1[order], opens)
    counts = g1 - g0
    counts //= step
    counts += 1                                          # stepped frames of each stretch
    cols = counts + 2                                    # and two padding columns before each
    ends = np.add.accumulate(cols)                       # one past each stretch's last column
    # chunks of whole stretches of at most _MAX_CELLS cells each (one on typical queries)
    if m * int(ends[-1]) < _MAX_CELLS:
        bounds = [0, g0.size]
    else:
        chunk = ends * m // _MAX_CELLS
        bounds = np.r_[0, (chunk[1:] != chunk[:-1]).nonzero()[0] + 1, g0.size].tolist()
    scores = np.empty(h)                                 # every hit's stretch is in one chunk
    for lo, hi in zip(bounds[:-1], bounds[1:]):          # loop over chunks: few
        if hi - lo == g0.size:
            col0 = ends - counts                         # first real column of each stretch
            mine: np.ndarray | slice = slice(None)
            hit_group = group
        else:
            col0 = ends[lo:hi] - counts[lo:hi]
            if lo:
                col0 -= ends[lo - 1]
            mine = ((group >= lo) & (group < hi)).nonzero()[0]
            hit_group = group[mine] - lo
        width = int(col0[-1] + counts[hi - 1])
        # column c of stretch k reads row shift_k + step * c (shift_k = g0_k - step * col0_k);
        # its two padding columns (pad) read the padding frame
        shift = g0[lo:hi] - step * col0
        pad = (col0[:, None] - _PAD_BEFORE).reshape(-1)
        if table is not None:
            # the stretch's stepped frames are consecutive rows of the table, from row
            # row_of[g0_k]; padding reads the table's row 0
            rows = (table.row_of.take(g0[lo:hi]) - col0).repeat(cols[lo:hi])
            rows += np.arange(width, dtype=np.int64)
            rows[pad] = 0
            frames = table.rows.take(rows, axis=0)       # take: faster than rows[...]
        else:
            rows = shift.repeat(cols[lo:hi])
            rows += np.arange(0, step * width, step, dtype=np.int64)
            np.maximum(rows, 0, out=rows)                # padding before the first row
            frames = np.empty((width, d + 2), np.float32)
            if origin is None:
                np.subtract(x.take(rows, axis=0), centre, out=frames[:, :d], casting="unsafe")
                np.einsum("ij,ij->i", frames[:, :d], frames[:, :d], out=frames[:, d])
            else:
                frames[:, :d] = x.take(rows, axis=0)
                if squared_norms is None:
                    np.einsum("ij,ij->i", frames[:, :d], frames[:, :d], out=frames[:, d])
                else:
                    frames[:, d] = squared_norms.take(rows)
            frames[:, d + 1] = 1.0
            _as_padding(frames, d, pad)                  # as the table's rows
        local = augmented_costs(qa, frames)
        acc = accumulated_costs(local, tail=1)           # the accumulated costs, then an end sentinel
        # each hit's end columns, its window's stepped frames: columns a .. b - 1 with
        # a = ceil((r0 - shift) / step), b - 1 = floor((r1 - shift) / step)
        hit_shift = shift.take(hit_group)
        ranges = np.empty((hit_shift.size, 2), np.int64)  # min over acc[a:b]: the even entries
        np.subtract(hit_shift, r0[mine], out=ranges[:, 0])
        np.subtract(r1[mine], hit_shift, out=ranges[:, 1])
        ranges //= step
        ranges *= _SIGNS                                 # a = -floor((shift - r0) / step)
        ranges += _END_AFTER                             # b = floor((r1 - shift) / step) + 1
        a, b = ranges.T
        least = np.minimum.reduceat(acc, ranges.reshape(-1))[0::2]
        best = np.divide(least, m, dtype=np.float64)
        # no stepped frame in the window (b <= a), or only alignments through padding: inf
        best[(b <= a) | (least >= _NO_FIT)] = np.inf
        scores[mine] = best
    return scores


def packed_windows(first_row: np.ndarray | int, r0: np.ndarray, r1: np.ndarray, step: int) -> np.ndarray:
    """Hit windows as :func:`packed_window_scores` reads them: (5, H) int64 rows
    ``r0 + first_row - 1``, ``r1 + first_row`` (the overlap chain's axis, on which windows of
    two clips never touch: as :func:`window_scores`), ``r0``, ``r0 + step - 1``, ``r1 + step``.

    first_row : (H,) int64 (or a scalar) first row of each hit's clip; r0, r1 : (H,) int64
    inclusive window rows of the stacked trajectories (:func:`row_windows`); step >= 1.
    Laid out once per query length by the database (``r0 + step - 1`` and ``r1 + step`` turn
    the ceiling and floor of a window's stepped columns into two floor divisions)."""
    out = np.empty((5, np.shape(r0)[0]), np.int64)
    np.add(r0, first_row, out=out[0])
    out[0] -= 1
    np.add(r1, first_row, out=out[1])
    out[2] = r0
    np.add(r0, step - 1, out=out[3])
    np.add(r1, step, out=out[4])
    return out


def packed_window_scores(windows: np.ndarray, table: SteppedRows, augmented: np.ndarray) -> np.ndarray:
    """:func:`window_scores` on the stepped table, of hits given as :func:`packed_windows`
    (5, H) int64 for ``table.step``; ``augmented`` the :func:`stepped_query` rows (m, d + 2)
    float32 of the query for that step and the table's origin. Returns (H,) float64, the same
    scores bit for bit, with fewer array operations: the hits are scored in the order of their
    windows' first rows (each overlap group's hits consecutive, so a chunk of whole groups is
    a slice) and the scores put back in the given order at the end."""
    step = table.step
    h = windows.shape[1]
    if h == 0:
        return np.full(0, np.inf)
    m = augmented.shape[0]
    order = windows[0].argsort(kind="stable")
    taken = windows.take(order, axis=1)
    key0, key1, s0 = taken[0], taken[1], taken[2]
    # overlap groups (:func:`_chain`): a window opens one when its first row - 1 lies past
    # every earlier window's last row; ``edge`` flags each group's first hit and, shifted by
    # one, each group's last (edge[h] closes the last group)
    reach = np.maximum.accumulate(key1)
    edge = np.empty(h + 1, dtype=bool)
    np.greater(key0[1:], reach[:-1], out=edge[1:h])
    edge[0] = edge[h] = True
    opens = edge[:h].nonzero()[0]
    closes = edge[1:].nonzero()[0]
    g0 = s0.take(opens)                                  # each stretch's first row
    # stepped frames of each stretch: (its last row - g0) // step + 1, the last row read off
    # the running maximum at the group's last hit (key1 - key0 - 1 = r1 - r0 within a clip)
    counts = reach.take(closes)
    counts -= key0.take(opens)
    counts += step - 1
    counts //= step
    sizes = closes - opens
    sizes += 1                                           # hits per group
    cols = counts + 2                                    # and two padding columns before each
    ends = np.add.accumulate(cols)                       # one past each stretch's last column
    n_groups = g0.size
    # chunks of whole stretches of at most _MAX_CELLS cells each (one on typical queries)
    if m * int(ends[-1]) < _MAX_CELLS:
        bounds = [0, n_groups]
    else:
        chunk = ends * m // _MAX_CELLS
        bounds = np.r_[0, (chunk[1:] != chunk[:-1]).nonzero()[0] + 1, n_groups].tolist()
    starts = opens.tolist() + [h]                        # each group's first hit in this order
    scores = np.empty(h)
    for lo, hi in zip(bounds[:-1], bounds[1:]):          # loop over chunks: few
        t0, t1 = starts[lo], starts[hi]
        if hi - lo == n_groups:
            col0 = ends - counts                         # first real column of each stretch
            chunk_cols, first, chunk_sizes = cols, g0, sizes
        else:
            col0 = ends[lo:hi] - counts[lo:hi]
            if lo:
                col0 -= ends[lo - 1]
            chunk_cols, first, chunk_sizes = cols[lo:hi], g0[lo:hi], sizes[lo:hi]
        width = int(col0[-1] + counts[hi - 1])
        # column c of stretch k reads table row row_of[g0_k] + c - col0_k (its stepped
        # frames are consecutive rows); its two padding columns read the padding row 0
        rows = (table.row_of.take(first) - col0).repeat(chunk_cols)
        rows += np.arange(width, dtype=np.int64)
        rows[(col0[:, None] - _PAD_BEFORE).reshape(-1)] = 0
        frames = table.rows.take(rows, axis=0)           # take: faster than rows[...]
        acc = accumulated_costs(augmented_costs(augmented, frames), tail=1)
        # each hit's end columns, its window's stepped frames: columns a .. b - 1 with
        # a = ceil((r0 - shift) / step), b = floor((r1 - shift) / step) + 1, column c of
        # its stretch reading row shift + step * c (shift = g0 - step * col0)
        shift = np.multiply(col0, -step)
        shift += first
        ranges = np.empty((t1 - t0, 2), np.int64)       # min over acc[a:b]: the even entries
        np.subtract(taken[3:, t0:t1].T, shift.repeat(chunk_sizes)[:, None], out=ranges)
        ranges //= step                                  # (r0 + step - 1, r1 + step) - shift
        least = np.minimum.reduceat(acc, ranges.reshape(-1))[0::2]
        best = np.divide(least, m, dtype=np.float64)
        # no stepped frame in the window (b <= a), or only alignments through padding: inf
        best[((ranges[:, 1] <= ranges[:, 0]) | (least >= _NO_FIT)).nonzero()[0]] = np.inf
        scores[t0:t1] = best
    out = np.empty(h)
    out[order] = scores
    return out
