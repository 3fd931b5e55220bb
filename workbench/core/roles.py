"""The canonical body roles: the vocabulary every body map, feature and manifest uses.

``ROLES`` fixes the order of the role axis of every canonical position array
``(frames, len(ROLES), 3)``. A skeleton lacking a role (no separate chest joint, no toes)
falls back along :data:`ROLE_FALLBACK` to the nearest role up the chain; the others are
:data:`REQUIRED_ROLES`. Plain constants, so the readers and the manifest can name roles
without depending on the body model itself (:mod:`workbench.core.body`).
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

# Where a role falls back to when a skeleton lacks it: the nearest role up the chain.
ROLE_FALLBACK: dict[str, str] = {
    "spine": "root", "chest": "spine", "neck": "chest", "head": "neck",
    "l_toes": "l_ankle", "r_toes": "r_ankle",
}
REQUIRED_ROLES: tuple[str, ...] = tuple(r for r in ROLES if r not in ROLE_FALLBACK)

#: Frame rate of canonical positions, frames per second (the analysis rate features,
#: segments and queries work at; the thesis analyses at 30 fps).
ANALYSIS_FPS: float = 30.0
