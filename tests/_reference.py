"""A deliberately simple reference BVH reader and forward kinematics for the tests.

Independent of the package on purpose (no ``workbench`` import, nothing shared with
``workbench/io/bvh.py`` or ``workbench/kinematics.py``): a plain-Python line parser and per
frame, per joint 4x4 homogeneous matrices,

    T_joint = T_parent · Translate(t) · R(c_1) · R(c_2) · ... (rotation channels in file order)

with elementary rotation matrices written out from cos/sin below. ``t`` is the joint's
position channels where it has them (each position channel replaces that component of the
OFFSET) and the OFFSET otherwise. Slow by design: per-frame loops, so callers pass the frames
they want (:func:`sample_frames`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RefJoint:
    name: str
    parent: int
    offset: list[float]
    channels: list[str] = field(default_factory=list)


@dataclass
class RefBVH:
    joints: list[RefJoint]
    frames: int
    frame_time: float
    rows: dict[int, list[float]]      # frame index -> channel values (only the frames asked for)
    n_data_lines: int                 # non-empty lines after "Frame Time"


def parse(text: str, frames_wanted=None) -> RefBVH:
    """Parse BVH text line by line. ``frames_wanted``: iterable of frame indices to keep
    (None keeps all). Braces must be on lines of their own or end a ROOT/JOINT/End Site line."""
    lines = text.splitlines()
    joints: list[RefJoint] = []
    stack: list[int] = []             # open blocks: joint index, or -1 for an End Site
    k = 0
    while k < len(lines):
        words = lines[k].split()
        k += 1
        if not words:
            continue
        key = words[0]
        if key in ("ROOT", "JOINT"):
            name = lines[k - 1].strip()[len(key):].strip()
            if name.endswith("{"):
                name = name[:-1].strip()
            parent = stack[-1] if stack else -1
            joints.append(RefJoint(name, parent, [0.0, 0.0, 0.0]))
            stack.append(len(joints) - 1)
        elif key == "End":
            stack.append(-1)
        elif key == "OFFSET":
            if stack[-1] >= 0:
                joints[stack[-1]].offset = [float(w) for w in words[1:4]]
        elif key == "CHANNELS":
            joints[stack[-1]].channels = words[2:2 + int(words[1])]
        elif key == "}":
            stack.pop()
        elif key == "MOTION":
            break
    frames = None
    frame_time = 0.0
    while k < len(lines):
        line = lines[k].strip()
        k += 1
        if line.startswith("Frames:"):
            frames = int(line.split(":")[1])
        elif line.startswith("Frame Time:"):
            frame_time = float(line.split(":")[1])
            break
    data = [line for line in lines[k:] if line.strip()]
    if not any(j.channels for j in joints):
        data = [""] * frames          # no channels: every frame line is empty (or absent)
    wanted = range(len(data)) if frames_wanted is None else frames_wanted
    rows = {f: [float(w) for w in data[f].split()] for f in wanted}
    return RefBVH(joints, frames, frame_time, rows, len(data))


def translate(t) -> np.ndarray:
    m = np.eye(4)
    m[0, 3], m[1, 3], m[2, 3] = t
    return m


def rotate(axis: str, degrees: float) -> np.ndarray:
    """Right-handed rotation about one coordinate axis, written out."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        r = [[1, 0, 0], [0, c, -s], [0, s, c]]
    elif axis == "Y":
        r = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    elif axis == "Z":
        r = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    else:
        raise ValueError(axis)
    m = np.eye(4)
    m[:3, :3] = r
    return m


def frame_transforms(ref: RefBVH, frame: int) -> list[np.ndarray]:
    """Global 4x4 transform of every joint at ``frame`` (must be in ``ref.rows``)."""
    values = iter(ref.rows[frame])
    out: list[np.ndarray] = []
    for joint in ref.joints:
        t = list(joint.offset)
        rotation = np.eye(4)
        for channel in joint.channels:
            v = next(values)
            axis, kind = channel[0].upper(), channel[1:].lower()
            if kind == "position":
                t["XYZ".index(axis)] = v          # replaces the OFFSET component
            else:
                rotation = rotation @ rotate(axis, v)
        local = translate(t) @ rotation
        out.append(local if joint.parent < 0 else out[joint.parent] @ local)
    return out


def positions(ref: RefBVH, frames) -> np.ndarray:
    """Global joint positions ``(len(frames), J, 3)``."""
    return np.array([[t[:3, 3] for t in frame_transforms(ref, f)] for f in frames])


def rotations(ref: RefBVH, frames) -> np.ndarray:
    """Global joint rotation matrices ``(len(frames), J, 3, 3)``."""
    return np.array([[t[:3, :3] for t in frame_transforms(ref, f)] for f in frames])


def sample_frames(n_frames: int, inner: int = 8) -> list[int]:
    """First, last and ``inner`` evenly spaced frames between them (sorted, unique)."""
    if n_frames <= 0:
        return []
    picks = {0, n_frames - 1}
    picks.update(int(round(x)) for x in np.linspace(0, n_frames - 1, inner + 2)[1:-1])
    return sorted(picks)


# ----------------------------------------------------------------------------------------
# quaternions, written out (w, x, y, z tuples inside; scalar-last (x, y, z, w) at the edges)
# ----------------------------------------------------------------------------------------
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _qconj(a):
    return (a[0], -a[1], -a[2], -a[3])


def _qlog(a):
    """Pure quaternion log of a unit quaternion: (0, axis * half angle)."""
    w = max(-1.0, min(1.0, a[0]))
    v = math.sqrt(a[1] ** 2 + a[2] ** 2 + a[3] ** 2)
    if v < 1e-15:
        return (0.0, 0.0, 0.0, 0.0)
    k = math.atan2(v, w) / v
    return (0.0, a[1] * k, a[2] * k, a[3] * k)


def _qexp(a):
    v = math.sqrt(a[1] ** 2 + a[2] ** 2 + a[3] ** 2)
    if v < 1e-15:
        return (1.0, 0.0, 0.0, 0.0)
    k = math.sin(v) / v
    return (math.cos(v), a[1] * k, a[2] * k, a[3] * k)


def _qpow(a, t):
    lg = _qlog(a)
    return _qexp(tuple(t * c for c in lg))


def _slerp(a, b, t):
    """a (a^-1 b)^t, on the quaternions as given (no hemisphere flip)."""
    return _qmul(a, _qpow(_qmul(_qconj(a), b), t))


def squad(knots_xyzw, at) -> np.ndarray:
    """Shoemake's squad (SIGGRAPH 1985 course notes / 1987) through unit quaternion knots
    ``(F, 4)`` (x, y, z, w) at fractional positions ``at`` -> ``(K, 4)`` (x, y, z, w).

    Knots are first made sign-consistent (q_{i+1} -> -q_{i+1} when the dot product is
    negative); intermediate points s_i = q_i exp(-(log(q_i^-1 q_{i+1}) + log(q_i^-1 q_{i-1})) / 4),
    the end knots repeated; squad = slerp(slerp(q_i, q_{i+1}, h), slerp(s_i, s_{i+1}, h), 2h(1-h)).
    """
    q = [(float(k[3]), float(k[0]), float(k[1]), float(k[2])) for k in knots_xyzw]
    for i in range(1, len(q)):
        if sum(x * y for x, y in zip(q[i - 1], q[i])) < 0:
            q[i] = tuple(-c for c in q[i])
    n = len(q)
    s = []
    for i in range(n):
        prev, nxt = q[max(i - 1, 0)], q[min(i + 1, n - 1)]
        inv = _qconj(q[i])
        a, b = _qlog(_qmul(inv, nxt)), _qlog(_qmul(inv, prev))
        s.append(_qmul(q[i], _qexp(tuple(-(x + y) / 4.0 for x, y in zip(a, b)))))
    out = []
    for p in at:
        p = min(max(float(p), 0.0), n - 1.0)
        i = min(int(math.floor(p)), n - 2)
        h = p - i
        r = _slerp(_slerp(q[i], q[i + 1], h), _slerp(s[i], s[i + 1], h), 2 * h * (1 - h))
        out.append((r[1], r[2], r[3], r[0]))
    return np.array(out)
