"""Quantities every relational feature shares: layout, facing direction, body units, velocities.

A :class:`PoseContext` wraps one canonical position array ``pos`` (frames, len(ROLES), 3),
Y-up, metres, at one frame rate, and computes each shared quantity at most once, on first
use: :func:`compute_features` builds one context per call and hands it to every feature, so
nine features that need the facing direction compute it once. A context never changes its
input and holds no state beyond this memo; feature functions stay pure.

Layout: the positions are copied once into ``coords`` of shape (len(ROLES), 3, frames), so
that every coordinate of every role is one contiguous (frames,) row -- numpy arithmetic on
contiguous rows is an order of magnitude faster than on the strided ``pos[:, j, k]`` views.

Batches of clips: ``PoseContext(pos, fps, clip_starts)`` describes many clips stacked
along the frame axis (clip ``c`` from row ``clip_starts[c]``, see :mod:`.clips`). Per-frame
quantities (facing, axes, floor level) need nothing special; the per-clip ones are computed
per clip in one vectorised pass -- body units as per-clip medians, velocity windows clipped
at every clip's ends -- so that every clip's values equal those of a context of that clip
alone, bit for bit.

Body units (Müller, Röder and Clausen 2005, "Efficient content-based retrieval of motion
capture data", SIGGRAPH 2005, section 3: thresholds are given relative to the actor's size,
e.g. in humerus lengths) are medians over frames of one bone length or joint distance, so a
few bad frames do not move them.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.body import ANALYSIS_FPS, ROLE_INDEX, ROLES
from ..errors import BodyMapError, FeatureError, MotionError
from .clips import check_clip_starts, clip_lengths, clip_medians, edge_frames

__all__ = [
    "PoseContext",
    "as_context",
    "centred_velocity",
    "check_positions",
    "femur_length",
    "hip_width",
    "humerus_length",
    "roles_exist",
    "shoulder_width",
]

_N_ROLES = len(ROLES)
_TRANSPOSE_BLOCK = 512  # frames per block: a block's rows stay in L1/L2 while transposed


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


def _transpose_roles(pos: np.ndarray) -> np.ndarray:
    """(F, R, 3) -> contiguous (R, 3, F), copied block by block (a single strided copy is ~5x slower)."""
    n = pos.shape[0]
    flat = pos.reshape(n, _N_ROLES * 3)
    out = np.empty((_N_ROLES * 3, n), dtype=pos.dtype)
    for start in range(0, n, _TRANSPOSE_BLOCK):
        stop = start + _TRANSPOSE_BLOCK
        out[:, start:stop] = flat[start:stop].T
    return out.reshape(_N_ROLES, 3, n)


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame Euclidean distance of two (3, F) point rows -> (F,)."""
    dx = a[0] - b[0]
    dy = a[1] - b[1]
    dz = a[2] - b[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def _median(values: np.ndarray) -> float:
    """Median over frames ignoring NaN; NaN for an empty clip (no warning)."""
    nan = np.isnan(values)
    if nan.all():                       # also the empty clip; np.nanmedian would warn
        return float("nan")
    return float(np.nanmedian(values)) if nan.any() else float(np.median(values))


def _clip_median(values: np.ndarray, clip_starts: np.ndarray) -> np.ndarray:
    """(C,) float64 median of each clip's values (one clip: :func:`_median`, a partition)."""
    if clip_starts.size == 1:
        return np.array([_median(values)])
    return clip_medians(values, clip_starts)


def _role_rows(pos: np.ndarray, role: str) -> np.ndarray:
    """(3, F) view of one role of a (F, R, 3) array."""
    return pos[:, ROLE_INDEX[role], :].T


def _humerus_values(rows) -> np.ndarray:
    left = _distance(rows("l_shoulder"), rows("l_elbow"))
    right = _distance(rows("r_shoulder"), rows("r_elbow"))
    return 0.5 * (left + right)


def _femur_values(rows) -> np.ndarray:
    left = _distance(rows("l_hip"), rows("l_knee"))
    right = _distance(rows("r_hip"), rows("r_knee"))
    return 0.5 * (left + right)


def _shoulder_values(rows) -> np.ndarray:
    return _distance(rows("l_shoulder"), rows("r_shoulder"))


def _hip_values(rows) -> np.ndarray:
    return _distance(rows("l_hip"), rows("r_hip"))


_UNIT_VALUES = {"humerus_length": _humerus_values, "femur_length": _femur_values,
                "shoulder_width": _shoulder_values, "hip_width": _hip_values}


def _body_unit(pos: np.ndarray, kind: str, clip_starts: np.ndarray | None) -> float | np.ndarray:
    pos = check_positions(pos)
    starts = check_clip_starts(clip_starts, pos.shape[0])
    values = _UNIT_VALUES[kind](lambda r: _role_rows(pos, r))
    if clip_starts is None:
        return _median(values)
    return _clip_median(values, starts) if starts.size else np.zeros(0)


def humerus_length(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Humerus length (shoulder joint to elbow), metres: median over frames of the mean of
    the left and right upper-arm lengths. ``pos``: (F, len(ROLES), 3), metres.

    The unit "hl" of Müller, Röder and Clausen (2005) for distances and speeds. With
    ``clip_starts`` (C,) (clips stacked, see :mod:`.clips`): (C,) float64, one per clip."""
    return _body_unit(pos, "humerus_length", clip_starts)


def femur_length(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Femur length (hip joint to knee), metres: median over frames of the mean of the left
    and right thigh lengths. ``pos``: (F, len(ROLES), 3), metres. With ``clip_starts``:
    (C,) float64, one per clip."""
    return _body_unit(pos, "femur_length", clip_starts)


def shoulder_width(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Shoulder width (left to right shoulder joint), metres, median over frames.
    ``pos``: (F, len(ROLES), 3), metres. The unit "sw" of Müller et al. (2005). With
    ``clip_starts``: (C,) float64, one per clip."""
    return _body_unit(pos, "shoulder_width", clip_starts)


def hip_width(pos: np.ndarray, clip_starts: np.ndarray | None = None) -> float | np.ndarray:
    """Hip width (left to right hip joint), metres, median over frames.
    ``pos``: (F, len(ROLES), 3), metres. The unit "hw" of Müller et al. (2005). With
    ``clip_starts``: (C,) float64, one per clip."""
    return _body_unit(pos, "hip_width", clip_starts)


def _unit_horizontal(x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalise the horizontal vectors (x, 0, z); zero vectors stay zero."""
    norm = np.sqrt(x * x + z * z)
    tiny = np.finfo(norm.dtype).tiny
    inv = 1.0 / np.maximum(norm, tiny)
    inv[norm <= tiny] = 0.0
    return x * inv, z * inv


def _unit(v: np.ndarray) -> np.ndarray:
    """Normalise (3, F) vectors; zero vectors stay zero."""
    norm = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    tiny = np.finfo(norm.dtype).tiny
    inv = 1.0 / np.maximum(norm, tiny)
    inv[norm <= tiny] = 0.0
    return v * inv


def centred_velocity(x: np.ndarray, fps: float, window: int = 5,
                     clip_starts: np.ndarray | None = None) -> np.ndarray:
    """Average velocity over a centred window, along the last axis (frames).

    ``v[t] = (x[t + h] - x[t - h]) * fps / (2 h)`` with ``h = window // 2``; near the ends
    of a clip the window is clipped to the clip (one-sided), a one-frame clip has velocity 0.

    Parameters
    ----------
    x : (..., F) float array, e.g. (3, F) coordinates in metres.
    fps : frame rate, frames per second.
    window : odd number of frames >= 3 (5 frames = 1/6 s at 30 fps).
    clip_starts : (C,) int first frame of each clip when several clips are stacked along
        the last axis (first 0, strictly increasing); no window crosses a clip boundary.
        None: one clip.

    Returns
    -------
    (..., F) array of the same dtype, units of ``x`` per second; each clip equal to the
    velocity of its slice alone.
    """
    if window < 3 or window % 2 == 0:
        raise FeatureError(f"window: expected an odd number of frames >= 3, got {window!r}")
    n = x.shape[-1]
    h = window // 2
    starts = check_clip_starts(clip_starts, n)
    v = np.empty_like(x)
    if n < 2:
        v[...] = 0.0
        return v
    if n > 2 * h:
        np.subtract(x[..., 2 * h:], x[..., :-2 * h], out=v[..., h:n - h])
        v[..., h:n - h] *= fps / (2 * h)
    if starts.size == 1:
        edge = np.r_[0:h, n - h:n] if n > 2 * h else np.arange(n)
        lo = np.maximum(edge - h, 0)
        hi = np.minimum(edge + h, n - 1)
    else:
        # Frames whose window would reach past their clip, windows clipped to the clip.
        edge = edge_frames(starts, n, h)
        clip = np.searchsorted(starts, edge, side="right") - 1
        first = starts[clip]
        last = first + clip_lengths(starts, n)[clip] - 1
        lo = np.maximum(edge - h, first)
        hi = np.minimum(edge + h, last)
    width = hi - lo
    single = width == 0                       # one-frame clips: velocity 0
    scale = (fps / np.maximum(width, 1)).astype(x.dtype)
    v[..., edge] = (x[..., hi] - x[..., lo]) * scale
    if single.any():
        v[..., edge[single]] = 0.0
    return v


class PoseContext:
    """Memo of the quantities shared by relational features for one position array.

    Parameters
    ----------
    pos : (F, len(ROLES), 3) float32 or float64, Y-up, metres, roles in ``ROLES`` order.
    fps : frame rate of ``pos`` (frames per second).
    clip_starts : (C,) int first row of each clip when ``pos`` stacks several clips (first
        0, strictly increasing, see :mod:`.clips`); None: ``pos`` is one clip.

    All rows returned are contiguous (F,) or (3, F) arrays in the dtype of ``pos``
    (float32 stays float32; anything else becomes float64). Do not modify them.
    Per-clip quantities come in two forms: ``humerus_lengths`` etc. are (C,) float64 (one
    per clip), :meth:`unit` gives a float for a one-clip context and the (C,) array
    otherwise (the form :func:`.hysteresis.hysteresis` thresholds take), and
    ``humerus_length`` etc. a float for one clip and a per-frame (F,) float64 array (each
    frame its clip's value) for several, so that ``x / ctx.humerus_length`` works on both.
    """

    def __init__(self, pos: np.ndarray, fps: float = ANALYSIS_FPS, clip_starts: np.ndarray | None = None):
        self.pos = check_positions(pos, fps)
        self.fps = float(fps)
        self.n_frames = int(self.pos.shape[0])
        self.dtype = self.pos.dtype
        self.clip_starts = check_clip_starts(clip_starts, self.n_frames)
        self.clip_starts.setflags(write=False)
        self.n_clips = int(self.clip_starts.size)
        self.clip_lengths = clip_lengths(self.clip_starts, self.n_frames)
        self.coords = _transpose_roles(self.pos)
        self._memo: dict = {}

    def _cached(self, key, compute):
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def per_frame(self, per_clip: np.ndarray) -> np.ndarray:
        """(F,) the value of each frame's clip, from (C,) values (one per clip)."""
        return np.repeat(np.asarray(per_clip), self.clip_lengths)

    def same_clips(self, clip_starts: np.ndarray | None) -> bool:
        """Whether ``clip_starts`` (None: one clip) describes this context's clips."""
        starts = check_clip_starts(clip_starts, self.n_frames)
        return bool(np.array_equal(starts, self.clip_starts))

    # --- positions -----------------------------------------------------------------
    def p(self, role: str) -> np.ndarray:
        """(3, F) contiguous position rows (x, y, z) of one role, metres."""
        try:
            return self.coords[ROLE_INDEX[role]]
        except KeyError:
            raise BodyMapError(f"unknown role {role!r}; roles are {ROLES}") from None

    def rel(self, role: str, origin: str) -> np.ndarray:
        """(3, F) vector from ``origin`` to ``role``, metres (a new array each call: caching
        every difference would hold hundreds of MB for a long clip, and few are reused)."""
        return self.p(role) - self.p(origin)

    @property
    def lowest_y(self) -> np.ndarray:
        """(F,) lowest height over all roles in each frame (the body's floor level), metres."""
        return self._cached("lowest_y", lambda: self.coords[:, 1, :].min(axis=0))

    # --- body frame ----------------------------------------------------------------
    @property
    def left(self) -> np.ndarray:
        """(3, F) body left vector: (l_hip - r_hip) + (l_shoulder - r_shoulder), metres.

        Hips and shoulders together so that the pelvis/shoulder counter-rotation of a
        walk averages out."""
        return self._cached("left", lambda: self.rel("l_hip", "r_hip") + self.rel("l_shoulder", "r_shoulder"))

    @property
    def forward(self) -> tuple[np.ndarray, np.ndarray]:
        """Facing direction as horizontal unit vectors (fx, fz), each (F,) (fy = 0).

        ``forward = left x up`` projected on the floor, i.e. ``(-left_z, 0, left_x)``
        normalised (Y-up, right-handed: a body whose left points to +X faces +Z). Frames
        where hips and shoulders are vertical (no horizontal left vector) give (0, 0)."""
        def compute():
            left = self.left
            return _unit_horizontal(-left[2], left[0])
        return self._cached("forward", compute)

    @property
    def hip_axis(self) -> np.ndarray:
        """(3, F) unit vector from the right to the left hip joint."""
        return self._cached("hip_axis", lambda: _unit(self.rel("l_hip", "r_hip")))

    @property
    def shoulder_axis(self) -> np.ndarray:
        """(3, F) unit vector from the right to the left shoulder joint."""
        return self._cached("shoulder_axis", lambda: _unit(self.rel("l_shoulder", "r_shoulder")))

    @property
    def spine_up(self) -> np.ndarray:
        """(3, F) unit vector from the chest to the neck (the body's own "up")."""
        return self._cached("spine_up", lambda: _unit(self.rel("neck", "chest")))

    # --- body units ----------------------------------------------------------------
    def _clip_unit(self, kind: str) -> np.ndarray:
        def compute():
            arr = _clip_median(_UNIT_VALUES[kind](self.p), self.clip_starts) if self.n_clips else np.zeros(0)
            arr.setflags(write=False)
            return arr
        return self._cached(("clip_unit", kind), compute)

    def unit(self, kind: str) -> float | np.ndarray:
        """A body unit per clip: ``kind`` one of "humerus_length", "femur_length",
        "shoulder_width", "hip_width"; metres. A float for a one-clip context (NaN for an
        empty one), else (C,) float64, one per clip."""
        if kind not in _UNIT_VALUES:
            raise FeatureError(f"unknown body unit {kind!r}; units are {sorted(_UNIT_VALUES)}")
        if self.n_clips <= 1:
            values = self._clip_unit(kind)
            return float(values[0]) if values.size else float("nan")
        return self._clip_unit(kind)

    def _frame_unit(self, kind: str) -> float | np.ndarray:
        if self.n_clips <= 1:
            return self.unit(kind)
        return self._cached(("frame_unit", kind), lambda: self.per_frame(self._clip_unit(kind)))

    @property
    def humerus_length(self) -> float | np.ndarray:
        """Humerus length, metres (see :func:`humerus_length`): a float for one clip, (F,)
        per frame for several."""
        return self._frame_unit("humerus_length")

    @property
    def femur_length(self) -> float | np.ndarray:
        """Femur length, metres (see :func:`femur_length`): float for one clip, (F,) for several."""
        return self._frame_unit("femur_length")

    @property
    def shoulder_width(self) -> float | np.ndarray:
        """Shoulder width, metres (see :func:`shoulder_width`): float for one clip, (F,) for several."""
        return self._frame_unit("shoulder_width")

    @property
    def hip_width(self) -> float | np.ndarray:
        """Hip width, metres (see :func:`hip_width`): float for one clip, (F,) for several."""
        return self._frame_unit("hip_width")

    @property
    def humerus_lengths(self) -> np.ndarray:
        """(C,) float64 humerus length of each clip, metres."""
        return self._clip_unit("humerus_length")

    @property
    def femur_lengths(self) -> np.ndarray:
        """(C,) float64 femur length of each clip, metres."""
        return self._clip_unit("femur_length")

    @property
    def shoulder_widths(self) -> np.ndarray:
        """(C,) float64 shoulder width of each clip, metres."""
        return self._clip_unit("shoulder_width")

    @property
    def hip_widths(self) -> np.ndarray:
        """(C,) float64 hip width of each clip, metres."""
        return self._clip_unit("hip_width")

    # --- motion --------------------------------------------------------------------
    def velocity(self, role: str, window: int = 5) -> np.ndarray:
        """(3, F) velocity of a role, m/s, averaged over a centred window of frames
        (clipped at each clip's ends, see :func:`centred_velocity`)."""
        return self._cached(("velocity", role, window),
                            lambda: centred_velocity(self.p(role), self.fps, window, self.clip_starts))

    def speed(self, role: str, window: int = 5) -> np.ndarray:
        """(F,) speed of a role, m/s, over a centred window of frames."""
        def compute():
            v = self.velocity(role, window)
            return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        return self._cached(("speed", role, window), compute)

    def forward_velocity(self, role: str, window: int = 5) -> np.ndarray:
        """(F,) velocity of a role relative to the root, projected on the facing direction, m/s.

        Positive = moving forward relative to the body; rotating or translating the whole
        body leaves it unchanged."""
        def compute():
            v = self.velocity(role, window) - self.velocity("root", window)
            fx, fz = self.forward
            return v[0] * fx + v[2] * fz
        return self._cached(("forward_velocity", role, window), compute)


def as_context(pos: np.ndarray, fps: float, ctx: PoseContext | None,
               clip_starts: np.ndarray | None = None) -> PoseContext:
    """The context a feature works on: ``ctx`` if given (it must describe ``pos`` and, when
    ``clip_starts`` is given, the same clips), else a new one of ``pos`` and ``clip_starts``."""
    if ctx is None:
        return PoseContext(pos, fps, clip_starts)
    n = np.shape(pos)[0] if pos is not None else ctx.n_frames
    if n != ctx.n_frames or float(fps) != ctx.fps:
        raise FeatureError(
            f"ctx describes {ctx.n_frames} frames at {ctx.fps} fps, but pos has {n} frames at {fps} fps")
    if clip_starts is not None and not ctx.same_clips(clip_starts):
        raise FeatureError(f"ctx describes {ctx.n_clips} clip(s) starting at other rows than clip_starts")
    return ctx


def roles_exist(roles: Sequence[str], what: str) -> tuple[str, ...]:
    """Validate role names; returns them as a tuple."""
    roles = tuple(roles)
    unknown = [r for r in roles if r not in ROLE_INDEX]
    if unknown:
        raise BodyMapError(f"{what}: unknown role(s) {unknown}; roles are {ROLES}")
    return roles
