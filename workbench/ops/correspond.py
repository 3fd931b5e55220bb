"""Segment correspondence: segment ``l`` of a base motion <-> segment ``l`` of a donor.

Both motions are described by their segment *knots* in their own NATIVE frames: for ``L``
segments, ``L + 1`` numbers ``[s_0, s_1, ..., s_{L-1}, e_{L-1}]`` -- each segment's first
frame, then the last segment's last frame (inclusive). Segment ``l`` spans knots ``l`` to
``l + 1``; the inner knots are the segment borders. The two motions may have different
frame rates: the time map sends every base frame to a fractional donor frame, so the donor
is resampled to the base's rate and timing in one step (thesis section 3.2.1: each segment
keeps the base's duration and the donor's style).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AssemblyError


@dataclass(frozen=True)
class Correspondence:
    """Base and donor knots, after trimming the donor's outer segments.

    Attributes:
        base_knots: int64 ``(L + 1,)`` base native frames (see the module doc).
        donor_knots: float64 ``(L + 1,)`` donor native frames, after trimming.
        base_fps, donor_fps: frame rates of the two motions.
        trimmed_start_s, trimmed_end_s: seconds cut from the donor's first / last segment
            (0 when it was not longer than the base's).
    """

    base_knots: np.ndarray
    donor_knots: np.ndarray
    base_fps: float
    donor_fps: float
    trimmed_start_s: float = 0.0
    trimmed_end_s: float = 0.0

    @property
    def n_segments(self) -> int:
        return len(self.base_knots) - 1

    @property
    def n_frames(self) -> int:
        """Frames of the result: the base's frames from its first to its last knot."""
        return int(self.base_knots[-1] - self.base_knots[0] + 1)

    @property
    def borders(self) -> np.ndarray:
        """int64 ``(L - 1,)``: the inner borders as frames of the result (0 = first base frame)."""
        return (self.base_knots[1:-1] - self.base_knots[0]).astype(np.int64)

    def note(self) -> str:
        """One line saying what was trimmed (empty when nothing was)."""
        parts = []
        if self.trimmed_start_s > 0:
            parts.append(f"donor's first segment trimmed by {self.trimmed_start_s:.3f} s to the base's")
        if self.trimmed_end_s > 0:
            parts.append(f"donor's last segment trimmed by {self.trimmed_end_s:.3f} s to the base's")
        return "; ".join(parts)

    def time_map(self, smooth: bool = True) -> np.ndarray:
        """Fractional donor frame ``(n_frames,)`` for every result frame.

        Knots map to knots exactly. Between knots the map is linear (``smooth=False``) or
        the monotone C1 cubic through the knots (PCHIP, the default): it passes through
        every border and removes the change of speed a piecewise linear map has there, so
        the aligned donor moves without a kink at the borders. Identical knots give the
        identity map either way (PCHIP reproduces linear data).

        The smooth map also plays the donor at its own speed across every border the base
        plays faster than the donor (:func:`border_knots`): one base frame either side of
        the border advances exactly ``donor_fps / base_fps`` donor frames, so the step from
        a segment into the next is one of the donor's own steps, and the segment's speed-up
        is taken up inside it. Without this, a fast donor moment that falls on a compressed
        border would step faster there than the donor ever does (measured on the corpus: a
        CMU boxing hand, 59.6 deg in one frame against the sources' largest 48.4).
        """
        frames = np.arange(self.base_knots[0], self.base_knots[-1] + 1, dtype=np.float64)
        x = self.base_knots.astype(np.float64)
        y = self.donor_knots
        keep = np.r_[True, np.diff(x) > 0]          # a one-frame last segment repeats a knot
        x, y = x[keep], y[keep]
        if len(x) < 2:
            return np.full(frames.shape, y[0])
        if not smooth or len(x) < 3:
            return np.interp(frames, x, y)
        x, y = border_knots(x, y, self.donor_fps / self.base_fps)
        return monotone_cubic(x, y, frames)


def border_knots(x: np.ndarray, y: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The knots ``(x, y)`` (base frames, donor frames; strictly increasing, >= 3) with, at
    each inner knot, a knot one base frame before and one after at the donor's own speed
    ``(x_k -+ 1, y_k -+ rate)``, on each side where the segment there plays the donor
    faster than ``rate`` donor frames per base frame and is at least 2 base frames long (so
    the new knot lies strictly inside it and the knots stay strictly increasing). The
    monotone cubic through them then advances exactly ``rate`` over those frames.

    Returns ``(x', y')``, the original knots among them unchanged.
    """
    h = np.diff(x)
    faster = np.diff(y) > rate * h + 1e-9                 # segment l plays the donor faster
    inner = np.arange(1, len(x) - 1)
    before = inner[faster[inner - 1] & (h[inner - 1] >= 2)]
    after = inner[faster[inner] & (h[inner] >= 2)]
    if not before.size and not after.size:
        return x, y
    xs = np.r_[x, x[before] - 1.0, x[after] + 1.0]
    ys = np.r_[y, y[before] - rate, y[after] + rate]
    order = np.argsort(xs, kind="stable")
    xs, ys = xs[order], ys[order]
    keep = np.r_[True, np.diff(xs) > 0]                   # a 2-frame segment eased from both ends
    return xs[keep], ys[keep]


def monotone_cubic(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The monotone piecewise cubic Hermite interpolant through ``(x, y)`` (Fritsch & Carlson
    1980: weighted harmonic-mean tangents inside, the end segments' secants at the ends),
    evaluated at ``at``. ``x`` strictly increasing, >= 3
    knots. Monotone data give a monotone curve; linear data are reproduced exactly."""
    h = np.diff(x)
    delta = np.diff(y) / h
    d = np.empty_like(y)
    d[0], d[-1] = delta[0], delta[-1]          # end tangents: the end segments' secants
    w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
    same = delta[:-1] * delta[1:] > 0
    safe0, safe1 = np.where(same, delta[:-1], 1.0), np.where(same, delta[1:], 1.0)
    d[1:-1] = np.where(same, (w1 + w2) / (w1 / safe0 + w2 / safe1), 0.0)   # weighted harmonic mean
    k = np.clip(np.searchsorted(x, at, side="right") - 1, 0, len(x) - 2)
    s = (at - x[k]) / h[k]
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y[k] + (s3 - 2 * s2 + s) * h[k] * d[k]
            + (-2 * s3 + 3 * s2) * y[k + 1] + (s3 - s2) * h[k] * d[k + 1])


def segment_knots(start_native: np.ndarray, end_native: np.ndarray) -> np.ndarray:
    """Knots ``(L + 1,)`` of consecutive segments given their native first / last frames ``(L,)``."""
    start = np.asarray(start_native, dtype=np.int64)
    end = np.asarray(end_native, dtype=np.int64)
    if start.size == 0 or start.shape != end.shape:
        raise AssemblyError("segments: need one start and one end frame per segment, at least one segment")
    if np.any(end < start) or np.any(start[1:] <= start[:-1]):
        raise AssemblyError(f"segments must be consecutive and non-empty, got starts {start.tolist()}, "
                         f"ends {end.tolist()}")
    return np.r_[start, end[-1]]


def correspond(base_knots: np.ndarray, donor_knots: np.ndarray, base_fps: float, donor_fps: float,
               trim: bool = True) -> Correspondence:
    """Match segment ``l`` of the base with segment ``l`` of the donor.

    ``trim``: a hit's first and last segments can be far longer than the query's (the
    pose before the first border may last seconds); a donor's first (last) segment longer
    than the base's, in seconds, keeps only its part nearest the first (last) inner
    border, of the base's duration. The cut is reported in the result.

    Raises ValueError when the two have different numbers of segments.
    """
    b = np.asarray(base_knots, dtype=np.int64)
    d = np.asarray(donor_knots, dtype=np.float64).copy()
    if b.shape != d.shape or b.size < 2:
        raise AssemblyError(f"base has {b.size - 1} segments, donor {d.size - 1}: assembly needs the same "
                         "segment sequence (hits of one query)")
    cut_start = cut_end = 0.0
    if trim and b.size > 2:
        ratio = donor_fps / base_fps
        want = (b[1] - b[0]) * ratio
        if d[1] - d[0] > want:
            cut_start = (d[1] - d[0] - want) / donor_fps
            d[0] = d[1] - want
        want = (b[-1] - b[-2]) * ratio
        if d[-1] - d[-2] > want:
            cut_end = (d[-1] - d[-2] - want) / donor_fps
            d[-1] = d[-2] + want
    return Correspondence(b, d, float(base_fps), float(donor_fps), cut_start, cut_end)
