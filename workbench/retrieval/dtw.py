"""Numerical similarity of partial figures: heading-free trajectories and subsequence DTW.

The one definition of both, used by the ranking of relational hits
(:mod:`workbench.retrieval.rank`) and by the numerical baseline of the evaluation
(:mod:`workbench.eval.dtw`, which re-exports :func:`facing_trajectory` and
:func:`subsequence_dtw`).

DTW step set (query index i, database index j): steps (1,1), (2,1) and (1,2), i.e. the
local tempo may vary between x0.5 and x2 (Sakoe-Chiba slope constraint P = 1). The cell
skipped by a (2,1) or (1,2) step is charged as well, so every query frame contributes to the
cost and skipping query frames earns no discount. Local cost is the Euclidean distance of
two frames' feature vectors; the reported ``cost`` is the accumulated cost divided by the
query length m (mean distance per query frame, in the trajectory's units -- metres for
:func:`facing_trajectory`). Open begin and end: a match may start and end at any frame of
one clip (or one window, for the ranking), never across clips.
"""
from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..core.body import ROLE_INDEX
from ..core.geometry import facing_direction
from ..errors import MotionError, QueryError, TableError

__all__ = ["TRAJECTORY_DEFINITION", "facing_trajectory", "subsequence_dtw"]

#: Names the trajectory definition in cache keys: change it when facing_trajectory changes.
TRAJECTORY_DEFINITION = "root-relative, heading from core.geometry.facing_direction, metres"


# --------------------------------------------------------------------------------------
# trajectories
# --------------------------------------------------------------------------------------
def facing_trajectory(positions: np.ndarray, joints: Sequence[int] | None = None) -> np.ndarray:
    """Joint positions relative to the root, rotated into the body's facing frame.

    Parameters
    ----------
    positions : (F, len(ROLES), 3) float canonical positions (Y-up, metres;
        :func:`workbench.core.body.canonical_positions`).
    joints : role indices to keep (default: all).

    Returns
    -------
    (F, len(joints) * 3) float32, metres. Per frame the heading is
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
def local_costs(query: np.ndarray, frames: np.ndarray, dtype: type = np.float64,
                frames_squared: np.ndarray | None = None) -> np.ndarray:
    """Euclidean distance of every query frame to every database frame.

    query : (m, d) float; frames : (n, d) float; frames_squared : (n,) ``|x|^2`` of the
    frames when known (a cache; saves a pass). Returns (m, n) ``dtype``,
    ``sqrt(max(|q|^2 + |x|^2 - 2 q.x, 0))`` (one matrix product, no (m, n, d) array). In
    float32 (the ranking) the sums are formed in place in the product's array, which saves
    an allocation and a pass; float64 (the baseline) keeps its operation order, so its
    costs stay bit for bit what they were.
    """
    q: np.ndarray = np.asarray(query, dtype=dtype)
    x: np.ndarray = np.asarray(frames, dtype=dtype)
    q2 = np.einsum("ij,ij->i", q, q)
    x2 = np.einsum("ij,ij->i", x, x) if frames_squared is None else np.asarray(frames_squared, dtype=dtype)
    if dtype == np.float32:
        out = _serial_product(q * -2.0, x)                     # (m, n): -2 q.x
        out += x2[None, :]
        out += q2[:, None]
        # against a row of zeros, not the scalar 0: numpy's float32 maximum with a scalar
        # operand is ~5x slower (measured: 70 vs 14 us on 13 x 4600)
        np.maximum(out, np.zeros(out.shape[1], dtype=out.dtype), out=out)
    else:
        gram = q @ x.T                                          # (m, n)
        gram *= 2.0
        out = q2[:, None] + x2[None, :]
        out -= gram                                             # |q|^2 + |x|^2 - 2 q.x
        del gram
        np.maximum(out, 0.0, out=out)
    return np.sqrt(out, out=out)


#: OpenBLAS runs a matrix product on one thread while m * n * k is at most this (its
#: GEMM_MULTITHREAD_THRESHOLD 4 x 65536); above it, on every core, which for the ranking's
#: short, wide products costs more in thread hand-off than it saves (measured: 13 x 24 by
#: 4600 columns, 150 us on one thread, 200-280 us on two of a loaded 2-core machine).
_SERIAL_PRODUCT_CELLS = 4 * 65536


def _one_blas_thread() -> bool:
    """True when OpenBLAS was told to use one thread (its variables, in the order it reads
    them) or the machine has one core: then no product goes multithreaded, and splitting it
    into column blocks only adds calls (each cold call costs ~20 us more)."""
    for name in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS"):
        value = os.environ.get(name, "").strip()
        if value.isdigit() and int(value) > 0:
            return int(value) == 1
    return (os.cpu_count() or 1) == 1


#: Read once, as OpenBLAS reads its variables once when numpy loads it.
_ONE_BLAS_THREAD = _one_blas_thread()


def _serial_product(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``a @ x.T`` (a (m, k), x (n, k) float32) in column blocks small enough for one BLAS
    thread each (:data:`_SERIAL_PRODUCT_CELLS`), each written in place into the result;
    one product when it is small already or BLAS runs on one thread anyway."""
    m, k = a.shape
    n = x.shape[0]
    cols = max(_SERIAL_PRODUCT_CELLS // max(m * k, 1), 1)
    if n <= cols or _ONE_BLAS_THREAD:
        return a @ x.T
    out = np.empty((m, n), dtype=np.result_type(a, x))
    for lo in range(0, n, cols):                # loop over column blocks: a few
        np.matmul(a, x[lo:lo + cols].T, out=out[:, lo:lo + cols])
    return out


def augmented_query(query: np.ndarray) -> np.ndarray:
    """The query side of :func:`augmented_costs`: (m, d + 2) float32 rows ``[-2 q, 1, |q|^2]``
    of ``query`` (m, d) float32."""
    m, d = query.shape
    out = np.empty((m, d + 2), np.float32)
    np.multiply(query, -2.0, out=out[:, :d])
    out[:, d] = 1.0
    np.einsum("ij,ij->i", query, query, out=out[:, d + 1])
    return out


def augmented_costs(query: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Euclidean distances of every query frame to every frame, from augmented rows.

    query : (m, d + 2) float32 :func:`augmented_query` rows ``[-2 q, 1, |q|^2]``; frames :
    (n, d + 2) float32 rows ``[x, |x|^2, 1]`` (finite or NaN; no infinities: a product with
    an infinity raises numpy's invalid-value warning inside BLAS). Returns (m, n) float32
    ``sqrt(max(|q|^2 + |x|^2 - 2 q.x, 0))``: the whole sum in one matrix product (blocks of
    one BLAS thread, :func:`_serial_product`) and two passes, no broadcast additions.
    """
    out = _serial_product(query, frames)
    # against a row of zeros, not the scalar 0: numpy's float32 maximum with a scalar
    # operand is ~5x slower (measured: 70 vs 14 us on 13 x 4600)
    np.maximum(out, np.zeros(out.shape[1], dtype=out.dtype), out=out)
    return np.sqrt(out, out=out)


def dtw_recursion(local: np.ndarray, track_start: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """The accumulated-cost recursion (module doc's step set), open begin, over padded columns.

    Parameters
    ----------
    local : (m, width) float local costs. Columns 0 and 1 and the two columns before every
        further clip (or window) are padding of infinite cost: every shift by one or two
        columns from a clip's first column then reads infinity, so no alignment crosses a
        clip border and each row update is a plain slice over all clips at once.
    track_start : also follow each alignment's first column.

    Returns
    -------
    acc : (width,) accumulated cost of the cheapest alignment of all m query frames ending
        at each column (inf at padding and where none fits), NOT divided by m.
    start : (width,) int64 first column of that alignment (ties prefer the diagonal step);
        None without ``track_start``.
    """
    m, width = local.shape
    if not track_start and m > 1 and width > 2:
        return _recursion_rows(local), None
    dtype = local.dtype
    inner = slice(2, width)                                     # columns j >= 2
    d_prev2 = np.empty(width, dtype=dtype)                     # D[i-2]
    d_prev2.fill(np.inf)
    d_prev1 = local[0].copy()                                   # D[0]: open begin
    d_new = np.empty(width, dtype=dtype)
    d_new.fill(np.inf)
    skip_q = np.empty(width - 2, dtype=dtype)
    skip_x = np.empty(width - 2, dtype=dtype)
    best = np.empty(width - 2, dtype=dtype)
    if track_start:
        s_prev2 = np.zeros(width, dtype=np.int64)
        s_prev1 = np.arange(width, dtype=np.int64)              # start column of D[0, j] is j
        s_new = np.zeros(width, dtype=np.int64)
        pick = np.empty(width - 2, dtype=bool)
    for i in range(1, m):                    # loop over query frames; vector ops over the database
        diag = d_prev1[1:-1]                                    # from (i-1, j-1)
        np.add(d_prev2[1:-1], local[i - 1, 2:], out=skip_q)     # from (i-2, j-1) via (i-1, j)
        np.add(d_prev1[:-2], local[i, 1:-1], out=skip_x)        # from (i-1, j-2) via (i, j-1)
        np.minimum(skip_q, skip_x, out=best)
        np.minimum(best, diag, out=best)
        if track_start:
            s_new[inner] = s_prev1[:-2]
            np.equal(best, skip_q, out=pick)
            np.copyto(s_new[inner], s_prev2[1:-1], where=pick)
            np.equal(best, diag, out=pick)                      # ties go to the diagonal
            np.copyto(s_new[inner], s_prev1[1:-1], where=pick)
            s_prev2, s_prev1, s_new = s_prev1, s_new, s_prev2
        np.add(local[i, 2:], best, out=d_new[inner])
        d_prev2, d_prev1, d_new = d_prev1, d_new, d_prev2
    return d_prev1, (s_prev1 if track_start else None)


def _recursion_rows(local: np.ndarray, tail: int = 0) -> np.ndarray:
    """:func:`dtw_recursion` without start tracking, in four vector operations per query
    frame instead of five, with the same additions and minima on the same operands (so the
    same costs, bit for bit).

    The diagonal sum ``P_i[j] = D[i-1, j-1] + local[i, j]`` of one row is both of the
    skipped-cell sums the recursion needs: ``D[i-1, j-2] + local[i, j-1]`` is ``P_i[j-1]``,
    and the next row's ``D[i-2, j-1] + local[i-1, j]`` is ``P_{i-1}[j]``; so a row is
    ``P_i``, two minima and ``D[i] = local[i] + min(P_{i-1}[j], P_i[j-1], D[i-1, j-1])``
    (the baseline's order of the minima). For few, wide rows (the ranking's: ~10 query
    frames by a few hundred to a few thousand columns) a row's cost is mostly numpy's
    per-call overhead; the views are made once.

    local : (m >= 2, width >= 3). Returns (width + tail,): the accumulated costs, then
    ``tail`` entries of +inf (a sentinel the caller's reductions may read)."""
    m, width = local.shape
    dtype = local.dtype
    full = (np.empty(width + tail, dtype=dtype), np.empty(width + tail, dtype=dtype))   # D[i-1], D[i]
    full[0][width:] = np.inf
    full[0][:width] = local[0]                                   # D[0]: open begin
    full[1].fill(np.inf)                                         # columns 0, 1 stay inf (padding)
    d = [b[:width] for b in full]
    d_left = [b[:-1] for b in d]                                 # D[., j-1] for j = 1 .. width-1
    d_mid = [b[1:-1] for b in d]                                 # D[., j-1] for j = 2 .. width-1
    d_right = [b[2:] for b in d]
    p = (np.empty(width - 1, dtype=dtype), np.empty(width - 1, dtype=dtype))   # P_i[j], j = 1 .. width-1
    p[0].fill(np.inf)                                            # P_0: from D[-1] = inf
    p_next = [b[1:] for b in p]                                  # P[j] for j = 2 .. width-1
    p_prev = [b[:-1] for b in p]                                 # P[j-1] for j = 2 .. width-1
    local_tail = list(local[:, 1:])
    local_right = list(local[:, 2:])
    best = np.empty(width - 2, dtype=dtype)
    old, new = 0, 1
    for i in range(1, m):                    # loop over query frames; vector ops over the database
        np.add(d_left[old], local_tail[i], out=p[new])          # P_i: from (i-1, j-1)
        np.minimum(p_next[old], p_prev[new], out=best)          # via (i-1, j) from (i-2, j-1); via (i, j-1)
        np.minimum(best, d_mid[old], out=best)                  # from (i-1, j-1)
        np.add(local_right[i], best, out=d_right[new])
        old, new = new, old
    return full[old]


def accumulated_costs(local: np.ndarray, tail: int = 0) -> np.ndarray:
    """:func:`dtw_recursion`'s accumulated costs (no start tracking) of ``local`` (m >= 1,
    width >= 3) float, followed by ``tail`` entries of +inf: (width + tail,)."""
    m, width = local.shape
    if m > 1:
        return _recursion_rows(local, tail)
    out = np.empty(width + tail, dtype=local.dtype)
    out[:width] = local[0]                                      # one query frame: D[0] is its costs
    out[width:] = np.inf
    return out


def padded_columns(clip_starts: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Where :func:`dtw_recursion` puts each real frame: two padding columns before every clip.

    clip_starts : (c,) int ascending first rows of the clips among ``n`` rows (0 first).
    Returns ``dest`` (n,) int64, the column of each row, and the layout's width ``n + 2 c``.
    """
    lengths = np.diff(np.concatenate([clip_starts, [n]]))
    pad_before = 2 * (np.repeat(np.arange(clip_starts.size, dtype=np.int64), lengths) + 1)
    return np.arange(n, dtype=np.int64) + pad_before, n + 2 * int(clip_starts.size)


def dtw_block(query: np.ndarray, block: np.ndarray, clip_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Subsequence DTW (module doc's step set) over one block of whole clips.

    query (m, d) float64; block (nb, d); clip_starts (c,) ascending local first frames (0 first).
    Returns cost (nb,) float64 (accumulated cost / m) and start (nb,) int64 local to the block.
    """
    m = query.shape[0]
    nb = block.shape[0]
    dest, width = padded_columns(clip_starts, nb)
    local = np.full((m, width), np.inf)
    local[:, dest] = local_costs(query, block)
    acc, start_col = dtw_recursion(local, track_start=True)
    assert start_col is not None                       # track_start=True always returns it
    # start columns back to block frames (a finite cost always starts on a real frame)
    return acc[dest] / m, start_col[dest] - (dest - np.arange(nb))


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
        c, s = dtw_block(q, x[a:b], local_starts)
        cost[a:b] = c
        start[a:b] = s + a
    return cost, start
