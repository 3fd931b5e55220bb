"""Naturalness metrics of a motion (for assemblies, against their sources' levels).

All positions are Y-up metres (through the motion's :class:`~workbench.core.body.BodyMap`),
at the motion's native frame rate:

* ``foot_skate_m_s``: mean horizontal speed of the ankles and toes on frames where they are
  in contact (within ``contact_m`` of the ground);
* ``penetration_m``: mean over frames of how far the lowest joint is below the ground
  (0 when above); ``max_penetration_m`` its maximum;
* ``jerk_m_s3``: mean norm of the third time derivative of the positions of ``joints``
  (default: all), finite differences;
* ``border_jump_deg``: largest rotation between consecutive frames of ``joints`` at the
  given segment ``borders`` (frame ``b - 1`` to ``b``); ``max_step_deg``: the same over all
  frames (the level a border jump is judged against);
* ``limit_violation``: fraction of (frame, joint, axis) Euler angles of ``joints`` outside
  ``limits`` (e.g. :func:`joint_ranges` of the database's clips on this rig).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..core.body import BodyMap
from ..core.motion import Motion
from ..errors import MotionError

CONTACT_M = 0.05


def frame_steps_deg(motion: Motion, joints: np.ndarray | None = None) -> np.ndarray:
    """Rotation angle (degrees) between consecutive frames' local rotations ``(F - 1, J')``."""
    q = motion.rotations if joints is None else motion.rotations[:, np.asarray(joints, dtype=np.int64)]
    dot = np.abs(np.sum(q[1:] * q[:-1], axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def wrapped_degrees(angles: np.ndarray) -> np.ndarray:
    """Angles in degrees wrapped to ``[-180, 180)``."""
    return (np.asarray(angles) + 180.0) % 360.0 - 180.0


def joint_ranges(motions: Iterable[Motion]) -> np.ndarray:
    """Per joint and axis the range of the (wrapped) Euler angles seen ``(J, 3, 2)`` (min, max)
    over motions of one rig (e.g. every database clip of the rig)."""
    lows, highs = [], []
    for m in motions:
        e = wrapped_degrees(m.euler_angles())
        lows.append(e.min(axis=0))
        highs.append(e.max(axis=0))
    if not lows:
        raise MotionError("joint_ranges: no motions")
    return np.stack([np.min(lows, axis=0), np.max(highs, axis=0)], axis=-1)


def naturalness(motion: Motion, body_map: BodyMap | None = None, *, joints: Sequence[int] | None = None,
                borders: Sequence[int] | None = None, limits: np.ndarray | None = None,
                ground: float | None = None, contact_m: float = CONTACT_M) -> pd.Series:
    """The naturalness metrics of the module doc as a Series.

    Args:
        motion: any motion.
        body_map: its body map (default: :func:`workbench.retrieval.query.infer_body_map`).
        joints: joint indices whose jerk, steps and limits are measured (default: all).
        borders: frames where segments meet (``border_jump_deg`` is NaN without them).
        limits: ``(J, 3, 2)`` angle ranges of the rig (``limit_violation`` NaN without).
        ground: ground height in metres (default: the lowest foot height of the motion,
            its 2nd percentile over frames, so one bad frame does not set the floor).
        contact_m: a foot closer to the ground than this is in contact.
    """
    from ..core.roles import ROLE_INDEX

    if body_map is None:
        from ..retrieval.query import infer_body_map

        body_map = infer_body_map(motion)
    pos = body_map.to_y_up_metres(motion.global_positions())
    roles = body_map.joint_indices(motion.joint_names)
    feet = np.unique(roles[[ROLE_INDEX[r] for r in ("l_ankle", "r_ankle", "l_toes", "r_toes")]])
    foot = pos[:, feet]
    if ground is None:
        ground = float(np.percentile(foot[..., 1].min(axis=1), 2))
    fps = motion.fps
    speed = np.linalg.norm(np.diff(foot[..., [0, 2]], axis=0), axis=-1) * fps
    contact = (foot[1:, :, 1] - ground) < contact_m
    depth = np.maximum(ground - pos[..., 1].min(axis=1), 0.0)
    sel = np.arange(motion.n_joints) if joints is None else np.asarray(joints, dtype=np.int64)
    jerk = np.zeros(1)
    if motion.n_frames > 3:
        jerk = np.linalg.norm(np.diff(pos[:, sel], n=3, axis=0), axis=-1) * fps ** 3
    steps = frame_steps_deg(motion, sel) if motion.n_frames > 1 else np.zeros((1, sel.size))
    out: dict[str, Any] = {
        "frames": motion.n_frames,
        "foot_skate_m_s": float(speed[contact].mean()) if contact.any() else 0.0,
        "penetration_m": float(depth.mean()),
        "max_penetration_m": float(depth.max()),
        "jerk_m_s3": float(jerk.mean()),
        "max_step_deg": float(steps.max()),
        "border_jump_deg": np.nan,
        "limit_violation": np.nan,
    }
    if borders is not None and len(borders):
        b = np.asarray(borders, dtype=np.int64)
        b = b[(b >= 1) & (b < motion.n_frames)]
        out["border_jump_deg"] = float(steps[b - 1].max()) if b.size else 0.0
    if limits is not None:
        e = wrapped_degrees(motion.euler_angles()[:, sel])
        lim = np.asarray(limits)[sel]
        outside = (e < lim[None, :, :, 0] - 1e-9) | (e > lim[None, :, :, 1] + 1e-9)
        out["limit_violation"] = float(outside.mean())
    return pd.Series(out, name="naturalness")
