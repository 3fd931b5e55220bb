"""Retrieval quality by class on fixed example queries: relational (thesis / extended sets),
subsequence DTW, and relational filter + DTW ranking (issue 12; ``benchmarks/bench_quality.py``
times the same calls and notebook 03 shows the table).

Methods (:data:`METHODS`), the query's own clip excluded everywhere:

``relational_thesis``
    ``db.search`` of the excerpt on the thesis's set (``legs`` = F1, F2; ``arms`` = F3, F4),
    fuzzy ``"transitions"``, hits in table order (clip id, start frame): unranked.
``relational_extended``
    the same on ``legs_extended`` / ``arms_extended`` (:mod:`workbench.features.catalogue`).
``dtw``
    :func:`workbench.eval.dtw.dtw_search_database` on the same excerpt and the extended set's
    joints: subsequence DTW against every clip, the best match per clip, cheapest first.
``ranked``
    ``db.search(query, rank="dtw")`` on the extended set: the hits of
    ``relational_extended``, ordered by their DTW score.

Measures of one hit list (:func:`list_scores`): ``p@k`` relevant hits among the first k rows
divided by k (a list shorter than k counts its missing rows as misses); ``clip_prec``
relevant clips among the clips retrieved (a relational method: every clip with a hit; DTW,
which matches every clip: its first R clips, R the number of relevant clips -- its
R-precision), 0 when nothing was retrieved; ``recall`` relevant clips retrieved (DTW: within
its first R) / R. A clip is relevant when its ``action_class`` is in the query's set; the
reasons for each query's set are in ``benchmarks/bench_quality.py``'s docstring.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..database.db import MotionDatabase
from ..errors import QueryError, TableError
from .dtw import dtw_search_database

__all__ = ["METHODS", "QUERIES", "TOP_K", "ExampleQuery", "list_scores", "method_calls", "precision_recall_curve",
           "quality_table", "relevant_clips"]

METHODS = ("relational_thesis", "relational_extended", "dtw", "ranked")
TOP_K = (5, 10, 20)


@dataclass(frozen=True)
class ExampleQuery:
    """One example: an excerpt of a corpus clip, its body part and the classes it should find."""

    name: str
    clip_id: str
    start_frame: int | None     # native frames, inclusive; None: the clip's first / last frame
    end_frame: int | None
    part: str                   # "legs" or "arms": the thesis set; "<part>_extended" the new one
    relevant: frozenset[str]


def _q(name: str, clip_id: str, frames: tuple[int | None, int | None], part: str, *relevant: str) -> ExampleQuery:
    return ExampleQuery(name, clip_id, frames[0], frames[1], part, frozenset(relevant))


#: The fixed example queries (reasons in ``benchmarks/bench_quality.py``).
QUERIES: tuple[ExampleQuery, ...] = (
    _q("walk", "bandai_ds1/dataset-1_walk_normal_001", (3, 51), "legs", "walk"),
    _q("run", "bandai_ds1/dataset-1_dash_active_001", (1, 44), "legs", "run"),
    _q("jog", "bandai_ds1/dataset-1_run_active_001", (1, 42), "legs", "run"),
    _q("front kick", "hachaj_karate/sr1_mae_geri_right_00", (None, None), "legs", "kick"),
    _q("jump", "cmu_bfa_m21/content_jump", (60, 140), "legs", "jump"),
    _q("punch", "bandai_ds1/dataset-1_punch_normal_002", (40, 120), "arms", "punch", "shadowbox", "combination"),
    _q("elbow strike", "hachaj_karate/sr1_empi_right_00", (None, None), "arms", "strike"),
    _q("rising block", "hachaj_karate/sr1_age_uke_right_00", (None, None), "arms", "defense"),
    _q("downward block", "hachaj_karate/sr1_gedan_barai_right_00", (None, None), "arms", "defense", "combination"),
)


def relevant_clips(db: MotionDatabase, q: ExampleQuery) -> set[str]:
    """Clips with a body whose class is relevant to ``q``, its own clip excluded."""
    body = db.clips[db.clips["has_body"].astype(bool)]
    ids = body.loc[body["action_class"].isin(q.relevant), "clip_id"].astype(str)
    return set(ids) - {q.clip_id}


def list_scores(hits: pd.DataFrame, relevant_classes: frozenset[str] | set[str], relevant: set[str],
                clip_cutoff: int | None = None) -> dict[str, float]:
    """``p@5``, ``p@10``, ``p@20``, ``clip_prec``, ``recall``, ``hits``, ``clips`` of one hit
    list (module doc); ``clip_cutoff``: look at the first so many distinct clips only."""
    if len(hits) and not {"clip_id", "action_class"} <= set(hits.columns):
        raise TableError("hits: needs columns 'clip_id' and 'action_class'")
    is_rel = hits["action_class"].isin(relevant_classes).to_numpy() if len(hits) else np.zeros(0, bool)
    out: dict[str, float] = {f"p@{k}": float(is_rel[:k].sum()) / k for k in TOP_K}
    clip_list = pd.unique(hits["clip_id"].astype(str)) if len(hits) else np.zeros(0, dtype=object)
    if clip_cutoff is not None:
        clip_list = clip_list[:clip_cutoff]
    found = set(clip_list) & relevant
    out["clip_prec"] = len(found) / len(clip_list) if len(clip_list) else 0.0
    out["recall"] = len(found) / len(relevant) if relevant else math.nan
    out["hits"] = len(hits)
    out["clips"] = len(clip_list)
    return out


def method_calls(db: MotionDatabase, q: ExampleQuery) -> dict[str, Callable[[], pd.DataFrame]]:
    """The four methods of one query as calls that return its hit list (best first where ranked)."""
    frames = (q.start_frame, q.end_frame)
    thesis = db.query_from_clip(q.clip_id, q.part, *frames)
    extended = db.query_from_clip(q.clip_id, f"{q.part}_extended", *frames)
    return {
        "relational_thesis": lambda: db.search(thesis, exclude_clip=True),
        "relational_extended": lambda: db.search(extended, exclude_clip=True),
        "dtw": lambda: dtw_search_database(db, q.clip_id, f"{q.part}_extended", *frames),
        "ranked": lambda: db.search(extended, rank="dtw", exclude_clip=True),
    }


def quality_table(db: MotionDatabase, queries: Sequence[ExampleQuery] = QUERIES,
                  results: dict[str, dict[str, pd.DataFrame]] | None = None) -> pd.DataFrame:
    """One row per (query, method): query, method and the measures of :func:`list_scores`.

    ``results``: hit lists already computed, ``{query name: {method: hits}}`` (e.g. by a
    benchmark that timed the calls); missing ones are computed here.
    """
    rows: list[dict[str, Any]] = []
    for q in queries:                                   # loop over queries: a handful
        relevant = relevant_clips(db, q)
        done = (results or {}).get(q.name, {})
        calls = method_calls(db, q)
        for name in METHODS:
            hits = done[name] if name in done else calls[name]()
            cutoff = len(relevant) if name == "dtw" else None
            rows.append({"query": q.name, "method": name, **list_scores(hits, q.relevant, relevant, cutoff)})
    return pd.DataFrame(rows)


def precision_recall_curve(hits: pd.DataFrame, relevant: set[str]) -> pd.DataFrame:
    """Clip-level precision and recall down a ranked hit list.

    Parameters
    ----------
    hits : a hits table in rank order (column clip_id); a clip counts at its first row.
    relevant : the relevant clip ids (recall's denominator; must not be empty).

    Returns
    -------
    One row per distinct clip in list order: rank (1-based), clip_id, relevant (bool),
    precision (relevant clips so far / rank), recall (relevant clips so far / len(relevant)).
    """
    if not relevant:
        raise QueryError("precision_recall_curve: no relevant clips")
    if len(hits) and "clip_id" not in hits.columns:
        raise TableError("hits: needs column 'clip_id'")
    clips = pd.unique(hits["clip_id"].astype(str)) if len(hits) else np.zeros(0, dtype=object)
    is_rel = np.isin(clips.astype(str), np.array(sorted(relevant), dtype=str))
    found = np.cumsum(is_rel)
    rank = np.arange(1, len(clips) + 1)
    return pd.DataFrame({"rank": rank, "clip_id": clips, "relevant": is_rel,
                         "precision": found / np.maximum(rank, 1), "recall": found / len(relevant)})
