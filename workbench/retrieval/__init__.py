"""Relational retrieval on tables: segments, inverted lists, queries, hits (thesis 3.1).

- :mod:`.segments` -- feature vectors run-length merged into segments;
- :mod:`.index` -- inverted lists and the hit formula ``Hit = ∩_l (L(V_l) − l + 1)``;
- :mod:`.query` -- queries from motions, feature matrices and given sets; the fuzzy modes
  (``"transitions"`` default, ``"sets"`` the thesis's, ``"adaptive"``, ``"exact"``);
- :mod:`.hits` -- hit positions turned into hits tables; one hit per clip, overlapping hits
  merged or grouped;
- :mod:`.dtw` -- heading-free trajectories and subsequence DTW (the one definition; the
  evaluation's baseline re-exports it);
- :mod:`.rank` -- the ranking of hits by DTW in each hit's window (``db.search(rank="dtw")``);
- :mod:`.cache` -- definition digests every cached table is keyed by;
- :mod:`.tables` -- features, segments and indexes of many clips at once (the build's).

Nothing here knows a database folder; :mod:`workbench.database.search` applies these to one.
"""
from __future__ import annotations

from .index import HITS_COLUMNS, InvertedIndex, Query, counts_by_class, hits_table, search
from .query import (
    FUZZY_MIN_FRAMES,
    FUZZY_MODES,
    THESIS_FUZZY_MODE,
    RetrievalQuery,
    infer_body_map,
    query_from_motion,
    query_from_sets,
    query_from_values,
)
from .segments import SEGMENT_COLUMNS, segments_from_clips

__all__ = ["FUZZY_MIN_FRAMES", "FUZZY_MODES", "HITS_COLUMNS", "SEGMENT_COLUMNS", "THESIS_FUZZY_MODE", "InvertedIndex",
           "Query", "RetrievalQuery", "counts_by_class", "hits_table", "infer_body_map", "query_from_motion",
           "query_from_sets", "query_from_values", "search", "segments_from_clips"]
