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
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["Motion", "Skeleton", "MotionFileError", "load_motion", "save_bvh", *_LAZY]
