"""The motion model and the geometry every later stage shares.

- :mod:`.skeleton` -- :class:`Skeleton`, joint hierarchy and channel layout;
- :mod:`.motion` -- :class:`Motion`: skeleton + local rotations/translations at a frame rate;
- :mod:`.kinematics` -- pure array kinematics (Euler/quaternion/matrix, vectorised FK, slerp);
- :mod:`.roles` -- the canonical body roles;
- :mod:`.body` -- :class:`BodyMap`: a rig's joints onto the roles, canonical positions
  (Y-up, metres, analysis rate);
- :mod:`.clips` -- the layout of many clips stacked in one array (``clip_starts``), per-clip medians;
- :mod:`.geometry` -- facing direction, body units (humerus length, femur length, shoulder and
  hip width) and native/analysis frame maps, defined once.
"""
from __future__ import annotations

from .body import ANALYSIS_FPS, BodyMap, body_map_for, canonical_positions
from .motion import Motion
from .roles import REQUIRED_ROLES, ROLE_INDEX, ROLES
from .skeleton import Skeleton

__all__ = ["ANALYSIS_FPS", "REQUIRED_ROLES", "ROLES", "ROLE_INDEX", "BodyMap", "Motion", "Skeleton",
           "body_map_for", "canonical_positions"]
