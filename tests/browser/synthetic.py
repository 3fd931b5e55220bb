"""A synthetic walking stick figure (20 joints, Y-up, metres) for player tests.

Self-contained (numpy only) so that its source can be pasted into a test notebook.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WALKER_JOINTS: tuple[str, ...] = (
    "Hips", "Spine", "Chest", "Neck", "Head", "HeadTop",
    "LeftShoulder", "LeftElbow", "LeftWrist",
    "RightShoulder", "RightElbow", "RightWrist",
    "LeftHip", "LeftKnee", "LeftAnkle", "LeftToes",
    "RightHip", "RightKnee", "RightAnkle", "RightToes",
)
WALKER_PARENTS = np.array([-1, 0, 1, 2, 3, 4, 2, 6, 7, 2, 9, 10, 0, 12, 13, 14, 0, 16, 17, 18])


def walking_figure(n_frames: int = 60, fps: float = 30.0, stride_hz: float = 1.0, speed: float = 1.2) -> np.ndarray:
    """Joint positions ``(n_frames, 20, 3)`` float64 of a figure walking along +X, Y-up, metres.

    One gait cycle per ``1 / stride_hz`` s: thighs swing +-0.45 rad about Z (left and right in
    antiphase), knees bend on the swing phase, arms swing against the legs, the pelvis bobs
    2 cm and moves forward at ``speed`` m/s (0: on the spot). Joint order is ``WALKER_JOINTS``.
    """
    t = np.arange(n_frames) / fps
    phase = 2 * np.pi * stride_hz * t
    pos = np.zeros((n_frames, len(WALKER_JOINTS), 3))
    root = np.stack([speed * t, 0.95 + 0.02 * np.cos(2 * phase), np.zeros_like(t)], axis=-1)

    def down(angle: np.ndarray, length: float) -> np.ndarray:
        # A segment hanging from its joint, swung forward (+X) by ``angle`` radians.
        return length * np.stack([np.sin(angle), -np.cos(angle), np.zeros_like(angle)], axis=-1)

    up = np.array([0.0, 1.0, 0.0])
    side = np.array([0.0, 0.0, -1.0])  # -Z is the left of a figure walking along +X (Y up, right-handed)
    pos[:, 0] = root
    pos[:, 1] = root + 0.15 * up
    pos[:, 2] = root + 0.38 * up
    pos[:, 3] = root + 0.55 * up
    pos[:, 4] = root + 0.65 * up
    pos[:, 5] = root + 0.80 * up
    for sign, (shoulder, elbow, wrist), (hip, knee, ankle, toes), offset in (
        (1.0, (6, 7, 8), (12, 13, 14, 15), 0.0),
        (-1.0, (9, 10, 11), (16, 17, 18, 19), np.pi),
    ):
        swing = phase + offset
        pos[:, shoulder] = pos[:, 2] + 0.18 * sign * side + 0.1 * up
        arm = -0.35 * np.sin(swing)
        pos[:, elbow] = pos[:, shoulder] + down(arm, 0.28)
        pos[:, wrist] = pos[:, elbow] + down(arm + 0.35, 0.25)
        pos[:, hip] = root + 0.10 * sign * side
        thigh = 0.45 * np.sin(swing)
        shank = thigh - 0.7 * np.clip(np.cos(swing), 0.0, None)
        pos[:, knee] = pos[:, hip] + down(thigh, 0.45)
        pos[:, ankle] = pos[:, knee] + down(shank, 0.43)
        pos[:, toes] = pos[:, ankle] + np.array([0.14, -0.05, 0.0])
    return pos


def facing_figure(n_frames: int = 60, fps: float = 30.0, heading_deg: float = 0.0, speed: float = 1.2) -> np.ndarray:
    """:func:`walking_figure` turned to walk along +Z (its left at +X; towards the player's
    camera in front when it covers less than ``workbench.viz.player.TRAVEL_MIN_M``, else the
    camera looks from the side) and then ``heading_deg`` about +Y (180: walking away)."""
    walk = walking_figure(n_frames, fps, speed=speed)
    toward_z = np.stack([-walk[..., 2], walk[..., 1], walk[..., 0]], axis=-1)   # -90 deg about +Y
    a = np.radians(heading_deg)
    x, z = toward_z[..., 0], toward_z[..., 2]
    return np.stack([np.cos(a) * x + np.sin(a) * z, toward_z[..., 1], -np.sin(a) * x + np.cos(a) * z], axis=-1)


@dataclass
class FakeMotion:
    """The part of ``workbench.Motion`` the player reads (duck typing)."""

    positions: np.ndarray
    parents: np.ndarray = field(default_factory=lambda: WALKER_PARENTS.copy())
    fps: float = 30.0
    joint_names: list[str] = field(default_factory=lambda: list(WALKER_JOINTS))
    source: str | None = None

    def global_positions(self) -> np.ndarray:
        return self.positions
