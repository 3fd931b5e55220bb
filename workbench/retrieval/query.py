"""Relational retrieval against a database: queries from motions and clips, fuzzy matching, hits.

Thesis 3.1.2 (after Müller, Röder and Clausen 2005): a query is a sequence of sets of
allowed feature vectors ``V_1 .. V_L`` and a hit is a run of ``L`` consecutive database
segments ``w_k .. w_{k+L-1}`` with ``w_{k+l-1} in V_l``. :mod:`workbench.index` evaluates
hits with inverted lists; this module builds the queries and chooses the segment sequence
they are matched against.

The fuzzy rule (``fuzzy=True``, the default)
--------------------------------------------
Feature vectors that hold for only a frame or two are transitions, not poses: the thesis's
example is the ``(0, 0)`` segment of a walk (3.1.2, Fig. 14: both feet "behind" for an
instant while they pass), which "might not appear in other walking motions because of the
numerical error". On the shared corpus the same happens with ``(1, 1)``: CMU walks pass
through one frame of it at every step, Bandai walks through one frame of ``(0, 0)`` now and
then, so an exact query from one source misses the other. The rule, applied identically to
the query and to the database:

1. a segment of at most ``min_frames`` analysis frames (default :data:`FUZZY_MIN_FRAMES`
   = 2, i.e. <= 67 ms at 30 fps) is a transition and is dropped;
2. neighbours that now carry the same vector merge into one segment; the frames of
   dropped segments belong to the stable segment before them (a clip's leading
   transitions to its first stable segment), so the segments still tile each clip.

The query's sets then stay single vectors, consecutive sets are disjoint (merging leaves no
two equal neighbours), and the database side is the same rule applied to every clip's
stored segments (:func:`smooth_segments`, computed on first use and kept in memory). A hit's
frame range covers the dropped frames inside it; its ``start_segment``/``end_segment`` are
numbers of the stored (exact) segments. Because both sides smooth alike, a query cut from a
database clip always finds its own place again: its smoothed sequence is a contiguous piece
of the clip's (only pieces truncated to <= ``min_frames`` at the excerpt's ends can drop out).
``fuzzy=False`` matches the exact segments.

Masking (``mask=`` feature names) is the thesis's other kind of fuzziness: a masked feature
may take any value. Rather than expanding every set to all values of the masked features --
which leaves database stretches split only by masked features unmerged -- the query and the
database are both segmented on the unmasked features alone (the database side projected from
the stored segments) -- Müller et al.'s adaptive treatment of fuzzy queries, in the case of
one mask shared by every set.

Public functions: :func:`query_from_motion`, :func:`query_from_values`,
:func:`infer_body_map`, :func:`smooth_runs`, :func:`smooth_segments`, and the database
helpers behind :class:`workbench.database.MotionDatabase`'s ``segments``, ``search``,
``query_from_clip`` and ``features``.
"""
from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

try:  # pandas >= 3: a DataFrame from ready-made column blocks, without per-column inference
    from pandas.api.internals import create_dataframe_from_blocks as _frame_from_blocks
except ImportError:  # pragma: no cover - older pandas: the plain constructor
    _frame_from_blocks = None

from ..core.body import ANALYSIS_FPS, ROLE_INDEX, ROLES, BodyMap, canonical_positions, resample_positions
from ..core.geometry import excerpt_bounds
from ..core.motion import Motion
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
from .index import Query
from .segments import decode_codes, encode_vectors, run_lengths, validate_cardinalities

if TYPE_CHECKING:  # pragma: no cover
    from ..io.manifest import Manifest

__all__ = [
    "FUZZY_MIN_FRAMES",
    "HitMapper",
    "RetrievalQuery",
    "clip_feature_values",
    "database_index",
    "database_segments",
    "database_trajectories",
    "dtw_search_database",
    "infer_body_map",
    "native_to_analysis",
    "query_from_clip",
    "query_from_motion",
    "query_from_values",
    "search_database",
    "smooth_runs",
    "smooth_segments",
]

#: Segments of at most this many analysis frames are transitions under ``fuzzy=True``.
FUZZY_MIN_FRAMES = 2

#: Typical adult femur length (hip joint to knee), metres; used to pick a body map's unit.
_FEMUR_M = 0.42


# ----------------------------------------------------------------------------------------
# the smoothing rule, pure arrays
# ----------------------------------------------------------------------------------------
def smooth_runs(
    codes: np.ndarray,
    lengths: np.ndarray,
    clip_index: np.ndarray,
    min_frames: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop segments of ``<= min_frames`` frames and merge equal neighbours (the fuzzy rule).

    Parameters
    ----------
    codes : (S,) int64 code of each segment, rows ordered by clip, then segment number.
    lengths : (S,) int frames of each segment (> 0).
    clip_index : (S,) int non-decreasing clip of each segment.
    min_frames : segments of at most this many frames are dropped (0: only merge equal
        neighbours, which exact segments never have).

    Returns
    -------
    first_row, last_row : (G,) int64 first and last input row (inclusive) covered by each
        smoothed segment. Within a clip they tile the rows: a dropped row belongs to the
        stable segment before it, leading dropped rows to the clip's first one. A clip whose
        every segment is dropped has no smoothed segment.
    code : (G,) int64 code of each smoothed segment.
    """
    codes = np.asarray(codes, dtype=np.int64).reshape(-1)
    lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
    clip_index = np.asarray(clip_index, dtype=np.int64).reshape(-1)
    if not (codes.size == lengths.size == clip_index.size):
        raise ValueError(f"codes, lengths, clip_index: lengths {codes.size}, {lengths.size}, {clip_index.size} differ")
    if clip_index.size and np.any(np.diff(clip_index) < 0):
        raise ValueError("clip_index: rows must be ordered by clip")
    kept = np.flatnonzero(lengths > int(min_frames))
    if kept.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy(), empty.copy()
    k_code = codes[kept]
    k_clip = clip_index[kept]
    new = np.ones(kept.size, dtype=bool)
    new[1:] = (k_code[1:] != k_code[:-1]) | (k_clip[1:] != k_clip[:-1])
    g_clip = k_clip[new]
    first_kept = kept[new]
    first_of_clip = np.ones(g_clip.size, dtype=bool)
    first_of_clip[1:] = g_clip[1:] != g_clip[:-1]
    last_of_clip = np.ones(g_clip.size, dtype=bool)
    last_of_clip[:-1] = g_clip[1:] != g_clip[:-1]
    clip_first_row = np.searchsorted(clip_index, g_clip, side="left")
    clip_last_row = np.searchsorted(clip_index, g_clip, side="right") - 1
    first_row = np.where(first_of_clip, clip_first_row, first_kept).astype(np.int64)
    next_first = np.empty_like(first_row)
    next_first[:-1] = first_row[1:]
    next_first[-1] = 0
    last_row = np.where(last_of_clip, clip_last_row, next_first - 1).astype(np.int64)
    return first_row, last_row, k_code[new]


def smooth_segments(
    segments: pd.DataFrame,
    feature_names: Sequence[str],
    cardinalities: Sequence[int],
    min_frames: int = FUZZY_MIN_FRAMES,
    features: Sequence[str] | None = None,
) -> pd.DataFrame:
    """The segment sequence fuzzy queries are matched against.

    Parameters
    ----------
    segments : a stored segments table of one feature set (rows by clip, then ``seg_no``).
    feature_names, cardinalities : the set's features and their number of values.
    min_frames : transitions of at most this many analysis frames are dropped (see the
        module doc); 0 keeps every segment.
    features : the features to segment on (default: all); other features are masked.
        Neighbouring stored segments that agree on these features merge *before* segments
        are judged short.

    Returns
    -------
    A segments table (``SEGMENT_COLUMNS``, then one int8 column per feature in ``features``)
    plus ``first_seg``, ``last_seg``: the stored ``seg_no`` range each smoothed segment
    covers. ``seg_no`` is renumbered from 0 in every clip, ``code`` encodes the kept features.
    """
    names = [str(n) for n in feature_names]
    card = validate_cardinalities(cardinalities)
    keep = names if features is None else [str(f) for f in features]
    unknown = [f for f in keep if f not in names]
    if unknown or not keep:
        raise ValueError(f"features: {unknown or keep} not a non-empty subset of {names}")
    sub_card = card[[names.index(f) for f in keep]]
    clip_codes, clip_ids = pd.factorize(segments["clip_id"].astype(str), sort=False)
    clip_codes = clip_codes.astype(np.int64)
    vecs = segments[keep].to_numpy(np.int64)
    codes = encode_vectors(vecs, sub_card)
    start = segments["start_frame"].to_numpy(np.int64)
    end = segments["end_frame"].to_numpy(np.int64)
    if features is not None and len(keep) < len(names):
        # 1. merge neighbours equal on the kept features (segment on those features alone)
        a, b, _ = smooth_runs(codes, end - start + 1, clip_codes, 0)
    else:
        a = b = np.arange(codes.size, dtype=np.int64)
    # 2. drop transitions, merge equal neighbours
    fa, fb, code = smooth_runs(codes[a], end[b] - start[a] + 1, clip_codes[a], min_frames)
    first, last = a[fa], b[fb]
    g_clip = clip_codes[first]
    first_of_clip = np.flatnonzero(np.r_[True, g_clip[1:] != g_clip[:-1]]) if g_clip.size else np.zeros(0, np.int64)
    seg_no = np.arange(g_clip.size, dtype=np.int64) - np.repeat(first_of_clip, np.diff(np.r_[first_of_clip, g_clip.size]))
    out: dict[str, Any] = {
        "clip_id": np.asarray(clip_ids, dtype=object)[g_clip],
        "feature_set": segments["feature_set"].to_numpy()[first] if "feature_set" in segments else "",
        "seg_no": seg_no,
        "start_frame": start[first],
        "end_frame": end[last],
        "start_frame_native": segments["start_frame_native"].to_numpy(np.int64)[first],
        "end_frame_native": segments["end_frame_native"].to_numpy(np.int64)[last],
        "code": code,
    }
    # the vector of the stable segment (the first row may be a leading transition)
    stable = decode_codes(code, sub_card)
    for j, f in enumerate(keep):
        out[f] = stable[:, j]
    out["first_seg"] = segments["seg_no"].to_numpy(np.int64)[first]
    out["last_seg"] = segments["seg_no"].to_numpy(np.int64)[last]
    return pd.DataFrame(out)


# ----------------------------------------------------------------------------------------
# queries
# ----------------------------------------------------------------------------------------
class RetrievalQuery(Query):
    """A :class:`workbench.index.Query` that also says how it is to be matched.

    Attributes (beyond :class:`~workbench.index.Query`'s ``sets``, ``cardinalities``,
    ``feature_names``, ``feature_set``):

    min_frames : int, transitions of at most this many analysis frames are dropped on both
        sides (0: exact matching).
    features : tuple of the features the query is segmented on (= ``feature_names``; the
        set's other features are masked).
    analysis_fps : frame rate the segments were computed at.
    segments : DataFrame of the query's own segments after the fuzzy rule: seg_no,
        start_frame, end_frame (analysis frames of the query motion, inclusive), frames,
        code, one column per feature.
    clip_id : the database clip the query was cut from (None for a motion).
    description : one line, e.g. ``"bandai_ds1/... frames 30..120"``.
    """

    def __init__(self, sets: Sequence[Iterable[int]], cardinalities: Sequence[int], feature_names: Sequence[str],
                 feature_set: str, *, min_frames: int = 0, analysis_fps: float = ANALYSIS_FPS,
                 segments: pd.DataFrame | None = None, clip_id: str | None = None, description: str = ""):
        super().__init__(sets, cardinalities, feature_names, feature_set, overlap="error")
        self.min_frames = int(min_frames)
        self.analysis_fps = float(analysis_fps)
        self.segments = segments
        self.clip_id = clip_id
        self.description = description

    @property
    def features(self) -> tuple[str, ...]:
        return tuple(self.feature_names or ())

    def __repr__(self) -> str:
        base = super().__repr__()[len("Query("):-1]
        how = f"fuzzy (transitions <= {self.min_frames} frames dropped)" if self.min_frames else "exact"
        src = f", from {self.description}" if self.description else ""
        return f"RetrievalQuery({base}; {how}{src})"


def _resolve_set(feature_set: str | FeatureSet, registry: FeatureRegistry) -> FeatureSet:
    return registry.feature_set(feature_set)


def _kept_features(fs: FeatureSet, mask: object) -> list[str]:
    if mask is None:
        return list(fs.features)
    items = [mask] if isinstance(mask, (str, int, np.integer)) else list(mask)  # type: ignore[arg-type]
    masked = set()
    for m in items:
        if isinstance(m, str):
            if m not in fs.features:
                raise ValueError(f"mask: {m!r} is not a feature of set {fs.name!r} ({list(fs.features)})")
            masked.add(m)
        else:
            j = int(m)
            if not 0 <= j < len(fs.features):
                raise ValueError(f"mask: feature index {j} outside 0..{len(fs.features) - 1} of set {fs.name!r}")
            masked.add(fs.features[j])
    kept = [f for f in fs.features if f not in masked]
    if not kept:
        raise ValueError(f"mask: masks every feature of set {fs.name!r}; nothing left to match")
    return kept


def query_from_values(
    values: np.ndarray,
    feature_set: str | FeatureSet,
    fuzzy: bool = True,
    *,
    mask: object = None,
    min_frames: int | None = None,
    analysis_fps: float = ANALYSIS_FPS,
    clip_id: str | None = None,
    description: str = "",
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> RetrievalQuery:
    """Query from a per-frame feature matrix of the query motion.

    Parameters
    ----------
    values : (F, n) int8 features of ``feature_set`` at ``analysis_fps`` (F >= 1).
    feature_set : the set's name (or :class:`~workbench.features.FeatureSet`).
    fuzzy : apply the fuzzy rule (module doc): drop transitions of ``<= min_frames`` frames.
    mask : feature names or indices that may take any value.
    min_frames : transition length under ``fuzzy`` (default :data:`FUZZY_MIN_FRAMES`).

    Raises ValueError when nothing stable is left (every segment a transition).
    """
    fs = _resolve_set(feature_set, registry)
    vals = np.asarray(values)
    if vals.ndim != 2 or vals.shape[1] != len(fs.features) or vals.shape[0] == 0:
        raise ValueError(f"values: expected shape (frames >= 1, {len(fs.features)}) for set {fs.name!r}, got {vals.shape}")
    kept = _kept_features(fs, mask)
    cols = [fs.features.index(f) for f in kept]
    card = np.asarray(fs.cardinalities, dtype=np.int64)[cols]
    sub = vals[:, cols]
    codes = encode_vectors(sub, card)
    starts, ends = run_lengths(codes)
    mf = (FUZZY_MIN_FRAMES if min_frames is None else int(min_frames)) if fuzzy else 0
    if mf < 0:
        raise ValueError(f"min_frames = {mf}: must be >= 0")
    first, last, gcode = smooth_runs(codes[starts], ends - starts + 1, np.zeros(starts.size, np.int64), mf)
    if gcode.size == 0:
        raise ValueError(f"query ({description or 'motion'}, set {fs.name!r}): every segment lasts <= {mf} "
                         "analysis frames, nothing stable to search for; use a longer excerpt or fuzzy=False")
    seg = pd.DataFrame({"seg_no": np.arange(gcode.size), "start_frame": starts[first], "end_frame": ends[last]})
    seg["frames"] = seg["end_frame"] - seg["start_frame"] + 1
    seg["code"] = gcode
    stable = decode_codes(gcode, card)
    for j, f in enumerate(kept):
        seg[f] = stable[:, j]
    return RetrievalQuery([[int(c)] for c in gcode], card, kept, fs.name, min_frames=mf,
                          analysis_fps=analysis_fps, segments=seg, clip_id=clip_id, description=description)


def _femur_length_m(global_pos: np.ndarray, joint_names: Sequence[str], bm: BodyMap) -> float:
    idx = bm.joint_indices(list(joint_names))
    pos = bm.to_y_up_metres(global_pos[:, idx])
    left = np.linalg.norm(pos[:, ROLE_INDEX["l_hip"]] - pos[:, ROLE_INDEX["l_knee"]], axis=-1)
    right = np.linalg.norm(pos[:, ROLE_INDEX["r_hip"]] - pos[:, ROLE_INDEX["r_knee"]], axis=-1)
    return float(np.median(0.5 * (left + right)))


@functools.lru_cache(maxsize=4)
def _load_manifest_cached(path: str, mtime_ns: int) -> "Manifest":
    from ..io.manifest import load_manifest

    return load_manifest(path)


def _manifest(manifest: "Manifest | str | os.PathLike[str] | None") -> "Manifest":
    """The given manifest, one read from a path, or the project's (each file parsed once
    while it is unchanged: the project's manifest takes ~0.2 s to read)."""
    from ..io.manifest import Manifest, default_manifest_path

    if isinstance(manifest, Manifest):
        return manifest
    path = os.fspath(default_manifest_path() if manifest is None else manifest)
    return _load_manifest_cached(path, os.stat(path).st_mtime_ns)


def infer_body_map(motion: Motion, manifest: "Manifest | str | os.PathLike[str] | None" = None) -> BodyMap:
    """The manifest source whose body map fits ``motion``'s skeleton.

    A source fits when every joint its roles name is one of the motion's joints. When
    several (source, unit) pairs fit -- CMU BVH and ASF skeletons share joint names but not
    units, and a source's files may override its unit -- the one giving the most plausible
    thigh (femur length closest to 0.42 m on the first frames, in log ratio) wins.

    Raises ValueError naming the sources and the joints each lacks when none fits.
    """
    from ..core.body import body_map_for

    man = _manifest(manifest)
    names = set(motion.joint_names)
    fitting, lacking = [], {}
    for name, spec in man.sources.items():
        need = [j for j in spec.roles.values() if j]
        miss = [j for j in need if j not in names]
        if miss:
            lacking[name] = miss
        else:
            fitting.append(spec)
    if not fitting:
        detail = "; ".join(f"{s}: lacks {m[:4]}{' ...' if len(m) > 4 else ''}" for s, m in lacking.items())
        raise ValueError(f"no manifest source's body map fits this skeleton (joints {motion.joint_names[:8]} ...): "
                         f"{detail}. Pass body_map= (a workbench.BodyMap) or source=")
    overrides: dict[str, set[float]] = {}
    for e in man.motion_files():
        if e.unit is not None:
            overrides.setdefault(e.source, set()).add(float(e.unit))
    candidates = [(spec, u) for spec in fitting for u in sorted({float(spec.unit)} | overrides.get(spec.name, set()))]
    if len(candidates) == 1:
        return body_map_for(candidates[0][0], candidates[0][1])
    sample = motion.slice(0, min(motion.n_frames, 10)).global_positions()
    best = min(candidates, key=lambda c: (abs(np.log(max(_femur_length_m(sample, motion.joint_names,
                                                                          body_map_for(c[0], c[1])), 1e-9) / _FEMUR_M)),
                                          c[1] != float(c[0].unit)))
    return body_map_for(best[0], best[1])


def _motion_positions(
    motion: Motion | np.ndarray,
    analysis_fps: float,
    body_map: BodyMap | None,
    source: str | None,
    manifest: "Manifest | str | None",
    fps: float | None,
) -> np.ndarray:
    """Canonical positions (F, len(ROLES), 3) at ``analysis_fps`` of a motion or array."""
    if isinstance(motion, Motion):
        if body_map is None:
            if source is not None:
                from ..core.body import body_map_for

                body_map = body_map_for(_manifest(manifest).source_spec(source))
            else:
                body_map = infer_body_map(motion, manifest)
        return canonical_positions(motion, body_map, fps=analysis_fps)
    pos = np.asarray(motion)
    if pos.ndim != 3 or pos.shape[1:] != (len(ROLES), 3):
        raise ValueError(f"motion: expected a Motion or canonical positions (frames, {len(ROLES)}, 3) "
                         f"(roles in workbench.body.ROLES order), got {type(motion).__name__} of shape {pos.shape}")
    if fps is not None and abs(float(fps) - analysis_fps) > 1e-9:
        pos = resample_positions(pos.astype(np.float64), float(fps), analysis_fps)
    return pos.astype(np.float32, copy=False)


def query_from_motion(
    motion: Motion | np.ndarray,
    feature_set: str | FeatureSet = "legs",
    fuzzy: bool = True,
    *,
    start_frame: int | None = None,
    end_frame: int | None = None,
    body_map: BodyMap | None = None,
    source: str | None = None,
    manifest: "Manifest | str | None" = None,
    fps: float | None = None,
    mask: object = None,
    min_frames: int | None = None,
    analysis_fps: float = ANALYSIS_FPS,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> RetrievalQuery:
    """Query from a motion's own segment sequence (thesis 3.1.2: query by example).

    Parameters
    ----------
    motion : a :class:`~workbench.motion.Motion` (native skeleton), or canonical positions
        (F, len(ROLES), 3) float, Y-up, metres (at ``fps``, default ``analysis_fps``).
    feature_set : the feature set to query with, e.g. ``"legs"`` or ``"arms"``.
    fuzzy : apply the fuzzy rule (module doc).
    start_frame, end_frame : the excerpt to query with, in the motion's NATIVE frames,
        inclusive (as ``db.query_from_clip`` and hits tables count them; default: the whole
        motion; for a position array, its rows). The same as passing
        ``motion[start_frame:end_frame + 1]`` (a Motion slices like a list: ``m[a:b]`` is
        frames ``a .. b - 1``). Features are computed on the excerpt alone, so near its ends
        they can differ from a whole clip's; for a clip of the database,
        ``db.query_from_clip`` slices the clip's stored features instead.
    body_map : how the motion's joints map to canonical roles; default: the manifest
        source named by ``source``, else the one inferred from the joint names
        (:func:`infer_body_map`).
    manifest : manifest (or its path) for ``source`` / inference; default: the project's.
    fps : frame rate of a position array (ignored for a Motion, which knows its own).
    mask : feature names (or indices) of the set that may take any value.
    min_frames : transition length under ``fuzzy`` (default :data:`FUZZY_MIN_FRAMES`).
    analysis_fps : the database's analysis rate (30 fps by default).

    Returns
    -------
    A :class:`RetrievalQuery`; pass it to ``db.search``.
    """
    if start_frame is not None or end_frame is not None:
        s, e = excerpt_bounds(start_frame, end_frame, len(motion))
        motion = motion[s:e + 1]
    fs = _resolve_set(feature_set, registry)
    pos = _motion_positions(motion, analysis_fps, body_map, source, manifest, fps)
    values = registry.compute_features(pos, analysis_fps, fs)
    what = f"motion {motion.source}" if isinstance(motion, Motion) and motion.source else "motion"
    return query_from_values(values, fs, fuzzy, mask=mask, min_frames=min_frames, analysis_fps=analysis_fps,
                             description=what, registry=registry)


