"""Clip layout of a batched position array: many clips stacked along the frame axis.

A database holds thousands of short clips (about 90 analysis frames each in the shared
corpus). Evaluating features clip by clip pays a fixed cost of tens of microseconds per
numpy call and clip, far more than the arithmetic; stacking the clips into one array and
computing every feature once over all of them removes that cost. Clip ``c`` then occupies
rows ``clip_starts[c] .. clip_starts[c + 1] - 1`` of the stacked array (the last clip runs
to the end), and every quantity that belongs to one clip -- a body unit (median over the
clip's frames), a velocity window, a hysteresis state -- is computed per clip so that the
result is exactly that of computing each clip separately.

The helpers here are the vectorised per-clip primitives the feature code builds on:

- :func:`check_clip_starts` -- validate ``clip_starts`` (int, first 0, strictly increasing);
- :func:`clip_lengths` -- frames per clip;
- :func:`clip_medians` -- per-clip median (NaN ignored), bit-identical to ``np.median`` on
  each clip's slice, by one sort of (clip, value) keys instead of a loop over clips;
- :func:`edge_frames` -- the frames within ``h`` frames of their clip's first or last frame.
"""
from __future__ import annotations

import numpy as np

from ..errors import TableError

__all__ = ["check_clip_starts", "clip_lengths", "clip_medians", "edge_frames"]


def check_clip_starts(clip_starts: np.ndarray | None, n_frames: int, what: str = "clip_starts") -> np.ndarray:
    """Validate the first row of each clip of a stacked array of ``n_frames`` rows.

    Parameters
    ----------
    clip_starts : (C,) integers, ``clip_starts[0] == 0``, strictly increasing, each
        ``< n_frames`` (so every clip has at least one frame); ``None`` means one clip (or
        none when ``n_frames == 0``). For ``n_frames == 0`` it must be empty or None.
    n_frames : number of rows of the stacked array.

    Returns
    -------
    (C,) int64 array (``[0]`` for None with ``n_frames > 0``).
    """
    if clip_starts is None:
        return np.zeros(1 if n_frames > 0 else 0, dtype=np.int64)
    arr = np.asarray(clip_starts)
    if arr.ndim != 1:
        raise TableError(f"{what}: expected a 1-D array of clip start rows, got shape {arr.shape}")
    if arr.size and not (np.issubdtype(arr.dtype, np.integer)):
        raise TableError(f"{what}: expected integer start rows, got dtype {arr.dtype}")
    starts = arr.astype(np.int64, copy=False)
    if n_frames == 0:
        if starts.size:
            raise TableError(f"{what}: {starts.size} clip start(s) given for an array of 0 frames")
        return starts
    if starts.size == 0 or starts[0] != 0:
        raise TableError(f"{what}: the first clip must start at row 0, got {starts[:1].tolist()}")
    steps = np.diff(starts)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise TableError(
            f"{what}: start rows must increase strictly (every clip needs >= 1 frame), "
            f"but clip_starts[{bad}] = {int(starts[bad])} follows {int(starts[bad - 1])}")
    if starts[-1] >= n_frames:
        raise TableError(f"{what}: last clip starts at row {int(starts[-1])}, beyond the {n_frames} frames")
    return starts


def clip_lengths(clip_starts: np.ndarray, n_frames: int) -> np.ndarray:
    """(C,) int64 frames of each clip, from validated ``clip_starts`` and the total frames."""
    return np.diff(np.append(clip_starts, n_frames))


def _sortable_keys(values: np.ndarray, clip_of_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F,) uint64 keys that sort by (clip, value) with NaN last in each clip, and the
    table mapping a key's low 32 bits back to the value."""
    n = values.shape[0]
    high = clip_of_frame.astype(np.uint64) << np.uint64(32)
    if values.dtype == np.float32 and not np.any(values < 0):
        # Non-negative float32 (lengths, the normal case): the IEEE bit pattern is
        # monotonic in the value; NaN maps above +inf. Adding +0.0 turns -0.0 into +0.0.
        bits = (values + np.float32(0.0)).view(np.uint32).copy()
        bits[np.isnan(values)] = np.uint32(0xFFFFFFFF)
        return high | bits, values
    # General case: the value's rank in a global sort (NaN sort last) stands for it.
    order = np.argsort(values)
    rank = np.empty(n, dtype=np.uint64)
    rank[order] = np.arange(n, dtype=np.uint64)
    return high | rank, values[order]


def clip_medians(values: np.ndarray, clip_starts: np.ndarray) -> np.ndarray:
    """Median of each clip's values, NaN ignored; NaN for a clip with no number.

    Equal bit for bit to ``np.median`` of each clip's non-NaN values (which is what
    ``np.nanmedian`` computes): the middle value of an odd count, for an even count the
    mean of the two middle values in the dtype of ``values``, ``(a + b) / 2``.

    Parameters
    ----------
    values : (F,) float32 or float64, one value per frame of the stacked clips.
    clip_starts : (C,) validated start rows (:func:`check_clip_starts`).

    Returns
    -------
    (C,) float64 medians.
    """
    values = np.asarray(values)
    n = values.shape[0]
    if values.dtype not in (np.float32, np.float64):
        values = values.astype(np.float64)
    if n >= 2**32 or clip_starts.size >= 2**31:
        raise TableError(f"clip_medians: at most 2**32 - 1 frames per call, got {n}")
    lengths = clip_lengths(clip_starts, n)
    clip_of_frame = np.repeat(np.arange(clip_starts.size, dtype=np.int64), lengths)
    if n == 0:
        return np.zeros(0, dtype=np.float64)
    keys, lookup = _sortable_keys(values, clip_of_frame)
    keys.sort()
    low = keys & np.uint64(0xFFFFFFFF)
    if lookup is values:                       # bit-pattern keys: the low bits are the value
        ordered = low.astype(np.uint32).view(np.float32)
    else:                                      # rank keys: look the value up
        ordered = lookup[low.astype(np.int64)]
    valid = np.add.reduceat((~np.isnan(values)).astype(np.int64), clip_starts)
    # Keys sort by clip first, so clip c's sorted values start at row clip_starts[c] too,
    # NaN after the numbers.
    a = ordered[clip_starts + np.maximum(valid - 1, 0) // 2]
    b = ordered[clip_starts + valid // 2]
    even = (a + b) / ordered.dtype.type(2)     # np.median: np.mean of the two middle values
    out = np.where(valid % 2 == 1, a, even).astype(np.float64)
    out[valid == 0] = np.nan
    return out


def edge_frames(clip_starts: np.ndarray, n_frames: int, h: int) -> np.ndarray:
    """(E,) int64 rows within ``h`` frames of their clip's first or last frame.

    These are the frames whose centred window of ``2 h + 1`` frames would reach past the
    clip; a clip of at most ``2 h`` frames consists of edge frames only. A frame near both
    ends of a short clip is listed twice (harmless for the gathers and stores it serves,
    and cheaper than making the list unique).
    """
    lengths = clip_lengths(clip_starts, n_frames)
    ends = clip_starts + lengths
    k = np.arange(h, dtype=np.int64)
    head = clip_starts[:, None] + k[None, :]
    tail = ends[:, None] - 1 - k[None, :]
    inside = k[None, :] < lengths[:, None]
    return np.concatenate([head[inside], tail[inside]])
