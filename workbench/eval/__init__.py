"""Evaluation: the numerical baseline (subsequence DTW) and retrieval metrics.

- :mod:`.dtw` -- heading-free trajectories, subsequence DTW, the baseline on a database;
- :mod:`.metrics` -- precision by class, clip-level precision and recall.
"""
from __future__ import annotations

from .dtw import dtw_search, dtw_search_database, facing_trajectory, subsequence_dtw
from .metrics import clip_precision_recall, precision_by_class

__all__ = ["clip_precision_recall", "dtw_search", "dtw_search_database", "facing_trajectory",
           "precision_by_class", "subsequence_dtw"]
