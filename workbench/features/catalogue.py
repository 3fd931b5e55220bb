"""The built-in relational feature catalogue: one function per feature.

After Müller, Röder and Clausen (2005), "Efficient content-based retrieval of motion capture
data", ACM Trans. Graph. 24(3) (SIGGRAPH 2005), section 3 (relational features): boolean
functions of a pose such as "right foot in front of the plane spanned by the left ankle, the
left hip and the root", with thresholds relative to the actor's size and two thresholds
combined by hysteresis. Thesis Table 1 (chapter 3.1.1) defines F1..F4, and the thesis's
"diversified" ternary form (1 moving forward, 0 moving backward, 2 still) is used for the
``*_forward_motion`` features.

Every feature has the signature ``feature(pos, fps=30.0, *, <thresholds>, clip_starts=None,
ctx=None) -> (F,) int8``:

- ``pos``: (F, len(ROLES), 3) float32/float64, Y-up, metres, roles in ``ROLES`` order;
- ``fps``: frame rate of ``pos`` (velocities are per second);
- thresholds ``on``/``off`` are keyword arguments in the body unit the docstring names
  (hl = humerus length, sw = shoulder width, hw = hip width, see :mod:`.context`; angles
  in degrees); a feature switches ON past ``on`` and OFF only past ``off`` (see
  :func:`.hysteresis.hysteresis`, whose midpoint rule also sets the state of a clip that
  starts inside the band);
- ``clip_starts``: (C,) int first row of each clip when ``pos`` stacks many clips (first
  0, strictly increasing; see :mod:`.clips`). Each clip is evaluated exactly as if alone:
  its own body units (medians over its frames), velocity windows clipped at its ends, the
  hysteresis state restarted at its first frame (midpoint rule), its own floor level. One
  call over a whole database replaces thousands of per-clip calls;
- ``ctx``: an optional :class:`PoseContext` of the same ``pos`` (and clips) to share work
  between features (``compute_features`` passes one).

"In front", "sideways" and "forward" are measured in the body's own frame (facing from
hips and shoulders, see :attr:`PoseContext.forward`), heights along world Y, so every
feature is invariant to rotating the whole body about the vertical axis and to translating
it. Default thresholds quoted from Müller et al. are marked (Müller); the others are this
catalogue's choice and are documented as such.

The bottom of the module registers every feature and the named feature sets.
"""
from __future__ import annotations

import numpy as np

from ..core.body import ANALYSIS_FPS, ROLES
from .context import PoseContext, as_context, centred_velocity
from .hysteresis import hysteresis, ternary_hysteresis
from .registry import DEFAULT_REGISTRY

__all__ = [
    "ARM_ROLES", "CATALOGUE_FEATURES", "FACING_ROLES", "LEG_ROLES", "LOWER_FEATURES", "MIX_FEATURES",
    "TORSO_ROLES", "UPPER_FEATURES",
    "F1", "F2", "F3", "F4",
    "right_hand_forward_motion", "left_hand_forward_motion",
    "right_foot_forward_motion", "left_foot_forward_motion",
    "right_hand_in_front", "left_hand_in_front",
    "right_hand_above_neck", "left_hand_above_neck",
    "right_hand_raised", "left_hand_raised",
    "right_hand_low", "left_hand_low",
    "right_hand_sideways", "left_hand_sideways",
    "hands_apart", "hands_approaching", "hands_moving_apart",
    "right_hand_fast", "left_hand_fast",
    "right_humerus_abducted", "left_humerus_abducted",
    "right_knee_bent", "left_knee_bent",
    "right_femur_abducted", "left_femur_abducted",
    "right_foot_raised", "left_foot_raised",
    "right_foot_sideways", "left_foot_sideways",
    "feet_apart", "feet_crossed",
    "right_foot_fast", "left_foot_fast",
    "root_fast", "root_slow", "spine_horizontal",
]

FACING_ROLES: tuple[str, ...] = ("l_shoulder", "r_shoulder", "l_hip", "r_hip")
_SIDE = {"r": "l", "l": "r"}


# ----------------------------------------------------------------------------------------
# shared geometry (private; each works on a PoseContext and returns (F,) rows)
# ----------------------------------------------------------------------------------------
def _check_band(feature: str, on: float, off: float, *, on_above: bool) -> None:
    """Thresholds must open a band in the feature's direction (``on`` stricter than ``off``)."""
    if on_above and not on >= off:
        raise ValueError(f"{feature}: need on >= off (ON above on, OFF below off), got on={on}, off={off}")
    if not on_above and not on <= off:
        raise ValueError(f"{feature}: need on <= off (ON below on, OFF above off), got on={on}, off={off}")


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Per-frame dot product of (3, F) rows -> (F,)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _plane_distance(ctx: PoseContext, a: str, b: str, c: str, point: str) -> np.ndarray:
    """Signed distance (m) of ``point`` from the plane through ``a``, ``b``, ``c``,
    positive on the side the body faces. (F,); NaN where the plane is degenerate."""
    u = ctx.rel(b, a)
    v = ctx.rel(c, a)
    w = ctx.rel(point, a)
    # normal = u x v, written out: np.cross on (3, F) rows costs several times more.
    nx = u[1] * v[2] - u[2] * v[1]
    ny = u[2] * v[0] - u[0] * v[2]
    nz = u[0] * v[1] - u[1] * v[0]
    fx, fz = ctx.forward
    with np.errstate(invalid="ignore", divide="ignore"):
        orient = np.sign(nx * fx + nz * fz)
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        return (nx * w[0] + ny * w[1] + nz * w[2]) * orient / norm


def _cos_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cosine of the angle between (3, F) vectors -> (F,); NaN where one is zero."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _dot(u, v) / np.sqrt(_dot(u, u) * _dot(v, v))


def _angle_hysteresis(cos: np.ndarray, on_deg: float, off_deg: float, clip_starts: np.ndarray) -> np.ndarray:
    """Hysteresis on an angle given by its cosine, without arccos, per clip.

    The cosine falls as the angle grows, so ``angle <= on`` is ``cos >= cos(on)`` and
    :func:`hysteresis` picks the orientation from the transformed thresholds. The initial
    state of each clip follows the midpoint rule in *degrees* (the clip's first frame
    against ``(on + off) / 2``), not in cosine."""
    initial = None
    if cos.shape[0]:
        cos_mid = np.cos(np.radians(0.5 * (on_deg + off_deg)))
        # ON below the band: angle0 <= mid  <=>  cos0 >= cos(mid); ON above: the reverse.
        # (cos_mid is a float64 scalar, so the comparison runs in float64 for float32 cos.)
        first = cos[clip_starts]
        initial = (first >= cos_mid) if on_deg <= off_deg else (first <= cos_mid)
    return hysteresis(cos, float(np.cos(np.radians(on_deg))), float(np.cos(np.radians(off_deg))), initial,
                      clip_starts)


def _height_above_floor(ctx: PoseContext, role: str) -> np.ndarray:
    """(F,) height of a role above the lowest body point of the same frame, metres."""
    return ctx.p(role)[1] - ctx.lowest_y


# ----------------------------------------------------------------------------------------
# family implementations (private, side = "r" or "l")
# ----------------------------------------------------------------------------------------
def _foot_in_front(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    other = _SIDE[side]
    d = _plane_distance(ctx, f"{other}_ankle", f"{other}_hip", "root", f"{side}_ankle")
    hl = ctx.unit("humerus_length")
    return hysteresis(d, on * hl, off * hl, clip_starts=ctx.clip_starts)


def _elbow_bent(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    cos = _cos_between(ctx.rel(f"{side}_shoulder", f"{side}_elbow"), ctx.rel(f"{side}_wrist", f"{side}_elbow"))
    return _angle_hysteresis(cos, on, off, ctx.clip_starts)


def _forward_motion(ctx: PoseContext, role: str, unit: float, on: float, off: float, window: int) -> np.ndarray:
    return ternary_hysteresis(ctx.forward_velocity(role, window), on * unit, off * unit, ctx.clip_starts)


def _hand_in_front(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    d = _plane_distance(ctx, "neck", "l_hip", "r_hip", f"{side}_wrist")
    hl = ctx.unit("humerus_length")
    return hysteresis(d, on * hl, off * hl, clip_starts=ctx.clip_starts)


def _hand_above_neck(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    h = _dot(ctx.rel(f"{side}_wrist", "neck"), ctx.spine_up)
    hl = ctx.unit("humerus_length")
    return hysteresis(h, on * hl, off * hl, clip_starts=ctx.clip_starts)


def _hand_raised(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    h = ctx.p(f"{side}_wrist")[1] - ctx.p("head")[1]
    hl = ctx.unit("humerus_length")
    return hysteresis(h, on * hl, off * hl, clip_starts=ctx.clip_starts)


def _hand_low(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    hl = ctx.unit("humerus_length")
    return hysteresis(_height_above_floor(ctx, f"{side}_wrist"), on * hl, off * hl, clip_starts=ctx.clip_starts)


def _hand_sideways(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    out = _dot(ctx.rel(f"{side}_wrist", f"{side}_shoulder"), ctx.shoulder_axis)
    if side == "r":
        out = -out
    hl = ctx.unit("humerus_length")
    return hysteresis(out, on * hl, off * hl, clip_starts=ctx.clip_starts)


def _speed_fast(ctx: PoseContext, role: str, on: float, off: float, window: int) -> np.ndarray:
    hl = ctx.unit("humerus_length")
    return hysteresis(ctx.speed(role, window), on * hl, off * hl, clip_starts=ctx.clip_starts)


def _humerus_abducted(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    cos = _cos_between(ctx.rel(f"{side}_elbow", f"{side}_shoulder"), ctx.rel("root", "neck"))
    return _angle_hysteresis(cos, on, off, ctx.clip_starts)


def _knee_bent(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    cos = _cos_between(ctx.rel(f"{side}_hip", f"{side}_knee"), ctx.rel(f"{side}_ankle", f"{side}_knee"))
    return _angle_hysteresis(cos, on, off, ctx.clip_starts)


def _femur_abducted(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    cos = _cos_between(ctx.rel(f"{side}_knee", f"{side}_hip"), ctx.rel("root", "neck"))
    return _angle_hysteresis(cos, on, off, ctx.clip_starts)


def _foot_raised(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    hl = ctx.unit("humerus_length")
    return hysteresis(_height_above_floor(ctx, f"{side}_ankle"), on * hl, off * hl, clip_starts=ctx.clip_starts)


def _foot_sideways(ctx: PoseContext, side: str, on: float, off: float) -> np.ndarray:
    out = _dot(ctx.rel(f"{side}_ankle", f"{side}_hip"), ctx.hip_axis)
    if side == "r":
        out = -out
    hw = ctx.unit("hip_width")
    return hysteresis(out, on * hw, off * hw, clip_starts=ctx.clip_starts)


def _hands_distance_rate(ctx: PoseContext, window: int) -> np.ndarray:
    """(F,) rate of change of the wrist-to-wrist distance, m/s (positive = moving apart)."""
    d = ctx.rel("l_wrist", "r_wrist")
    return centred_velocity(np.sqrt(_dot(d, d)), ctx.fps, window, ctx.clip_starts)


# ----------------------------------------------------------------------------------------
# Table 1 of the thesis
# ----------------------------------------------------------------------------------------
def F1(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.1, off: float = 0.0,
       clip_starts: np.ndarray | None = None,
       ctx: PoseContext | None = None) -> np.ndarray:
    """F1, right foot in front: 1 in front, 0 behind (thesis Table 1).

    Signed distance of the right ankle from the plane through the left ankle, the left hip
    and the root, the plane's normal oriented to the side the body faces. After Müller,
    Röder & Clausen (2005), "Efficient content-based retrieval of motion capture data",
    SIGGRAPH 2005, section 3: "the right foot lies in front of the plane spanned by the
    left foot, the left hip and the root".

    Thresholds in humerus lengths: ON at ``d >= on`` (default 0.1 hl, about 3 cm), OFF at
    ``d < off`` (default 0 hl). The small positive ``on`` keeps a foot beside the other leg
    at 0, as the thesis's Fig. 14 shows for both feet during the passing phase of a walk.

    pos (F, len(ROLES), 3) metres, Y-up -> (F,) int8 in {0, 1}.
    """
    _check_band("F1", on, off, on_above=True)
    return _foot_in_front(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def F2(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.1, off: float = 0.0,
       clip_starts: np.ndarray | None = None,
       ctx: PoseContext | None = None) -> np.ndarray:
    """F2, left foot in front: 1 in front, 0 behind (thesis Table 1).

    Mirror of :func:`F1`: the left ankle against the plane through the right ankle, the
    right hip and the root, oriented with the facing direction (Müller, Röder & Clausen
    2005, "Efficient content-based retrieval of motion capture data", SIGGRAPH 2005,
    section 3). Thresholds in humerus lengths: ON at ``>= on`` (0.1), OFF at ``< off`` (0).

    pos (F, len(ROLES), 3) metres, Y-up -> (F,) int8 in {0, 1}.
    """
    _check_band("F2", on, off, on_above=True)
    return _foot_in_front(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def F3(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 110.0, off: float = 120.0,
       clip_starts: np.ndarray | None = None,
       ctx: PoseContext | None = None) -> np.ndarray:
    """F3, right elbow bent: 1 bent, 0 stretched (thesis Table 1).

    Angle at the right elbow between the upper arm (elbow -> shoulder) and the forearm
    (elbow -> wrist); 180 degrees is a straight arm. Hysteresis as in Müller, Röder &
    Clausen (2005), "Efficient content-based retrieval of motion capture data", SIGGRAPH
    2005: bent switches ON at ``angle <= on`` (110 degrees) and OFF only at
    ``angle > off`` (120 degrees); in between the previous state holds. A clip starting
    inside the band starts bent at or below the midpoint 115 degrees and stretched above it
    (midpoint rule of :func:`hysteresis`); a NaN first frame (zero-length bone) starts
    stretched.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("F3", on, off, on_above=False)
    return _elbow_bent(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def F4(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 110.0, off: float = 120.0,
       clip_starts: np.ndarray | None = None,
       ctx: PoseContext | None = None) -> np.ndarray:
    """F4, left elbow bent: 1 bent, 0 stretched (thesis Table 1).

    Mirror of :func:`F3` for the left arm (Müller, Röder & Clausen 2005, "Efficient
    content-based retrieval of motion capture data", SIGGRAPH 2005): ON at
    ``angle <= on`` (110 degrees), OFF at ``angle > off`` (120 degrees).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("F4", on, off, on_above=False)
    return _elbow_bent(as_context(pos, fps, ctx, clip_starts), "l", on, off)


# ----------------------------------------------------------------------------------------
# the thesis's ternary "diversified" form: 1 moving forward, 0 moving backward, 2 still
# ----------------------------------------------------------------------------------------
def right_hand_forward_motion(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.8,
                              off: float = 1.3, window: int = 5,
                              clip_starts: np.ndarray | None = None,
                              ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand moving forward (1), backward (0) or still (2) -- thesis 3.1.1 ternary form.

    Velocity of the right wrist relative to the root, averaged over a centred window of
    ``window`` frames (5 = 1/6 s at 30 fps), projected on the facing direction, in humerus
    lengths per second. Forward ON at ``>= on`` and OFF below ``off``; backward the mirror
    (``<= -on`` / ``> -off``); otherwise still. Defaults 1.8 / 1.3 hl/s are Müller, Röder &
    Clausen's (2005) thresholds for "hand moving forward".

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1, 2}.
    """
    ctx = as_context(pos, fps, ctx, clip_starts)
    return _forward_motion(ctx, "r_wrist", ctx.unit("humerus_length"), on, off, window)


def left_hand_forward_motion(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.8,
                             off: float = 1.3, window: int = 5,
                             clip_starts: np.ndarray | None = None,
                             ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand moving forward (1), backward (0) or still (2) -- thesis 3.1.1 ternary form.

    Mirror of :func:`right_hand_forward_motion` (left wrist relative to the root, facing
    direction, hl/s; thresholds after Müller, Röder & Clausen 2005).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1, 2}.
    """
    ctx = as_context(pos, fps, ctx, clip_starts)
    return _forward_motion(ctx, "l_wrist", ctx.unit("humerus_length"), on, off, window)


def right_foot_forward_motion(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 3.0,
                              off: float = 2.0, window: int = 5,
                              clip_starts: np.ndarray | None = None,
                              ctx: PoseContext | None = None) -> np.ndarray:
    """Right foot moving forward (1), backward (0) or still (2) -- thesis 3.1.1 ternary form.

    Velocity of the right ankle relative to the root over a centred ``window``, projected
    on the facing direction, in hip widths per second: forward ON at ``>= on`` (3 hw/s,
    about 0.55 m/s), OFF below ``off`` (2 hw/s); backward the mirror. In a walk the swing
    foot moves forward and the stance foot backward relative to the root; a foot idle
    stays 2. Relational feature in the sense of Müller, Röder & Clausen (2005); the
    thresholds are this catalogue's choice.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1, 2}.
    """
    ctx = as_context(pos, fps, ctx, clip_starts)
    return _forward_motion(ctx, "r_ankle", ctx.unit("hip_width"), on, off, window)


def left_foot_forward_motion(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 3.0,
                             off: float = 2.0, window: int = 5,
                             clip_starts: np.ndarray | None = None,
                             ctx: PoseContext | None = None) -> np.ndarray:
    """Left foot moving forward (1), backward (0) or still (2) -- thesis 3.1.1 ternary form.

    Mirror of :func:`right_foot_forward_motion` (left ankle relative to the root, hip
    widths per second; after Müller, Röder & Clausen 2005).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1, 2}.
    """
    ctx = as_context(pos, fps, ctx, clip_starts)
    return _forward_motion(ctx, "l_ankle", ctx.unit("hip_width"), on, off, window)


# ----------------------------------------------------------------------------------------
# Müller's relational families: hands
# ----------------------------------------------------------------------------------------
def right_hand_in_front(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                        off: float = 0.0, clip_starts: np.ndarray | None = None,
                        ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand in front of the body (1) or not (0).

    Signed distance of the right wrist from the torso plane through the neck and both hip
    joints, positive on the facing side (Müller, Röder & Clausen 2005, "hand in front"),
    in humerus lengths: ON at ``>= on`` (0.2 hl), OFF below ``off`` (0 hl).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_in_front", on, off, on_above=True)
    return _hand_in_front(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_hand_in_front(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                       off: float = 0.0, clip_starts: np.ndarray | None = None,
                       ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand in front of the body (1) or not (0).

    Mirror of :func:`right_hand_in_front` (Müller, Röder & Clausen 2005); hl thresholds
    0.2 / 0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_in_front", on, off, on_above=True)
    return _hand_in_front(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_hand_above_neck(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                          off: float = 0.0, clip_starts: np.ndarray | None = None,
                          ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand above the neck (1) or not (0), measured along the body's own up axis.

    Height of the right wrist over the plane through the neck whose normal is the spine
    direction chest -> neck (so it also works lying down), in humerus lengths: ON at
    ``>= on`` (0.2 hl), OFF below ``off`` (0 hl) (Müller, Röder & Clausen 2005, "hand above
    neck", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_above_neck", on, off, on_above=True)
    return _hand_above_neck(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_hand_above_neck(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                         off: float = 0.0, clip_starts: np.ndarray | None = None,
                         ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand above the neck (1) or not (0); mirror of :func:`right_hand_above_neck`
    (Müller, Röder & Clausen 2005), hl thresholds 0.2 / 0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_above_neck", on, off, on_above=True)
    return _hand_above_neck(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_hand_raised(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                      off: float = 0.0, clip_starts: np.ndarray | None = None,
                      ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand raised above the head (1) or not (0), in world vertical.

    Height (world Y) of the right wrist above the head joint, in humerus lengths: ON at
    ``>= on`` (0.2 hl), OFF below ``off`` (0 hl). Unlike :func:`right_hand_above_neck` this
    is measured against gravity, not along the spine. Relational feature after Müller,
    Röder & Clausen (2005); thresholds are this catalogue's choice.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_raised", on, off, on_above=True)
    return _hand_raised(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_hand_raised(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.2,
                     off: float = 0.0, clip_starts: np.ndarray | None = None,
                     ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand raised above the head (1) or not (0); mirror of :func:`right_hand_raised`
    (after Müller, Röder & Clausen 2005), hl thresholds 0.2 / 0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_raised", on, off, on_above=True)
    return _hand_raised(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_hand_low(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                   off: float = 1.4, clip_starts: np.ndarray | None = None,
                   ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand low, near the floor (1) or not (0).

    Height of the right wrist above the lowest body point of the frame, in humerus lengths:
    ON at ``<= on`` (1.2 hl), OFF above ``off`` (1.4 hl) (Müller, Röder & Clausen 2005, "hand
    lowered", thresholds (Müller)). A standing person's hanging hand is about 2.5 hl up.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_low", on, off, on_above=False)
    return _hand_low(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_hand_low(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                  off: float = 1.4, clip_starts: np.ndarray | None = None,
                  ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand low, near the floor (1) or not (0); mirror of :func:`right_hand_low`
    (Müller, Röder & Clausen 2005), hl thresholds 1.2 / 1.4.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_low", on, off, on_above=False)
    return _hand_low(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_hand_sideways(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                        off: float = 1.0, clip_starts: np.ndarray | None = None,
                        ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand out to the right side (1) or not (0).

    Offset of the right wrist from the right shoulder joint along the shoulder axis,
    positive away from the body, in humerus lengths: ON at ``>= on`` (1.2 hl), OFF below
    ``off`` (1.0 hl); a T-pose arm reaches about 1.8 hl. Relational feature after Müller,
    Röder & Clausen (2005); thresholds are this catalogue's choice.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_sideways", on, off, on_above=True)
    return _hand_sideways(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_hand_sideways(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                       off: float = 1.0, clip_starts: np.ndarray | None = None,
                       ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand out to the left side (1) or not (0); mirror of :func:`right_hand_sideways`
    (after Müller, Röder & Clausen 2005), hl thresholds 1.2 / 1.0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_sideways", on, off, on_above=True)
    return _hand_sideways(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def hands_apart(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.5, off: float = 2.0,
                clip_starts: np.ndarray | None = None,
                ctx: PoseContext | None = None) -> np.ndarray:
    """Hands far apart sideways (1) or not (0).

    Wrist-to-wrist distance along the shoulder axis, in shoulder widths: ON at ``>= on``
    (2.5 sw), OFF below ``off`` (2.0 sw) (Müller, Röder & Clausen 2005, "hands far apart,
    sideways", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("hands_apart", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    spread = _dot(ctx.rel("l_wrist", "r_wrist"), ctx.shoulder_axis)
    sw = ctx.unit("shoulder_width")
    return hysteresis(spread, on * sw, off * sw, clip_starts=ctx.clip_starts)


def hands_approaching(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.4,
                      off: float = 1.2, window: int = 5,
                      clip_starts: np.ndarray | None = None,
                      ctx: PoseContext | None = None) -> np.ndarray:
    """Hands approaching each other (1) or not (0).

    Rate at which the wrist-to-wrist distance shrinks, over a centred ``window``, in
    humerus lengths per second: ON at ``>= on`` (1.4 hl/s), OFF below ``off`` (1.2 hl/s)
    (Müller, Röder & Clausen 2005, "hands approaching each other", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("hands_approaching", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    hl = ctx.unit("humerus_length")
    return hysteresis(-_hands_distance_rate(ctx, window), on * hl, off * hl, clip_starts=ctx.clip_starts)


def hands_moving_apart(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.4,
                       off: float = 1.2, window: int = 5,
                       clip_starts: np.ndarray | None = None,
                       ctx: PoseContext | None = None) -> np.ndarray:
    """Hands moving apart (1) or not (0).

    Rate at which the wrist-to-wrist distance grows, over a centred ``window``, in humerus
    lengths per second: ON at ``>= on`` (1.4 hl/s), OFF below ``off`` (1.2 hl/s) (mirror of
    :func:`hands_approaching`, after Müller, Röder & Clausen 2005).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("hands_moving_apart", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    hl = ctx.unit("humerus_length")
    return hysteresis(_hands_distance_rate(ctx, window), on * hl, off * hl, clip_starts=ctx.clip_starts)


def right_hand_fast(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.5, off: float = 2.0,
                    window: int = 5, clip_starts: np.ndarray | None = None,
                    ctx: PoseContext | None = None) -> np.ndarray:
    """Right hand fast (1) or not (0).

    Speed of the right wrist over a centred ``window``, in humerus lengths per second: ON
    at ``>= on`` (2.5 hl/s), OFF below ``off`` (2.0 hl/s) (Müller, Röder & Clausen 2005,
    "hand fast", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_hand_fast", on, off, on_above=True)
    return _speed_fast(as_context(pos, fps, ctx, clip_starts), "r_wrist", on, off, window)


def left_hand_fast(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.5, off: float = 2.0,
                   window: int = 5, clip_starts: np.ndarray | None = None,
                   ctx: PoseContext | None = None) -> np.ndarray:
    """Left hand fast (1) or not (0); mirror of :func:`right_hand_fast` (Müller, Röder &
    Clausen 2005), hl/s thresholds 2.5 / 2.0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_hand_fast", on, off, on_above=True)
    return _speed_fast(as_context(pos, fps, ctx, clip_starts), "l_wrist", on, off, window)


def right_humerus_abducted(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 30.0,
                           off: float = 25.0, clip_starts: np.ndarray | None = None,
                           ctx: PoseContext | None = None) -> np.ndarray:
    """Right upper arm lifted away from the trunk (1) or hanging (0).

    Angle between the right humerus (shoulder -> elbow) and the trunk's downward direction
    (neck -> root), degrees: ON at ``>= on`` (30), OFF below ``off`` (25) (Müller, Röder &
    Clausen 2005, "humerus abducted", thresholds (Müller)). Lifting the arm forward counts
    as well as lifting it sideways.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_humerus_abducted", on, off, on_above=True)
    return _humerus_abducted(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_humerus_abducted(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 30.0,
                          off: float = 25.0, clip_starts: np.ndarray | None = None,
                          ctx: PoseContext | None = None) -> np.ndarray:
    """Left upper arm lifted away from the trunk (1) or hanging (0); mirror of
    :func:`right_humerus_abducted` (Müller, Röder & Clausen 2005), degrees 30 / 25.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_humerus_abducted", on, off, on_above=True)
    return _humerus_abducted(as_context(pos, fps, ctx, clip_starts), "l", on, off)


# ----------------------------------------------------------------------------------------
# Müller's relational families: legs
# ----------------------------------------------------------------------------------------
def right_knee_bent(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 110.0,
                    off: float = 120.0, clip_starts: np.ndarray | None = None,
                    ctx: PoseContext | None = None) -> np.ndarray:
    """Right knee bent (1) or stretched (0).

    Angle at the right knee between thigh (knee -> hip) and shank (knee -> ankle), 180 =
    straight, degrees: ON at ``<= on`` (110), OFF above ``off`` (120) (Müller, Röder &
    Clausen 2005, "knee bent", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_knee_bent", on, off, on_above=False)
    return _knee_bent(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_knee_bent(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 110.0,
                   off: float = 120.0, clip_starts: np.ndarray | None = None,
                   ctx: PoseContext | None = None) -> np.ndarray:
    """Left knee bent (1) or stretched (0); mirror of :func:`right_knee_bent` (Müller,
    Röder & Clausen 2005), degrees 110 / 120.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_knee_bent", on, off, on_above=False)
    return _knee_bent(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_femur_abducted(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 50.0,
                         off: float = 45.0, clip_starts: np.ndarray | None = None,
                         ctx: PoseContext | None = None) -> np.ndarray:
    """Right thigh lifted away from the trunk line (1) or not (0).

    Angle between the right femur (hip -> knee) and the trunk's downward direction (neck ->
    root), degrees: ON at ``>= on`` (50), OFF below ``off`` (45) (Müller, Röder & Clausen
    2005, "femur abducted", thresholds (Müller)): high knee, kick, sitting, wide split.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_femur_abducted", on, off, on_above=True)
    return _femur_abducted(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_femur_abducted(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 50.0,
                        off: float = 45.0, clip_starts: np.ndarray | None = None,
                        ctx: PoseContext | None = None) -> np.ndarray:
    """Left thigh lifted away from the trunk line (1) or not (0); mirror of
    :func:`right_femur_abducted` (Müller, Röder & Clausen 2005), degrees 50 / 45.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_femur_abducted", on, off, on_above=True)
    return _femur_abducted(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_foot_raised(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                      off: float = 1.0, clip_starts: np.ndarray | None = None,
                      ctx: PoseContext | None = None) -> np.ndarray:
    """Right foot raised (1) or not (0).

    Height of the right ankle above the lowest body point of the frame, in humerus lengths:
    ON at ``>= on`` (1.2 hl), OFF below ``off`` (1.0 hl) (Müller, Röder & Clausen 2005,
    "foot raised", thresholds (Müller)). Measuring from the frame's lowest point needs no
    floor height; a jump with both feet together therefore does not count.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_foot_raised", on, off, on_above=True)
    return _foot_raised(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_foot_raised(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.2,
                     off: float = 1.0, clip_starts: np.ndarray | None = None,
                     ctx: PoseContext | None = None) -> np.ndarray:
    """Left foot raised (1) or not (0); mirror of :func:`right_foot_raised` (Müller, Röder
    & Clausen 2005), hl thresholds 1.2 / 1.0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_foot_raised", on, off, on_above=True)
    return _foot_raised(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def right_foot_sideways(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.0,
                        off: float = 0.75, clip_starts: np.ndarray | None = None,
                        ctx: PoseContext | None = None) -> np.ndarray:
    """Right foot out to the right side (1) or not (0).

    Offset of the right ankle from the right hip joint along the hip axis, positive away
    from the body, in hip widths: ON at ``>= on`` (1.0 hw), OFF below ``off`` (0.75 hw)
    (after Müller, Röder & Clausen 2005, "foot sideways"; thresholds are this catalogue's
    choice).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_foot_sideways", on, off, on_above=True)
    return _foot_sideways(as_context(pos, fps, ctx, clip_starts), "r", on, off)


def left_foot_sideways(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 1.0,
                       off: float = 0.75, clip_starts: np.ndarray | None = None,
                       ctx: PoseContext | None = None) -> np.ndarray:
    """Left foot out to the left side (1) or not (0); mirror of :func:`right_foot_sideways`
    (after Müller, Röder & Clausen 2005), hw thresholds 1.0 / 0.75.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_foot_sideways", on, off, on_above=True)
    return _foot_sideways(as_context(pos, fps, ctx, clip_starts), "l", on, off)


def feet_apart(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.1, off: float = 1.8,
               clip_starts: np.ndarray | None = None,
               ctx: PoseContext | None = None) -> np.ndarray:
    """Feet far apart sideways (1) or not (0).

    Ankle-to-ankle distance along the hip axis, in hip widths: ON at ``>= on`` (2.1 hw),
    OFF below ``off`` (1.8 hw) (Müller, Röder & Clausen 2005, "feet far apart, sideways",
    thresholds (Müller)). A long stride does not count, a straddle does.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("feet_apart", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    spread = _dot(ctx.rel("l_ankle", "r_ankle"), ctx.hip_axis)
    hw = ctx.unit("hip_width")
    return hysteresis(spread, on * hw, off * hw, clip_starts=ctx.clip_starts)


def feet_crossed(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.1, off: float = 0.0,
                 clip_starts: np.ndarray | None = None,
                 ctx: PoseContext | None = None) -> np.ndarray:
    """Feet crossed over (1) or not (0).

    How far the right ankle lies to the LEFT of the left ankle along the hip axis, in hip
    widths: ON at ``>= on`` (0.1 hw), OFF below ``off`` (0 hw) (after Müller, Röder &
    Clausen 2005, "feet crossed over"; thresholds are this catalogue's choice).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("feet_crossed", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    crossing = _dot(ctx.rel("r_ankle", "l_ankle"), ctx.hip_axis)
    hw = ctx.unit("hip_width")
    return hysteresis(crossing, on * hw, off * hw, clip_starts=ctx.clip_starts)


def right_foot_fast(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.5, off: float = 2.0,
                    window: int = 5, clip_starts: np.ndarray | None = None,
                    ctx: PoseContext | None = None) -> np.ndarray:
    """Right foot fast (1) or not (0).

    Speed of the right ankle over a centred ``window``, in humerus lengths per second: ON
    at ``>= on`` (2.5 hl/s), OFF below ``off`` (2.0 hl/s) (Müller, Röder & Clausen 2005,
    "foot fast", thresholds (Müller)); a standing foot of a walk is 0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("right_foot_fast", on, off, on_above=True)
    return _speed_fast(as_context(pos, fps, ctx, clip_starts), "r_ankle", on, off, window)


def left_foot_fast(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.5, off: float = 2.0,
                   window: int = 5, clip_starts: np.ndarray | None = None,
                   ctx: PoseContext | None = None) -> np.ndarray:
    """Left foot fast (1) or not (0); mirror of :func:`right_foot_fast` (Müller, Röder &
    Clausen 2005), hl/s thresholds 2.5 / 2.0.

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("left_foot_fast", on, off, on_above=True)
    return _speed_fast(as_context(pos, fps, ctx, clip_starts), "l_ankle", on, off, window)


# ----------------------------------------------------------------------------------------
# Müller's relational families: whole body
# ----------------------------------------------------------------------------------------
def root_fast(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 2.3, off: float = 2.0,
              window: int = 5, clip_starts: np.ndarray | None = None,
              ctx: PoseContext | None = None) -> np.ndarray:
    """Root (pelvis) moving fast (1) or not (0).

    Speed of the root over a centred ``window``, in humerus lengths per second: ON at
    ``>= on`` (2.3 hl/s, a brisk walk or a run), OFF below ``off`` (2.0 hl/s) (Müller,
    Röder & Clausen 2005, "root fast", thresholds (Müller)).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("root_fast", on, off, on_above=True)
    return _speed_fast(as_context(pos, fps, ctx, clip_starts), "root", on, off, window)


def root_slow(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 0.5, off: float = 1.0,
              window: int = 5, clip_starts: np.ndarray | None = None,
              ctx: PoseContext | None = None) -> np.ndarray:
    """Root (pelvis) nearly at rest (1) or moving (0).

    Speed of the root over a centred ``window``, in humerus lengths per second: ON at
    ``<= on`` (0.5 hl/s), OFF above ``off`` (1.0 hl/s; a narrower band flickers on the
    sway of a fighting stance). Counterpart of :func:`root_fast`
    (after Müller, Röder & Clausen 2005; thresholds are this catalogue's choice).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("root_slow", on, off, on_above=False)
    ctx = as_context(pos, fps, ctx, clip_starts)
    hl = ctx.unit("humerus_length")
    return hysteresis(ctx.speed("root", window), on * hl, off * hl, clip_starts=ctx.clip_starts)


def spine_horizontal(pos: np.ndarray, fps: float = ANALYSIS_FPS, *, on: float = 70.0,
                     off: float = 60.0, clip_starts: np.ndarray | None = None,
                     ctx: PoseContext | None = None) -> np.ndarray:
    """Trunk near horizontal (1) or upright (0).

    Angle between the trunk (root -> neck) and world up, degrees: ON at ``>= on`` (70),
    OFF below ``off`` (60) (Müller, Röder & Clausen 2005, "spine horizontal": the trunk
    within 20 degrees of the floor plane to switch on, 30 to stay on).

    pos (F, len(ROLES), 3) metres -> (F,) int8 in {0, 1}.
    """
    _check_band("spine_horizontal", on, off, on_above=True)
    ctx = as_context(pos, fps, ctx, clip_starts)
    trunk = ctx.rel("neck", "root")
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_up = trunk[1] / np.sqrt(_dot(trunk, trunk))
    return _angle_hysteresis(cos_up, on, off, ctx.clip_starts)


# ----------------------------------------------------------------------------------------
# registration
# ----------------------------------------------------------------------------------------
ARM_ROLES: tuple[str, ...] = ("l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
LEG_ROLES: tuple[str, ...] = ("l_hip", "l_knee", "l_ankle", "l_toes", "r_hip", "r_knee", "r_ankle", "r_toes")
TORSO_ROLES: tuple[str, ...] = ("root", "spine", "chest", "neck", "head")
# roles the body units and the facing direction read
_HL = ("l_shoulder", "l_elbow", "r_shoulder", "r_elbow")
_HW = ("l_hip", "r_hip")
_SW = ("l_shoulder", "r_shoulder")


def _roles(*groups: tuple[str, ...] | str) -> tuple[str, ...]:
    """Union of role names / role tuples, in ROLES order."""
    wanted = {r for g in groups for r in ((g,) if isinstance(g, str) else g)}
    return tuple(r for r in ROLES if r in wanted)


# (name, function, roles read, values, description), in catalogue column order.
_BUILTINS = [
    ("F1", F1, _roles("root", "l_hip", "l_ankle", "r_ankle", FACING_ROLES, _HL), (0, 1),
     "right foot in front of the plane through left ankle, left hip and root (thesis Table 1)"),
    ("F2", F2, _roles("root", "r_hip", "r_ankle", "l_ankle", FACING_ROLES, _HL), (0, 1),
     "left foot in front of the plane through right ankle, right hip and root (thesis Table 1)"),
    ("F3", F3, _roles("r_shoulder", "r_elbow", "r_wrist"), (0, 1),
     "right elbow bent: on <= 110 deg, off > 120 deg (thesis Table 1)"),
    ("F4", F4, _roles("l_shoulder", "l_elbow", "l_wrist"), (0, 1),
     "left elbow bent: on <= 110 deg, off > 120 deg (thesis Table 1)"),
    ("right_hand_forward_motion", right_hand_forward_motion, _roles("root", "r_wrist", FACING_ROLES, _HL),
     (0, 1, 2), "right hand relative to root: 1 forward, 0 backward, 2 still (hl/s)"),
    ("left_hand_forward_motion", left_hand_forward_motion, _roles("root", "l_wrist", FACING_ROLES, _HL),
     (0, 1, 2), "left hand relative to root: 1 forward, 0 backward, 2 still (hl/s)"),
    ("right_foot_forward_motion", right_foot_forward_motion, _roles("root", "r_ankle", FACING_ROLES, _HW),
     (0, 1, 2), "right foot relative to root: 1 forward, 0 backward, 2 still (hw/s)"),
    ("left_foot_forward_motion", left_foot_forward_motion, _roles("root", "l_ankle", FACING_ROLES, _HW),
     (0, 1, 2), "left foot relative to root: 1 forward, 0 backward, 2 still (hw/s)"),
    ("right_hand_in_front", right_hand_in_front, _roles("neck", "r_wrist", FACING_ROLES, _HL), (0, 1),
     "right wrist in front of the torso plane (neck, hips)"),
    ("left_hand_in_front", left_hand_in_front, _roles("neck", "l_wrist", FACING_ROLES, _HL), (0, 1),
     "left wrist in front of the torso plane (neck, hips)"),
    ("right_hand_above_neck", right_hand_above_neck, _roles("chest", "neck", "r_wrist", _HL), (0, 1),
     "right wrist above the neck along the spine"),
    ("left_hand_above_neck", left_hand_above_neck, _roles("chest", "neck", "l_wrist", _HL), (0, 1),
     "left wrist above the neck along the spine"),
    ("right_hand_raised", right_hand_raised, _roles("head", "r_wrist", _HL), (0, 1),
     "right wrist above the head (world vertical)"),
    ("left_hand_raised", left_hand_raised, _roles("head", "l_wrist", _HL), (0, 1),
     "left wrist above the head (world vertical)"),
    ("right_hand_low", right_hand_low, ROLES, (0, 1), "right wrist near the body's lowest point"),
    ("left_hand_low", left_hand_low, ROLES, (0, 1), "left wrist near the body's lowest point"),
    ("right_hand_sideways", right_hand_sideways, _roles("r_wrist", _SW, _HL), (0, 1),
     "right wrist out to the side of the right shoulder"),
    ("left_hand_sideways", left_hand_sideways, _roles("l_wrist", _SW, _HL), (0, 1),
     "left wrist out to the side of the left shoulder"),
    ("hands_apart", hands_apart, _roles("l_wrist", "r_wrist", _SW), (0, 1),
     "wrists far apart along the shoulder axis (sw)"),
    ("hands_approaching", hands_approaching, _roles("l_wrist", "r_wrist", _HL), (0, 1),
     "wrist-to-wrist distance shrinking fast (hl/s)"),
    ("hands_moving_apart", hands_moving_apart, _roles("l_wrist", "r_wrist", _HL), (0, 1),
     "wrist-to-wrist distance growing fast (hl/s)"),
    ("right_hand_fast", right_hand_fast, _roles("r_wrist", _HL), (0, 1), "right wrist speed high (hl/s)"),
    ("left_hand_fast", left_hand_fast, _roles("l_wrist", _HL), (0, 1), "left wrist speed high (hl/s)"),
    ("right_humerus_abducted", right_humerus_abducted, _roles("root", "neck", "r_shoulder", "r_elbow"), (0, 1),
     "right upper arm lifted away from the trunk (on > 30 deg)"),
    ("left_humerus_abducted", left_humerus_abducted, _roles("root", "neck", "l_shoulder", "l_elbow"), (0, 1),
     "left upper arm lifted away from the trunk (on > 30 deg)"),
    ("right_knee_bent", right_knee_bent, _roles("r_hip", "r_knee", "r_ankle"), (0, 1),
     "right knee bent: on <= 110 deg, off > 120 deg"),
    ("left_knee_bent", left_knee_bent, _roles("l_hip", "l_knee", "l_ankle"), (0, 1),
     "left knee bent: on <= 110 deg, off > 120 deg"),
    ("right_femur_abducted", right_femur_abducted, _roles("root", "neck", "r_hip", "r_knee"), (0, 1),
     "right thigh lifted away from the trunk line (on > 50 deg)"),
    ("left_femur_abducted", left_femur_abducted, _roles("root", "neck", "l_hip", "l_knee"), (0, 1),
     "left thigh lifted away from the trunk line (on > 50 deg)"),
    ("right_foot_raised", right_foot_raised, ROLES, (0, 1), "right ankle high above the body's lowest point"),
    ("left_foot_raised", left_foot_raised, ROLES, (0, 1), "left ankle high above the body's lowest point"),
    ("right_foot_sideways", right_foot_sideways, _roles("r_ankle", _HW), (0, 1),
     "right ankle out to the side of the right hip (hw)"),
    ("left_foot_sideways", left_foot_sideways, _roles("l_ankle", _HW), (0, 1),
     "left ankle out to the side of the left hip (hw)"),
    ("feet_apart", feet_apart, _roles("l_ankle", "r_ankle", _HW), (0, 1),
     "ankles far apart along the hip axis (hw)"),
    ("feet_crossed", feet_crossed, _roles("l_ankle", "r_ankle", _HW), (0, 1),
     "right ankle to the left of the left ankle (legs crossed)"),
    ("right_foot_fast", right_foot_fast, _roles("r_ankle", _HL), (0, 1), "right ankle speed high (hl/s)"),
    ("left_foot_fast", left_foot_fast, _roles("l_ankle", _HL), (0, 1), "left ankle speed high (hl/s)"),
    ("root_fast", root_fast, _roles("root", _HL), (0, 1), "root speed high (hl/s)"),
    ("root_slow", root_slow, _roles("root", _HL), (0, 1), "root nearly at rest (hl/s)"),
    ("spine_horizontal", spine_horizontal, _roles("root", "neck"), (0, 1),
     "trunk near horizontal (on > 70 deg from up)"),
]

#: Names of the built-in features, catalogue column order.
CATALOGUE_FEATURES: tuple[str, ...] = tuple(name for name, *_ in _BUILTINS)

UPPER_FEATURES: tuple[str, ...] = (
    "F3", "F4", "right_hand_forward_motion", "left_hand_forward_motion",
    "right_hand_in_front", "left_hand_in_front", "right_hand_above_neck", "left_hand_above_neck",
    "right_hand_raised", "left_hand_raised", "right_hand_low", "left_hand_low",
    "right_hand_sideways", "left_hand_sideways", "hands_apart", "hands_approaching", "hands_moving_apart",
    "right_hand_fast", "left_hand_fast", "right_humerus_abducted", "left_humerus_abducted",
)
LOWER_FEATURES: tuple[str, ...] = (
    "F1", "F2", "right_foot_forward_motion", "left_foot_forward_motion",
    "right_knee_bent", "left_knee_bent", "right_femur_abducted", "left_femur_abducted",
    "right_foot_raised", "left_foot_raised", "right_foot_sideways", "left_foot_sideways",
    "feet_apart", "feet_crossed", "right_foot_fast", "left_foot_fast",
)
MIX_FEATURES: tuple[str, ...] = ("root_fast", "root_slow", "spine_horizontal")

_SETS = [
    ("table1", ("F1", "F2", "F3", "F4"), LEG_ROLES + ARM_ROLES, "thesis Table 1: F1..F4"),
    ("legs", ("F1", "F2"), LEG_ROLES, "thesis: lower body of a walk (F1, F2)"),
    ("arms", ("F3", "F4"), ARM_ROLES, "thesis: arms of a punch (F3, F4)"),
    ("legs_motion", ("right_foot_forward_motion", "left_foot_forward_motion"), LEG_ROLES,
     "ternary feet motion (1 forward, 0 backward, 2 still)"),
    ("arms_motion", ("right_hand_forward_motion", "left_hand_forward_motion"), ARM_ROLES,
     "ternary hand motion (1 forward, 0 backward, 2 still)"),
    ("upper", UPPER_FEATURES, ARM_ROLES, "every arm and hand feature"),
    ("lower", LOWER_FEATURES, LEG_ROLES, "every leg and foot feature"),
    ("mix", MIX_FEATURES, TORSO_ROLES, "whole-body features (root speed, trunk)"),
    ("catalogue", CATALOGUE_FEATURES, ROLES, "every built-in feature"),
]


def _register_builtins() -> None:
    for name, fn, joints, values, description in _BUILTINS:
        DEFAULT_REGISTRY.register_feature(name, fn, joints=joints, values=values, description=description)
    for name, features, joints, description in _SETS:
        DEFAULT_REGISTRY.register_feature_set(name, features, joints, description=description)


_register_builtins()
