"""Two-threshold (hysteresis) decisions, vectorised over frames and clips.

Müller, Röder and Clausen (2005, "Efficient content-based retrieval of motion capture
data", SIGGRAPH 2005, section 3) make relational features robust against noise by combining
two thresholds: a feature switches ON only past the stricter threshold and OFF only past the
looser one; in between it keeps its previous state, so a quantity hovering around one
threshold does not split a segment into many short ones.

Both functions here run without a per-frame Python loop: each frame that is *decided*
(outside the band) records its own index, undecided frames record 0, and a running maximum
(``np.maximum.accumulate``) forward-fills the index of the last decided frame; the state is
then one gather. Many clips stacked in one array (``clip_starts``, see :mod:`.clips`) are
handled in the same pass: the first frame of every clip is made a decided frame holding the
clip's initial state, so the running maximum never carries a state across a clip boundary
and each clip comes out exactly as if it had been computed alone.
"""
from __future__ import annotations

import numpy as np

from ..core.clips import check_clip_starts, clip_lengths
from ..errors import FeatureError

__all__ = ["hysteresis", "ternary_hysteresis"]


def _per_clip(value, n_clips: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return np.full(n_clips, float(arr))
    if arr.shape != (n_clips,):
        raise FeatureError(f"hysteresis: {what} must be a number or one per clip ({n_clips},), got shape {arr.shape}")
    return arr


def hysteresis(x: np.ndarray, on, off, initial=None, clip_starts: np.ndarray | None = None) -> np.ndarray:
    """Boolean state of a 1-D quantity under two thresholds, per clip.

    Orientation follows from the thresholds:

    - ``on >= off`` (large values switch ON): ON where ``x >= on``, OFF where ``x < off``;
    - ``on < off`` (small values switch ON, e.g. an angle that must drop to be "bent"):
      ON where ``x <= on``, OFF where ``x > off``.

    Frames in between (and NaN frames) keep the state of the last decided frame of the same
    clip. With ``on == off`` this is a plain threshold.

    Parameters
    ----------
    x : (F,) float array, one value per frame (several clips stacked, see ``clip_starts``).
    on, off : the two thresholds, in the units of ``x``: numbers, or (C,) float arrays with
        one threshold per clip (e.g. a distance in humerus lengths times each clip's
        humerus length); the orientation is then decided per clip. Per-clip thresholds are
        rounded to the dtype of ``x`` before comparing, as numpy does with a Python float.
    initial : state (0 or 1) before each clip's first frame, used by its leading undecided
        frames; a (C,) array of 0/1 gives one per clip. ``None`` (default): each clip's first
        frame decides against the band's midpoint ``(on + off) / 2`` (ON on the ON side of
        the midpoint, OFF on the other side or if the first frame is NaN) -- so a clip
        starting inside the band starts on the nearer side and the result never depends on
        later frames.
    clip_starts : (C,) int first row of each clip (first 0, strictly increasing); None: one clip.

    Returns
    -------
    (F,) int8 array of 0/1; clip ``c`` equals ``hysteresis`` of its own slice alone.
    """
    x = np.asarray(x)
    if x.ndim != 1:
        raise FeatureError(f"hysteresis: x must be 1-D (frames,), got shape {x.shape}")
    n = x.shape[0]
    starts = check_clip_starts(clip_starts, n)
    n_clips = starts.size
    if initial is not None:
        init = np.asarray(initial)
        if init.ndim == 0:
            if initial not in (0, 1):
                raise FeatureError(f"hysteresis: initial must be None, 0 or 1, got {initial!r}")
            init = np.full(n_clips, bool(initial))
        elif init.shape != (n_clips,) or not np.isin(init, (0, 1)).all():
            raise FeatureError(f"hysteresis: initial must be None, 0, 1 or one 0/1 per clip ({n_clips},)")
        init = init.astype(bool)
    if n == 0:
        return np.zeros(0, dtype=np.int8)
    if np.ndim(on) == 0 and np.ndim(off) == 0:
        # One pair of thresholds for every clip: compare against the numbers as given.
        if on < off:
            decided_on = x <= on
            decided = decided_on | (x > off)
            start_mid = x[starts] <= 0.5 * (on + off)
        else:
            decided_on = x >= on
            decided = decided_on | (x < off)
            start_mid = x[starts] >= 0.5 * (on + off)
    else:
        on_c, off_c = _per_clip(on, n_clips, "on"), _per_clip(off, n_clips, "off")
        lengths = clip_lengths(starts, n)
        cmp_dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.float64
        on_f = np.repeat(on_c.astype(cmp_dtype), lengths)
        off_f = np.repeat(off_c.astype(cmp_dtype), lengths)
        mid_c = (0.5 * (on_c + off_c)).astype(cmp_dtype)
        x0 = x[starts]
        low_on = on_c < off_c                    # NaN thresholds: high orientation, never decided
        if not low_on.any():
            decided_on = x >= on_f
            decided = decided_on | (x < off_f)
            start_mid = x0 >= mid_c
        elif low_on.all():
            decided_on = x <= on_f
            decided = decided_on | (x > off_f)
            start_mid = x0 <= mid_c
        else:                                    # mixed orientations (degenerate units)
            low_f = np.repeat(low_on, lengths)
            decided_on = np.where(low_f, x <= on_f, x >= on_f)
            decided = decided_on | np.where(low_f, x > off_f, x < off_f)
            start_mid = np.where(low_on, x0 <= mid_c, x0 >= mid_c)
    if initial is None:
        init = start_mid
    # Each clip's first frame: its own decision if it has one, else the initial state.
    decided_on[starts] = np.where(decided[starts], decided_on[starts], init)
    decided[starts] = True
    index_dtype = np.int32 if n < 2**31 - 1 else np.int64
    last: np.ndarray = np.arange(n, dtype=index_dtype)
    last *= decided
    np.maximum.accumulate(last, out=last)     # row 0 is decided, so every frame finds one
    return np.take(decided_on.view(np.int8), last)


def ternary_hysteresis(x: np.ndarray, on, off, clip_starts: np.ndarray | None = None) -> np.ndarray:
    """The thesis's ternary "diversified" state of a signed rate: 1 forward, 0 backward, 2 still.

    Forward uses :func:`hysteresis` with ON at ``x >= on`` and OFF at ``x < off``; backward
    the mirror image (ON at ``x <= -on``, OFF at ``x > -off``). The still band is
    ``|x| < off`` once the state has left a motion, ``|x| < on`` from standstill; because
    ``off > 0`` forward and backward can never hold at the same time.

    Parameters
    ----------
    x : (F,) float array, signed rate (positive = forward), clips stacked as in :func:`hysteresis`.
    on, off : thresholds with ``on >= off > 0``, in the units of ``x``: numbers or (C,)
        arrays, one per clip (every clip must satisfy the condition).
    clip_starts : (C,) int first row of each clip; None: one clip.

    Returns
    -------
    (F,) int8 array of values in {0, 1, 2}.
    """
    on_a, off_a = np.asarray(on, dtype=np.float64), np.asarray(off, dtype=np.float64)
    ok = (on_a >= off_a) & (off_a > 0)
    if not np.all(ok):
        if np.ndim(ok) == 0:
            raise FeatureError(f"ternary_hysteresis: need on >= off > 0, got on={on}, off={off}")
        bad = int(np.flatnonzero(~ok)[0])
        raise FeatureError(f"ternary_hysteresis: need on >= off > 0, got on={on_a[bad]}, off={off_a[bad]} "
                           f"for clip {bad}")
    if np.ndim(on) != 0 or np.ndim(off) != 0:
        on, off = on_a, off_a
    forward = hysteresis(x, on, off, clip_starts=clip_starts)
    backward = hysteresis(x, -on, -off, clip_starts=clip_starts)
    # forward -> 1, backward -> 0, neither -> 2 (never both, see docstring).
    out = np.full(forward.shape, 2, dtype=np.int8)
    out -= forward
    out -= 2 * backward
    return out
