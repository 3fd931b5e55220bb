"""3D skeleton player for Jupyter: pythreejs scene + ipywidgets play/pause and frame slider.

``play(m)`` shows one clip; ``play(walk, punch)`` shows several side by side (offset along X)
under one shared slider. Inputs are duck-typed Motion objects (anything with
``global_positions()``, ``parents``, ``fps`` and optionally ``joint_names``/``source``) or raw
arrays ``positions=(F, J, 3)``, ``parents=(J,)``, ``fps=``.

How it draws: every joint is a small sphere and every bone (parent joint -> child joint) a
thin tube. pythreejs' old three.js (r97) cannot animate vertices in the browser, so the kernel
moves them: per clip, all joint spheres form one ``Mesh`` and all bone tubes another, and a
frame is sent as their vertex arrays (binary buffers, two or three messages per clip). One
pythreejs object per joint would cost one comm message each, ~0.5 ms apiece through the
kernel (measured: ~18 ms a frame for a 20-joint figure, vs ~1 ms this way). Everything that
depends on the frame (joint positions, bone midpoints, rotations, lengths) is precomputed
once as float32, vectorised over frames and bones; a slider change only indexes it and
places the template vertices with one ``einsum``.

Time: the shared slider counts frames of a *timeline* running at the highest clip rate; clip
``c`` shows frame ``floor(i * fps_c / timeline_fps)``, its latest frame at that time, so
clips of different rates stay in sync (a clip that has ended holds its last frame). ``Play``
ticks at most ``MAX_TICK_HZ`` times a second: ``interval = round(1000 * step / timeline_fps)``
ms with ``step = max(1, round(timeline_fps / MAX_TICK_HZ))`` frames per tick, e.g. 30 fps ->
1 frame every 33 ms, 120 fps -> 4 frames every 33 ms, so a high-rate clip still plays in real
time without flooding the kernel (the interval is whole milliseconds: 30 fps plays 1% fast).
The frontend coalesces slider messages while the kernel is busy, so a slow kernel drops
frames rather than lagging behind.

Display coordinates are Y-up (three.js convention); ``up="z"`` inputs are rotated by -90 deg
about X, ``(x, y, z) -> (x, z, -y)``, and everything is multiplied by ``unit_scale``.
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

from ..errors import DisplayError, MotionError, OutOfRangeError, WrongTypeError

MAX_TICK_HZ: float = 30.0
"""Upper bound on Play ticks per second (kernel round trips per second while playing)."""

JOINT_RADIUS: float = 0.022
"""Joint sphere radius as a fraction of the figure height."""
BONE_RADIUS: float = 0.011
"""Bone tube radius as a fraction of the figure height."""
RIGID_TOLERANCE: float = 0.1
"""A bone whose length varies by more than this fraction of the figure height is not drawn."""

LEFT_COLOR = "#2f6fd6"
RIGHT_COLOR = "#d94a3d"
CENTER_COLOR = "#505050"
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
    """Express ``(..., 3)`` points of a ``up``-axis frame ("y" or "z") in Y-up coordinates.

    Z-up is rotated by -90 deg about X: ``(x, y, z) -> (x, z, -y)`` (right-handed, the old
    +Z becomes +Y and the old +Y points away from the default camera, along -Z).
    """
    up = up.lower()
    if up == "y":
        return positions
    if up == "z":
        return np.stack([positions[..., 0], positions[..., 2], -positions[..., 1]], axis=-1)
    raise DisplayError(f"up: expected 'y' or 'z', got {up!r}")


def drawn_parts(positions: np.ndarray, parents: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Which bones and joints to draw: ``(bone_children (B,), joints (K,))`` int64.

    A bone (``child`` -> ``parents[child]``) whose length changes by more than ``tolerance``
    over the clip is no body segment: e.g. Bandai's ``joint_Root`` stays at the world origin
    while ``Hips`` walks 8 m away from it. Such bones are not drawn, nor joints all of whose
    bones are such (a joint without any bone is drawn). positions: ``(F, J, 3)``.
    """
    children = np.flatnonzero(parents >= 0)
    lengths = np.linalg.norm(positions[:, children] - positions[:, parents[children]], axis=-1)
    rigid = children[np.ptp(lengths, axis=0) <= tolerance] if len(children) else children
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
    round(1000 * step / fps)``; e.g. 30 -> (1, 33), 25 -> (1, 40), 120 -> (4, 33).
    """
    if not fps > 0:
        raise DisplayError(f"fps must be > 0, got {fps!r}")
    step = max(1, int(round(fps / max_tick_hz)))
    return step, max(1, int(round(1000.0 * step / fps)))


def side_by_side_offsets(clips: Sequence[np.ndarray], gap: float) -> np.ndarray:
    """X offsets ``(C, 3)`` float64 that put clips' whole-clip bounding boxes next to each other.

    clips: ``(F_c, J_c, 3)`` Y-up positions. Boxes are laid out left to right in argument
    order with ``gap`` between them and the row is centred on X = 0; Y and Z are not moved.
    A single clip is not moved (offset zero).
    """
    offsets = np.zeros((len(clips), 3))
    if len(clips) < 2:
        return offsets
    x_min = np.array([float(c[..., 0].min()) for c in clips])
    x_max = np.array([float(c[..., 0].max()) for c in clips])
    widths = x_max - x_min
    starts = np.concatenate([[0.0], np.cumsum(widths[:-1] + gap)])
    total = starts[-1] + widths[-1]
    offsets[:, 0] = starts - x_min - 0.5 * total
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


def _tiled_faces(faces: np.ndarray, n_vertices: int, copies: int) -> np.ndarray:
    """Index array (uint32, flat) of ``copies`` meshes of ``n_vertices`` vertices each."""
    offsets = n_vertices * np.arange(copies, dtype=np.int64)[:, None, None]
    return (faces[None] + offsets).reshape(-1).astype(np.uint32)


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
        clips.append(_Clip(pos, par, rate, names, Path(source).stem if source else f"clip {k}"))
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


class Player(widgets.VBox):
    """A pythreejs skeleton player (an ``ipywidgets.VBox``: renderer above, controls below).

    Build it with ``play(...)``, which validates the inputs.

    Attributes:
        renderer, scene, camera, controls: the pythreejs objects.
        play: ``ipywidgets.Play`` (``play_link``: jslinked to ``slider``); slider: ``IntSlider`` over timeline
            frames ``0 .. len(frame_map) - 1``; time_label: ``Label`` with time and frames.
        timeline_fps: float; frame_map: ``(T, C)`` int64 clip frame at each timeline frame.
        positions: list of ``(F_c, J_c, 3)`` float32 display positions (Y-up, scaled, offset).
        offsets: ``(C, 3)`` float64 offset added to each clip (side-by-side layout).
        drawn_joints[c]: joints of clip c that are drawn (see ``drawn_parts``);
        joint_mesh[c]: one Mesh of its joint spheres (see ``joint_vertices``);
        bone_mesh[c]: one Mesh of all its bone tubes (``bone_vertices``; None without bones),
            bone b joining joint bone_children[c][b] to its parent.
        shown_frames: the frame of each clip currently drawn.
    """

    def __init__(
        self,
        clips: Sequence[_Clip],
        *,
        show_labels: bool | None = None,
        width: int = 640,
        height: int = 400,
    ) -> None:
        clips = list(clips)
        display = [to_y_up(c.positions, c.up) * c.unit_scale for c in clips]
        # Figure height: median per-frame vertical extent, so one raised arm does not count.
        figure_height = max(
            float(np.median(p[..., 1].max(axis=1) - p[..., 1].min(axis=1))) for p in display
        )
        if figure_height <= 0:  # e.g. a figure lying flat: use its largest extent instead
            figure_height = max(float(np.ptp(p.reshape(-1, 3), axis=0).max()) for p in display) or 1.0
        self.figure_height = figure_height
        parts = [drawn_parts(p, c.parents, RIGID_TOLERANCE * figure_height) for p, c in zip(display, clips)]
        self.bone_children = [bones for bones, _ in parts]
        self.drawn_joints = [joints for _, joints in parts]
        self.offsets = side_by_side_offsets(
            [p[:, joints] for p, joints in zip(display, self.drawn_joints)], gap=0.5 * figure_height
        )
        self.positions = [(p + o).astype(np.float32) for p, o in zip(display, self.offsets)]
        self.timeline_fps, self.frame_map = timeline(
            [len(p) for p in self.positions], [c.fps for c in clips]
        )
        self.labels = [c.label for c in clips]
        self._clip_layout = [(c.parents, c.fps, c.up, c.unit_scale) for c in clips]  # set_clip_positions

        # All per-frame bone placements at once, vectorised over frames and bones.
        self._bone_mid: list[np.ndarray] = []
        self._bone_rot: list[np.ndarray] = []
        self._bone_scale: list[np.ndarray] = []
        min_length = np.float32(1e-4 * figure_height)  # keeps zero-length bones non-degenerate
        for p, clip_c, bones in zip(self.positions, clips, self.bone_children):
            _, mid, quat, length = bone_transforms(p, clip_c.parents, bones)
            scale = np.ones((*length.shape, 3), dtype=np.float32)
            scale[..., 1] = np.maximum(length, min_length)
            rot = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().astype(np.float32)
            self._bone_mid.append(mid)
            self._bone_rot.append(rot.reshape(*length.shape, 3, 3))
            self._bone_scale.append(scale)

        # One mesh of all joint spheres and one of all bone tubes per clip: a frame is then
        # two or three binary array messages per clip instead of one message per object
        # (~0.5 ms each through the kernel's comm, measured).
        self.sphere_vertices, sphere_faces = sphere_mesh(JOINT_RADIUS * figure_height)
        self.tube_vertices, self.tube_normals, tube_faces = tube_mesh(BONE_RADIUS * figure_height)
        sphere_normals = self.sphere_vertices / np.linalg.norm(self.sphere_vertices, axis=1, keepdims=True)
        material = three.MeshLambertMaterial(vertexColors="VertexColors")
        side_rgb = {side: _rgb(color) for side, color in
                    (("left", LEFT_COLOR), ("right", RIGHT_COLOR), ("center", CENTER_COLOR))}
        self.joint_mesh: list[three.Mesh] = []
        self.bone_mesh: list[three.Mesh | None] = []
        self._joint_attr: list[three.BufferAttribute] = []
        self._bone_attr: list[tuple[three.BufferAttribute, three.BufferAttribute] | None] = []
        self._shown = self.frame_map[0].copy()
        for c, clip in enumerate(clips):
            sides = (
                [joint_side(n) for n in clip.joint_names] if clip.joint_names
                else ["center"] * self.positions[c].shape[1]
            )
            colors = np.array([side_rgb[s] for s in sides], dtype=np.float32)  # (J, 3) every joint
            n_joints = len(self.drawn_joints[c])
            f = int(self._shown[c])
            n_sphere = len(self.sphere_vertices)
            position = three.BufferAttribute(array=self.joint_vertices(c, f), normalized=False)
            geometry = three.BufferGeometry(
                index=three.BufferAttribute(array=_tiled_faces(sphere_faces, n_sphere, n_joints), normalized=False),
                attributes={
                    "position": position,
                    "normal": three.BufferAttribute(array=np.tile(sphere_normals, (n_joints, 1)), normalized=False),
                    "color": three.BufferAttribute(
                        array=np.repeat(colors[self.drawn_joints[c]], n_sphere, axis=0), normalized=False
                    ),
                },
            )
            # Vertices move away from the geometry's first bounding sphere: never cull.
            self.joint_mesh.append(three.Mesh(geometry=geometry, material=material, frustumCulled=False))
            self._joint_attr.append(position)
            n_bones = len(self.bone_children[c])
            if n_bones == 0:
                self.bone_mesh.append(None)
                self._bone_attr.append(None)
                continue
            n_tube = len(self.tube_vertices)
            vertices, normals = self.bone_vertices(c, f)
            position = three.BufferAttribute(array=vertices, normalized=False)
            normal = three.BufferAttribute(array=normals, normalized=False)
            geometry = three.BufferGeometry(
                index=three.BufferAttribute(array=_tiled_faces(tube_faces, n_tube, n_bones), normalized=False),
                attributes={
                    "position": position,
                    "normal": normal,
                    "color": three.BufferAttribute(
                        array=np.repeat(colors[self.bone_children[c]], n_tube, axis=0), normalized=False
                    ),
                },
            )
            self.bone_mesh.append(three.Mesh(geometry=geometry, material=material, frustumCulled=False))
            self._bone_attr.append((position, normal))

        # Ground grid under the whole-clip bounding box of every clip.
        all_points = np.concatenate([self._drawn_positions(c).reshape(-1, 3) for c in range(len(clips))])
        lo, hi = all_points.min(axis=0).astype(float), all_points.max(axis=0).astype(float)
        cell = _nice_step(figure_height / 4)
        extent = max(hi[0] - lo[0], hi[2] - lo[2]) + 2 * figure_height
        divisions = int(np.ceil(extent / cell / 2)) * 2
        centre_xz = np.round(0.5 * (lo + hi) / cell) * cell
        grid = three.GridHelper(
            size=divisions * cell,
            divisions=divisions,
            colorCenterLine="#999999",
            colorGrid="#c8c8c8",
            position=(float(centre_xz[0]), float(lo[1]), float(centre_xz[2])),
        )
        self.floor_height = float(lo[1])

        # Sky/ground light shades the figure from above. pythreejs' point and directional
        # lights (r97) log "Error setting state: t.on is not a function" in the browser.
        children: list[three.Object3D] = [
            grid,
            three.AmbientLight(color="#ffffff", intensity=0.35),
            # Its "sky" direction leans toward the default camera so tubes show their roundness.
            three.HemisphereLight(color="#ffffff", groundColor="#505050", intensity=0.8,
                                  position=(0.4, 1.0, 0.8)),
        ]
        children.extend(m for m in self.bone_mesh + self.joint_mesh if m is not None)
        has_labels = show_labels if show_labels is not None else len(clips) > 1
        if has_labels:
            children.extend(self._label_sprites(hi))

        # Camera: in front (+Z), a little to the side and above, just far enough for the
        # bounding box of every frame (and the labels) to fit the view.
        self.target = 0.5 * (lo + hi)
        top = hi[1] + (0.35 * figure_height if has_labels else 0.0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], top) for z in (lo[2], hi[2])])
        fov = 45.0
        aspect = width / height
        direction = np.array([0.45, 0.35, 1.0])
        distance = fit_distance(corners, self.target, direction, fov, aspect)
        eye = self.target + distance * direction / np.linalg.norm(direction)
        self.camera = three.PerspectiveCamera(
            fov=fov,
            aspect=aspect,
            near=distance / 100,
            far=distance * 100,
            position=tuple(eye.tolist()),
            quaternion=tuple(look_at_quaternion(eye, self.target, np.array([0.0, 1.0, 0.0])).tolist()),
            up=(0.0, 1.0, 0.0),
        )
        children.append(self.camera)
        self.scene = three.Scene(children=children, background=BACKGROUND_COLOR)
        self.controls = three.OrbitControls(controlling=self.camera, target=tuple(self.target.tolist()))
        self.renderer = three.Renderer(
            camera=self.camera,
            scene=self.scene,
            controls=[self.controls],
            width=width,
            height=height,
            antialias=True,
        )
        # OrbitControls ignores its target for the first view unless the camera is pointed
        # again once the view exists; _view_count tracks views being created.
        self.renderer._view_count = 0
        self.renderer.observe(self._on_view_count, names="_view_count")

        step, interval = playback_timing(self.timeline_fps)
        last = len(self.frame_map) - 1
        self.play = widgets.Play(value=0, min=0, max=last, step=step, interval=interval, repeat=True,
                                 description="play")
        self.slider = widgets.IntSlider(value=0, min=0, max=last, step=1, description="frame",
                                        continuous_update=True,
                                        layout=widgets.Layout(width=f"{max(width - 320, 200)}px"))
        self.play_link = widgets.jslink((self.play, "value"), (self.slider, "value"))
        self.time_label = widgets.Label(value=self._time_text(0))
        self.slider.observe(self._on_slider, names="value")
        super().__init__(
            children=[self.renderer, widgets.HBox([self.play, self.slider, self.time_label])]
        )

    # -- per-frame update ------------------------------------------------------------------
    def set_frame(self, i: int) -> None:
        """Show timeline frame ``i`` (0 .. ``slider.max``); moves the slider too."""
        i = int(i)
        if not 0 <= i < len(self.frame_map):
            raise OutOfRangeError(f"frame {i} out of range 0..{len(self.frame_map) - 1}")
        if self.slider.value != i:
            self.slider.value = i  # the observer draws it
        else:
            self._draw(i)

    def _on_slider(self, change: dict) -> None:
        self._draw(int(change["new"]))

    def _draw(self, i: int) -> None:
        for c, f in enumerate(self.frame_map[i].tolist()):
            if f == self._shown[c]:
                continue
            self._joint_attr[c].array = self.joint_vertices(c, f)
            bone_attr = self._bone_attr[c]
            if bone_attr is not None:
                position, normal = bone_attr
                position.array, normal.array = self.bone_vertices(c, f)
            self._shown[c] = f
        self.time_label.value = self._time_text(i)

    @property
    def shown_frames(self) -> list[int]:
        """Frame of each clip currently drawn."""
        return self._shown.tolist()

    def joint_vertices(self, c: int, f: int) -> np.ndarray:
        """``(K * V, 3)`` float32 vertices of clip ``c``'s joint spheres at its frame ``f``:
        sphere ``k`` (rows ``k*V .. k*V+V-1``) is ``sphere_vertices`` moved to joint
        ``drawn_joints[c][k]``."""
        centres = self.positions[c][f][self.drawn_joints[c]]
        return (centres[:, None, :] + self.sphere_vertices[None]).reshape(-1, 3)

    def _drawn_positions(self, c: int) -> np.ndarray:
        """``(F, K, 3)`` display positions of clip ``c``'s drawn joints."""
        return self.positions[c][:, self.drawn_joints[c]]

    def bone_vertices(self, c: int, f: int) -> tuple[np.ndarray, np.ndarray]:
        """``(B * V, 3)`` float32 vertices and normals of clip ``c``'s bone tubes at frame ``f``:
        ``tube_vertices`` scaled along Y to the bone length, turned onto the bone and moved to
        its midpoint, so the tube's ``y = -0.5`` ring circles the parent joint and ``y = +0.5``
        the child joint (``bone_children[c][b]``)."""
        rot = self._bone_rot[c][f]
        local = self.tube_vertices[None] * self._bone_scale[c][f][:, None, :]
        vertices = self._bone_mid[c][f][:, None, :] + np.einsum("bij,bvj->bvi", rot, local)
        normals = np.einsum("bij,vj->bvi", rot, self.tube_normals)
        return vertices.reshape(-1, 3).astype(np.float32), normals.reshape(-1, 3).astype(np.float32)

    def _time_text(self, i: int) -> str:
        frames = " ".join(f"{f}" for f in self.frame_map[i].tolist())
        return f"{i / self.timeline_fps:6.2f} s   frame {frames}"

    # -- editing a clip in place (key-frame editor; the player contract's two methods) --------
    def set_clip_positions(self, c: int, positions: np.ndarray) -> None:
        """Replace clip ``c``'s frames and redraw the current frame.

        positions: ``(F, J, 3)`` in the clip's own units and up axis (what
        ``Motion.global_positions()`` gives), the clip's joints (same parents); ``F`` may
        differ from before (the timeline, slider and Play range follow). The side-by-side
        offset, the drawn joints and bones and the camera stay as built.
        """
        parents, fps, up, scale = self._clip_layout[c]
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (len(parents), 3) or len(pos) < 1:
            raise MotionError(f"clip {c}: positions must have shape (frames, {len(parents)}, 3), got {pos.shape}")
        self.positions[c] = (to_y_up(pos, up) * scale + self.offsets[c]).astype(np.float32)
        _, mid, quat, length = bone_transforms(self.positions[c], parents, self.bone_children[c])
        bone_scale = np.ones((*length.shape, 3), dtype=np.float32)
        bone_scale[..., 1] = np.maximum(length, np.float32(1e-4 * self.figure_height))
        self._bone_mid[c], self._bone_scale[c] = mid, bone_scale
        self._bone_rot[c] = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().astype(np.float32).reshape(
            *length.shape, 3, 3)
        old_length = len(self.frame_map)
        self.timeline_fps, self.frame_map = timeline(
            [len(p) for p in self.positions], [layout[1] for layout in self._clip_layout])
        last = len(self.frame_map) - 1
        if len(self.frame_map) != old_length:
            if self.slider.value > last:     # the frame shown no longer exists: show the last
                self._shown[:] = -1
                self.slider.value = last
            self.play.max = self.slider.max = last
        self._shown[c] = -1                  # force this clip's redraw
        self._draw(int(self.slider.value))
        self._place_highlight()

    def highlight_joint(self, c: int, joint: int | None) -> None:
        """Mark joint ``joint`` of clip ``c`` with a larger translucent sphere that follows
        the frame; ``None`` clears the mark."""
        halo = getattr(self, "_halo", None)
        if halo is None:
            radius = 2.2 * JOINT_RADIUS * self.figure_height
            halo = self._halo = three.Mesh(
                geometry=three.SphereGeometry(radius=radius, widthSegments=16, heightSegments=12),
                material=three.MeshLambertMaterial(color="#f2b600", transparent=True, opacity=0.75),
                visible=False,
            )
            self.scene.children = (*self.scene.children, halo)
            self.slider.observe(lambda change: self._place_highlight(), names="value")
        self._highlight = None if joint is None else (int(c), int(joint))
        self._place_highlight()

    def _place_highlight(self) -> None:
        halo, mark = getattr(self, "_halo", None), getattr(self, "_highlight", None)
        if halo is None:
            return
        if mark is None:
            halo.visible = False
            return
        c, joint = mark
        f = int(self.frame_map[min(int(self.slider.value), len(self.frame_map) - 1), c])
        halo.position = tuple(float(x) for x in self.positions[c][f, joint])
        halo.visible = True

    # -- scene helpers -----------------------------------------------------------------------
    def point_camera(self) -> None:
        """Point the camera at the figures' centre (``camera.lookAt`` in the browser)."""
        self.camera.lookAt(tuple(self.target.tolist()))

    def _on_view_count(self, change: dict) -> None:
        if change["new"]:
            self.point_camera()

    def _label_sprites(self, hi: np.ndarray) -> list[three.Sprite]:
        """A text sprite above each clip, no wider than the clip's box plus most of the gap."""
        sprites = []
        gap = 0.5 * self.figure_height  # as in side_by_side_offsets
        for c, label in enumerate(self.labels):
            p = self._drawn_positions(c)
            x_lo, x_hi = float(p[..., 0].min()), float(p[..., 0].max())
            z_centre = 0.5 * float(p[..., 2].min() + p[..., 2].max())
            texture = three.TextTexture(string=label, size=64, color="#303030", squareTexture=False)
            # TextTexture's canvas is the text's measured width by (size + 2) px; Arial
            # averages ~0.58 em per character.
            aspect = (0.58 * 64 * len(label) + 2) / 66
            text_height = min(0.12 * self.figure_height, (x_hi - x_lo + 0.8 * gap) / aspect)
            sprites.append(three.Sprite(
                material=three.SpriteMaterial(map=texture, transparent=True),
                position=(0.5 * (x_lo + x_hi), float(hi[1]) + 0.2 * self.figure_height, z_centre),
                scale=(text_height * aspect, text_height, 1.0),
            ))
        return sprites


def play(
    *motions: Any,
    positions: np.ndarray | Sequence[np.ndarray] | None = None,
    parents: np.ndarray | Sequence[np.ndarray] | None = None,
    fps: float | Sequence[float] | None = None,
    up: str | Sequence[str] = "y",
    unit_scale: float | Sequence[float] = 1.0,
    labels: Sequence[str] | None = None,
    width: int = 640,
    height: int = 400,
) -> Player:
    """A 3D player widget for one or several clips (display it, or let it be the cell's value).

    motions: Motion-like objects (``global_positions() -> (F, J, 3)``, ``parents (J,)``,
        ``fps``; ``joint_names`` colours left/right joints blue/red, ``source`` names the clip).
    positions: raw ``(F, J, 3)`` joint positions (or a list of them), with ``parents`` ``(J,)``
        int (-1 for roots; one array for all, or one per clip) and ``fps`` (one or per clip).
    up: the inputs' up axis, "y" or "z" (Z-up is shown Y-up), one for all clips or one per
        clip (Motion objects first, then positions= arrays). unit_scale: multiplies positions
        (e.g. 0.01 for cm -> m), one or one per clip; sizes of spheres, bones and grid follow
        the figure, so only clips shown together need a common unit.
    labels: one name per clip, drawn above each clip when there are several (or when given).
    width, height: renderer size in pixels.

    Several clips are laid out left to right along X, their timelines mapped onto one slider
    (see the module docstring). Returns a ``Player`` (an ``ipywidgets.VBox``).
    """
    clips = _gather_clips(motions, positions, parents, fps, labels)
    ups = [up] * len(clips) if isinstance(up, str) else list(up)
    scales = ([float(unit_scale)] * len(clips) if isinstance(unit_scale, (int, float, np.number))  # type: ignore[arg-type]
              else [float(x) for x in unit_scale])
    if len(ups) != len(clips) or len(scales) != len(clips):
        raise DisplayError(f"play(): {len(clips)} clips but {len(ups)} up axes and {len(scales)} unit_scales")
    for clip, clip_up, scale in zip(clips, ups, scales):
        if clip_up.lower() not in ("y", "z"):
            raise DisplayError(f"play(): up must be 'y' or 'z', got {clip_up!r} for {clip.label}")
        if not (np.isfinite(scale) and scale > 0):
            raise DisplayError(f"play(): unit_scale must be > 0, got {scale!r} for {clip.label}")
        clip.up, clip.unit_scale = clip_up, float(scale)
    return Player(
        clips,
        show_labels=True if labels is not None else None,
        width=width,
        height=height,
    )
