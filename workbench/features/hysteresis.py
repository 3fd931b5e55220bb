"""Two-threshold (hysteresis) decisions, vectorised over frames.

Müller, Röder and Clausen (2005, "Efficient content-based retrieval of motion capture
data", SIGGRAPH 2005, section 3) make relational features robust against noise by combining
two thresholds: a feature switches ON only past the stricter threshold and OFF only past the
looser one; in between it keeps its previous state, so a quantity hovering around one
threshold does not split a segment into many short ones.

Both functions here run without a per-frame Python loop: each frame that is *decided*
(outside the band) records its own index, undecided frames record 0, and a running maximum
(``np.maximum.accumulate``) forward-fills the index of the last decided frame; the state is
then one gather.
"""
from __future__ import annotations

import numpy as np

__all__ = ["hysteresis", "ternary_hysteresis"]


def hysteresis(x: np.ndarray, on: float, off: float, initial: int | None = None) -> np.ndarray:
    """Boolean state of a 1-D quantity under two thresholds.

    Orientation follows from the thresholds:

    - ``on >= off`` (large values switch ON): ON where ``x >= on``, OFF where ``x < off``;
    - ``on < off`` (small values switch ON, e.g. an angle that must drop to be "bent"):
      ON where ``x <= on``, OFF where ``x > off``.

    Frames in between (and NaN frames) keep the state of the last decided frame. With
    ``on == off`` this is a plain threshold.

    Parameters
    ----------
    x : (F,) float array, one value per frame.
    on, off : the two thresholds, in the units of ``x``.
    initial : state (0 or 1) before the first frame, used by leading undecided frames.
        ``None`` (default): the first frame decides against the band's midpoint
        ``(on + off) / 2`` (ON on the ON side of the midpoint, OFF on the other side or if
        the first frame is NaN) -- so a clip starting inside the band starts on the nearer
        side and the result never depends on later frames.

    Returns
    -------
    (F,) int8 array of 0/1.
    """
    x = np.asarray(x)
    if x.ndim != 1:
        raise ValueError(f"hysteresis: x must be 1-D (frames,), got shape {x.shape}")
    if initial not in (None, 0, 1):
        raise ValueError(f"hysteresis: initial must be None, 0 or 1, got {initial!r}")
    n = x.shape[0]
    if on < off:
        # Mirror so that large values switch ON; keeps one code path below.
        x, on, off = -x, -on, -off
    if n == 0:
        return np.zeros(0, dtype=np.int8)
    if initial is None:
        initial = int(bool(x[0] >= 0.5 * (on + off)))
    decided_on = x >= on
    decided = decided_on | (x < off)
    # values[0] is the state before the first frame; values[i + 1] the decision of frame i.
    values = np.empty(n + 1, dtype=np.int8)
    values[0] = initial
    values[1:] = decided_on
    index_dtype = np.int32 if n < 2**31 - 1 else np.int64
    last = np.arange(1, n + 1, dtype=index_dtype)
    last *= decided
    np.maximum.accumulate(last, out=last)
    return np.take(values, last)


def ternary_hysteresis(x: np.ndarray, on: float, off: float) -> np.ndarray:
    """The thesis's ternary "diversified" state of a signed rate: 1 forward, 0 backward, 2 still.

    Forward uses :func:`hysteresis` with ON at ``x >= on`` and OFF at ``x < off``; backward
    the mirror image (ON at ``x <= -on``, OFF at ``x > -off``). The still band is
    ``|x| < off`` once the state has left a motion, ``|x| < on`` from standstill; because
    ``off > 0`` forward and backward can never hold at the same time.

    Parameters
    ----------
    x : (F,) float array, signed rate (positive = forward).
    on, off : thresholds with ``on >= off > 0``, in the units of ``x``.

    Returns
    -------
    (F,) int8 array of values in {0, 1, 2}.
    """
    if not (on >= off > 0):
        raise ValueError(f"ternary_hysteresis: need on >= off > 0, got on={on}, off={off}")
    forward = hysteresis(x, on, off)
    backward = hysteresis(x, -on, -off)
    # forward -> 1, backward -> 0, neither -> 2 (never both, see docstring).
    out = np.full(forward.shape, 2, dtype=np.int8)
    out -= forward
    out -= 2 * backward
    return out
