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
few bad frames do not move them. They are defined once, in :mod:`workbench.core.geometry`
(``humerus_length`` etc. are re-exported here); the context evaluates them on its own rows.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from ..core.body import ANALYSIS_FPS, ROLE_INDEX, ROLES
from ..core.clips import check_clip_starts, clip_lengths, edge_frames
from ..core.geometry import (
    BODY_UNITS,
    body_unit_medians,
    body_unit_samples,
    check_positions,
    femur_length,
    hip_width,
    humerus_length,
    shoulder_width,
)
from ..errors import BodyMapError, FeatureError

__all__ = [
    "PoseContext",
    "as_context",
    "centred_extreme",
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


def _transpose_roles(pos: np.ndarray) -> np.ndarray:
    """(F, R, 3) -> contiguous (R, 3, F), copied block by block (a single strided copy is ~5x slower)."""
    n = pos.shape[0]
    flat = pos.reshape(n, _N_ROLES * 3)
    out = np.empty((_N_ROLES * 3, n), dtype=pos.dtype)
    for start in range(0, n, _TRANSPOSE_BLOCK):
        stop = start + _TRANSPOSE_BLOCK
        out[:, start:stop] = flat[start:stop].T
    return out.reshape(_N_ROLES, 3, n)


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


def centred_extreme(x: np.ndarray, window: int, clip_starts: np.ndarray | None = None, *,
                    largest: bool = True) -> np.ndarray:
    """Maximum (or minimum) of a per-frame quantity over a centred window of frames, per clip.

    ``out[t] = max(x[lo .. hi])`` with ``lo = max(t - h, first)``, ``hi = min(t + h, last)``,
    ``h = window // 2`` and ``first``/``last`` the frames of ``t``'s clip: near a clip's ends
    the window is clipped to the clip, and no window reaches into another clip. NaN frames
    are ignored; a window of NaN only gives NaN.

    Parameters
    ----------
    x : (F,) float array, one value per frame (several clips stacked, see ``clip_starts``).
    window : odd number of frames >= 1 (1: ``x`` itself).
    clip_starts : (C,) int first row of each clip (first 0, strictly increasing); None: one clip.
    largest : True for the maximum, False for the minimum.

    Returns
    -------
    (F,) array of the dtype of ``x``; each clip equal to the extreme of its slice alone.
    """
    if window < 1 or window % 2 == 0:
        raise FeatureError(f"window: expected an odd number of frames >= 1, got {window!r}")
    x = np.asarray(x)
    n = x.shape[0]
    starts = check_clip_starts(clip_starts, n)
    h = window // 2
    if n == 0 or h == 0:
        return x.copy()
    # One filter pass over all clips: h filler frames before each clip and after the last
    # keep every window inside its own clip (the filler never wins the comparison).
    fill = -np.inf if largest else np.inf
    clip = np.repeat(np.arange(starts.size, dtype=np.int64), clip_lengths(starts, n))
    rows = np.arange(n, dtype=np.int64) + h * (clip + 1)
    valid = ~np.isnan(x)
    padded = np.full(n + h * (starts.size + 1), fill, dtype=x.dtype)
    padded[rows] = np.where(valid, x, fill)
    extreme = maximum_filter1d if largest else minimum_filter1d
    out = extreme(padded, size=window, mode="constant", cval=fill)[rows]
    seen = np.zeros(padded.shape[0], dtype=np.uint8)
    seen[rows] = valid
    out[maximum_filter1d(seen, size=window, mode="constant", cval=0)[rows] == 0] = np.nan
    return out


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

    def axis(self, role: str, origin: str) -> np.ndarray:
        """(3, F) unit vector from ``origin`` to ``role`` (zero where they coincide), memoised."""
        return self._cached(("axis", role, origin), lambda: _unit(self.rel(role, origin)))

    @property
    def hip_axis(self) -> np.ndarray:
        """(3, F) unit vector from the right to the left hip joint."""
        return self.axis("l_hip", "r_hip")

    @property
    def shoulder_axis(self) -> np.ndarray:
        """(3, F) unit vector from the right to the left shoulder joint."""
        return self.axis("l_shoulder", "r_shoulder")

    @property
    def spine_up(self) -> np.ndarray:
        """(3, F) unit vector from the chest to the neck (the body's own "up")."""
        return self.axis("neck", "chest")

    # --- body units ----------------------------------------------------------------
    def _clip_unit(self, kind: str) -> np.ndarray:
        def compute():
            arr = body_unit_medians(body_unit_samples(self.coords, kind), self.clip_starts)
            arr.setflags(write=False)
            return arr
        return self._cached(("clip_unit", kind), compute)

    def unit(self, kind: str) -> float | np.ndarray:
        """A body unit per clip: ``kind`` one of "humerus_length", "femur_length",
        "shoulder_width", "hip_width"; metres. A float for a one-clip context (NaN for an
        empty one), else (C,) float64, one per clip."""
        if kind not in BODY_UNITS:
            raise FeatureError(f"unknown body unit {kind!r}; units are {sorted(BODY_UNITS)}")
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
