"""3D skeleton player for Jupyter: pythreejs scene, played by three.js in the browser.

``play(m)`` shows one clip; ``play(walk, punch)`` shows several side by side under one
shared slider. Inputs are duck-typed Motion objects (anything with ``global_positions()``,
``parents``, ``fps`` and optionally ``joint_names``/``source``) or raw arrays
``positions=(F, J, 3)``, ``parents=(J,)``, ``fps=``.

Units and axes
    Every clip is shown Y-up in metres, so figures from different sources stand at the same
    size: each clip's :class:`~workbench.core.body.BodyMap` (given, else the manifest's or
    one inferred for any rig by :func:`workbench.retrieval.query.infer_body_map` /
    :func:`workbench.core.rigs.infer_rig_body_map`: up axis by
    :func:`~workbench.core.body.infer_up_axis`, unit by :func:`~workbench.core.body.infer_unit`)
    gives the up axis and metres per file unit. ``up=`` and ``unit_scale=`` override them;
    a clip no body map fits is shown as given (Y-up, unit 1) unless overridden.

Drawing
    Every drawn joint is a sphere ``Mesh`` and every bone (parent joint -> child joint) a
    solid tube ``Mesh`` hung under its parent joint's sphere, turned onto the bone by a
    quaternion and stretched along its local +Y to the bone length. Colours say the side and
    the partial figure (:data:`COLORS`): left / right arm and leg, trunk, from the body map's
    roles (:func:`body_parts`); joints a rig's roles do not place are coloured by side from
    their names (:func:`joint_side`). Each clip's label floats above its figure and moves
    with it.

Playback in the browser
    Each clip is one three.js ``AnimationClip``: a ``VectorKeyframeTrack`` of every joint
    sphere's position, a ``QuaternionKeyframeTrack`` of every bone's orientation (plus a
    scale track for a bone whose length varies) and a position track for its label; keys
    sit at the timeline frames where each clip frame first shows, interpolation discrete,
    so timeline frame ``i`` shows exactly ``frame_map[i]``. Each clip's (and the follow
    camera's) ``AnimationAction`` has a mixer of its own; its ``time`` counts timeline frames.
    Play: when Play starts, the kernel starts every action at the slider's frame with
    ``timeScale = timeline_fps``; from then on the browser's render loop advances the pose
    by the real time between renders, at whatever rate the browser renders (no kernel round
    trip per frame, and no frame waits for a timer tick). ``ipywidgets.Play`` meanwhile ticks
    the slider ``MAX_TICK_HZ`` times a second, so the readout moves; under load it may trail
    the drawn pose. When Play stops, the browser sends back the time it paused at and the
    slider jumps to that frame (:meth:`Player._on_browser_time`). While paused
    (``timeScale = 0``), a slider move (from the browser or :meth:`Player.set_frame`) is
    drawn by the kernel setting the actions' time and starting and pausing them once (one
    redraw). A slider dragged while playing moves the readout only.

Editing while paused (:meth:`Player.set_clip_positions`, the key-frame editor's sliders)
    updates only the kernel's copy of the clip's tracks; the browser's objects are posed
    directly, one small message per object whose pose changed (an elbow edit: the forearm
    and hand), and no mixer runs for that clip, so nothing overwrites the pose. Play sends
    the tracks, a new AnimationClip and AnimationAction first. Rebuilding the tracks in the
    browser on every edit cost most of a redraw (measured in headless Chromium: ~45 track
    arrays and two new widget models per slider move, median 370 ms slider -> canvas).

Time: the shared slider counts frames of a *timeline* running at the highest clip rate;
clip ``c`` shows frame ``floor(i * fps_c / timeline_fps)``, its latest frame at that time
(:func:`timeline`; a clip that has ended holds its last frame). ``Play`` ticks the slider
at most ``MAX_TICK_HZ`` times a second (:func:`playback_timing`: 30 fps -> 6 frames every
200 ms, 120 fps -> 24 frames every 200 ms).
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import ipywidgets as widgets
import numpy as np
import pythreejs as three
from scipy.spatial.transform import Rotation

from ..core.body import _UP_TO_Y, BodyMap
from ..core.motion import Motion
from ..errors import DisplayError, MotionError, OutOfRangeError, WorkbenchError, WrongTypeError

MAX_TICK_HZ: float = 5.0
"""Upper bound on Play's slider ticks per second. The pose is drawn on the browser's clock;
these ticks only move the slider and readout, and each costs kernel messages that compete
with rendering under software GL (measured in headless Chromium, 2 loaded cores: median
24.5 distinct frames/s shown at 30 ticks/s, 26.5 at 10, 28.2 at 5)."""

JOINT_RADIUS: float = 0.022
"""Joint sphere radius as a fraction of the figure height."""
BONE_RADIUS: float = 0.014
"""Bone tube radius as a fraction of the figure height."""
HIGHLIGHT_RADIUS: float = 0.045
"""Radius of the highlight marker (:meth:`Player.highlight_joint`), fraction of the figure height."""
RIGID_TOLERANCE: float = 0.1
"""A bone whose length varies by more than this fraction of the figure height is not drawn."""
LENGTH_TOLERANCE: float = 1e-4
"""A drawn bone whose length varies by more than this fraction of the figure height gets a
scale track (else one constant length)."""

#: Colour of each kind of body part: ``"<side> <limb>"`` for the limbs a body map's roles
#: place, ``"left"``/``"right"`` for sided joints no role places, ``"trunk"`` for the rest.
COLORS: dict[str, str] = {
    "left arm": "#3d95e6",
    "left leg": "#1f4fc4",
    "right arm": "#f07f35",
    "right leg": "#c8302a",
    "left": "#2f6fd6",
    "right": "#d94a3d",
    "trunk": "#505050",
}
LEFT_COLOR = COLORS["left"]
RIGHT_COLOR = COLORS["right"]
CENTER_COLOR = COLORS["trunk"]
HIGHLIGHT_COLOR = "#ffd21f"
BACKGROUND_COLOR = "#f4f4f4"

# Side of a joint from its name: "LeftArm", "Shoulder_L", "LHipJoint", "l_hip", "lhumerus"
# (CMU ASF names put a bare l/r before the bone name).
_ASF_BONES = "clavicle|humerus|radius|wrist|hand|fingers|thumb|femur|tibia|foot|toes|hipjoint"
_SIDE_PATTERNS = {
    side: re.compile(
        rf"^{word}|^(?i:{c})(?=[_\-.\s])|^{c}(?=[A-Z])|[_\-.\s](?i:{c})$|^{c.lower()}(?:{_ASF_BONES})",
    )
    for side, word, c in (("left", "(?i:left)", "L"), ("right", "(?i:right)", "R"))
}


def joint_side(name: str) -> str:
    """``"left"``, ``"right"`` or ``"center"`` for a joint name (colouring only)."""
    for side, pattern in _SIDE_PATTERNS.items():
        if pattern.search(name):
            return side
    return "center"


def to_y_up(positions: np.ndarray, up: str) -> np.ndarray:
    """Express ``(..., 3)`` points of an ``up``-axis frame ("x", "y" or "z") in Y-up coordinates.

    The turn of :class:`~workbench.core.body.BodyMap` (one definition): Z-up is rotated by
    -90 deg about X, ``(x, y, z) -> (x, z, -y)``; X-up by +90 deg about Z,
    ``(x, y, z) -> (-y, x, z)`` (right-handed, never mirrored).
    """
    key = str(up).lower()
    if key not in _UP_TO_Y:
        raise DisplayError(f"up: expected 'x', 'y' or 'z', got {up!r}")
    turn = _UP_TO_Y[key]
    if turn is None:
        return positions
    matrix = np.rint(turn.as_matrix())           # exact signed permutation
    return np.einsum("ij,...j->...i", matrix, positions)


def body_parts(parents: np.ndarray, role_joints: dict[str, int] | None,
               joint_names: Sequence[str] | None = None) -> list[str]:
    """Colour class (a key of :data:`COLORS`) of every joint ``(J,)``; a bone takes its child's.

    role_joints: joint index of the roles ``"head"``, ``"l_shoulder"``, ``"r_shoulder"``,
    ``"l_hip"``, ``"r_hip"`` (from a body map), or None. The trunk is the head's ancestors,
    the head and everything below it; each limb is the whole branch leaving the trunk that
    holds its role joint (so a clavicle belongs to its arm, fingers to the hand's arm).
    Joints outside these take ``"left"``/``"right"`` from their names (:func:`joint_side`)
    or ``"trunk"``.
    """
    n = len(parents)
    names = list(joint_names) if joint_names is not None else [""] * n
    out = [{"left": "left", "right": "right"}.get(joint_side(nm), "trunk") for nm in names]
    if not role_joints:
        return out
    children: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)

    def subtree(j: int) -> list[int]:
        stack, seen = [j], []
        while stack:
            k = stack.pop()
            seen.append(k)
            stack.extend(children[k])
        return seen

    head = role_joints["head"]
    trunk = set(subtree(head))
    k = head
    while k >= 0:
        trunk.add(k)
        k = int(parents[k])
    for j in trunk:
        out[j] = "trunk"
    for role, part in (("l_shoulder", "left arm"), ("r_shoulder", "right arm"),
                       ("l_hip", "left leg"), ("r_hip", "right leg")):
        j = role_joints[role]
        if j in trunk:          # a degenerate map: the limb joint lies on the trunk chain
            continue
        while int(parents[j]) >= 0 and int(parents[j]) not in trunk:
            j = int(parents[j])
        for k in subtree(j):
            out[k] = part
    return out


def infer_display_body_map(motion: Any, positions: np.ndarray, parents: np.ndarray,
                           joint_names: Sequence[str] | None) -> BodyMap | None:
    """The body map a clip is shown by when none is given, or None when no map fits.

    A :class:`~workbench.core.motion.Motion`: :func:`workbench.retrieval.query.infer_body_map`
    (the manifest's sources first, then any rig). Anything else (duck-typed motions, raw
    arrays): :func:`workbench.core.rigs.infer_rig_body_map` on a skeleton whose rest pose is
    the clip's first frame (joint names, else ``j0 .. jN``, whose geometry may still fit).
    """
    from ..core.rigs import infer_rig_body_map
    from ..core.skeleton import Skeleton
    from ..retrieval.query import infer_body_map

    # Inference fails with a BodyMapError (or a MotionError for an unordered hierarchy) on
    # rigs it cannot read; anything but a fitting map means "show as given".
    try:
        if isinstance(motion, Motion):
            return infer_body_map(motion)
        names = tuple(joint_names) if joint_names else tuple(f"j{j}" for j in range(len(parents)))
        first = positions[0]
        offsets = first - np.where(parents[:, None] >= 0, first[np.maximum(parents, 0)], 0.0)
        skeleton = Skeleton(names, parents, offsets, tuple(() for _ in names))
        return infer_rig_body_map(skeleton)
    except (WorkbenchError, ValueError, IndexError):
        return None


def key_times(frame_map_column: np.ndarray, n_frames: int) -> np.ndarray:
    """``(n_frames,)`` float32 timeline frame at which each clip frame first shows (an
    integer, exact in float32), from one column of :func:`timeline`'s frame map. A discrete
    keyframe track with these times shows ``frame_map[i]`` at timeline frame ``i``."""
    return np.searchsorted(frame_map_column, np.arange(n_frames), side="left").astype(np.float32)


def drawn_parts(positions: np.ndarray, parents: np.ndarray, tolerance: float,
                body_root: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which bones and joints to draw: ``(bone_children (B,), joints (K,))`` int64.

    A bone (``child`` -> ``parents[child]``) whose length changes by more than ``tolerance``
    over the clip is no body segment: e.g. Bandai's ``joint_Root`` stays at the world origin
    while ``Hips`` walks 8 m away from it. Such bones are not drawn, nor joints all of whose
    bones are such (a joint without any bone is drawn). positions: ``(F, J, 3)``.
    body_root: the joint of the body map's ``root`` role, if known: the joints above it
    (a ground reference such as Bandai's ``joint_Root``) are no body segment either, even
    when the figure stands still and the bone to them keeps its length.
    """
    children = np.flatnonzero(parents >= 0)
    lengths = np.linalg.norm(positions[:, children] - positions[:, parents[children]], axis=-1)
    rigid = children[np.ptp(lengths, axis=0) <= tolerance] if len(children) else children
    if body_root is not None:
        above = []
        j = int(parents[body_root])
        while j >= 0:
            above.append(j)
            j = int(parents[j])
        rigid = rigid[~np.isin(parents[rigid], above)]
    has_bone = np.zeros(len(parents), dtype=bool)
    has_bone[children] = has_bone[parents[children]] = True
    has_rigid = np.zeros(len(parents), dtype=bool)
    has_rigid[rigid] = has_rigid[parents[rigid]] = True
    return rigid.astype(np.int64), np.flatnonzero(has_rigid | ~has_bone).astype(np.int64)


def bone_transforms(
    positions: np.ndarray, parents: np.ndarray, children: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame placement of a unit +Y cylinder on every bone (parent joint -> child joint).

    positions: ``(F, J, 3)`` joint positions; parents: ``(J,)`` int, -1 for roots;
    children: the bones to place, by child joint (default: every joint with a parent).
    Returns ``(children (B,), midpoints (F, B, 3), quaternions (F, B, 4), lengths (F, B))``:
    bone ``b`` joins ``children[b]`` to its parent; quaternions are scalar-last ``(x, y, z, w)``
    (scipy and three.js order) rotating +Y onto the bone direction. Zero-length bones get the
    identity rotation. All outputs are float32 except ``children`` (int64).
    """
    if children is None:
        children = np.flatnonzero(parents >= 0)
    heads = positions[:, parents[children]].astype(np.float64)
    tails = positions[:, children].astype(np.float64)
    vectors = tails - heads
    lengths = np.linalg.norm(vectors, axis=-1)
    safe = np.where(lengths > 0, lengths, 1.0)
    directions = vectors / safe[..., None]
    # Rotation of +Y onto d: axis = y x d = (d_z, 0, -d_x), angle = arccos(d_y).
    axes = np.stack([directions[..., 2], np.zeros_like(lengths), -directions[..., 0]], axis=-1)
    axis_norm = np.linalg.norm(axes, axis=-1)
    angles = np.arccos(np.clip(directions[..., 1], -1.0, 1.0))
    # Bone along -Y: any horizontal axis works; use +X.
    antiparallel = (axis_norm < 1e-9) & (directions[..., 1] < 0)
    axes = np.where(antiparallel[..., None], [1.0, 0.0, 0.0], axes)
    axis_norm = np.where(antiparallel, 1.0, axis_norm)
    rotvecs = np.where(
        (axis_norm > 1e-9)[..., None], axes / np.maximum(axis_norm, 1e-12)[..., None] * angles[..., None], 0.0
    )
    quats = Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_quat().reshape(*lengths.shape, 4)
    midpoints = 0.5 * (heads + tails)
    return (
        children.astype(np.int64),
        midpoints.astype(np.float32),
        quats.astype(np.float32),
        lengths.astype(np.float32),
    )


def timeline(n_frames: Sequence[int], fps: Sequence[float]) -> tuple[float, np.ndarray]:
    """Shared timeline of several clips.

    Returns ``(timeline_fps, frame_map)``: the timeline runs at the highest clip rate and
    ``frame_map[i, c]`` (int64, shape ``(T, C)``) is the frame of clip ``c`` shown at timeline
    frame ``i``, i.e. at time ``i / timeline_fps``: the clip's latest frame at or before that
    time, ``min(floor(i * fps_c / timeline_fps), n_c - 1)`` (sample and hold; a clip that has
    ended holds its last frame). ``T`` reaches the last frame of the longest clip; a single clip
    maps onto itself (``T = n_frames``).
    """
    n = np.asarray(n_frames, dtype=np.int64)
    rates = np.asarray(fps, dtype=np.float64)
    timeline_fps = float(rates.max())
    eps = 1e-9  # 0.1 s * 30 must floor to 3, not 2.9999999
    length = int(np.ceil(np.max((n - 1) * timeline_fps / rates) - eps)) + 1
    ticks = np.arange(length, dtype=np.float64)[:, None]
    frame_map = np.minimum(np.floor(ticks * rates / timeline_fps + eps).astype(np.int64), n - 1)
    return timeline_fps, frame_map


def playback_timing(fps: float, max_tick_hz: float = MAX_TICK_HZ) -> tuple[int, int]:
    """``(step, interval_ms)`` for ``ipywidgets.Play`` so that ``fps`` frames play in real time.

    ``step = max(1, round(fps / max_tick_hz))`` frames per tick, ``interval_ms =
    round(1000 * step / fps)``; at the default 5 ticks/s e.g. 30 -> (6, 200), 24 -> (5, 208),
    120 -> (24, 200); at ``max_tick_hz=30``, 30 -> (1, 33), 120 -> (4, 33).
    """
    if not fps > 0:
        raise DisplayError(f"fps must be > 0, got {fps!r}")
    step = max(1, int(round(fps / max_tick_hz)))
    return step, max(1, int(round(1000.0 * step / fps)))


#: metres a figure must cover (its joints' mean, along its principal direction) before the
#: player lays the clips out along that line and looks at it from the side (:func:`travel_axis`).
TRAVEL_MIN_M = 1.0


def travel_axis(clips: Sequence[np.ndarray]) -> np.ndarray:
    """Unit horizontal direction ``(3,)`` (Y = 0) along which the figures travel most.

    clips: ``(F_c, J_c, 3)`` Y-up positions. The figure's position in a frame is the mean of
    its joints; the axis is the principal direction (largest eigenvector of the 2x2 X/Z
    scatter) of those positions over every frame of every clip, each clip taken relative to
    its own mean, so a long walk decides it and a punch on the spot hardly counts. Its sign
    makes the most travelled clip's first-to-last displacement non-negative. +X (the camera
    in front) when no clip's figure spans :data:`TRAVEL_MIN_M` along it: a step or a lunge
    does not turn the view, a walk of a second or more does.
    """
    centred, moves = [], []
    for c in clips:
        root = np.asarray(c, float).mean(axis=1)[:, [0, 2]]
        centred.append(root - root.mean(axis=0))
        moves.append(root[-1] - root[0])
    xz = np.concatenate(centred)
    if not len(xz) or np.abs(xz).max() <= 0.0:
        return np.array([1.0, 0.0, 0.0])
    _, vectors = np.linalg.eigh(xz.T @ xz)
    axis = vectors[:, -1]
    spans = [float(np.ptp(r @ axis)) for r in centred]
    if max(spans) < TRAVEL_MIN_M:
        return np.array([1.0, 0.0, 0.0])
    if float(moves[int(np.argmax(spans))] @ axis) < 0:
        axis = -axis
    return np.array([axis[0], 0.0, axis[1]])


def side_by_side_offsets(clips: Sequence[np.ndarray], gap: float,
                         axis: np.ndarray | Sequence[float] = (1.0, 0.0, 0.0)) -> np.ndarray:
    """Offsets ``(C, 3)`` float64 along ``axis`` that put clips' whole-clip extents next to each other.

    clips: ``(F_c, J_c, 3)`` Y-up positions; axis: unit horizontal direction (default +X; the
    player passes :func:`travel_axis`, so a walk and a figure beside it stand apart along the
    line the walk covers, which the camera shows from the side). Extents (the positions
    projected on ``axis``) are laid out in argument order with ``gap`` between them and the
    row is centred on 0; nothing moves across ``axis``. A single clip is not moved.
    """
    offsets = np.zeros((len(clips), 3))
    if len(clips) < 2:
        return offsets
    u = np.asarray(axis, dtype=float)
    along = [np.asarray(c, float) @ u for c in clips]
    lo = np.array([float(a.min()) for a in along])
    hi = np.array([float(a.max()) for a in along])
    widths = hi - lo
    starts = np.concatenate([[0.0], np.cumsum(widths[:-1] + gap)])
    total = starts[-1] + widths[-1]
    offsets[:] = (starts - lo - 0.5 * total)[:, None] * u[None, :]
    return offsets


def look_at_quaternion(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Camera orientation ``(x, y, z, w)`` looking from ``eye`` at ``target`` (three.js cameras
    look down their local -Z with local +Y towards ``up``)."""
    z_axis = np.asarray(eye, float) - np.asarray(target, float)
    z_axis /= np.linalg.norm(z_axis)
    x_axis = np.cross(up, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    return Rotation.from_matrix(np.column_stack([x_axis, y_axis, z_axis])).as_quat()


def fit_distance(
    points: np.ndarray,
    target: np.ndarray,
    direction: np.ndarray,
    fov_deg: float,
    aspect: float,
    margin: float = 1.08,
) -> float:
    """Distance from ``target`` along ``direction`` at which a camera looking at ``target``
    (vertical field of view ``fov_deg``, width/height ``aspect``) sees all ``points (N, 3)``
    with ``margin`` to spare. A point at ``rel = p - target`` is at depth ``d - rel.z`` and
    must satisfy ``|rel.x| <= depth tan(hfov/2) / margin`` (same for y with the vertical fov).
    """
    rotation = Rotation.from_quat(look_at_quaternion(direction, np.zeros(3), np.array([0.0, 1.0, 0.0])))
    rel = rotation.inv().apply(np.asarray(points, float) - np.asarray(target, float))  # camera axes
    tan_v = np.tan(np.radians(fov_deg) / 2)
    tan_h = tan_v * aspect
    needed = rel[:, 2] + margin * np.maximum(np.abs(rel[:, 0]) / tan_h, np.abs(rel[:, 1]) / tan_v)
    return float(max(needed.max(), 1e-6))


def _outward(vertices: np.ndarray, faces: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Faces re-wound counter-clockwise seen from outside (three.js front faces): a face
    whose normal points against ``outward`` (one direction per face) is flipped."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), outward) < 0
    faces = faces.copy()
    faces[inward] = faces[inward][:, ::-1]
    return faces


def sphere_mesh(radius: float, width_segments: int = 10, height_segments: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """UV sphere around the origin: ``(vertices (V, 3) float32, faces (T, 3) int64)``.

    ``V = 2 + (height_segments - 1) * width_segments`` (one vertex per pole), faces wound
    counter-clockwise seen from outside; the unit normals are ``vertices / radius``.
    """
    w, h = width_segments, height_segments
    theta = np.pi * np.arange(1, h) / h  # polar angle of each ring
    phi = 2 * np.pi * np.arange(w) / w
    rings = np.stack(
        [np.outer(np.sin(theta), np.cos(phi)), np.repeat(np.cos(theta)[:, None], w, axis=1),
         np.outer(np.sin(theta), np.sin(phi))],
        axis=-1,
    ).reshape(-1, 3)
    vertices = np.concatenate([[[0.0, 1.0, 0.0]], rings, [[0.0, -1.0, 0.0]]]) * radius
    m = np.arange(w)
    m_next = (m + 1) % w
    top = np.stack([np.zeros(w, dtype=np.int64), 1 + m, 1 + m_next], axis=-1)
    k = np.arange(h - 2)[:, None]
    upper, upper_next = 1 + k * w + m, 1 + k * w + m_next
    lower, lower_next = upper + w, upper_next + w
    middle = np.concatenate([
        np.stack([upper, lower, upper_next], axis=-1).reshape(-1, 3),
        np.stack([upper_next, lower, lower_next], axis=-1).reshape(-1, 3),
    ])
    last_ring = 1 + (h - 2) * w
    bottom = np.stack([np.full(w, len(vertices) - 1), last_ring + m_next, last_ring + m], axis=-1)
    faces = np.concatenate([top, middle, bottom])
    centroids = vertices[faces].mean(axis=1)
    return vertices.astype(np.float32), _outward(vertices, faces, centroids)


def tube_mesh(radius: float, radial_segments: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open cylinder of height 1 along Y, centred on the origin (ends hidden in the joints).

    Returns ``(vertices (2R, 3) float32, normals (2R, 3) float32, faces (2R, 3) int64)``:
    rows ``0 .. R-1`` are the ``y = -0.5`` ring, ``R .. 2R-1`` the ``y = +0.5`` ring.
    """
    r = radial_segments
    phi = 2 * np.pi * np.arange(r) / r
    ring = np.stack([np.cos(phi), np.zeros(r), np.sin(phi)], axis=-1)
    vertices = np.concatenate([radius * ring - [0.0, 0.5, 0.0], radius * ring + [0.0, 0.5, 0.0]])
    normals = np.concatenate([ring, ring])
    m = np.arange(r)
    m_next = (m + 1) % r
    faces = np.concatenate([np.stack([m, r + m, m_next], axis=-1), np.stack([m_next, r + m, r + m_next], axis=-1)])
    outward = vertices[faces].mean(axis=1) * [1.0, 0.0, 1.0]
    return vertices.astype(np.float32), normals.astype(np.float32), _outward(vertices, faces, outward)


def _rgb(color: str) -> tuple[float, float, float]:
    """``"#rrggbb"`` -> RGB in 0..1."""
    r, g, b = (int(color[k:k + 2], 16) / 255 for k in (1, 3, 5))
    return r, g, b


def _nice_step(x: float) -> float:
    """Smallest of 1, 2, 5 x 10^k that is >= x."""
    power = 10.0 ** np.floor(np.log10(x))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if factor * power >= x * (1 - 1e-9):
            return float(factor * power)
    return float(10 * power)


@dataclass
class _Clip:
    positions: np.ndarray  # (F, J, 3) float64, file frame, file units
    parents: np.ndarray  # (J,) int64
    fps: float
    joint_names: list[str] | None
    label: str
    up: str = "y"
    unit_scale: float = 1.0
    motion: Any = None          # what was passed (a Motion: its body map is inferred from it)
    body_map: BodyMap | None = None


def _check_clip(positions: Any, parents: Any, fps: Any, what: str) -> tuple[np.ndarray, np.ndarray, float]:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
        raise MotionError(f"{what}: positions must have shape (frames, joints, 3), got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        frame = int(np.flatnonzero(~np.isfinite(pos).all(axis=(1, 2)))[0])
        raise MotionError(f"{what}: positions contain NaN/inf (first at frame {frame})")
    par = np.asarray(parents)
    if par.shape != (pos.shape[1],) or not np.issubdtype(par.dtype, np.integer):
        raise MotionError(
            f"{what}: parents must be an integer array of shape ({pos.shape[1]},), got "
            f"{par.dtype} {par.shape}"
        )
    par = par.astype(np.int64)
    bad = np.flatnonzero((par < -1) | (par >= len(par)) | (par == np.arange(len(par))))
    if bad.size:
        raise MotionError(f"{what}: parents[{bad[0]}] = {par[bad[0]]} is not -1 or another joint index")
    try:
        rate = float(fps)
    except (TypeError, ValueError):
        raise MotionError(f"{what}: fps must be a number, got {fps!r}") from None
    if not (np.isfinite(rate) and rate > 0):
        raise MotionError(f"{what}: fps must be > 0, got {fps!r}")
    return pos, par, rate


def _gather_clips(
    motions: Sequence[Any],
    positions: Any,
    parents: Any,
    fps: Any,
    labels: Sequence[str] | None,
) -> list[_Clip]:
    clips: list[_Clip] = []
    for k, m in enumerate(motions):
        if not callable(getattr(m, "global_positions", None)):
            raise WrongTypeError(
                f"play(): argument {k} is a {type(m).__name__}, expected a Motion "
                "(with global_positions(), parents, fps); pass raw arrays as positions=, parents=, fps="
            )
        pos, par, rate = _check_clip(m.global_positions(), m.parents, m.fps, f"motion {k}")
        names = list(getattr(m, "joint_names", None) or []) or None
        if names is not None and len(names) != pos.shape[1]:
            raise MotionError(f"motion {k}: {len(names)} joint_names for {pos.shape[1]} joints")
        source = getattr(m, "source", None)
        clips.append(_Clip(pos, par, rate, names, Path(source).stem if source else f"clip {k}", motion=m))
    if positions is not None:
        if isinstance(positions, np.ndarray) and positions.ndim == 3:
            positions = [positions]
        n = len(positions)
        if parents is None or fps is None:
            raise DisplayError("play(): positions= needs parents= and fps=")
        par_list = [parents] * n if np.ndim(parents[0] if len(parents) else 0) == 0 else list(parents)
        fps_list = [fps] * n if np.ndim(fps) == 0 else list(fps)
        if len(par_list) != n or len(fps_list) != n:
            raise DisplayError(
                f"play(): {n} positions arrays but {len(par_list)} parents and {len(fps_list)} fps"
            )
        for k, (p, q, r) in enumerate(zip(positions, par_list, fps_list)):
            pos, par, rate = _check_clip(p, q, r, f"positions[{k}]")
            clips.append(_Clip(pos, par, rate, None, f"clip {len(clips)}"))
    elif parents is not None or fps is not None:
        raise DisplayError(
            "play(): parents=/fps= only apply to positions= arrays; Motion objects carry their own "
            "(use m.resample(fps) to change a Motion's rate)"
        )
    if not clips:
        raise DisplayError("play(): nothing to show; pass Motion objects or positions=, parents=, fps=")
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(clips):
            raise DisplayError(f"play(): {len(labels)} labels for {len(clips)} clips")
        for clip, label in zip(clips, labels):
            clip.label = str(label)
    return clips


def _role_indices(clip: _Clip) -> np.ndarray | None:
    """Joint index of every role in :data:`~workbench.core.roles.ROLES` order, from the
    clip's body map (None without one, or when its joints are not all there)."""
    if clip.body_map is None:
        return None
    names = clip.joint_names or [f"j{j}" for j in range(len(clip.parents))]
    try:
        return clip.body_map.joint_indices(names)
    except (WorkbenchError, KeyError):
        return None


def _role_joints(clip: _Clip) -> dict[str, int] | None:
    """Joint index of the roles :func:`body_parts` needs (or None)."""
    from ..core.roles import ROLES

    idx = _role_indices(clip)
    if idx is None:
        return None
    return {r: int(idx[ROLES.index(r)]) for r in ("head", "l_shoulder", "r_shoulder", "l_hip", "r_hip")}


def _body_root(clip: _Clip) -> int | None:
    """Joint index of the body map's ``root`` role (or None)."""
    from ..core.roles import ROLES

    idx = _role_indices(clip)
    return None if idx is None else int(idx[ROLES.index("root")])


def _geometry(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> three.BufferGeometry:
    return three.BufferGeometry(
        index=three.BufferAttribute(array=faces.reshape(-1).astype(np.uint32), normalized=False),
        attributes={
            "position": three.BufferAttribute(array=vertices.astype(np.float32), normalized=False),
            "normal": three.BufferAttribute(array=normals.astype(np.float32), normalized=False),
        },
    )


def _send(action: three.AnimationAction, **values: Any) -> None:
    """Set traits of ``action`` and send them to the browser in one message, even when the
    kernel's copy already holds them: the browser's may differ (``stop()`` resets its time,
    and the state it sends back on ``play()``/``pause()`` can be older than what the kernel
    sent since). Observers are not notified."""
    action._trait_values.update(values)
    action.send_state(list(values))


class Player(widgets.VBox):
    """A pythreejs skeleton player (an ``ipywidgets.VBox``: renderer above, controls below).

    Build it with ``play(...)``, which validates the inputs. The contract the key-frame
    editor and the rater widget rely on: :meth:`set_clip_positions`, :meth:`highlight_joint`,
    :meth:`set_frame`, ``slider``, ``play``, ``renderer``.

    Attributes:
        renderer, scene, camera, controls: the pythreejs objects; mixers[c]: clip c's
            AnimationMixer (mixer: clip 0's).
        play: ``ipywidgets.Play`` (``play_link``: jslinked to ``slider``), ticking in the
            browser; slider: ``IntSlider`` over timeline frames ``0 .. len(frame_map) - 1``;
            time_label: ``Label``, e.g. ``"t 1.40 s · frame 42 / 59"``; follow: ToggleButton
            (camera follows the figures' root); view_button: frames every figure again.
        timeline_fps: float; frame_map: ``(T, C)`` int64 clip frame at each timeline frame.
        positions: list of ``(F_c, J_c, 3)`` float32 display positions (Y-up metres, offset).
        unit_scales, ups, body_maps: per clip, metres per file unit, file up axis and the
            body map used (None where none fits).
        offsets: ``(C, 3)`` float64 offset added to each clip (side-by-side layout).
        figure_height: metres, the tallest clip's median standing height.
        drawn_joints[c], bone_children[c]: drawn joints and bones (by child joint) of clip c
            (see ``drawn_parts``); parts[c]: colour class of every joint (``body_parts``).
        joint_objects[c][k]: sphere Mesh of joint ``drawn_joints[c][k]``;
        bone_objects[c][b]: tube Mesh of bone ``bone_children[c][b]``, a child of its
            parent joint's sphere; label_sprites[c]: the clip's label (or None).
        tracks[c]: the KeyframeTracks of clip c (the kernel's copies are always current; the
            browser's catch up when Play starts, module doc); animation_clips[c], actions[c]:
            its three.js AnimationClip and AnimationAction; camera_action: the follow-root
            camera track's.
        shown_frames: the frame of each clip at the slider's timeline frame.
        highlighted: ``(clip, joint)`` marked by :meth:`highlight_joint`, or None.
    """

    def __init__(
        self,
        clips: Sequence[_Clip],
        *,
        show_labels: bool | None = None,
        width: int = 640,
        height: int = 400,
        follow_root: bool = False,
    ) -> None:
        clips = list(clips)
        self._clips = clips
        self.unit_scales = [c.unit_scale for c in clips]
        self.ups = [c.up for c in clips]
        self.body_maps = [c.body_map for c in clips]
        display = [to_y_up(c.positions, c.up) * c.unit_scale for c in clips]
        # Figure height: median per-frame vertical extent, so one raised arm does not count.
        figure_height = max(
            float(np.median(p[..., 1].max(axis=1) - p[..., 1].min(axis=1))) for p in display
        )
        if figure_height <= 0:  # e.g. a figure lying flat: use its largest extent instead
            figure_height = max(float(np.ptp(p.reshape(-1, 3), axis=0).max()) for p in display) or 1.0
        self.figure_height = h = figure_height
        parts = [drawn_parts(p, c.parents, RIGID_TOLERANCE * h, _body_root(c)) for p, c in zip(display, clips)]
        self.bone_children = [bones for bones, _ in parts]
        self.drawn_joints = [joints for _, joints in parts]
        drawn = [p[:, joints] for p, joints in zip(display, self.drawn_joints)]
        self.travel_axis = travel_axis(drawn)
        self.offsets = side_by_side_offsets(drawn, gap=0.5 * h, axis=self.travel_axis)
        self.positions = [(p + o).astype(np.float32) for p, o in zip(display, self.offsets)]
        self.timeline_fps, self.frame_map = timeline([len(p) for p in self.positions], [c.fps for c in clips])
        self.labels = [c.label for c in clips]
        self.parts = [body_parts(c.parents, _role_joints(c), c.joint_names) for c in clips]
        self.highlighted: tuple[int, int] | None = None
        has_labels = show_labels if show_labels is not None else len(clips) > 1

        # Shared geometry and materials: a sphere per joint, a tube from y = 0 (the parent
        # joint) to y = 1 (the child joint) per bone, stretched along Y to the bone length.
        sphere_v, sphere_f = sphere_mesh(JOINT_RADIUS * h)
        sphere_n = sphere_v / np.linalg.norm(sphere_v, axis=1, keepdims=True)
        self._sphere_geometry = _geometry(sphere_v, sphere_n, sphere_f)
        tube_v, tube_n, tube_f = tube_mesh(BONE_RADIUS * h)
        self._tube_geometry = _geometry(tube_v + np.array([0.0, 0.5, 0.0], dtype=np.float32), tube_n, tube_f)
        self.materials = {kind: three.MeshLambertMaterial(color=color) for kind, color in COLORS.items()}
        marker_v, marker_f = sphere_mesh(HIGHLIGHT_RADIUS * h)
        self._marker = three.Mesh(
            geometry=_geometry(marker_v, marker_v / np.linalg.norm(marker_v, axis=1, keepdims=True), marker_f),
            material=three.MeshLambertMaterial(color=HIGHLIGHT_COLOR, emissive="#6b5200"),
            name="highlight",
        )

        self.joint_objects: list[list[three.Mesh]] = []
        self.bone_objects: list[list[three.Mesh]] = []
        self.label_sprites: list[three.Sprite | None] = []
        figures: list[three.Object3D] = []
        for c in range(len(clips)):
            figures.extend(self._build_figure(c, has_labels))

        # Ground grid under the whole-clip bounding box of every clip.
        all_points = np.concatenate([self._drawn_positions(c).reshape(-1, 3) for c in range(len(clips))])
        lo, hi = all_points.min(axis=0).astype(float), all_points.max(axis=0).astype(float)
        cell = _nice_step(h / 4)
        extent = max(hi[0] - lo[0], hi[2] - lo[2]) + 2 * h
        divisions = int(np.ceil(extent / cell / 2)) * 2
        centre_xz = np.round(0.5 * (lo + hi) / cell) * cell
        grid = three.GridHelper(
            size=divisions * cell, divisions=divisions, colorCenterLine="#999999", colorGrid="#c8c8c8",
            position=(float(centre_xz[0]), float(lo[1]), float(centre_xz[2])),
        )
        self.floor_height = float(lo[1])

        # Camera: looking across the travel axis (a walk seen from the side, crossing the
        # view left to right), a little along it and above, just far enough for the bounding
        # box of every frame (and the labels) to fit the view. With no travel the axis is +X
        # and the camera stands in front (+Z).
        fov, aspect = 45.0, width / height
        across = np.cross(self.travel_axis, [0.0, 1.0, 0.0])          # screen right = travel axis
        view = 0.3 * self.travel_axis + np.array([0.0, 0.3, 0.0]) + across
        self._view_direction = view / np.linalg.norm(view)
        self._has_labels = has_labels
        distance = self._fit_view(fov, aspect)
        self.camera = three.PerspectiveCamera(
            fov=fov, aspect=aspect, near=distance / 100, far=distance * 100,
            position=tuple(self.eye.tolist()),
            quaternion=tuple(look_at_quaternion(self.eye, self.target, np.array([0.0, 1.0, 0.0])).tolist()),
            up=(0.0, 1.0, 0.0), name="camera",
        )
        # Sky/ground light shades the figure from above. pythreejs' point and directional
        # lights (r97) log "Error setting state: t.on is not a function" in the browser.
        children: list[three.Object3D] = [
            grid,
            three.AmbientLight(color="#ffffff", intensity=0.35),
            three.HemisphereLight(color="#ffffff", groundColor="#505050", intensity=0.8, position=(0.4, 1.0, 0.8)),
            *figures,
            self.camera,
        ]
        self.scene = three.Scene(children=children, background=BACKGROUND_COLOR)
        self.controls = three.OrbitControls(controlling=self.camera, target=tuple(self.target.tolist()))
        self.renderer = three.Renderer(camera=self.camera, scene=self.scene, controls=[self.controls],
                                       width=width, height=height, antialias=False)
        # No multisampling: under software GL (SwiftShader, headless Chromium) it halves the
        # frames drawn per second while playing (measured: ~8 vs ~16 renders/s on a loaded
        # 2-core machine). OrbitControls ignores its target for the first view unless the camera is pointed
        # again once the view exists; _view_count tracks views being created.
        self.renderer._view_count = 0
        self.renderer.observe(self._on_view_count, names="_view_count")

        step, interval = playback_timing(self.timeline_fps)
        last = len(self.frame_map) - 1
        self.play = widgets.Play(value=0, min=0, max=last, step=step, interval=interval, repeat=True,
                                 description="play", show_repeat=True,
                                 tooltip=f"Play / pause at the clips' own rate ({self.timeline_fps:g} fps, drawn "
                                         "in the browser); the loop button repeats")
        self.slider = widgets.IntSlider(value=0, min=0, max=last, step=1, description="frame",
                                        continuous_update=True, tooltip="Timeline frame: drag to scrub",
                                        style={"description_width": "40px"},
                                        layout=widgets.Layout(width=f"{max(width - 230, 150)}px"))
        self.play_link = widgets.jslink((self.play, "value"), (self.slider, "value"))
        self.time_label = widgets.Label(value=self._time_text(0))
        self.follow = widgets.ToggleButton(value=bool(follow_root), description="",
                                           icon="video-camera", layout=widgets.Layout(width="40px"),
                                           tooltip="Camera follows the figures' root (off: one view of "
                                                   "every frame)")
        self.view_button = widgets.Button(description="", icon="crosshairs", layout=widgets.Layout(width="40px"),
                                          tooltip="Frame every figure as it is now (after orbiting or editing)")

        # One mixer per action: in the browser every playing action updates its own mixer
        # after each render by the time since its last update, so actions sharing a mixer
        # would each advance all of them (two clips: twice the speed).
        self.mixers = [three.AnimationMixer(rootObject=self.scene) for _ in clips]
        self.mixer = self.mixers[0]
        self._camera_mixer = three.AnimationMixer(rootObject=self.scene)
        self.tracks: list[list[three.KeyframeTrack]] = [[] for _ in clips]
        self.animation_clips: list[three.AnimationClip] = [None] * len(clips)  # type: ignore[list-item]
        self._track_targets: list[list[tuple[three.Object3D, str]]] = [[] for _ in clips]
        self.actions: list[three.AnimationAction] = [None] * len(clips)  # type: ignore[list-item]
        self._catching_up = False
        # Clips whose tracks the kernel has updated but the browser has not (see _draw)
        self._unsent_tracks: set[int] = set()
        # What _pose_objects last sent each clip's objects, {id(object): {property: value}},
        # while no mixer has moved them since (else None: the browser's pose is unknown)
        self._sent_pose: list[dict[int, dict[str, tuple[float, ...]]] | None] = [None] * len(clips)
        for c in range(len(clips)):
            self._build_animation(c)
        # the follow-root camera is rebuilt when it is next switched on (~2 ms saved here)
        self._camera_stale = True
        if self.follow.value:
            self._build_camera_animation()
        self._shown = self.frame_map[0].copy()

        self.slider.observe(self._on_slider, names="value")
        self.play.observe(self._on_playing, names="playing")
        self.play.observe(self._on_repeat, names="repeat")
        self.follow.observe(self._on_follow, names="value")
        self.view_button.on_click(lambda _: self.reset_view())
        # The readout lists every clip's frame, so it has a line of its own under the
        # controls, which keep to the canvas's width (a row wider than the canvas pushed the
        # whole player wider, and the editor's view below its control panel).
        self.time_label.layout = widgets.Layout(width=f"{width}px")
        super().__init__(children=[
            self.renderer,
            widgets.HBox([self.play, self.slider, self.follow, self.view_button]),
            self.time_label,
        ], layout=widgets.Layout(width=f"{width}px"))
        if follow_root:
            self._place_camera(following=True)

    # -- building --------------------------------------------------------------------------
    def _build_figure(self, c: int, has_labels: bool) -> list[three.Object3D]:
        """Joint spheres (bones hung under them) and the label of clip ``c`` at its frame 0."""
        p0 = self.positions[c][0]
        joints: dict[int, three.Mesh] = {}
        for j in self.drawn_joints[c].tolist():
            joints[j] = three.Mesh(geometry=self._sphere_geometry, material=self.materials[self.parts[c][j]],
                                   position=tuple(p0[j].tolist()), name=f"c{c}j{j}")
        bones = []
        _, _, quat, length = bone_transforms(self.positions[c][:1], self._clips[c].parents, self.bone_children[c])
        for b, j in enumerate(self.bone_children[c].tolist()):
            bone = three.Mesh(geometry=self._tube_geometry, material=self.materials[self.parts[c][j]],
                              quaternion=tuple(quat[0, b].tolist()),
                              scale=(1.0, max(float(length[0, b]), 1e-4 * self.figure_height), 1.0),
                              name=f"c{c}b{j}")
            bones.append(bone)
        by_parent: dict[int, list[three.Mesh]] = {}
        for bone, j in zip(bones, self.bone_children[c].tolist()):
            by_parent.setdefault(int(self._clips[c].parents[j]), []).append(bone)
        for parent, kids in by_parent.items():
            joints[parent].children = tuple(kids)
        self.joint_objects.append(list(joints.values()))
        self.bone_objects.append(bones)
        out: list[three.Object3D] = list(joints.values())
        sprite = None
        if has_labels:
            label = self.labels[c]
            texture = three.TextTexture(string=label, size=64, color="#303030", squareTexture=False)
            # TextTexture's canvas is the text's measured width by (size + 2) px; Arial
            # averages ~0.58 em per character.
            aspect = (0.58 * 64 * len(label) + 2) / 66
            text_height = 0.1 * self.figure_height
            sprite = three.Sprite(material=three.SpriteMaterial(map=texture, transparent=True),
                                  position=tuple(self._label_positions(c)[0].tolist()),
                                  scale=(text_height * aspect, text_height, 1.0), name=f"c{c}label")
            out.append(sprite)
        self.label_sprites.append(sprite)
        return out

    def _label_positions(self, c: int) -> np.ndarray:
        """``(F, 3)`` float32 label place of clip ``c`` per frame: above its figure's head."""
        p = self._drawn_positions(c)
        centre = p.mean(axis=1)
        centre[:, 1] = p[..., 1].max(axis=1) + 0.15 * self.figure_height
        return centre.astype(np.float32)

    def _track_data(self, c: int) -> list[tuple[type, str, np.ndarray, np.ndarray]]:
        """``(track class, name, times, values)`` of clip ``c``'s tracks (float32, flat values);
        sets the constant length of every bone without a scale track."""
        pos = self.positions[c]
        times = key_times(self.frame_map[:, c], len(pos))
        data: list[tuple[type, str, np.ndarray, np.ndarray]] = [
            (three.VectorKeyframeTrack, f"c{c}j{j}.position", times, np.ascontiguousarray(pos[:, j]).reshape(-1))
            for j in self.drawn_joints[c].tolist()
        ]
        _, _, quat, length = bone_transforms(pos, self._clips[c].parents, self.bone_children[c])
        shortest = 1e-4 * self.figure_height          # keeps zero-length bones non-degenerate
        varying = np.ptp(length, axis=0) > LENGTH_TOLERANCE * self.figure_height
        typical = np.maximum(np.median(length, axis=0), shortest).tolist()
        for b, j in enumerate(self.bone_children[c].tolist()):
            data.append((three.QuaternionKeyframeTrack, f"c{c}b{j}.quaternion", times,
                         np.ascontiguousarray(quat[:, b]).reshape(-1)))
            if varying[b]:
                scale = np.ones((len(pos), 3), dtype=np.float32)
                scale[:, 1] = np.maximum(length[:, b], shortest)
                data.append((three.VectorKeyframeTrack, f"c{c}b{j}.scale", times, scale.reshape(-1)))
            else:
                self.bone_objects[c][b].scale = (1.0, typical[b], 1.0)
        if self.label_sprites[c] is not None:
            data.append((three.VectorKeyframeTrack, f"c{c}label.position", times,
                         self._label_positions(c).reshape(-1)))
        return data

    def _build_animation(self, c: int, send: bool = True) -> None:
        """Keyframe tracks, AnimationClip and AnimationAction of clip ``c`` (replacing any).

        Tracks of the same names are updated in place: their arrays are float32 and
        contiguous already, so they are sent without traitlets' array validation (~0.6 ms per
        array, most of a redraw for a 25-joint figure). A three.js action keeps the arrays
        its interpolants were made from, so a new clip and action always follow.

        ``send=False`` (an edit while paused): only the kernel's copies of the tracks are
        updated and the clip is marked unsent; :meth:`_send_tracks` sends them, a new clip
        and action when Play next starts. Rebuilding them in the browser costs ~200 ms of
        its time under software GL (~45 track arrays, then a new AnimationClip and
        AnimationAction whose models wait for every track), most of a slider redraw."""
        data = self._track_data(c)
        old = {t.name: t for t in self.tracks[c]}
        if not send and self.actions[c] is not None and [name for _, name, _, _ in data] == list(old):
            for track, (_, _, times, values) in zip(self.tracks[c], data):
                track._trait_values["times"], track._trait_values["values"] = times, values
            self._unsent_tracks.add(c)
            return
        tracks: list[three.KeyframeTrack] = []
        for cls, name, times, values in data:
            track = old.get(name)
            if track is None:
                track = cls(name=name, times=times, values=values, interpolation="InterpolateDiscrete")
            else:
                track._trait_values["times"], track._trait_values["values"] = times, values
                track.send_state(["times", "values"])
            tracks.append(track)
        self.tracks[c] = tracks
        self._unsent_tracks.discard(c)
        self._track_targets[c] = self._targets(c, tracks)
        self.actions[c] = self._new_action(self.actions[c], self.mixers[c], f"clip{c}", tracks)
        if c == 0:
            self.actions[c].observe(self._on_browser_time, names="time")
        self.animation_clips[c] = self.actions[c].clip

    def _targets(self, c: int, tracks: list[three.KeyframeTrack]) -> list[tuple[three.Object3D, str]]:
        """``(object, property)`` each of clip ``c``'s tracks animates (track names are
        ``"<object name>.<property>"``)."""
        by_name = {obj.name: obj for obj in [*self.joint_objects[c], *self.bone_objects[c]]}
        sprite = self.label_sprites[c]
        if sprite is not None:
            by_name[sprite.name] = sprite
        out = []
        for track in tracks:
            name, _, prop = track.name.rpartition(".")
            out.append((by_name[name], prop))
        return out

    def _send_tracks(self) -> None:
        """Send the browser every clip's tracks the kernel updated without sending, then a
        new AnimationClip and AnimationAction of them (before Play starts)."""
        for c in sorted(self._unsent_tracks):
            for track in self.tracks[c]:
                track.send_state(["times", "values"])
            self.actions[c] = self._new_action(self.actions[c], self.mixers[c], f"clip{c}", self.tracks[c])
            if c == 0:
                self.actions[c].observe(self._on_browser_time, names="time")
            self.animation_clips[c] = self.actions[c].clip
        self._unsent_tracks.clear()

    def _pose_objects(self, c: int, i: int) -> None:
        """Put clip ``c``'s objects where its (kernel-side) tracks put them at timeline frame
        ``i``, one message per object whose pose changed since the last call (an elbow edit
        moves the forearm and hand only) and no mixer update: the paused pose of a clip
        whose browser tracks are stale. Its action stays paused, so no mixer overwrites the
        pose until Play, which sends the tracks first."""
        k = int(self.frame_map[min(i, len(self.frame_map) - 1), c])
        objects = self._track_targets[c]
        pose: dict[int, dict[str, tuple[float, ...]]] = {}
        for track, (obj, prop) in zip(self.tracks[c], objects):
            values = np.asarray(track._trait_values["values"])
            width = len(values) // len(track._trait_values["times"])
            pose.setdefault(id(obj), {})[prop] = tuple(values[k * width:(k + 1) * width].tolist())
        sent = self._sent_pose[c] or {}
        by_id = {id(obj): obj for obj, _ in objects}
        for key, props in pose.items():
            changed = {name: v for name, v in props.items() if sent.get(key, {}).get(name) != v}
            if changed:
                obj = by_id[key]
                obj._trait_values.update(changed)
                obj.send_state(list(changed))
        self._sent_pose[c] = pose

    def _new_action(self, old_action: three.AnimationAction | None, mixer: three.AnimationMixer, name: str,
                    tracks: list[three.KeyframeTrack]) -> three.AnimationAction:
        """A paused action (``timeScale`` 0) of a new AnimationClip of ``tracks``, at the
        slider's frame; the old action stopped (its bindings would blend with the new one's).

        The clip lasts the whole timeline, ``len(frame_map)`` frames, so that while playing
        the last timeline frame shows for one frame time before the loop starts over."""
        if old_action is not None:
            old_action.unobserve_all()
            old_action.stop()
        clip = three.AnimationClip(name=name, duration=float(len(self.frame_map)), tracks=tracks)
        return three.AnimationAction(mixer, clip, self.scene, timeScale=0.0,
                                     time=float(self.slider.value) if hasattr(self, "slider") else 0.0)

    def _follow_shift(self) -> np.ndarray:
        """``(T, 3)`` horizontal move of the figures' mean root from timeline frame 0."""
        roots = np.stack([self._drawn_positions(c)[self.frame_map[:, c]].mean(axis=1)
                          for c in range(len(self.positions))]).mean(axis=0)
        shift = roots - roots[0]
        shift[:, 1] = 0.0
        return shift

    def _build_camera_animation(self) -> None:
        """The follow-root camera: a position track at every timeline frame, far enough that
        every figure fits the view at every frame while the camera moves with the root."""
        shift = self._follow_shift()
        points = []
        for c in range(len(self.positions)):
            p = self._drawn_positions(c)[self.frame_map[:, c]] - shift[:, None, :]
            lo, hi = p.min(axis=1), p.max(axis=1)
            hi[:, 1] += 0.35 * self.figure_height if any(s is not None for s in self.label_sprites) else 0.0
            points.append(np.stack([np.stack([np.where(m & 1, hi[:, 0], lo[:, 0]), np.where(m & 2, hi[:, 1], lo[:, 1]),
                                              np.where(m & 4, hi[:, 2], lo[:, 2])], axis=-1) for m in range(8)]))
        points_all = np.concatenate([p.reshape(-1, 3) for p in points])
        lo, hi = points_all.min(axis=0), points_all.max(axis=0)
        self.follow_target = 0.5 * (lo + hi)
        distance = fit_distance(points_all, self.follow_target, self._view_direction, self.camera.fov,
                                self.camera.aspect)
        self.follow_eye = self.follow_target + distance * self._view_direction
        eyes = np.ascontiguousarray((self.follow_eye + shift).astype(np.float32)).reshape(-1)
        times = np.arange(len(shift), dtype=np.float32)
        track = getattr(self, "camera_track", None)
        if track is None:
            self.camera_track = three.VectorKeyframeTrack(name="camera.position", times=times, values=eyes,
                                                          interpolation="InterpolateDiscrete")
        else:
            track._trait_values["times"], track._trait_values["values"] = times, eyes
            track.send_state(["times", "values"])
        self._camera_stale = False
        self.camera_action = self._new_action(getattr(self, "camera_action", None), self._camera_mixer,
                                              "follow", [self.camera_track])

    # -- the contract ------------------------------------------------------------------------
    def set_frame(self, i: int) -> None:
        """Show timeline frame ``i`` (0 .. ``slider.max``); moves the slider too."""
        i = int(i)
        if not 0 <= i < len(self.frame_map):
            raise OutOfRangeError(f"frame {i} out of range 0..{len(self.frame_map) - 1}")
        if self.slider.value != i:
            self.slider.value = i  # the observer draws it
        else:
            self._draw(i)

    def set_clip_positions(self, c: int, positions: np.ndarray) -> None:
        """Replace clip ``c``'s frames and redraw the current frame.

        positions: ``(F, J, 3)`` in that clip's own units and up axis (what
        ``Motion.global_positions()`` gives), the same joints and parents; ``F`` may differ
        from before (the timeline and slider follow). The clip keeps its place in the
        layout, its drawn joints and bones, colours and highlight.
        """
        c = self._clip_index(c)
        clip = self._clips[c]
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != clip.positions.shape[1:] or len(pos) < 1:
            raise MotionError(f"set_clip_positions({c}): positions must have shape (frames, "
                              f"{clip.positions.shape[1]}, 3), got {pos.shape}")
        if not np.all(np.isfinite(pos)):
            frame = int(np.flatnonzero(~np.isfinite(pos).all(axis=(1, 2)))[0])
            raise MotionError(f"set_clip_positions({c}): positions contain NaN/inf (first at frame {frame})")
        clip.positions = pos
        self.positions[c] = (to_y_up(pos, clip.up) * clip.unit_scale + self.offsets[c]).astype(np.float32)
        self.timeline_fps, self.frame_map = timeline([len(p) for p in self.positions], [k.fps for k in self._clips])
        last = len(self.frame_map) - 1
        frame = min(int(self.slider.value), last)
        with self.hold_trait_notifications():
            for w in (self.slider, self.play):
                if w.value > last:
                    w.value = last
                w.max = last
        self._build_animation(c, send=bool(self.play.playing))
        # the follow-root camera is rebuilt when it is next switched on (~2 ms saved here)
        self._camera_stale = True
        if self.follow.value:
            self._build_camera_animation()
        if self.play.playing:
            self._start_actions(frame)
        else:
            self._draw(frame)

    def highlight_joint(self, c: int, joint: int | None) -> None:
        """Mark joint ``joint`` (index into clip ``c``'s joints) with a larger yellow sphere
        that moves with it; ``None`` clears the mark."""
        c = self._clip_index(c)
        marker = self._marker
        for objects in self.joint_objects:
            for obj in objects:
                if marker in obj.children:
                    obj.children = tuple(k for k in obj.children if k is not marker)
        if joint is None:
            self.highlighted = None
            return
        j = int(joint)
        n = self._clips[c].positions.shape[1]
        if not 0 <= j < n:
            raise OutOfRangeError(f"highlight_joint({c}, {j}): joint out of range 0..{n - 1}")
        drawn = self.drawn_joints[c].tolist()
        if j not in drawn:
            raise DisplayError(f"highlight_joint({c}, {j}): joint {self._joint_name(c, j)} is not drawn "
                               "(no rigid bone joins it to the figure)")
        obj = self.joint_objects[c][drawn.index(j)]
        obj.children = (*obj.children, marker)
        self.highlighted = (c, j)

    # -- per-frame update ------------------------------------------------------------------
    def _live_actions(self) -> list[three.AnimationAction]:
        return [*self.actions, *([self.camera_action] if self.follow.value else [])]

    def _on_slider(self, change: dict) -> None:
        i = int(change["new"])
        if self.play.playing:            # the browser draws; only the readout follows
            self._shown = self.frame_map[min(i, len(self.frame_map) - 1)].copy()
            self.time_label.value = self._time_text(i)
        else:
            self._draw(i)

    def _on_playing(self, change: dict) -> None:
        if change["new"]:
            start = int(self.slider.value)
            if start >= len(self.frame_map) - 1 and not self.play.repeat:
                start = 0               # Play starts over from the end, as ipywidgets.Play does
            self._start_actions(start)
            return
        for action in self._live_actions():
            action.pause()               # the browser sends back the time it paused at
        if self.renderer._view_count:
            # _on_browser_time moves the slider to the drawn frame; until its echo arrives
            # the kernel's copy of the time is a value no echo equals, so the echo is seen.
            self._catching_up = True
            self.actions[0]._trait_values["time"] = -1.0
        else:
            self._draw(int(self.slider.value))

    def _start_actions(self, start: int) -> None:
        """Run every live action from timeline frame ``start`` on the browser's clock: time
        advances ``timeline_fps`` frames a second; the loop repeats if Play does, else the
        last frame holds."""
        self._catching_up = False
        self._send_tracks()
        self._sent_pose = [None] * len(self.actions)      # the mixers move the objects
        loop = "LoopRepeat" if self.play.repeat else "LoopOnce"
        for action in self._live_actions():
            _send(action, timeScale=float(self.timeline_fps), time=float(start), loop=loop,
                  clampWhenFinished=True)
            action.play()

    def _on_repeat(self, change: dict) -> None:
        if self.play.playing:
            for action in self._live_actions():
                _send(action, loop="LoopRepeat" if change["new"] else "LoopOnce")

    def _on_browser_time(self, change: dict) -> None:
        """The time clip 0's action paused at, sent by the browser: show that frame (the
        slider, ticked by Play, may trail the drawn pose under load).

        Only the pause's report counts (``paused`` true in the same message): when the
        kernel lags behind the browser (a loaded machine, measured in CI) the report of
        Play's start, with the start time and ``paused`` false, can arrive after the kernel
        has already sent the pause, and taking it would snap the figure back to the start."""
        if not self._catching_up or self.play.playing or not self.actions[0].paused:
            return
        self._catching_up = False
        last = len(self.frame_map) - 1
        i = min(max(int(np.floor(float(change["new"]) + 1e-6)), 0), last)
        if self.slider.value != i:
            self.slider.value = i        # the observer draws it
        else:
            self._draw(i)

    def _draw(self, i: int) -> None:
        """Pose timeline frame ``i`` in the browser: each action stopped in time
        (``timeScale`` 0) at ``i`` and one mixer update (``play()`` runs one update and a
        redraw, ``pause()`` stops the loop); a clip whose browser tracks are stale (edited
        while paused) has its objects posed directly instead (:meth:`_pose_objects`)."""
        self._catching_up = False
        for c, action in enumerate(self.actions):
            if c in self._unsent_tracks:
                self._pose_objects(c, i)
                continue
            self._sent_pose[c] = None          # the mixer moves the objects
            _send(action, timeScale=0.0, time=float(i))
            action.play()
            action.pause()
        if self.follow.value:
            _send(self.camera_action, timeScale=0.0, time=float(i))
            self.camera_action.play()
            self.camera_action.pause()
        self._shown = self.frame_map[i].copy()
        self.time_label.value = self._time_text(i)

    @property
    def shown_frames(self) -> list[int]:
        """Frame of each clip at the slider's timeline frame."""
        return self._shown.tolist()

    def track_values(self, c: int, i: int) -> dict[str, np.ndarray]:
        """What clip ``c``'s tracks give at timeline frame ``i`` (discrete: the last key at or
        before ``i``): ``{track name: value (3,) or (4,)}`` float32, e.g. ``"c0j3.position"``."""
        out = {}
        for track in self.tracks[c]:
            times = np.asarray(track.times)
            k = max(int(np.searchsorted(times, i, side="right")) - 1, 0)
            values = np.asarray(track.values).reshape(len(times), -1)
            out[track.name] = values[k]
        return out

    def _drawn_positions(self, c: int) -> np.ndarray:
        """``(F, K, 3)`` display positions of clip ``c``'s drawn joints."""
        return self.positions[c][:, self.drawn_joints[c]]

    def _clip_index(self, c: int) -> int:
        c = int(c)
        if not 0 <= c < len(self._clips):
            raise OutOfRangeError(f"clip {c} out of range 0..{len(self._clips) - 1}")
        return c

    def _joint_name(self, c: int, j: int) -> str:
        names = self._clips[c].joint_names
        return f"{j} ({names[j]})" if names else str(j)

    def _time_text(self, i: int) -> str:
        """``"t 1.40 s · frame 42 / 59"`` (one clip) or ``"t 1.40 s · walk 42 / 59 · punch
        168 / 240"``: the timeline time and each clip's frame of its last frame."""
        frames = self.frame_map[min(i, len(self.frame_map) - 1)].tolist()
        lasts = [len(p) - 1 for p in self.positions]
        if len(frames) == 1:
            clips = f"frame {frames[0]} / {lasts[0]}"
        else:
            clips = " · ".join(f"{label} {f} / {n}" for label, f, n in zip(self.labels, frames, lasts))
        return f"t {i / self.timeline_fps:.2f} s · {clips}"

    # -- camera ------------------------------------------------------------------------------
    def _place_camera(self, following: bool) -> None:
        i = int(self.slider.value)
        eye = self.follow_eye + self._follow_shift()[min(i, len(self.frame_map) - 1)] if following else self.eye
        target = eye - (self.follow_eye - self.follow_target if following else self.eye - self.target)
        self.camera.position = tuple(eye.tolist())
        self.camera.quaternion = tuple(look_at_quaternion(eye, target, np.array([0.0, 1.0, 0.0])).tolist())
        self.controls.target = tuple(target.tolist())

    def _on_follow(self, change: dict) -> None:
        if change["new"]:
            if self._camera_stale:
                self._build_camera_animation()
            if self.play.playing:       # figures and camera restart together from the slider
                self._start_actions(int(self.slider.value))
            else:
                self._draw(int(self.slider.value))
        else:
            self.camera_action.stop()
        self._place_camera(bool(change["new"]))

    def _fit_view(self, fov: float, aspect: float) -> float:
        """Set ``target`` (the centre of every drawn joint's box over every frame) and ``eye``
        (along the view direction, just far enough for that box, and the labels above it,
        to fit the view); returns the distance."""
        points = np.concatenate([self._drawn_positions(c).reshape(-1, 3) for c in range(len(self.positions))])
        lo, hi = points.min(axis=0).astype(float), points.max(axis=0).astype(float)
        self.target = 0.5 * (lo + hi)
        top = hi[1] + (0.35 * self.figure_height if self._has_labels else 0.0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], top) for z in (lo[2], hi[2])])
        distance = fit_distance(corners, self.target, self._view_direction, fov, aspect)
        self.eye = self.target + distance * self._view_direction
        return distance

    def reset_view(self) -> None:
        """Put the camera where it frames every figure as they are now (after orbiting, or
        after :meth:`set_clip_positions` moved a figure), following the root or not."""
        if not self.follow.value:
            self._fit_view(self.camera.fov, self.camera.aspect)
        self._place_camera(bool(self.follow.value))
        self.point_camera()

    def point_camera(self) -> None:
        """Point the camera at the figures' centre (``camera.lookAt`` in the browser)."""
        self.camera.lookAt(tuple(self.controls.target))

    def _on_view_count(self, change: dict) -> None:
        if change["new"]:
            self.point_camera()
            self._draw(int(self.slider.value))     # activates the actions in the new view


def _per_clip(value: Any, n: int, name: str, scalar_types: tuple[type, ...]) -> list[Any]:
    if value is None or isinstance(value, scalar_types):
        return [value] * n
    values = list(value)
    if len(values) != n:
        raise DisplayError(f"play(): {n} clips but {len(values)} {name}")
    return values


def play(
    *motions: Any,
    positions: np.ndarray | Sequence[np.ndarray] | None = None,
    parents: np.ndarray | Sequence[np.ndarray] | None = None,
    fps: float | Sequence[float] | None = None,
    up: str | Sequence[str | None] | None = None,
    unit_scale: float | Sequence[float | None] | None = None,
    body_map: BodyMap | Sequence[BodyMap | None] | None = None,
    labels: Sequence[str] | None = None,
    follow_root: bool = False,
    width: int = 640,
    height: int = 400,
) -> Player:
    """A 3D player widget for one or several clips (display it, or let it be the cell's value).

    motions: Motion-like objects (``global_positions() -> (F, J, 3)``, ``parents (J,)``,
        ``fps``; ``joint_names`` for colours and body maps, ``source`` names the clip).
    positions: raw ``(F, J, 3)`` joint positions (or a list of them), with ``parents`` ``(J,)``
        int (-1 for roots; one array for all, or one per clip) and ``fps`` (one or per clip).
    up, unit_scale: the inputs' up axis ("x", "y" or "z") and metres per file unit (e.g.
        0.01 for cm), one for all clips or one per clip (Motion objects first, then
        positions= arrays; None entries inferred). Default: from each clip's body map, so
        every clip is shown in metres and stands at its true size (module docstring).
    body_map: a :class:`~workbench.core.body.BodyMap` (or one per clip) to read the clips
        by (roles colour arms, legs and trunk; its up and unit apply); default inferred.
    labels: one name per clip, drawn above each clip when there are several (or when given).
    follow_root: start with the camera following the figures' root (the "follow" button).
    width, height: renderer size in pixels.

    Several clips are laid out left to right along X, apart over their whole trajectories,
    their timelines mapped onto one slider (see the module docstring). Returns a ``Player``
    (an ``ipywidgets.VBox``).
    """
    clips = _gather_clips(motions, positions, parents, fps, labels)
    n = len(clips)
    ups = _per_clip(up, n, "up axes", (str,))
    scales = _per_clip(unit_scale, n, "unit_scales", (int, float, np.number))
    maps = _per_clip(body_map, n, "body maps", (BodyMap,))
    for clip, clip_up, scale, bm in zip(clips, ups, scales, maps):
        if clip_up is not None and str(clip_up).lower() not in ("x", "y", "z"):
            raise DisplayError(f"play(): up must be 'x', 'y' or 'z', got {clip_up!r} for {clip.label}")
        if scale is not None and not (np.isfinite(float(scale)) and float(scale) > 0):
            raise DisplayError(f"play(): unit_scale must be > 0, got {scale!r} for {clip.label}")
        if bm is None and (clip_up is None or scale is None or clip.joint_names):
            bm = infer_display_body_map(clip.motion, clip.positions, clip.parents, clip.joint_names)
        clip.body_map = bm
        clip.up = str(clip_up).lower() if clip_up is not None else (bm.up if bm is not None else "y")
        clip.unit_scale = float(scale) if scale is not None else (bm.unit_to_metres if bm is not None else 1.0)
    return Player(clips, show_labels=True if labels is not None else None, width=width, height=height,
                  follow_root=follow_root)


_DESCRIPTION_FRAMES = re.compile(r"frames (\d+)\.\.(\d+)$")


def hit_excerpt(db: Any, hit: Any) -> tuple[str, int, int]:
    """``(clip_id, start, end)`` of a hit: a row of ``db.search(...)`` (a Series, dict or
    named tuple with ``clip_id``, ``start_frame``, ``end_frame``; NATIVE frames, inclusive),
    checked against the clip's frames."""
    from ..core.geometry import excerpt_bounds

    try:
        get = hit.get if hasattr(hit, "get") else (lambda k: getattr(hit, k))
        clip_id, start, end = str(get("clip_id")), get("start_frame"), get("end_frame")
    except (AttributeError, KeyError):
        raise DisplayError("play_hit(): a hit is a row of db.search(...) with clip_id, start_frame and "
                           "end_frame (native frames)") from None
    if start is None or end is None:
        raise DisplayError(f"play_hit(): hit of {clip_id!r} lacks start_frame/end_frame")
    s, e = excerpt_bounds(int(start), int(end), int(db.clip(clip_id)["frames"]), what=f"hit in clip {clip_id!r}")
    return clip_id, s, e


def query_excerpt(db: Any, query: Any, query_frames: tuple[int, int] | None = None) -> tuple[Any, str]:
    """``(motion, label)`` of what was searched, cut to the frames it was made from: a Motion
    (whole, or ``query_frames``), a clip id with ``query_frames`` (native, inclusive), or a
    query made by ``db.query_from_clip`` (its clip cut to the native frames read from its
    description ``"<clip> frames s..e"``, or to ``query_frames``)."""
    from ..core.geometry import excerpt_bounds

    if isinstance(query, Motion) or callable(getattr(query, "global_positions", None)):
        if query_frames is None:
            return query, "query"
        qs, qe = excerpt_bounds(*query_frames, len(query.global_positions()), what="query")
        return query.slice(qs, qe + 1), f"query {qs}..{qe}"
    q_clip = query if isinstance(query, str) else getattr(query, "clip_id", None)
    if not q_clip:
        raise DisplayError("play_hit(): query must be a Motion, a clip id or a query made from a "
                           f"database clip (db.query_from_clip); got {type(query).__name__}")
    frames: tuple[int | None, int | None] = (None, None)
    if query_frames is not None:
        frames = query_frames
    elif found := _DESCRIPTION_FRAMES.search(str(getattr(query, "description", ""))):
        frames = (int(found.group(1)), int(found.group(2)))
    q_full = db.motion(q_clip)
    qs, qe = excerpt_bounds(frames[0], frames[1], q_full.n_frames, what=f"query clip {q_clip!r}")
    return q_full.slice(qs, qe + 1), f"query {Path(q_clip).name} {qs}..{qe}"


def play_hit(db: Any, hit: Any, query: Any = None, *, query_frames: tuple[int, int] | None = None,
             **kwargs: Any) -> Player:
    """A retrieved hit played beside its query, both starting at timeline frame 0.

    db: the :class:`~workbench.database.db.MotionDatabase` searched. hit: one row of
    ``db.search(...)`` (``clip_id``, ``start_frame``, ``end_frame``: native frames,
    inclusive); the hit's clip is cut to those frames, so its ``start_frame`` shows at
    timeline frame 0. query: what was searched -- a Motion (shown from its frame 0), a
    query made by ``db.query_from_clip`` (its clip cut to the native frames it was made
    from, read from its description ``"<clip> frames s..e"``, or ``query_frames``), a clip
    id with ``query_frames=(start, end)`` (native, inclusive), or None (the hit alone).
    kwargs: passed to :func:`play` (``labels=`` replaces "query ..." / "hit ...").
    """
    clip_id, s, e = hit_excerpt(db, hit)
    motions = []
    labels = []
    if query is not None:
        q_motion, q_label = query_excerpt(db, query, query_frames)
        motions.append(q_motion)
        labels.append(q_label)
    motions.append(db.motion(clip_id).slice(s, e + 1))
    labels.append(f"hit {Path(clip_id).name} {s}..{e}")
    kwargs.setdefault("labels", labels)
    return play(*motions, **kwargs)
