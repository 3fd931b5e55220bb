"""Motion Workbench: partial-figure motion retrieval and assembly for Jupyter.

The pipeline, one sub-package per stage (a lower stage never imports a higher one):
core (skeleton, motion, kinematics, roles, body, geometry) -> io -> features -> retrieval ->
database -> ops (pure Motion -> Motion functions) -> eval, with viz, notebook and cli at the
edges.

``import workbench as wb`` is cheap: the database and retrieval layers (pandas, pyarrow)
load on first use of their names.
"""
from __future__ import annotations

import importlib

from .core.motion import Motion
from .core.skeleton import Skeleton
from .errors import MotionFileError
from .io import load_motion, save_bvh

__version__ = "0.1.0"

# name -> module that defines it, imported on first attribute access (PEP 562).
_LAZY = {
    "WorkbenchError": "errors",
    "DatabaseError": "errors",
    "BodyMapError": "errors",
    "BuildError": "errors",
    "FetchError": "errors",
    "ManifestError": "errors",
    "FeatureError": "errors",
    "QueryError": "errors",
    "MotionError": "errors",
    "TableError": "errors",
    "DisplayError": "errors",
    "UnknownNameError": "errors",
    "OutOfRangeError": "errors",
    "WrongTypeError": "errors",
    "MissingPathError": "errors",
    "AssemblyError": "errors",
    "StudyError": "errors",
    "open_database": "database.db",
    "build_database": "database.build",
    "MotionDatabase": "database.db",
    "BodyMap": "core.body",
    "canonical_positions": "core.body",
    "ROLES": "core.roles",
    "load_manifest": "io.manifest",
    "play": "viz.player",
    "play_hit": "viz.player",
    "editor": "viz.editor",
    "KeyframeEditor": "viz.editor",
    "preview_body_map": "viz.rig",
    "features": None,
    "ops": None,
    "compute_features": "features",
    "feature_quantities": "features",
    "feature_set": "features",
    "feature_sets": "features",
    "register_feature": "features",
    "register_feature_set": "features",
    "InvertedIndex": "retrieval.index",
    "Query": "retrieval.index",
    "search": "retrieval.index",
    "hits_table": "retrieval.index",
    "counts_by_class": "retrieval.index",
    "segments_from_clips": "retrieval.segments",
    "dtw_search": "eval.dtw",
    "export_hits": "database.export",
    "export_hits_bvh": "database.export",
    "precision_by_class": "eval.metrics",
    "fetch": "database.fetch",
    "query_from_motion": "retrieval.query",
    "query_from_sets": "retrieval.query",
    "RetrievalQuery": "retrieval.query",
    "infer_body_map": "retrieval.query",
    "mirror": "ops.mirror",
    "assemble": "ops.batch",
    "AssemblyBatch": "ops.batch",
    "KeyframeSequence": "ops.keyframes",
    "example_queries": "ops.keyframes",
    "naturalness": "eval.naturalness",
    "StudyDefinition": "eval.rating",
    "RaterSession": "eval.rating",
    "RaterWidget": "viz.rater",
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
