"""Feature segments: run-length merge of per-frame feature vectors (thesis 3.1.1).

For one feature set, consecutive frames with the same feature vector merge into one
segment ``(clip, start frame, end frame, vector)``. Everything here is pure array code over
a feature matrix ``values`` of shape ``(frames, n_features)``, dtype int8, where feature ``j``
takes the values ``0 .. cardinalities[j] - 1`` (2 for a boolean feature, 3 for the thesis's
ternary "moving forward / backward / still" form).

A feature vector is packed into one int64 *code* by a mixed-radix number whose first feature
is the most significant digit, so with boolean features ``(F1, F2)`` the vector ``(1, 0)``
has code ``2`` -- the code reads like the vector written as a binary number.

Frame numbers: ``start_frame``/``end_frame`` count analysis frames (``analysis_fps``, 30 fps
by default in :mod:`workbench.body`) and ``end_frame`` is INCLUSIVE. Each segment is also
mapped to the clip's native frame rate by :func:`analysis_to_native`.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..core.geometry import analysis_to_native
from ..errors import FeatureError, TableError

__all__ = [
    "SEGMENT_COLUMNS",
    "analysis_to_native",
    "code_space_size",
    "radix_weights",
    "validate_cardinalities",
    "decode_codes",
    "encode_vectors",
    "run_lengths",
    "segment_columns",
    "segments_from_clips",
    "segments_table",
]

#: Fixed columns of a segments table, in order; one int8 column per feature follows.
SEGMENT_COLUMNS: tuple[str, ...] = (
    "clip_id", "feature_set", "seg_no", "start_frame", "end_frame",
    "start_frame_native", "end_frame_native", "code",
)


def validate_cardinalities(cardinalities: Sequence[int] | np.ndarray) -> np.ndarray:
    """Cardinalities as int64 ``(n,)``; raises ValueError unless each is >= 2 and their product < 2**62."""
    card = np.asarray(cardinalities, dtype=np.int64).reshape(-1)
    if card.size == 0:
        raise FeatureError("cardinalities: a feature set needs at least one feature")
    if np.any(card < 2):
        bad = int(np.flatnonzero(card < 2)[0])
        raise FeatureError(f"cardinalities[{bad}] = {int(card[bad])}: each feature needs >= 2 values")
    # Python ints: the product must not overflow int64 (codes are int64).
    if int(np.prod([int(c) for c in card], dtype=object)) >= 2**62:
        raise FeatureError(f"cardinalities {card.tolist()}: code space exceeds 2**62, split the feature set")
    return card


def radix_weights(card: np.ndarray) -> np.ndarray:
    """Mixed-radix place values ``(n,)`` int64, first feature most significant."""
    # weight_j = prod_{i > j} card_i
    return np.concatenate([np.cumprod(card[::-1])[::-1][1:], [1]]).astype(np.int64)


def code_space_size(cardinalities: Sequence[int] | np.ndarray) -> int:
    """Number of distinct feature vectors, ``prod(cardinalities)``."""
    return int(np.prod(validate_cardinalities(cardinalities)))


def encode_vectors(values: np.ndarray, cardinalities: Sequence[int] | np.ndarray) -> np.ndarray:
    """Pack feature vectors into mixed-radix codes.

    Parameters
    ----------
    values : (F, n) integer array (normally int8), ``0 <= values[:, j] < cardinalities[j]``.
    cardinalities : (n,) number of values of each feature.

    Returns
    -------
    codes : (F,) int64, ``sum_j values[:, j] * prod_{i>j} cardinalities[i]`` (first feature
        most significant).
    """
    card = validate_cardinalities(cardinalities)
    vals = np.asarray(values)
    if vals.ndim != 2 or vals.shape[1] != card.size:
        raise TableError(
            f"values: expected shape (frames, {card.size}) for {card.size} features, got {vals.shape}")
    if not np.issubdtype(vals.dtype, np.integer):
        raise TableError(f"values: expected an integer array, got dtype {vals.dtype}")
    if vals.size:
        bad = (vals < 0) | (vals >= card)
        if bad.any():
            frame, feat = (int(i) for i in np.argwhere(bad)[0])
            raise TableError(
                f"values[{frame}, {feat}] = {int(vals[frame, feat])} outside 0..{int(card[feat]) - 1}")
    return vals.astype(np.int64) @ radix_weights(card)


def decode_codes(codes: np.ndarray, cardinalities: Sequence[int] | np.ndarray) -> np.ndarray:
    """Unpack mixed-radix codes into feature vectors.

    Parameters
    ----------
    codes : (K,) integer codes from :func:`encode_vectors`.
    cardinalities : (n,) number of values of each feature.

    Returns
    -------
    values : (K, n) int8.
    """
    card = validate_cardinalities(cardinalities)
    c = np.asarray(codes, dtype=np.int64).reshape(-1)
    size = int(np.prod(card))
    if c.size and (c.min() < 0 or c.max() >= size):
        bad = int(np.flatnonzero((c < 0) | (c >= size))[0])
        raise TableError(f"codes[{bad}] = {int(c[bad])} outside 0..{size - 1} for cardinalities {card.tolist()}")
    return ((c[:, None] // radix_weights(card)) % card).astype(np.int8)


def run_lengths(codes: np.ndarray, breaks: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run-length merge of consecutive equal codes.

    Parameters
    ----------
    codes : (F,) per-frame codes (any dtype comparable with ``!=``).
    breaks : optional (B,) frame indices where a new run must start even if the code is
        unchanged (clip boundaries when several clips are concatenated).

    Returns
    -------
    starts, ends : (K,) int64 first and last (INCLUSIVE) frame of each run.
    """
    c = np.asarray(codes).reshape(-1)
    n = c.size
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    is_start = np.empty(n, dtype=bool)
    is_start[0] = True
    np.not_equal(c[1:], c[:-1], out=is_start[1:])
    if breaks is not None:
        b = np.asarray(breaks, dtype=np.int64).reshape(-1)
        is_start[b[(b >= 0) & (b < n)]] = True
    starts = np.flatnonzero(is_start).astype(np.int64)
    ends = np.empty_like(starts)
    ends[:-1] = starts[1:] - 1
    ends[-1] = n - 1
    return starts, ends


def _feature_names(feature_names: Sequence[str], n: int) -> list[str]:
    names = [str(x) for x in feature_names]
    if len(names) != n:
        raise FeatureError(f"feature_names: {len(names)} names for {n} features")
    if len(set(names)) != n:
        raise FeatureError(f"feature_names: duplicate names in {names}")
    clash = sorted(set(names) & set(SEGMENT_COLUMNS))
    if clash:
        raise FeatureError(f"feature_names: {clash} clash with the segments table's fixed columns")
    return names


def _columns(
    clip_ids: np.ndarray,
    feature_set: str,
    seg_no: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    start_nat: np.ndarray,
    end_nat: np.ndarray,
    codes: np.ndarray,
    vectors: np.ndarray,
    names: list[str],
) -> dict[str, np.ndarray]:
    columns: dict[str, np.ndarray] = {
        "clip_id": clip_ids,
        "feature_set": np.full(codes.size, feature_set, dtype=object),
        "seg_no": seg_no.astype(np.int64),
        "start_frame": start.astype(np.int64),
        "end_frame": end.astype(np.int64),
        "start_frame_native": start_nat.astype(np.int64),
        "end_frame_native": end_nat.astype(np.int64),
        "code": codes.astype(np.int64),
    }
    for j, name in enumerate(names):
        columns[name] = vectors[:, j].astype(np.int8)
    return columns


def segments_table(
    clip_id: str,
    feature_set: str,
    values: np.ndarray,
    cardinalities: Sequence[int] | np.ndarray,
    feature_names: Sequence[str],
    analysis_fps: float,
    native_fps: float,
    native_frames: int | None = None,
) -> pd.DataFrame:
    """Segments of one clip for one feature set.

    Parameters
    ----------
    clip_id : the clip's id (``clips.clip_id``).
    feature_set : name of the feature set (e.g. ``"legs"``).
    values : (F, n) int8 feature matrix at the analysis rate.
    cardinalities : (n,) values per feature.
    feature_names : (n,) column names for the vector.
    analysis_fps, native_fps : frame rates of ``values`` and of the clip's file.
    native_frames : optional native frame count, to clip the last segment's native end.

    Returns
    -------
    DataFrame with columns :data:`SEGMENT_COLUMNS` plus one int8 column per feature; one row
    per segment, ``seg_no`` 0-based, frames inclusive.
    """
    return segments_from_clips(
        [clip_id], feature_set, [values], cardinalities, feature_names,
        analysis_fps, [native_fps], None if native_frames is None else [native_frames])


def segments_from_clips(
    clip_ids: Sequence[str] | np.ndarray,
    feature_set: str,
    values: Sequence[np.ndarray],
    cardinalities: Sequence[int] | np.ndarray,
    feature_names: Sequence[str],
    analysis_fps: float,
    native_fps: float | Sequence[float] | np.ndarray,
    native_frames: Sequence[int] | np.ndarray | None = None,
) -> pd.DataFrame:
    """Segments of many clips in one vectorised pass (database builds).

    The clips' feature matrices are concatenated and run-length merged once, with a forced
    run start at every clip's first frame, so no segment spans two clips.

    Parameters
    ----------
    clip_ids : (C,) clip ids, one per matrix.
    feature_set : name of the feature set.
    values : C feature matrices ``(F_c, n)`` int8 at the analysis rate (F_c may be 0).
    cardinalities : (n,) values per feature.
    feature_names : (n,) column names for the vector.
    analysis_fps : analysis frame rate.
    native_fps : scalar or (C,) native frame rate of each clip.
    native_frames : optional (C,) native frame counts (clip the last native end frame).

    Returns
    -------
    Segments table (see :func:`segments_table`), clips in the given order, ``seg_no``
    ascending within each clip.
    """
    columns, _ = segment_columns(clip_ids, feature_set, values, cardinalities, feature_names, analysis_fps,
                                 native_fps, native_frames)
    return pd.DataFrame(columns)


def segment_columns(
    clip_ids: Sequence[str] | np.ndarray,
    feature_set: str,
    values: Sequence[np.ndarray] | np.ndarray,
    cardinalities: Sequence[int] | np.ndarray,
    feature_names: Sequence[str],
    analysis_fps: float,
    native_fps: float | Sequence[float] | np.ndarray,
    native_frames: Sequence[int] | np.ndarray | None = None,
    lengths: np.ndarray | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The columns of :func:`segments_from_clips`'s table as arrays (the table is
    ``pd.DataFrame(columns)``), and (S,) int64 each segment's clip as an index into
    ``clip_ids``. Parameters as :func:`segments_from_clips`; with ``lengths`` ((C,) frames
    per clip), ``values`` is one ``(sum(lengths), n)`` matrix of the clips back to back."""
    card = validate_cardinalities(cardinalities)
    names = _feature_names(feature_names, card.size)
    ids = np.asarray([str(c) for c in clip_ids], dtype=object)
    if lengths is not None:
        lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
        shape = np.shape(values)
        if lengths.size != ids.size or len(shape) != 2 or shape[1] != card.size or shape[0] != lengths.sum():
            raise TableError(f"values: expected shape ({int(lengths.sum())}, {card.size}) for {lengths.size} "
                             f"clips of {ids.size} ids, got {shape}")
        stacked = np.asarray(values)
    else:
        if len(values) != ids.size:
            raise TableError(f"values: {len(values)} feature matrices for {ids.size} clip ids")
        for c, v in zip(ids, values):
            shape = np.shape(v)
            if len(shape) != 2 or shape[1] != card.size:
                raise TableError(f"values for clip {c!r}: expected shape (frames, {card.size}), got {shape}")
        lengths = np.array([np.shape(v)[0] for v in values], dtype=np.int64)
        stacked = None
    nfps = np.broadcast_to(np.asarray(native_fps, dtype=np.float64), ids.shape)
    nframes = None
    if native_frames is not None:
        nframes = np.asarray(native_frames, dtype=np.int64).reshape(-1)
        if nframes.size != ids.size:
            raise TableError(f"native_frames: {nframes.size} counts for {ids.size} clips")
    if ids.size == 0 or lengths.sum() == 0:
        empty = np.zeros(0, dtype=np.int64)
        return _columns(np.zeros(0, dtype=object), feature_set, empty, empty, empty, empty, empty,
                        empty, np.zeros((0, card.size), np.int8), names), empty

    frames = stacked if stacked is not None else np.concatenate([np.asarray(v) for v in values], axis=0)
    codes = encode_vectors(frames, card)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    starts, ends = run_lengths(codes, breaks=offsets[:-1])
    # clip of each segment: the clip whose frame range holds the segment's first frame
    seg_clip = np.searchsorted(offsets, starts, side="right") - 1
    first_seg = np.searchsorted(starts, offsets[:-1])  # per clip, index of its first segment
    seg_no = np.arange(starts.size, dtype=np.int64) - first_seg[seg_clip]
    local_start = starts - offsets[seg_clip]
    local_end = ends - offsets[seg_clip]
    s_nat, e_nat = analysis_to_native(
        local_start, local_end, analysis_fps, nfps[seg_clip],
        None if nframes is None else nframes[seg_clip])
    return _columns(ids[seg_clip], feature_set, seg_no, local_start, local_end, s_nat, e_nat,
                    codes[starts], frames[starts].astype(np.int8), names), seg_clip.astype(np.int64)
