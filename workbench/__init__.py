"""Motion Workbench: partial-figure motion retrieval and assembly for Jupyter.

The pipeline, one module per stage: io -> motion/kinematics -> body -> features ->
segments -> index -> database -> keyframes -> assembly -> study, with viz and cli at the edges.
"""
from __future__ import annotations

from .errors import MotionFileError
from .io import load_motion, save_bvh
from .motion import Motion, Skeleton

__version__ = "0.1.0"

__all__ = ["Motion", "Skeleton", "MotionFileError", "load_motion", "save_bvh"]
