"""The clip layout of stacked position arrays, defined in :mod:`workbench.core.clips`.

Re-exported here because the feature functions' ``clip_starts`` arguments follow it and
code written against ``workbench.features.clips`` keeps working.
"""
from __future__ import annotations

from ..core.clips import check_clip_starts, clip_lengths, clip_medians, edge_frames

__all__ = ["check_clip_starts", "clip_lengths", "clip_medians", "edge_frames"]
