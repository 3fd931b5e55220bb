"""MotionDatabase: what a notebook holds -- the stored tables plus relational retrieval.

The storage (clips, motions, canonical positions) is :class:`~.store.MotionStore`; the
retrieval methods here are thin and call :mod:`.search`, whose tables are cached on the
database object keyed by the digest of what made them (feature definitions, fuzzy mode
and rule, generation).
"""
from __future__ import annotations

from os import PathLike
from typing import Any

import numpy as np
import pandas as pd

from .store import MotionStore


class MotionDatabase(MotionStore):
    """An opened database: the clips table, motions, canonical positions, segments, search.

    Attributes: those of :class:`~.store.MotionStore` (``clips``, ``root``, ``generation``,
    ``tables``, the definition-keyed cache of derived tables).
    """

    # --- relational retrieval (thin; the work is in workbench.retrieval) ------------------
    def segments(self, feature_set: str) -> pd.DataFrame:
        """Segments table of a feature set: clip_id, feature_set, seg_no, start_frame,
        end_frame (analysis frames, inclusive), start_frame_native, end_frame_native, code,
        one int8 column per feature. See :func:`workbench.retrieval.database_segments`."""
        from .search import database_segments

        return database_segments(self, feature_set)

    def index(self, feature_set: str):
        """The stored :class:`workbench.index.InvertedIndex` of a feature set (exact segments)."""
        from .search import database_index

        return database_index(self, feature_set)[0]

    def features(self, clip_id: str, feature_set: str) -> np.ndarray:
        """Per-frame features ``(analysis_frames, n)`` int8 of one clip, at the analysis rate."""
        from .search import clip_feature_values

        return clip_feature_values(self, clip_id, feature_set)

    def feature_quantities(self, clip_id: str, feature_set: str):
        """The continuous quantity behind each feature of a set on one clip, per analysis
        frame, with the on/off thresholds: a :class:`workbench.features.FeatureQuantities`
        (``values`` (analysis_frames, n) float64 in each feature's unit, ``thresholds`` one
        row per feature). Computed from :meth:`canonical`; see
        :func:`workbench.features.feature_quantities`."""
        from ..features.quantities import feature_quantities

        return feature_quantities(self.canonical(clip_id), self.analysis_fps, feature_set)

    def query_from_clip(self, clip_id: str, feature_set: str, start_frame: int | None = None,
                        end_frame: int | None = None, fuzzy: bool | str = "transitions", **kwargs: Any):
        """Query from native frames ``start_frame .. end_frame`` (inclusive) of a clip; see
        :func:`workbench.database.search.query_from_clip` (``mask=``, ``min_frames=``).

        ``fuzzy``: ``"transitions"`` (or True; the default, not the thesis's rule),
        ``"sets"`` (the thesis's 3.1.2), ``"adaptive"`` (Müller et al.'s adaptive fuzzy
        hits) or ``"exact"`` (or False); :mod:`workbench.retrieval.query` explains each."""
        from .search import query_from_clip

        return query_from_clip(self, clip_id, feature_set, start_frame, end_frame, fuzzy, **kwargs)

    def search(self, query: Any, feature_set: str | None = None, *, rank: str | None = None,
               one_per_clip: bool = False, overlaps: str = "keep", max_hits: int | None = None,
               min_duration_s: float | None = None, max_duration_s: float | None = None,
               exclude_clip: Any = None, min_frames: int | None = None, **kwargs: Any) -> pd.DataFrame:
        """Hits of ``query`` (clip_id, action_class, style, source, start/end segment, native
        start/end frame, duration_s); see :func:`workbench.database.search.search_database`.
        ``exclude_clip=True`` drops the query's own clip.

        ``rank="dtw"`` adds a ``score`` column (subsequence DTW cost of the query's motion in
        the hit's window, femur units per query frame) and sorts best first;
        ``one_per_clip=True`` keeps one hit per clip (the best-scored, or the first);
        ``overlaps="merge"`` / ``"group"`` merges or numbers overlapping hits of one clip.
        ``rank_margin=``, ``rank_step=`` tune the ranking (:mod:`workbench.retrieval.rank`)."""
        from .search import search_database

        return search_database(self, query, feature_set, rank=rank, one_per_clip=one_per_clip, overlaps=overlaps,
                               max_hits=max_hits, min_duration_s=min_duration_s, max_duration_s=max_duration_s,
                               exclude_clip=exclude_clip, min_frames=min_frames, **kwargs)


    def export_hits_bvh(self, hits: pd.DataFrame, folder: str | PathLike[str]) -> list:
        """Write each hit of ``hits`` (NATIVE frames ``start_frame .. end_frame`` of its clip)
        as one BVH file into ``folder``; see :func:`workbench.database.export.export_hits_bvh`.
        Returns the paths, in table order."""
        from .export import export_hits_bvh

        return export_hits_bvh(hits, folder, self)


def open_database(db_dir: str | PathLike[str]) -> MotionDatabase:
    """Open a database folder built by :func:`build_database`."""
    return MotionDatabase(db_dir)
