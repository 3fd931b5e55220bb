"""Canonical body model: the same body points on every skeleton.

Features need the same body points on every source. ``ROLES`` fixes their order in every
canonical position array ``(frames, len(ROLES), 3)``, which is always Y-up, in metres, at the
analysis frame rate (30 fps by default).
"""
from __future__ import annotations

ROLES: tuple[str, ...] = (
    "root", "spine", "chest", "neck", "head",
    "l_shoulder", "l_elbow", "l_wrist",
    "r_shoulder", "r_elbow", "r_wrist",
    "l_hip", "l_knee", "l_ankle", "l_toes",
    "r_hip", "r_knee", "r_ankle", "r_toes",
)
ROLE_INDEX: dict[str, int] = {name: i for i, name in enumerate(ROLES)}
ANALYSIS_FPS: float = 30.0
