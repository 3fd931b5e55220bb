"""Geometry every stage shares, defined once: facing direction, body units and frame maps.

Everything here works on canonical positions ``(F, len(ROLES), 3)`` (Y-up, metres; see
:mod:`workbench.core.body`) or on frame numbers; nothing reads files or databases.

Facing direction
    ``forward = left x up`` projected on the floor, with ``left = (l_hip - r_hip) +
    (l_shoulder - r_shoulder)``: hips and shoulders together, so that the pelvis/shoulder
    counter-rotation of a walk averages out. Y-up and right-handed: a body whose left
    points to +X faces +Z. Features (:class:`workbench.features.PoseContext`), the DTW
    baseline's heading-free trajectories and the plots all use this one definition.

Body units
    Müller, Röder and Clausen (2005, "Efficient content-based retrieval of motion capture
    data", SIGGRAPH 2005, section 3) give thresholds relative to the actor's size: humerus
    length "hl" (mean of the left and right shoulder-to-elbow distances), femur length (hip
    to knee, both sides), shoulder width "sw" and hip width "hw" (left to right joint).
    Each is the median over a clip's frames of its per-frame value, NaN frames ignored, so
    a few bad frames do not move it. Features, their quantities and the query's choice of a
    skeleton's unit all use these functions; :class:`workbench.features.PoseContext` calls
    :func:`body_unit_samples` and :func:`body_unit_medians` on its own row layout.

Frame maps
    Native frame ``n`` of a clip at ``native_fps`` covers the time ``[n, n + 1) /
    native_fps`` s; analysis frame ``i`` covers ``[i, i + 1) / analysis_fps`` s.
    :func:`analysis_to_native` maps analysis ranges to native ones (segments, hits),
    :func:`native_to_analysis` the other way (query excerpts, plots).
"""
from __future__ import annotations

import numpy as np

from ..errors import FeatureError, MotionError, QueryError
from .clips import check_clip_starts, clip_medians
from .roles import ANALYSIS_FPS, ROLE_INDEX, ROLES

__all__ = [
    "BODY_UNITS",
    "BODY_UNIT_PAIRS",
    "analysis_to_native",
    "body_left",
    "body_unit",
    "body_unit_medians",
    "body_unit_samples",
    "check_positions",
    "excerpt_bounds",
    "facing_direction",
    "femur_length",
    "hip_width",
    "humerus_length",
    "mean_facing_direction",
    "native_to_analysis",
    "shoulder_width",
]

_N_ROLES = len(ROLES)


def check_positions(pos: np.ndarray, fps: float = ANALYSIS_FPS) -> np.ndarray:
    """Validate a canonical position array and return it as a float32/float64 ndarray.

    Parameters
    ----------
    pos : (F, len(ROLES), 3) positions, Y-up, metres, roles in ``workbench.body.ROLES`` order.
    fps : frame rate of ``pos`` in frames per second, > 0.

    Returns
    -------
    The same data as a float32 (if given float32) or float64 array.
    """
    arr = np.asarray(pos)
    if arr.ndim != 3 or arr.shape[1] != _N_ROLES or arr.shape[2] != 3:
        raise MotionError(
            f"pos: expected canonical positions of shape (frames, {_N_ROLES}, 3) "
            f"(roles in workbench.body.ROLES order), got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise MotionError(f"pos: expected a float array, got dtype {arr.dtype}")
    if arr.dtype != np.float32:
        arr = arr.astype(np.float64, copy=False)
    if not (np.isfinite(fps) and fps > 0):
        raise MotionError(f"fps: expected a positive frame rate, got {fps!r}")
    return arr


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


# ----------------------------------------------------------------------------------------
# body units
# ----------------------------------------------------------------------------------------
#: The role pairs of each body unit: their distances, averaged per frame, make the unit.
BODY_UNIT_PAIRS: dict[str, tuple[tuple[str, str], ...]] = {
    "humerus_length": (("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow")),
    "femur_length": (("l_hip", "l_knee"), ("r_hip", "r_knee")),
    "shoulder_width": (("l_shoulder", "r_shoulder"),),
    "hip_width": (("l_hip", "r_hip"),),
}
#: Names of the body units (metres each): "humerus_length" (hl), "femur_length",
#: "shoulder_width" (sw), "hip_width" (hw).
BODY_UNITS: tuple[str, ...] = tuple(BODY_UNIT_PAIRS)


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame Euclidean distance of two (3, F) point rows -> (F,)."""
    dx = a[0] - b[0]
    dy = a[1] - b[1]
    dz = a[2] - b[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def body_unit_samples(coords: np.ndarray, kind: str) -> np.ndarray:
    """Per-frame value of one body unit, metres, before the median over frames.

    coords : (len(ROLES), 3, F) role-major positions (``coords[ROLE_INDEX[r]]`` the (3, F)
        x, y, z rows of role ``r``; ``np.moveaxis(pos, 0, -1)`` of canonical ``pos`` is such
        a view, a contiguous copy is faster).
    kind : one of :data:`BODY_UNITS`.

    Returns (F,) in the dtype of ``coords``: a distance, or the mean of the left and right
    bone lengths for "humerus_length" and "femur_length".
    """
    try:
        pairs = BODY_UNIT_PAIRS[kind]
    except KeyError:
        raise FeatureError(f"unknown body unit {kind!r}; units are {sorted(BODY_UNIT_PAIRS)}") from None
    lengths = [_distance(coords[ROLE_INDEX[a]], coords[ROLE_INDEX[b]]) for a, b in pairs]
    return lengths[0] if len(lengths) == 1 else 0.5 * (lengths[0] + lengths[1])


def _median(values: np.ndarray) -> float:
    """Median over frames ignoring NaN; NaN for an empty clip (no warning)."""
    nan = np.isnan(values)
    if nan.all():                       # also the empty clip; np.nanmedian would warn
        return float("nan")
    return float(np.nanmedian(values)) if nan.any() else float(np.median(values))


def body_unit_medians(samples: np.ndarray, clip_starts: np.ndarray) -> np.ndarray:
    """(C,) float64 median of each clip's samples (NaN ignored; NaN for a clip of NaN only).

    samples : (F,) per-frame values (:func:`body_unit_samples`) of clips stacked from the
        validated rows ``clip_starts`` (C,) (:func:`workbench.core.clips.check_clip_starts`).
    """
    if clip_starts.size == 0:
        return np.zeros(0)
    if clip_starts.size == 1:
        return np.array([_median(samples)])
    return clip_medians(samples, clip_starts)


def body_unit(pos: np.ndarray, kind: str, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """One body unit of canonical positions, metres.

    pos : (F, len(ROLES), 3) Y-up, metres. kind : one of :data:`BODY_UNITS`.
    clip_starts : (C,) first row of each clip when ``pos`` stacks clips; None: one clip.

    Returns the median over frames as a float (NaN for no frames), or with ``clip_starts``
    (C,) float64, one per clip.
    """
    pos = check_positions(pos)
    starts = check_clip_starts(clip_starts, pos.shape[0])
    samples = body_unit_samples(np.moveaxis(pos, 0, -1), kind)
    if clip_starts is None:
        return _median(samples)
    return body_unit_medians(samples, starts)


def humerus_length(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Humerus length (shoulder joint to elbow), metres: median over frames of the mean of
    the left and right upper-arm lengths. ``pos``: (F, len(ROLES), 3), metres.

    The unit "hl" of Müller, Röder and Clausen (2005) for distances and speeds. With
    ``clip_starts`` (C,) (clips stacked, see :mod:`.clips`): (C,) float64, one per clip."""
    return body_unit(pos, "humerus_length", clip_starts)


def femur_length(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Femur length (hip joint to knee), metres: median over frames of the mean of the left
    and right thigh lengths. ``pos``: (F, len(ROLES), 3), metres. With ``clip_starts``:
    (C,) float64, one per clip."""
    return body_unit(pos, "femur_length", clip_starts)


def shoulder_width(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Shoulder width (left to right shoulder joint), metres, median over frames.
    ``pos``: (F, len(ROLES), 3), metres. The unit "sw" of Müller et al. (2005). With
    ``clip_starts``: (C,) float64, one per clip."""
    return body_unit(pos, "shoulder_width", clip_starts)


def hip_width(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Hip width (left to right hip joint), metres, median over frames.
    ``pos``: (F, len(ROLES), 3), metres. The unit "hw" of Müller et al. (2005). With
    ``clip_starts``: (C,) float64, one per clip."""
    return body_unit(pos, "hip_width", clip_starts)


# ----------------------------------------------------------------------------------------
# frame maps
# ----------------------------------------------------------------------------------------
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
