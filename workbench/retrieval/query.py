"""Relational retrieval against a database: queries from motions and clips, fuzzy matching, hits.

Thesis 3.1.2 (after Müller, Röder and Clausen 2005): a query is a sequence of sets of
allowed feature vectors ``V_1 .. V_L`` and a hit is a run of ``L`` consecutive database
segments ``w_k .. w_{k+L-1}`` with ``w_{k+l-1} in V_l``. :mod:`workbench.retrieval.index`
evaluates hits with inverted lists; this module builds the queries and says, in the query's
``fuzzy`` mode, which segment sequence they are matched against and how.

Fuzzy modes (``fuzzy=`` of :func:`query_from_values`, :func:`query_from_motion`,
``db.query_from_clip``)
---------------------------------------------------------------------------------------
``"transitions"`` (also ``True``; the workbench default, NOT the thesis's rule)
    Short segments are dropped on both sides (below); the query's sets are single vectors.
``"sets"`` (the thesis's, 3.1.2)
    Each query segment ``l`` gets a set ``V_l`` of allowed vectors, given
    (:func:`query_from_sets`) or derived from the query (below); hits are
    ``Hit = ∩_l (L(V_l) − l + 1)`` on the EXACT stored database segments, one database
    segment per set.
``"adaptive"`` (Müller et al. 2005, "adaptive fuzzy hits"; not in the thesis)
    The sets of ``"sets"``, but database segments falling consecutively into the same
    ``V_l`` are merged before matching, so a run of different-but-allowed vectors counts as
    one segment (:func:`workbench.retrieval.index.search_adaptive_positions`).
``"exact"`` (also ``False``)
    The query's exact segments, one single-vector set each, against the exact segments.

The transition rule (``fuzzy="transitions"``)
---------------------------------------------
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

Why it is the default: derived sets can only accept, in the database, the transition
vectors the example itself shows; a CMU walk's one-frame ``(1, 1)`` that a Bandai example
never passes through still breaks every hit. Dropping short segments on the database side
too is what lets one source's example find the other's walks. Measured on the shared corpus
(Bandai ``dataset-1_walk_normal_001`` frames 3-51, legs, own clip excluded): 568 hits in
182 clips, 22 of them CMU walks, under ``"transitions"``; 316 hits and 1 CMU walk clip
under ``"sets"``, ``"adaptive"`` and ``"exact"`` alike (the excerpt shows no transition,
so its derived sets are single vectors). Hand-written sets
allowing each step's passing pose (``[[(0,1), (1,1)], [(1,0), (0,0)], [(0,1), (1,1)]]``)
reach 32 CMU walk clips under ``"sets"`` (602 hits) and 35 under ``"adaptive"`` (874 hits,
414 of them walks). The arm query (Bandai punch 002, frames 40-120): 42 hits under
``"transitions"``, 52 under the other three.

Sets derived from the query (``fuzzy="sets"`` / ``"adaptive"``)
----------------------------------------------------------------
:func:`derive_sets`: the query's exact segments go through the transition rule above, which
gives the stable segments ``S_1 .. S_L`` (the same ones, and the same frame ranges, as the
``"transitions"`` query); then

    V_l = {S_l} ∪ (T_l − {S_{l−1}, S_{l+1}} − V_{l−1})

where ``T_l`` holds the vectors of the transitions the rule folded into stable segment ``l``
(those after it, a clip's leading ones, and any between two equal stable neighbours). In
words: a set allows the pose and the transition vectors the example itself passes through
while in that pose. The two subtractions keep consecutive sets disjoint (thesis 3.1.2): a
transition vector that is the neighbouring pose stays that pose's, and one shown after two
consecutive poses is allowed only in the earlier set. ``min_frames=0`` (no transitions)
gives singleton sets, i.e. the exact query. Masked features (``mask=``) expand every set to
all values of the masked features; the query is then segmented on the unmasked features.

Masking under ``"transitions"``/``"exact"`` (``mask=`` feature names) is the thesis's other
kind of fuzziness: a masked feature may take any value. Rather than expanding every set to
all values of the masked features -- which leaves database stretches split only by masked
features unmerged -- the query and the database are both segmented on the unmasked features
alone (the database side projected from the stored segments) -- Müller et al.'s adaptive
treatment of fuzzy queries, in the case of one mask shared by every set.

How to choose: ``"transitions"`` to find a motion across sources (the default);
``"sets"`` to reproduce the thesis's formula literally, or to search with hand-written sets;
``"adaptive"`` when a set holds several vectors that may follow one another in the database
(hand-written sets, masks); ``"exact"`` to see what the raw segments match.

Public functions: :func:`query_from_motion`, :func:`query_from_values`,
:func:`query_from_sets`, :func:`derive_sets`, :func:`fuzzy_mode`, :func:`infer_body_map`,
:func:`smooth_runs`, :func:`smooth_segments`, and the database helpers behind
:class:`workbench.database.MotionDatabase`'s ``segments``, ``search``, ``query_from_clip``
and ``features``.
"""
from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..errors import MotionError, QueryError, TableError

try:  # pandas >= 3: a DataFrame from ready-made column blocks, without per-column inference
    from pandas.api.internals import create_dataframe_from_blocks as _frame_from_blocks
except ImportError:  # pragma: no cover - older pandas: the plain constructor
    _frame_from_blocks = None

from ..core.body import ANALYSIS_FPS, ROLES, BodyMap, canonical_positions, resample_positions
from ..core.geometry import excerpt_bounds, femur_length
from ..core.motion import Motion
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
from .index import Query
from .segments import decode_codes, encode_vectors, run_lengths, validate_cardinalities

if TYPE_CHECKING:  # pragma: no cover
    from ..io.manifest import Manifest

__all__ = [
    "FUZZY_MIN_FRAMES",
    "FUZZY_MODES",
    "THESIS_FUZZY_MODE",
    "RetrievalQuery",
    "derive_sets",
    "fuzzy_mode",
    "infer_body_map",
    "query_from_motion",
    "query_from_sets",
    "query_from_values",
    "smooth_runs",
    "smooth_segments",
]

#: Segments of at most this many analysis frames are transitions (``fuzzy="transitions"``,
#: and the transitions folded into derived sets under ``"sets"``/``"adaptive"``).
FUZZY_MIN_FRAMES = 2

#: The ways a query is matched (module doc); ``True`` means ``"transitions"``, ``False`` ``"exact"``.
FUZZY_MODES: tuple[str, ...] = ("transitions", "sets", "adaptive", "exact")

#: The mode that is the thesis's own rule (3.1.2): sets of allowed vectors on exact segments.
THESIS_FUZZY_MODE = "sets"

FuzzyArg = bool | str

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
        raise TableError(f"codes, lengths, clip_index: lengths {codes.size}, {lengths.size}, {clip_index.size} differ")
    if clip_index.size and np.any(np.diff(clip_index) < 0):
        raise TableError("clip_index: rows must be ordered by clip")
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
        raise TableError(f"features: {unknown or keep} not a non-empty subset of {names}")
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
    seg_no = np.arange(g_clip.size, dtype=np.int64) - np.repeat(
        first_of_clip, np.diff(np.r_[first_of_clip, g_clip.size])
    )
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
def fuzzy_mode(fuzzy: object) -> str:
    """The mode name of a ``fuzzy=`` argument: one of :data:`FUZZY_MODES`.

    ``True`` is ``"transitions"`` (the old boolean's meaning), ``False`` is ``"exact"``.
    Raises ValueError for anything else, naming the modes.
    """
    if fuzzy is True:
        return "transitions"
    if fuzzy is False:
        return "exact"
    if isinstance(fuzzy, str) and fuzzy in FUZZY_MODES:
        return fuzzy
    raise QueryError(f"fuzzy={fuzzy!r}: expected one of {list(FUZZY_MODES)} (or True = 'transitions', "
                     "False = 'exact')")


_MODE_NOTES = {
    "transitions": "workbench default; not the thesis's",
    "sets": "thesis 3.1.2",
    "adaptive": "Müller et al. 2005 adaptive fuzzy hits; not the thesis's",
    "exact": "exact segments",
}


class RetrievalQuery(Query):
    """A :class:`workbench.retrieval.index.Query` that also says how it is to be matched.

    Attributes (beyond :class:`~workbench.retrieval.index.Query`'s ``sets``,
    ``cardinalities``, ``feature_names``, ``feature_set``):

    fuzzy : str, the mode (one of :data:`FUZZY_MODES`, module doc): ``"transitions"``
        drops transitions on both sides, ``"sets"`` (the thesis's) and ``"adaptive"`` match
        the sets against the exact stored segments (``"adaptive"`` merging runs in one set),
        ``"exact"`` matches exact segments.
    min_frames : int, the transition length: under ``"transitions"`` dropped on both sides,
        under derived ``"sets"``/``"adaptive"`` folded into the sets (0: none; always 0 for
        ``"exact"`` and for given sets).
    features : tuple of the features the database side is segmented on (= ``feature_names``;
        under ``"transitions"``/``"exact"`` the set's other features are masked).
    mask : tuple of the set's masked features (empty: none).
    analysis_fps : frame rate the segments were computed at.
    segments : DataFrame of the query's own segments after the transition rule (one row per
        set): seg_no, start_frame, end_frame (analysis frames of the query motion,
        inclusive), frames, code, one column per segmented feature; None for given sets.
    clip_id : the database clip the query was cut from (None for a motion).
    description : one line, e.g. ``"bandai_ds1/... frames 30..120"``.
    positions : (F, len(ROLES), 3) float32 canonical positions (Y-up, metres) at
        ``analysis_fps`` of the excerpt or motion the query was made from (set by
        :func:`query_from_motion` and ``db.query_from_clip``; None for sets given by hand).
        The ranking (``db.search(..., rank="dtw")``) compares hits with this motion.
    """

    def __init__(self, sets: Sequence[Iterable[int]], cardinalities: Sequence[int] | np.ndarray,
                 feature_names: Sequence[str], feature_set: str, *, min_frames: int = 0,
                 analysis_fps: float = ANALYSIS_FPS,
                 segments: pd.DataFrame | None = None, clip_id: str | None = None, description: str = "",
                 fuzzy: FuzzyArg | None = None, mask: Sequence[str] = (), positions: np.ndarray | None = None):
        super().__init__(sets, cardinalities, feature_names, feature_set, overlap="error")
        self.min_frames = int(min_frames)
        # without a mode, the old meaning of min_frames: > 0 dropped transitions, 0 exact
        self.fuzzy = fuzzy_mode(fuzzy) if fuzzy is not None else ("transitions" if self.min_frames else "exact")
        self.mask = tuple(str(m) for m in mask)
        self.analysis_fps = float(analysis_fps)
        self.segments = segments
        self.clip_id = clip_id
        self.description = description
        if positions is not None:
            positions = np.array(positions, dtype=np.float32)    # a copy of its own
            if positions.ndim != 3 or positions.shape[1:] != (len(ROLES), 3) or positions.shape[0] == 0:
                raise QueryError(f"positions: expected shape (frames >= 1, {len(ROLES)}, 3), got {positions.shape}")
            positions.setflags(write=False)       # the ranking caches trajectories made from it
        self.positions = positions
        #: ranking trajectories of ``positions``, keyed by (joints, trajectory definition)
        self.trajectories: dict[tuple, np.ndarray] = {}

    @property
    def features(self) -> tuple[str, ...]:
        return tuple(self.feature_names or ())

    @property
    def on_exact_segments(self) -> bool:
        """True when the database side is its exact stored segments on every feature of the
        set (``"sets"``, ``"adaptive"``)."""
        return self.fuzzy in ("sets", "adaptive")

    def __repr__(self) -> str:
        base = super().__repr__()[len("Query("):-1]
        how = f"fuzzy={self.fuzzy!r} ({_MODE_NOTES[self.fuzzy]})"
        if self.fuzzy == "transitions":
            how += f": transitions <= {self.min_frames} frames dropped on both sides"
        elif self.on_exact_segments:
            how += (f": sets derived with transitions <= {self.min_frames} frames" if self.segments is not None
                    else ": sets given") + ", exact database segments"
        if self.mask:
            how += f"; masked {list(self.mask)}"
        src = f", from {self.description}" if self.description else ""
        return f"RetrievalQuery({base}; {how}{src})"


def _resolve_set(feature_set: str | FeatureSet, registry: FeatureRegistry) -> FeatureSet:
    return registry.feature_set(feature_set)


def _kept_features(fs: FeatureSet, mask: object) -> list[str]:
    if mask is None:
        return list(fs.features)
    items = [mask] if isinstance(mask, (str, int, np.integer)) else list(mask)  # type: ignore[call-overload]
    masked = set()
    for m in items:
        if isinstance(m, str):
            if m not in fs.features:
                raise QueryError(f"mask: {m!r} is not a feature of set {fs.name!r} ({list(fs.features)})")
            masked.add(m)
        else:
            j = int(m)
            if not 0 <= j < len(fs.features):
                raise QueryError(f"mask: feature index {j} outside 0..{len(fs.features) - 1} of set {fs.name!r}")
            masked.add(fs.features[j])
    kept = [f for f in fs.features if f not in masked]
    if not kept:
        raise QueryError(f"mask: masks every feature of set {fs.name!r}; nothing left to match")
    return kept


def derive_sets(
    codes: np.ndarray,
    lengths: np.ndarray,
    min_frames: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """The sets of allowed vectors of a query's segment sequence (module doc, "Sets derived").

    Parameters
    ----------
    codes : (S,) int64 codes of the query's exact segments, in order (neighbours differ).
    lengths : (S,) int frames of each segment (> 0).
    min_frames : segments of at most this many frames are transitions.

    Returns
    -------
    first_row, last_row, stable : (L,) int64 as :func:`smooth_runs` (one clip): the exact
        segments each stable segment covers and its code ``S_l``.
    sets : L sorted int64 code arrays, ``V_l = {S_l} ∪ (T_l − {S_{l−1}, S_{l+1}} − V_{l−1})``
        with ``T_l`` the codes of the transitions among rows ``first_row[l] .. last_row[l]``;
        consecutive sets are disjoint.
    """
    codes = np.asarray(codes, dtype=np.int64).reshape(-1)
    lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
    first, last, stable = smooth_runs(codes, lengths, np.zeros(codes.size, np.int64), min_frames)
    sets: list[np.ndarray] = []
    previous = np.zeros(0, np.int64)
    for l in range(stable.size):                     # loop over query segments: few
        rows = slice(int(first[l]), int(last[l]) + 1)
        transitions = codes[rows][lengths[rows] <= min_frames]
        neighbours = stable[max(l - 1, 0):l + 2]
        allowed = np.setdiff1d(np.setdiff1d(transitions, neighbours), previous)
        current = np.union1d(stable[l:l + 1], allowed)
        sets.append(current)
        previous = current
    return first, last, stable, sets


def query_from_values(
    values: np.ndarray,
    feature_set: str | FeatureSet,
    fuzzy: FuzzyArg = "transitions",
    *,
    mask: object = None,
    min_frames: int | None = None,
    analysis_fps: float = ANALYSIS_FPS,
    clip_id: str | None = None,
    description: str = "",
    positions: np.ndarray | None = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> RetrievalQuery:
    """Query, matched under a fuzzy mode, from a per-frame feature matrix of the query motion.

    Not :meth:`workbench.retrieval.index.Query.exact_from_values` (old name
    ``Query.from_values``), which makes a plain EXACT :class:`~workbench.retrieval.index.Query`
    of every segment. This function makes a :class:`RetrievalQuery` that carries its mode
    (default ``"transitions"``, the workbench's rule, not the thesis's).

    Parameters
    ----------
    values : (F, n) int8 features of ``feature_set`` at ``analysis_fps`` (F >= 1).
    feature_set : the set's name (or :class:`~workbench.features.FeatureSet`).
    fuzzy : the mode (module doc): ``"transitions"`` (or True; default) drops transitions of
        ``<= min_frames`` frames on both sides; ``"sets"`` (the thesis's) derives a set of
        allowed vectors per stable segment (:func:`derive_sets`) and matches it against the
        exact database segments; ``"adaptive"`` the same sets with runs in one set merged;
        ``"exact"`` (or False) the exact segments.
    mask : feature names or indices that may take any value.
    min_frames : transition length (default :data:`FUZZY_MIN_FRAMES`; ignored by ``"exact"``).
    positions : (F, len(ROLES), 3) canonical positions of the motion the values were computed
        from (kept as :attr:`RetrievalQuery.positions`, for the ranking).

    Raises ValueError when nothing stable is left (every segment a transition).
    """
    mode = fuzzy_mode(fuzzy)
    fs = _resolve_set(feature_set, registry)
    vals = np.asarray(values)
    if vals.ndim != 2 or vals.shape[1] != len(fs.features) or vals.shape[0] == 0:
        raise QueryError(
            f"values: expected shape (frames >= 1, {len(fs.features)}) for set {fs.name!r}, got {vals.shape}"
        )
    if positions is not None and np.shape(positions)[0] != vals.shape[0]:
        raise QueryError(f"positions: {np.shape(positions)[0]} frames for {vals.shape[0]} frames of feature values")
    kept = _kept_features(fs, mask)
    masked = tuple(f for f in fs.features if f not in kept)
    cols = [fs.features.index(f) for f in kept]
    card = np.asarray(fs.cardinalities, dtype=np.int64)[cols]
    sub = vals[:, cols]
    codes = encode_vectors(sub, card)
    starts, ends = run_lengths(codes)
    mf = (FUZZY_MIN_FRAMES if min_frames is None else int(min_frames)) if mode != "exact" else 0
    if mf < 0:
        raise QueryError(f"min_frames = {mf}: must be >= 0")
    first, last, gcode, kept_sets = derive_sets(codes[starts], ends - starts + 1, mf)
    if gcode.size == 0:
        raise QueryError(f"query ({description or 'motion'}, set {fs.name!r}): every segment lasts <= {mf} "
                         "analysis frames, nothing stable to search for; use a longer excerpt or fuzzy='exact'")
    seg = pd.DataFrame({"seg_no": np.arange(gcode.size), "start_frame": starts[first], "end_frame": ends[last]})
    seg["frames"] = seg["end_frame"] - seg["start_frame"] + 1
    seg["code"] = gcode
    stable = decode_codes(gcode, card)
    for j, f in enumerate(kept):
        seg[f] = stable[:, j]
    common = dict(analysis_fps=analysis_fps, segments=seg, clip_id=clip_id, description=description, mask=masked,
                  positions=positions)
    if mode in ("transitions", "exact"):
        return RetrievalQuery([[int(c)] for c in gcode], card, kept, fs.name, min_frames=mf, fuzzy=mode, **common)
    # sets / adaptive: the kept-feature sets, masked features expanded, over the whole set
    full_sets = []
    for codes_l in kept_sets:                      # loop over query sets: few
        vecs = decode_codes(codes_l, card)
        full = np.full((vecs.shape[0], len(fs.features)), None, dtype=object)
        full[:, cols] = vecs
        full_sets.append([list(v) for v in full])
    q = Query.from_vectors(full_sets, fs.cardinalities, fs.features, fs.name)
    return RetrievalQuery(q.sets, fs.cardinalities, fs.features, fs.name, min_frames=mf, fuzzy=mode, **common)


def query_from_sets(
    vectors: Sequence[object],
    feature_set: str | FeatureSet,
    fuzzy: FuzzyArg = "sets",
    *,
    analysis_fps: float = ANALYSIS_FPS,
    description: str = "",
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> RetrievalQuery:
    """Query from hand-written sets of allowed vectors (thesis 3.1.2), matched on the exact
    database segments.

    Parameters
    ----------
    vectors : ``vectors[l]`` is ``V_l``: one vector (entries are values, ``None``/``-1`` for
        any value) or a list of such vectors, as :meth:`~workbench.retrieval.index.Query.
        from_vectors`; consecutive sets must be disjoint.
    feature_set : the set the vectors are over (all its features, in its order).
    fuzzy : ``"sets"`` (the thesis's formula, one database segment per set; default) or
        ``"adaptive"`` (database runs within one set merged first).

    Example: the thesis's walk with the passing pose allowed in either step,
    ``query_from_sets([[(1, 0), (0, 0)], (0, 1), (1, 0)], "legs", "adaptive")``.
    """
    mode = fuzzy_mode(fuzzy)
    if mode not in ("sets", "adaptive"):
        raise QueryError(f"fuzzy={fuzzy!r}: given sets are matched as 'sets' or 'adaptive'")
    fs = _resolve_set(feature_set, registry)
    q = Query.from_vectors(list(vectors), fs.cardinalities, fs.features, fs.name)
    return RetrievalQuery(q.sets, fs.cardinalities, fs.features, fs.name, min_frames=0, fuzzy=mode,
                          analysis_fps=analysis_fps, description=description)


def _femur_length_m(global_pos: np.ndarray, joint_names: Sequence[str], bm: BodyMap) -> float:
    """Femur length in metres (:func:`workbench.core.geometry.femur_length`) of file-unit
    positions ``(F, J, 3)`` read through the body map ``bm``."""
    return float(femur_length(bm.to_y_up_metres(global_pos[:, bm.joint_indices(list(joint_names))])))


@functools.lru_cache(maxsize=4)
def _load_manifest_cached(path: str, mtime_ns: int) -> Manifest:
    from ..io.manifest import load_manifest

    return load_manifest(path)


def _manifest(manifest: Manifest | str | os.PathLike[str] | None) -> Manifest:
    """The given manifest, one read from a path, or the project's (each file parsed once
    while it is unchanged: the project's manifest takes ~0.2 s to read)."""
    from ..io.manifest import Manifest, default_manifest_path

    if isinstance(manifest, Manifest):
        return manifest
    path = os.fspath(default_manifest_path() if manifest is None else manifest)
    return _load_manifest_cached(path, os.stat(path).st_mtime_ns)


def infer_body_map(motion: Motion, manifest: Manifest | str | os.PathLike[str] | None = None) -> BodyMap:
    """The body map of ``motion``'s skeleton: a manifest source's, else one inferred for any rig.

    1. Manifest sources: a source fits when every joint its roles name is one of the
       motion's joints. When several (source, unit) pairs fit -- CMU BVH and ASF skeletons
       share joint names but not units, and a source's files may override its unit -- the
       one giving the most plausible thigh (femur length closest to 0.42 m on the first
       frames, in log ratio) wins.
    2. Otherwise :func:`workbench.core.rigs.infer_rig_body_map`: roles from the joint names
       of the common conventions (CMU/MotionBuilder, Mixamo, Reallusion, SMPL, Unreal,
       Bandai), else from bone geometry; up axis and unit from the first frame; checked for
       sense (head above feet, left and right not swapped).

    Raises BodyMapError (a ValueError) naming the missing roles and the call that fixes it
    when neither fits.
    """
    from ..core.body import body_map_for
    from ..core.rigs import infer_rig_body_map

    man = _manifest(manifest)
    names = set(motion.joint_names)
    fitting = [spec for spec in man.sources.values() if all(j in names for j in spec.roles.values() if j)]
    if not fitting:
        return infer_rig_body_map(motion)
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
    manifest: Manifest | str | None,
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
        raise MotionError(f"motion: expected a Motion or canonical positions (frames, {len(ROLES)}, 3) "
                         f"(roles in workbench.body.ROLES order), got {type(motion).__name__} of shape {pos.shape}")
    if fps is not None and abs(float(fps) - analysis_fps) > 1e-9:
        pos = resample_positions(pos.astype(np.float64), float(fps), analysis_fps)
    return pos.astype(np.float32, copy=False)


def query_from_motion(
    motion: Motion | np.ndarray,
    feature_set: str | FeatureSet = "legs",
    fuzzy: FuzzyArg = "transitions",
    *,
    start_frame: int | None = None,
    end_frame: int | None = None,
    body_map: BodyMap | None = None,
    source: str | None = None,
    manifest: Manifest | str | None = None,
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
    fuzzy : the mode (module doc; :func:`query_from_values`): ``"transitions"`` (or True;
        default), ``"sets"`` (the thesis's), ``"adaptive"``, ``"exact"`` (or False).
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
    min_frames : transition length (default :data:`FUZZY_MIN_FRAMES`).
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
                             description=what, positions=pos, registry=registry)


