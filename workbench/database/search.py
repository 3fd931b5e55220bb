"""Retrieval against an opened database: its segments, indexes, queries from its clips, search.

Every table here is cached on the database object under a key that digests what produced it
(:mod:`workbench.retrieval.cache`): the feature set's definition (features, their
functions and thresholds), the fuzzy mode and rule (the query's ``fuzzy`` mode is part of
every index key, so no two modes share an index) and the database generation. Redefining a
feature therefore gives fresh tables at once; an unchanged definition is served from the
cache.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..core.body import ROLE_INDEX
from ..core.geometry import excerpt_bounds, native_to_analysis
from ..core.motion import Motion
from ..errors import QueryError, WrongTypeError
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
from ..retrieval.cache import definition_key, feature_set_digest
from ..retrieval.hits import (
    HitMapper,
    HitRows,
    check_overlaps,
    first_per_clip,
    hit_rows,
    merge_groups,
    order_by_score,
    overlap_groups,
    rows_frame,
)
from ..retrieval.index import InvertedIndex, Query, search_adaptive_positions, search_positions
from ..retrieval.query import (
    FuzzyArg,
    RetrievalQuery,
    fuzzy_mode,
    query_from_motion,
    query_from_values,
    smooth_segments,
)
from ..retrieval.rank import (
    DEFAULT_MARGIN,
    DEFAULT_STEP,
    RANK_TRAJECTORY_DEFINITION,
    SteppedRows,
    body_trajectory,
    check_rank,
    packed_window_scores,
    packed_windows,
    row_windows,
    stacked_body_trajectories,
    stepped_query,
    stepped_rows,
)
from ..retrieval.tables import ClipFeatures, clips_with_body, compute_clip_features, index_for_set, segments_for_set

if TYPE_CHECKING:  # pragma: no cover
    from .store import MotionStore as MotionDatabase


# ----------------------------------------------------------------------------------------
# against a database
# ----------------------------------------------------------------------------------------
def _stored_sets(db: MotionDatabase) -> dict[str, Any]:
    path = db.generation / "retrieval.json"
    if not path.exists():
        return {}
    return json.loads(path.read_text()).get("sets", {})


def database_segments(db: MotionDatabase, feature_set: str | FeatureSet,
                      registry: FeatureRegistry = DEFAULT_REGISTRY) -> pd.DataFrame:
    """The segments table of a feature set as currently defined (cached on ``db``).

    The build stored one table per registered set with the digest of its definition; that
    table is used while the set's definition digest (:func:`workbench.retrieval.cache.
    feature_set_digest`) still equals it. A set registered or redefined after the build is
    segmented now from the database's canonical positions, in memory only (a rebuild
    stores it). Cached under :func:`workbench.retrieval.cache.definition_key`, so a
    redefined feature gives a fresh table and an unchanged one the cached table.
    """

    fs = registry.feature_set(feature_set)
    key = ("segments", definition_key(fs, registry))
    if key in db.tables:
        return db.tables[key]
    digest = feature_set_digest(fs, registry)
    stored = _stored_sets(db).get(fs.name)
    path = db.generation / "segments" / f"{fs.name}.parquet"
    if digest is not None and stored is not None and stored.get("digest") == digest and path.exists():
        seg = pd.read_parquet(path)
    else:
        body = clips_with_body(db.clips)
        lengths = body["analysis_frames"].to_numpy(np.int64)
        values = compute_clip_features(db.canonical_all, body["analysis_start"].to_numpy(np.int64), lengths,
                                       db.analysis_fps, fs.features, registry)
        feats = ClipFeatures(fs.features, body["clip_id"].astype(str).to_numpy(),
                             np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64), values)
        seg = segments_for_set(fs, feats, db.clips, db.analysis_fps)
    db.tables[key] = seg
    return seg


def _index_key(fs: FeatureSet, registry: FeatureRegistry, mode: str, features: tuple[str, ...],
               min_frames: int) -> tuple:
    """Cache key of the index a query under ``mode`` is matched against: the set's
    definition, the mode, the segmented features and the transition rule."""
    return ("index", definition_key(fs, registry), mode, features, int(min_frames))


def database_index(
    db: MotionDatabase,
    feature_set: str | FeatureSet,
    features: Sequence[str] | None = None,
    min_frames: int = 0,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
    *,
    fuzzy: FuzzyArg | None = None,
) -> tuple[InvertedIndex, pd.DataFrame]:
    """The index and segments table a query is matched against (memoised on ``db``).

    ``features`` (default: all of the set) and ``min_frames`` select the segment sequence:
    all features and 0 is the stored index; anything else is :func:`smooth_segments` of the
    stored segments, indexed on first use. ``fuzzy`` names the mode the index serves
    (default: ``"transitions"`` when ``min_frames > 0``, else ``"exact"``); it is part of the
    cache key, so two modes never share an index object (``"sets"`` and ``"adaptive"`` need
    all features and ``min_frames=0``: the exact stored segments)."""

    fs = registry.feature_set(feature_set)
    feats = tuple(fs.features) if features is None else tuple(features)
    mode = fuzzy_mode(fuzzy) if fuzzy is not None else ("transitions" if min_frames else "exact")
    if mode in ("sets", "adaptive") and (feats != tuple(fs.features) or min_frames):
        raise QueryError(f"fuzzy={mode!r} matches the exact segments of every feature of {fs.name!r}; "
                         f"got features {list(feats)}, min_frames {min_frames}")
    key = _index_key(fs, registry, mode, feats, min_frames)
    if key in db.tables:
        return db.tables[key]
    seg = database_segments(db, fs, registry)
    clip_ids = db.clips["clip_id"].astype(str).tolist()
    if feats == tuple(fs.features) and min_frames == 0:
        path = db.generation / "index" / f"{fs.name}.npz"
        stored = _stored_sets(db).get(fs.name)
        digest = feature_set_digest(fs, registry)
        if digest is not None and path.exists() and stored is not None and stored.get("digest") == digest:
            index = InvertedIndex.load(path)
        else:
            index = index_for_set(fs, seg, clip_ids)
        table = seg
    else:
        table = smooth_segments(seg, fs.features, fs.cardinalities, min_frames, feats)
        card = [fs.cardinalities[fs.features.index(f)] for f in feats]
        index = InvertedIndex.from_segments(table, card, feature_set=fs.name, feature_names=feats,
                                            clip_ids=sorted(clip_ids))   # in hits-table order, as index_for_set
    db.tables[key] = (index, table)
    return index, table


def clip_feature_values(db: MotionDatabase, clip_id: str, feature_set: str | FeatureSet,
                        registry: FeatureRegistry = DEFAULT_REGISTRY) -> np.ndarray:
    """Per-frame features (F, n) int8 of one clip at the analysis rate, from its stored segments."""
    fs = registry.feature_set(feature_set)
    row = db.clip(clip_id)
    if not bool(row["has_body"]):
        raise QueryError(f"clip {clip_id!r} has no canonical body (its source has no body map), so no features")
    seg = database_segments(db, fs, registry)
    mine = seg[seg["clip_id"] == clip_id]
    lengths = (mine["end_frame"] - mine["start_frame"] + 1).to_numpy(np.int64)
    return np.repeat(mine[list(fs.features)].to_numpy(np.int8), lengths, axis=0)


def excerpt_frames(db: MotionDatabase, clip_id: str, start_frame: int | None, end_frame: int | None,
             n_analysis: int) -> tuple[int, int, int, int]:
    """Native frames ``(s, e)`` of an excerpt (default: the whole clip; checked) and the
    analysis frames ``(a, b)`` covering them, all inclusive."""
    row = db.clip(clip_id)
    s, e = excerpt_bounds(start_frame, end_frame, int(row["frames"]), what=f"clip {clip_id!r}")
    a, b = native_to_analysis(s, e, float(row["fps"]), db.analysis_fps, n_analysis)
    return s, e, a, b


def query_from_clip(
    db: MotionDatabase,
    clip_id: str,
    feature_set: str | FeatureSet,
    start_frame: int | None = None,
    end_frame: int | None = None,
    fuzzy: FuzzyArg = "transitions",
    *,
    mask: object = None,
    min_frames: int | None = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> RetrievalQuery:
    """Query from an excerpt of a database clip.

    ``start_frame`` .. ``end_frame`` are the clip's NATIVE frames, inclusive (as in hits
    tables; default: the whole clip). The excerpt's features are the clip's own stored ones
    (computed on the whole clip, so body units and hysteresis states match the database);
    its canonical positions are the query's ``positions`` (for ``rank="dtw"``).
    ``fuzzy``: the mode (:mod:`workbench.retrieval.query`): ``"transitions"`` (or True;
    default), ``"sets"`` (the thesis's), ``"adaptive"``, ``"exact"`` (or False)."""
    values = clip_feature_values(db, clip_id, feature_set, registry)
    s, e, a, b = excerpt_frames(db, clip_id, start_frame, end_frame, values.shape[0])
    return query_from_values(values[a:b + 1], feature_set, fuzzy, mask=mask, min_frames=min_frames,
                             analysis_fps=db.analysis_fps, clip_id=clip_id,
                             description=f"{clip_id} frames {s}..{e}",
                             positions=db.canonical(clip_id)[a:b + 1], registry=registry)


def rank_trajectories(db: MotionDatabase, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ranking trajectories (:func:`workbench.retrieval.rank.stacked_body_trajectories`) of
    every clip with a body for the given roles, rows as ``db.canonical_all``'s, centred:
    ``(traj - origin, origin, squared norms)`` -- (N, 3 * len(joints)) float32 femur units,
    origin (3 * len(joints),) their mean row, (N,) float32. Cached on ``db`` under the roles
    and the trajectory definition."""
    key = ("rank_trajectories", tuple(joints), RANK_TRAJECTORY_DEFINITION)
    if key not in db.tables:
        body = clips_with_body(db.clips).sort_values("analysis_start")
        starts = body["analysis_start"].to_numpy(np.int64)
        canonical = np.asarray(db.canonical_all)
        if starts.size == 0:
            traj = np.zeros((canonical.shape[0], 3 * len(joints)), np.float32)
        else:
            traj = stacked_body_trajectories(canonical, starts, [ROLE_INDEX[r] for r in joints])
        finite = np.isfinite(traj).all(axis=1)
        origin = traj[finite].mean(axis=0) if finite.any() else np.zeros(traj.shape[1], np.float32)
        traj = traj - origin
        db.tables[key] = (traj, origin, np.einsum("ij,ij->i", traj, traj))
    return db.tables[key]


def query_rank_trajectory(query: RetrievalQuery, joints: Sequence[str]) -> np.ndarray:
    """The query's ranking trajectory (:func:`workbench.retrieval.rank.body_trajectory` of
    ``query.positions``), cached on the query under the roles and the trajectory definition.
    Raises QueryError when the query carries no motion."""
    if query.positions is None:
        raise QueryError(f"rank: ranking needs the query's motion, and query {query!r} carries none (sets given by "
                         "hand); make the query with db.query_from_clip or wb.query_from_motion")
    key = (tuple(joints), RANK_TRAJECTORY_DEFINITION)
    if key not in query.trajectories:
        query.trajectories[key] = body_trajectory(query.positions, [ROLE_INDEX[r] for r in joints])
    return query.trajectories[key]


def _dtw_scores_of_rows(db: MotionDatabase, query: RetrievalQuery, fs: FeatureSet, mapper: HitMapper,
                        rows: HitRows, margin: float, step: int, length: int | None = None) -> np.ndarray:
    """(H,) ranking score of each hit of ``rows`` (:func:`workbench.retrieval.rank.dtw_scores`);
    ``length``: the positions every hit spans, when one (not adaptive hits)."""
    q = query_rank_trajectory(query, fs.joints)
    at = mapper.analysis_rows()
    if at is None:
        raise QueryError("rank: this database's tables lack analysis frames (analysis_start, analysis_frames)")
    seg_first, seg_last, clip_first, clip_last = at
    _, origin, _ = rank_trajectories(db, fs.joints)
    step = _step(step)
    # the query's stepped, centred frames as the local costs want them, cached on the query
    # (like its trajectory) under the database's origin
    key = (tuple(fs.joints), RANK_TRAJECTORY_DEFINITION, "stepped", step, origin.tobytes())
    augmented = query.trajectories.get(key)
    if augmented is None:
        augmented = query.trajectories[key] = stepped_query(q, step, origin)
    # the hits' windows as rows of the stacked trajectories (as dtw_scores cuts them from
    # the hits' analysis frames; positions from the index need no checks), packed as the
    # scoring reads them; for hits of one length, laid out once per first position
    if length is None:
        lo = clip_first.take(rows.first)
        r0, r1 = row_windows(seg_first.take(rows.first), seg_last.take(rows.last), lo, clip_last.take(rows.first),
                             margin)
        windows = packed_windows(lo, r0, r1, step)
    else:
        windows_key = ("rank_windows", length, margin, step)
        by_position = mapper.derived.get(windows_key)
        if by_position is None:
            first = np.arange(seg_first.size, dtype=np.int64)
            last = np.minimum(first + (length - 1), max(seg_first.size - 1, 0))
            w0, w1 = row_windows(seg_first, seg_last.take(last), clip_first, clip_last, margin)
            by_position = packed_windows(clip_first, w0, w1, step)
            if len(mapper.derived) >= 64:                    # queries of many lengths: start over
                mapper.derived.clear()
            mapper.derived[windows_key] = by_position
        windows = by_position.take(rows.first, axis=1)
    return packed_window_scores(windows, rank_table(db, fs.joints, step), augmented)


def rank_table(db: MotionDatabase, joints: Sequence[str], step: int) -> SteppedRows:
    """:func:`workbench.retrieval.rank.stepped_rows` of :func:`rank_trajectories` for one
    temporal step, cached on ``db`` under the roles, the trajectory definition and the step."""
    key = ("rank_table", tuple(joints), RANK_TRAJECTORY_DEFINITION, int(step))
    if key not in db.tables:
        traj, _, norms = rank_trajectories(db, joints)
        db.tables[key] = stepped_rows(traj, norms, step)
    return db.tables[key]


def _step(step: int) -> int:
    """``step`` as an int, QueryError unless a whole number >= 1 (as :func:`dtw_scores`)."""
    if int(step) != step or step < 1:
        raise QueryError(f"step={step}: must be a whole number >= 1")
    return int(step)


def search_database(
    db: MotionDatabase,
    query: Query | Motion | np.ndarray,
    feature_set: str | None = None,
    *,
    max_hits: int | None = None,
    min_duration_s: float | None = None,
    max_duration_s: float | None = None,
    exclude_clip: str | Iterable[str] | bool | None = None,
    min_frames: int | None = None,
    rank: str | None = None,
    one_per_clip: bool = False,
    overlaps: str = "keep",
    rank_margin: float = DEFAULT_MARGIN,
    rank_step: int = DEFAULT_STEP,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> pd.DataFrame:
    """Hits of a query in the database, mapped to native frame ranges.

    Parameters
    ----------
    query : a :class:`RetrievalQuery` (matched as its ``fuzzy`` mode says, on its
        features), a plain :class:`~workbench.index.Query` over a whole set (its sets on the
        exact segments: the thesis's formula, ``"sets"``), or a Motion / canonical position
        array (turned into a ``"transitions"`` query first).
    feature_set : the set to search (default: the query's; must agree with it).
    max_hits : keep the first hits after sorting (by clip_id, then start_frame; with
        ``rank``, the best-scored) and the options below.
    min_duration_s, max_duration_s : keep hits whose duration lies in these bounds.
    exclude_clip : clip id(s) whose hits are dropped, or True for the query's own clip.
    min_frames : override the query's transition length (0 = exact segments); not for
        ``"sets"``/``"adaptive"`` queries, whose database side is always exact.
    rank : None (the hits in clip_id, start_frame order) or ``"dtw"``: the same hits plus a
        float64 column ``score``, sorted by it ascending (best first; ties by clip_id, then
        start_frame). The score is the subsequence DTW cost of the query's motion inside the
        hit's window (:mod:`workbench.retrieval.rank`): mean distance per query frame of the
        feature set's joints, root-relative and heading-free, in femur units; inf when no
        alignment fits. Needs a query made from a motion (``query.positions``).
    one_per_clip : keep one hit per clip: the best-scored with ``rank``, else the first.
    overlaps : overlapping or touching hits of one clip are ``"keep"`` -- kept as they are;
        ``"merge"`` -- merged into one row (start the least, end the greatest, score the
        least, column ``n_merged`` = hits merged); ``"group"`` -- kept, with an int column
        ``group`` numbering the overlap groups in table order.
    rank_margin, rank_step : the window's widening on each side (fraction of the hit's
        length) and the temporal step of the ranking DTW (module doc of
        :mod:`workbench.retrieval.rank`).

    Returns
    -------
    DataFrame with columns clip_id, action_class, style, source, start_segment,
    end_segment (stored segment numbers, inclusive), start_frame, end_frame (NATIVE frames,
    inclusive), duration_s[, score][, n_merged or group].
    """
    if isinstance(query, (Motion, np.ndarray)):
        query = query_from_motion(query, feature_set or "legs", analysis_fps=db.analysis_fps, registry=registry)
    if not isinstance(query, Query):
        raise WrongTypeError(f"query: expected a Query, Motion or position array, got {type(query).__name__}")
    name = query.feature_set or feature_set
    if name is None:
        raise QueryError("feature_set: the query names no feature set; pass feature_set=")
    if feature_set is not None and query.feature_set and feature_set != query.feature_set:
        raise QueryError(f"feature_set={feature_set!r}, but the query was built for {query.feature_set!r}")
    fs = registry.feature_set(name)
    check_rank(rank)
    check_overlaps(overlaps)
    if rank is not None and not (isinstance(query, RetrievalQuery) and query.positions is not None):
        raise QueryError(f"rank={rank!r}: ranking needs the query's motion, and this query carries none (a query of "
                         "sets given by hand, or a plain Query); make it with db.query_from_clip or "
                         "wb.query_from_motion")
    if isinstance(query, RetrievalQuery):
        if abs(query.analysis_fps - db.analysis_fps) > 1e-9:
            raise QueryError(f"query computed at {query.analysis_fps} fps, database analysed at {db.analysis_fps} fps")
        mode = query.fuzzy
        if query.on_exact_segments:
            if min_frames:
                raise QueryError(f"min_frames={min_frames}: a fuzzy={mode!r} query is matched against the exact "
                                 "segments; build it with fuzzy='transitions' to drop database transitions")
            features, rule = query.features, 0
        else:
            features, rule = query.features, query.min_frames if min_frames is None else int(min_frames)
    else:
        if query.feature_names is not None and tuple(query.feature_names) != tuple(fs.features):
            raise QueryError(f"query features {query.feature_names} differ from set {fs.name!r}'s {fs.features}")
        features, rule = tuple(fs.features), 0 if min_frames is None else int(min_frames)
        mode = "sets" if rule == 0 else "transitions"
    # the index's hit mapper, cached under the index's own key: this look-up is most of
    # what a repeated query costs besides the search itself
    key = _index_key(fs, registry, mode, features, rule)
    mapper = db.tables.get(("hit_mapper",) + key)
    if mapper is None:
        index, table = database_index(db, fs, features, rule, registry, fuzzy=mode)
        mapper = db.tables[("hit_mapper",) + key] = HitMapper(index, table, db.clips)
    if mode == "adaptive":
        positions, last = search_adaptive_positions(mapper.index, query)
    else:
        positions, last = search_positions(mapper.index, query), None
    if exclude_clip is True:
        exclude_clip = getattr(query, "clip_id", None)
    drop: set[str] = set()
    if exclude_clip is not None and exclude_clip is not False:
        drop = {exclude_clip} if isinstance(exclude_clip, str) else {str(c) for c in exclude_clip}
    rows = hit_rows(mapper, positions, len(query), drop, min_duration_s, max_duration_s, ascending=True,
                    last_positions=last)
    extra: dict[str, np.ndarray] = {}
    score = None
    if rank == "dtw":
        assert isinstance(query, RetrievalQuery)                    # checked above
        score = _dtw_scores_of_rows(db, query, fs, mapper, rows, rank_margin, rank_step,
                                    len(query) if last is None else None)
        # order_by_score's order: the hits come in table order and window_scores gives no
        # NaN (inf instead), so a stable sort by score alone is it; the scores are >= 0
        # (+0.0, never -0.0) or +inf, whose float64 bit patterns as int64 sort in the same
        # order -- and the int64 sort is the one the scoring has just run (warm code)
        order = score.view(np.int64).argsort(kind="stable")
        rows, score = rows.take(order), score.take(order)
    if one_per_clip:
        keep = first_per_clip(rows.clip)
        rows = rows.take(keep)
        score = None if score is None else score[keep]
    group = overlap_groups(rows.clip, rows.start_frame, rows.end_frame) if overlaps != "keep" else None
    n_merged = None
    if overlaps == "merge" and group is not None:
        rows, n_merged, score = merge_groups(rows, group, mapper.fps, score)
        if score is not None:
            order = order_by_score(score, mapper.clip_rank[rows.clip], rows.start_frame)
            rows, score, n_merged = rows.take(order), score[order], n_merged[order]
    if max_hits is not None:
        cut = slice(0, int(max_hits))
        rows = rows.take(cut)
        score = None if score is None else score[cut]
        n_merged = None if n_merged is None else n_merged[cut]
        group = None if group is None else group[cut]
    if score is not None:
        extra["score"] = score
    if n_merged is not None:
        extra["n_merged"] = n_merged
    elif overlaps == "group" and group is not None:
        extra["group"] = group
    return rows_frame(mapper, rows, extra)
