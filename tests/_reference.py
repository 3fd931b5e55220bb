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
