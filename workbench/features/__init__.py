"""Relational features of poses (thesis 3.1.1, after Müller, Röder and Clausen 2005).

Input everywhere: canonical positions ``pos`` (frames, len(ROLES), 3) float32/float64,
Y-up, metres, roles in ``workbench.body.ROLES`` order, and the frame rate ``fps``
(30 fps analysis rate by default). Output: one small integer (int8) per frame and feature.

- :mod:`.catalogue` -- one function per feature (F1..F4 of the thesis's Table 1, the
  ternary ``*_forward_motion`` features, and Müller's relational families);
- :mod:`.registry` -- ``register_feature``, ``register_feature_set``, ``feature_sets``,
  ``feature_set``, ``compute_features``;
- :mod:`.hysteresis` -- the vectorised two-threshold helper every feature uses;
- :mod:`.context` -- the per-call :class:`PoseContext` that shares facing direction, body
  units and velocities (the units themselves, humerus length, shoulder width, hip width,
  are defined in :mod:`workbench.core.geometry` and re-exported here);
- :mod:`.clips` -- re-exports :mod:`workbench.core.clips`, the layout of many clips stacked in
  one array (``clip_starts``) and its vectorised per-clip helpers (medians, edge frames).

Every function takes an optional ``clip_starts`` (first row of each clip): a whole
database is evaluated in one call, each clip exactly as if computed alone.
"""
from __future__ import annotations

from . import catalogue
from .catalogue import *  # noqa: F403 -- one public function per feature
from .catalogue import __all__ as _catalogue_all
from .clips import check_clip_starts, clip_medians
from .context import PoseContext, centred_velocity, femur_length, hip_width, humerus_length, shoulder_width
from .hysteresis import hysteresis, ternary_hysteresis
from .registry import (
    DEFAULT_REGISTRY,
    FeatureRegistry,
    FeatureSet,
    FeatureSpec,
    compute_features,
    feature,
    feature_names,
    feature_set,
    feature_sets,
    register_feature,
    register_feature_set,
)

__all__ = [
    "DEFAULT_REGISTRY",
    "FeatureRegistry",
    "FeatureSet",
    "FeatureSpec",
    "PoseContext",
    "catalogue",
    "centred_velocity",
    "check_clip_starts",
    "clip_medians",
    "compute_features",
    "feature",
    "feature_names",
    "feature_set",
    "feature_sets",
    "femur_length",
    "hip_width",
    "humerus_length",
    "hysteresis",
    "register_feature",
    "register_feature_set",
    "shoulder_width",
    "ternary_hysteresis",
    *_catalogue_all,
]
