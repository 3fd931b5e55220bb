"""Motion Workbench: partial-figure motion retrieval and assembly for Jupyter.

The pipeline, one module per stage: io -> motion/kinematics -> body -> features ->
segments -> index -> database -> keyframes -> assembly -> study, with viz and cli at the edges.

``import workbench as wb`` is cheap: the database and retrieval layers (pandas, pyarrow)
load on first use of their names.
"""
from __future__ import annotations

import importlib

from .errors import MotionFileError
from .io import load_motion, save_bvh
from .motion import Motion, Skeleton

__version__ = "0.1.0"

# name -> module that defines it, imported on first attribute access (PEP 562).
_LAZY = {
    "open_database": "database",
    "build_database": "database",
    "MotionDatabase": "database",
    "BodyMap": "body",
    "canonical_positions": "body",
    "ROLES": "body",
    "load_manifest": "io.manifest",
    "play": "viz.player",
    "features": None,
    "compute_features": "features",
    "feature_set": "features",
    "feature_sets": "features",
    "register_feature": "features",
    "register_feature_set": "features",
    "InvertedIndex": "index",
    "Query": "index",
    "search": "index",
    "hits_table": "index",
    "counts_by_class": "index",
    "segments_from_clips": "segments",
    "dtw_search": "evaluate",
    "precision_by_class": "evaluate",
    "fetch": "fetch",
    "query_from_motion": "retrieval",
    "RetrievalQuery": "retrieval",
    "infer_body_map": "retrieval",
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    module = _LAZY[name]
    if module is None:            # a subpackage itself
        value = importlib.import_module(f".{name}", __name__)
    else:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["Motion", "Skeleton", "MotionFileError", "load_motion", "save_bvh", *_LAZY]
