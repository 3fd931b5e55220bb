"""Synthetic canonical poses for tests, benchmarks and examples (no mocap file needed).

:func:`synthetic_walk` builds a plausible, fully vectorised walk cycle in canonical
positions (frames, len(ROLES), 3), Y-up, metres, facing +Z at heading 0: legs swing in the
sagittal plane with knee flexion, arms counter-swing with a bent elbow, the pelvis bobs.
With ``hop_m`` the whole body leaves the floor in every step (a run's flight phase).
:func:`synthetic_punches` is a boxer's guard in place with straight punches, right and left
in turn. Both are kinematic sketches, not biomechanics; their purpose is realistic
*relations* (feet alternate in front, hands swing opposite the feet, a punching wrist
reaches far in front of its shoulder) at realistic speeds.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..core.body import ANALYSIS_FPS, ROLE_INDEX, ROLES

__all__ = ["synthetic_punches", "synthetic_walk"]

# Segment lengths, metres (an adult of about 1.75 m).
_FEMUR, _TIBIA, _HUMERUS, _FOREARM = 0.45, 0.42, 0.30, 0.26
_HIP_HALF, _SHOULDER_HALF = 0.09, 0.19


# A standing T-pose facing +Z, in metres (Y-up): humerus 0.30 m, hip width 0.20 m. Unit
# tests build exact poses from it.
T_POSE = {
    "root": (0.0, 1.00, 0.0), "spine": (0.0, 1.10, 0.0), "chest": (0.0, 1.30, 0.0),
    "neck": (0.0, 1.50, 0.0), "head": (0.0, 1.65, 0.0),
    "l_shoulder": (0.2, 1.45, 0.0), "l_elbow": (0.5, 1.45, 0.0), "l_wrist": (0.75, 1.45, 0.0),
    "r_shoulder": (-0.2, 1.45, 0.0), "r_elbow": (-0.5, 1.45, 0.0), "r_wrist": (-0.75, 1.45, 0.0),
    "l_hip": (0.1, 0.95, 0.0), "l_knee": (0.1, 0.50, 0.0), "l_ankle": (0.1, 0.08, 0.0), "l_toes": (0.1, 0.0, 0.15),
    "r_hip": (-0.1, 0.95, 0.0), "r_knee": (-0.1, 0.50, 0.0), "r_ankle": (-0.1, 0.08, 0.0), "r_toes": (-0.1, 0.0, 0.15),
}


def synthetic_walk(
    n_frames: int,
    fps: float = ANALYSIS_FPS,
    *,
    speed: float = 1.3,
    stride_hz: float = 0.9,
    heading_deg: float = 0.0,
    turn_deg_per_s: float = 0.0,
    noise_m: float = 0.0,
    seed: int | None = 0,
    dtype: np.dtype | type = np.float32,
    hop_m: float = 0.0,
) -> np.ndarray:
    """A walk of ``n_frames`` frames in canonical positions.

    Parameters
    ----------
    n_frames : number of frames.
    fps : frame rate, frames per second.
    speed : forward speed of the root, m/s.
    stride_hz : full gait cycles (two steps) per second.
    heading_deg : initial facing, degrees about +Y (0 = facing +Z, 90 = facing +X).
    turn_deg_per_s : heading change rate, degrees per second (a curved path).
    noise_m : standard deviation of independent Gaussian noise added to every coordinate, m.
    seed : seed of the noise generator.
    dtype : float32 (default) or float64.
    hop_m : height of a hop in every step, m: the whole body is lifted by ``hop_m *
        max(0, sin(4 pi stride_hz t))``, i.e. it is in the air for the first half of every
        step (0: a walk, no hop).

    Returns
    -------
    (n_frames, len(ROLES), 3) array, Y-up, metres.
    """
    t = np.arange(n_frames, dtype=np.float64) / fps
    phase = 2.0 * np.pi * stride_hz * t
    local = np.zeros((n_frames, len(ROLES), 3))

    def put(role: str, x, y, z) -> None:
        local[:, ROLE_INDEX[role], 0] = x
        local[:, ROLE_INDEX[role], 1] = y
        local[:, ROLE_INDEX[role], 2] = z

    pelvis_y = 0.95 + 0.02 * np.cos(2.0 * phase)
    put("root", 0.0, pelvis_y, 0.0)
    put("spine", 0.0, pelvis_y + 0.12, 0.0)
    put("chest", 0.0, pelvis_y + 0.32, 0.01)
    put("neck", 0.0, pelvis_y + 0.52, 0.02)
    put("head", 0.0, pelvis_y + 0.66, 0.03)
    shoulder_y = pelvis_y + 0.47

    for side, sign, offset in (("l", 1.0, 0.0), ("r", -1.0, np.pi)):
        leg_phase = phase + offset
        # Thigh swing (forward positive) and knee flexion peaking in the swing phase.
        thigh = np.radians(25.0) * np.sin(leg_phase)
        knee_flex = np.radians(5.0 + 55.0 * np.clip(np.cos(leg_phase - 0.3), 0.0, None) ** 2)
        hip = np.stack([np.full(n_frames, sign * _HIP_HALF), pelvis_y - 0.05, np.zeros(n_frames)], axis=1)
        knee = hip + _FEMUR * np.stack([np.zeros(n_frames), -np.cos(thigh), np.sin(thigh)], axis=1)
        shank = thigh - knee_flex
        ankle = knee + _TIBIA * np.stack([np.zeros(n_frames), -np.cos(shank), np.sin(shank)], axis=1)
        toes = ankle + np.array([0.0, -0.06, 0.14])
        for role, p in (("hip", hip), ("knee", knee), ("ankle", ankle), ("toes", toes)):
            put(f"{side}_{role}", p[:, 0], p[:, 1], p[:, 2])
        # Arms swing opposite to the leg of the same side.
        arm = -np.radians(20.0) * np.sin(leg_phase)
        elbow_flex = np.radians(25.0 + 15.0 * np.sin(leg_phase + np.pi) ** 2)
        shoulder = np.stack([np.full(n_frames, sign * _SHOULDER_HALF), shoulder_y, np.zeros(n_frames)], axis=1)
        elbow = shoulder + _HUMERUS * np.stack([np.zeros(n_frames), -np.cos(arm), np.sin(arm)], axis=1)
        fore = arm + elbow_flex
        wrist = elbow + _FOREARM * np.stack([np.zeros(n_frames), -np.cos(fore), np.sin(fore)], axis=1)
        for role, p in (("shoulder", shoulder), ("elbow", elbow), ("wrist", wrist)):
            put(f"{side}_{role}", p[:, 0], p[:, 1], p[:, 2])

    # Heading about +Y, and the root path integrated along the heading.
    heading = np.radians(heading_deg + turn_deg_per_s * t)
    rot = Rotation.from_euler("y", heading[:, None])
    world = np.einsum("fij,frj->fri", rot.as_matrix(), local)
    dt = 1.0 / fps
    step = speed * dt * np.stack([np.sin(heading), np.zeros(n_frames), np.cos(heading)], axis=1)
    path = np.cumsum(step, axis=0) - step[0]
    world += path[:, None, :]
    if hop_m:
        world[:, :, 1] += (hop_m * np.clip(np.sin(2.0 * phase), 0.0, None))[:, None]
    if noise_m > 0:
        world += np.random.default_rng(seed).normal(0.0, noise_m, size=world.shape)
    return world.astype(dtype)


def synthetic_punches(
    n_frames: int,
    fps: float = ANALYSIS_FPS,
    *,
    punch_hz: float = 1.0,
    reach_m: float = 0.5,
    heading_deg: float = 0.0,
    dtype: np.dtype | type = np.float32,
) -> np.ndarray:
    """Straight punches from a guard, standing in place, in canonical positions.

    The T-pose body of :data:`T_POSE` with both fists in a guard 0.15 m in front of and
    0.15 m below their shoulders; ``punch_hz`` times a second one fist (right first, then
    left, in turn) travels straight forward to ``reach_m`` in front of its shoulder and back
    (``sin^2`` over the first half of its period), and rests in the guard for the second
    half. The elbow keeps the T-pose's humerus (0.30 m) and forearm (0.25 m), bending
    downward in the plane of the arm.

    Parameters
    ----------
    n_frames : number of frames.
    fps : frame rate, frames per second.
    punch_hz : punches per second (both arms together).
    reach_m : how far the wrist reaches in front of its shoulder at full extension, m
        (at most 0.55, the arm's length).
    heading_deg : facing, degrees about +Y (0 = facing +Z).
    dtype : float32 (default) or float64.

    Returns
    -------
    (n_frames, len(ROLES), 3) array, Y-up, metres.
    """
    humerus, forearm = 0.30, 0.25
    t = np.arange(n_frames, dtype=np.float64) / fps
    pos = np.repeat(np.array([T_POSE[r] for r in ROLES], dtype=np.float64)[None], n_frames, axis=0)
    cycle = punch_hz * t                                   # punches since the start
    k = np.floor(cycle)
    u = cycle - k                                          # phase within the current punch
    extend = np.where(u < 0.5, np.sin(2.0 * np.pi * u) ** 2, 0.0)
    for side, turn in (("r", 0.0), ("l", 1.0)):
        ext = np.where((k % 2) == turn, extend, 0.0)
        # the wrist, relative to the shoulder, on the line from the guard to full reach
        rel = np.stack([np.zeros(n_frames), -0.15 * (1.0 - ext), 0.15 + ext * (reach_m - 0.15)], axis=1)
        d = np.linalg.norm(rel, axis=1)
        along = (humerus ** 2 - forearm ** 2 + d ** 2) / (2.0 * d)           # two-bone arm, law of cosines
        drop = np.sqrt(np.maximum(humerus ** 2 - along ** 2, 0.0))
        unit = rel / d[:, None]
        down = np.stack([np.zeros(n_frames), -unit[:, 2], unit[:, 1]], axis=1)  # unit, perpendicular, below
        shoulder = pos[:, ROLE_INDEX[f"{side}_shoulder"]]
        pos[:, ROLE_INDEX[f"{side}_wrist"]] = shoulder + rel
        pos[:, ROLE_INDEX[f"{side}_elbow"]] = shoulder + along[:, None] * unit + drop[:, None] * down
    rot = Rotation.from_euler("y", np.radians(heading_deg)).as_matrix()
    return np.einsum("ij,frj->fri", rot, pos).astype(dtype)
