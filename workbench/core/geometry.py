"""Geometry every stage shares, defined once: facing direction and frame maps.

Everything here works on canonical positions ``(F, len(ROLES), 3)`` (Y-up, metres; see
:mod:`workbench.core.body`) or on frame numbers; nothing reads files or databases.

Facing direction
    ``forward = left x up`` projected on the floor, with ``left = (l_hip - r_hip) +
    (l_shoulder - r_shoulder)``: hips and shoulders together, so that the pelvis/shoulder
    counter-rotation of a walk averages out. Y-up and right-handed: a body whose left
    points to +X faces +Z. Features (:class:`workbench.features.PoseContext`), the DTW
    baseline's heading-free trajectories and the plots all use this one definition.

Frame maps
    Native frame ``n`` of a clip at ``native_fps`` covers the time ``[n, n + 1) /
    native_fps`` s; analysis frame ``i`` covers ``[i, i + 1) / analysis_fps`` s.
    :func:`analysis_to_native` maps analysis ranges to native ones (segments, hits),
    :func:`native_to_analysis` the other way (query excerpts, plots).
"""
from __future__ import annotations

import numpy as np

from ..errors import MotionError, QueryError
from .body import ROLE_INDEX

__all__ = ["analysis_to_native", "excerpt_bounds", "body_left", "facing_direction", "mean_facing_direction",
           "native_to_analysis"]


def body_left(positions: np.ndarray) -> np.ndarray:
    """Body left vector ``(l_hip - r_hip) + (l_shoulder - r_shoulder)``, metres.

    positions : (..., len(ROLES), 3) canonical positions. Returns (..., 3) float64.
    """
    p = np.asarray(positions, dtype=np.float64)
    return (p[..., ROLE_INDEX["l_hip"], :] - p[..., ROLE_INDEX["r_hip"], :]
            + p[..., ROLE_INDEX["l_shoulder"], :] - p[..., ROLE_INDEX["r_shoulder"], :])


def facing_direction(positions: np.ndarray) -> np.ndarray:
    """Per-frame facing direction as horizontal unit vectors ``(fx, fz)``.

    positions : (..., len(ROLES), 3) canonical positions (Y-up, metres).

    Returns (..., 2) float64, ``(-left_z, left_x)`` normalised (``forward = left x up``);
    ``(0, 0)`` where the left vector has no horizontal part.
    """
    left = body_left(positions)
    fx, fz = -left[..., 2], left[..., 0]
    norm = np.hypot(fx, fz)
    safe = np.where(norm > 0, norm, 1.0)
    return np.stack([np.where(norm > 0, fx / safe, 0.0), np.where(norm > 0, fz / safe, 0.0)], axis=-1)


def mean_facing_direction(positions: np.ndarray) -> tuple[float, float]:
    """Mean facing direction ``(fx, fz)`` of (F, len(ROLES), 3) poses, a unit vector
    (``(0, 1)``, facing +Z, when the poses give no horizontal left vector)."""
    left = body_left(positions).reshape(-1, 3).mean(axis=0)
    fx, fz = -left[2], left[0]
    norm = float(np.hypot(fx, fz))
    return (0.0, 1.0) if norm == 0 else (float(fx / norm), float(fz / norm))


def excerpt_bounds(start_frame: int | None, end_frame: int | None, n_frames: int,
                   what: str = "motion") -> tuple[int, int]:
    """Native frames ``(start, end)``, inclusive, of an excerpt of ``n_frames`` frames.

    ``None`` means the first (``start_frame``) or the last (``end_frame``) frame. Raises
    :class:`~workbench.errors.QueryError` naming ``what`` when the range is outside
    ``0 .. n_frames - 1`` or starts after it ends.
    """
    s = 0 if start_frame is None else int(start_frame)
    e = n_frames - 1 if end_frame is None else int(end_frame)
    if not 0 <= s <= e < n_frames:
        raise QueryError(f"{what}: frames {s}..{e} outside its native frames 0..{n_frames - 1} "
                         "(or start after end)")
    return s, e


def native_to_analysis(start: int, end: int, native_fps: float, analysis_fps: float,
                       n_analysis: int) -> tuple[int, int]:
    """Analysis frames ``a .. b`` (inclusive) overlapping native frames ``start .. end`` (inclusive).

    Clipped to ``0 .. n_analysis - 1`` (``b >= a``)."""
    r = analysis_fps / native_fps
    a = int(np.floor(start * r + 1e-9))
    b = int(np.ceil((end + 1) * r - 1e-9)) - 1
    a = min(max(a, 0), n_analysis - 1)
    return a, min(max(b, a), n_analysis - 1)
def analysis_to_native(
    start: np.ndarray,
    end: np.ndarray,
    analysis_fps: float,
    native_fps: float | np.ndarray,
    native_frames: int | np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Map inclusive analysis-frame ranges to inclusive native-frame ranges.

    Analysis frame ``i`` covers the time ``[i, i + 1) / analysis_fps`` seconds. The range
    ``start..end`` therefore covers ``[start, end + 1) / analysis_fps``; its native range is
    ``round(start * r) .. round((end + 1) * r) - 1`` with ``r = native_fps / analysis_fps``
    (round half up). Consecutive segments thus tile the native frames without gaps or
    overlaps when ``r >= 1``. When ``r < 1`` a short segment can shrink to one native frame
    (``end`` is never below ``start``).

    Parameters
    ----------
    start, end : (K,) int analysis frames, end inclusive.
    analysis_fps : frames per second of the analysis rate.
    native_fps : scalar or (K,) frames per second of each range's clip.
    native_frames : optional scalar or (K,) native frame count; results are clipped to
        ``0 .. native_frames - 1``.

    Returns
    -------
    start_native, end_native : (K,) int64, end inclusive.
    """
    if not analysis_fps > 0:
        raise MotionError(f"analysis_fps = {analysis_fps}: must be > 0")
    nfps = np.asarray(native_fps, dtype=np.float64)
    if np.any(~(nfps > 0)):
        raise MotionError(f"native_fps: every frame rate must be > 0, got {np.unique(nfps[~(nfps > 0)])}")
    s = np.asarray(start, dtype=np.float64)
    e = np.asarray(end, dtype=np.float64)
    ratio = nfps / float(analysis_fps)
    s_nat = np.floor(s * ratio + 0.5).astype(np.int64)
    e_nat = np.floor((e + 1.0) * ratio + 0.5).astype(np.int64) - 1
    if native_frames is not None:
        last = np.asarray(native_frames, dtype=np.int64) - 1
        s_nat = np.minimum(s_nat, last)
        e_nat = np.minimum(e_nat, last)
    e_nat = np.maximum(e_nat, s_nat)
    return s_nat, e_nat
