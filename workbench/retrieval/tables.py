"""Build-time retrieval tables: per-frame features, segments and inverted lists per feature set.

:func:`retrieval_tables` computes them for some clips in memory (:class:`RetrievalTables`);
:func:`build_retrieval_tables` computes them for every clip and writes them into a generation.
A database build (:func:`workbench.database.build_database`) calls the first once per
partition and merges the partitions' tables (:class:`RetrievalMerger`) into the same files
the second writes. For every registered feature set these are::

    segments/<set>.parquet   the set's segments table (workbench.segments.SEGMENT_COLUMNS
                             plus one int8 column per feature), clips in clips-table order
    index/<set>.npz          its inverted lists (workbench.index.InvertedIndex.save)
    retrieval.json           per set: features, cardinalities, definition digest; timings

How the work is shared:

* Features are computed once for the *union* of every set's features, for the clips with
  ``has_body`` (rows ``analysis_start : analysis_start + analysis_frames`` of
  ``canonical``), batched: clips are stacked into calls of about :data:`BATCH_FRAMES`
  frames and each call evaluates every feature over all its clips at once
  (``compute_features(..., clip_starts=...)``, one shared
  :class:`~workbench.features.PoseContext` per call). Body units (median humerus length,
  ...), velocity windows and hysteresis states still belong to one clip -- the batched
  features keep them per clip, so the values equal a clip-by-clip evaluation bit for bit.
* Every set is then a column subset of that matrix, segmented for all clips in one
  vectorised pass (:func:`workbench.segments.segments_from_clips`).
* Per-frame feature columns are cached in ``<cache_dir>/<feature>-<digest>.npz`` (a
  database build gives each of its partitions its own ``<db>/cache/features/<partition>/``,
  see :mod:`workbench.database.partition`; the partitions' tables are then merged by
  :func:`merge_retrieval_tables`).
  A column is keyed by the feature's definition digest (name, values, joints, the code of
  its function and of the feature package, see :func:`feature_digest`) and, per clip, by a
  digest of the clip's canonical positions and the analysis rate (which implies the file's
  sha256, its body map, unit and frame rate). An unchanged rebuild reads the columns back
  instead of recomputing them; a new or edited feature recomputes only its own column.

Why cache at all: clip by clip, evaluating the 40-feature catalogue over the shared corpus
(609 clips, 56,749 analysis frames) took about 0.8-1.6 s, nearly all per-call overhead on
short clips. Batched it takes ~0.08 s, and a 1M-frame database (10,962 clips) ~1.1 s. A
warm cache reads the corpus in ~0.06 s (1M frames: ~0.85 s, 0.4 s of it hashing the
positions), so for the built-in features it now saves little; it still pays for features
that cannot be batched (a user function without ``clip_starts`` runs clip by clip) and for
expensive user features.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..core.body import ROLES
from ..errors import FeatureError
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet
from .cache import (
    clip_content_keys,
    feature_cache_path,
    feature_digest,
    feature_set_digest,
    prune_feature_cache,
    read_feature_cache,
    source_digest,
    write_feature_cache,
)
from .index import InvertedIndex
from .segments import segment_columns, segments_from_clips

__all__ = [
    "BATCH_FRAMES",
    "RETRIEVAL_FORMAT",
    "ClipFeatures",
    "build_retrieval_tables",
    "clips_with_body",
    "compute_clip_features",
    "index_for_set",
    "segments_for_set",
]

RETRIEVAL_FORMAT = 1       # bump when segments/, index/ or retrieval.json change meaning


#: Frames per batched feature call. Measured on the retrieval benchmark's 1M-frame database
#: (10,962 clips, one core): table1 4.7M frames/s at 65,536 frames per call against 3.1M
#: for one call over everything (each (frames,) temporary then outgrows the L2 cache) and
#: 0.3M clip by clip; the catalogue 0.97M against 0.73M. It also bounds the memory of the
#: context (a transposed copy of the positions) to ~15 MB.
BATCH_FRAMES = 65_536


def _ranges(lo: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(lo[i], lo[i] + n[i])``, without a Python loop."""
    return np.arange(int(n.sum()), dtype=np.int64) - np.repeat(np.cumsum(n) - n - lo, n)


def _back_to_back(lo: np.ndarray, n: np.ndarray) -> bool:
    """Whether the row ranges ``lo[i] .. lo[i] + n[i]`` follow each other without gaps."""
    return bool(np.array_equal(lo[1:], lo[:-1] + n[:-1]))


def _batches(lengths: np.ndarray, max_frames: int) -> list[tuple[int, int]]:
    """(first, stop) clip ranges of consecutive clips holding about ``max_frames`` frames
    each: a batch takes the clips that start within its ``max_frames`` window, so a long
    clip may run over (and a clip longer than the window fills a batch of its own)."""
    first_frame = np.cumsum(lengths) - lengths
    batch = first_frame // max_frames
    cuts = np.flatnonzero(np.diff(batch)) + 1
    bounds = np.concatenate([[0], cuts, [lengths.size]]).astype(np.int64)
    return list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))


def clips_with_body(clips: pd.DataFrame) -> pd.DataFrame:
    """The rows of a clips table that carry canonical positions (``has_body`` and at least
    one analysis frame): the clips features, segments and trajectories are computed for."""
    return clips[clips["has_body"].astype(bool) & (clips["analysis_frames"] > 0)]


def compute_clip_features(
    canonical: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
    analysis_fps: float,
    feature_names: Sequence[str],
    registry: FeatureRegistry = DEFAULT_REGISTRY,
    out: np.ndarray | None = None,
    out_rows: np.ndarray | None = None,
    batch_frames: int = BATCH_FRAMES,
) -> np.ndarray:
    """Evaluate features for many clips, batched, each clip exactly as if computed alone.

    Clips are stacked into batches of about ``batch_frames`` frames and every batch is one
    :meth:`~workbench.features.FeatureRegistry.compute_features` call with ``clip_starts``,
    which keeps body units (per-clip medians), velocity windows and hysteresis states per
    clip; a batch of clips that lie back to back in ``canonical`` is a view, others are
    gathered.

    Parameters
    ----------
    canonical : (N, len(ROLES), 3) float32 canonical positions (Y-up, metres) at ``analysis_fps``.
    starts, lengths : (C,) int first row and frame count of each clip in ``canonical``
        (clips of 0 frames are skipped).
    feature_names : (n,) registered feature names; evaluated together, one shared
        :class:`~workbench.features.PoseContext` per batch.
    out, out_rows : optional (M, n) int8 array to fill and (C,) first row of each clip in it
        (default: a new (sum(lengths), n) array, clips back to back).
    batch_frames : frames per batched call (see :data:`BATCH_FRAMES`).

    Returns
    -------
    (M, n) int8, clip ``c`` at rows ``out_rows[c] .. out_rows[c] + lengths[c]``.
    """
    names = tuple(feature_names)
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if out is None:
        out = np.empty((int(lengths.sum()), len(names)), dtype=np.int8)
        out_rows = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    out_rows = np.asarray(out_rows, dtype=np.int64)
    if not names:
        return out
    if batch_frames < 1:
        raise FeatureError(f"batch_frames: expected a positive number of frames, got {batch_frames!r}")
    specs = [registry.feature(n) for n in names]
    fs = FeatureSet(name="_build", features=names, joints=ROLES,
                    cardinalities=tuple(s.cardinality for s in specs))
    keep = lengths > 0
    starts, lengths, out_rows = starts[keep], lengths[keep], out_rows[keep]
    for a, b in _batches(lengths, batch_frames):    # loop over batches: ~16 per million frames
        lo, n = starts[a:b], lengths[a:b]
        if _back_to_back(lo, n):
            pos = canonical[lo[0]:lo[-1] + n[-1]]
        else:
            pos = canonical[_ranges(lo, n)]
        block = registry.compute_features(pos, analysis_fps, fs, clip_starts=np.cumsum(n) - n)
        rows = out_rows[a:b]
        if _back_to_back(rows, n):
            out[rows[0]:rows[-1] + n[-1]] = block
        else:
            out[_ranges(rows, n)] = block
    return out


class ClipFeatures:
    """Per-frame values of a list of features for the clips with a body, back to back.

    values : (M, n) int8, feature ``names[j]`` in column ``j``.
    offsets : (C + 1,) int64; clip ``c`` (``clip_ids[c]``) at rows ``offsets[c] .. offsets[c+1]``.
    computed, reused : feature-columns x clips computed now / read from the cache.
    """

    def __init__(self, names: Sequence[str], clip_ids: np.ndarray, offsets: np.ndarray,
                 values: np.ndarray, computed: int = 0, reused: int = 0):
        self.names = tuple(names)
        self.clip_ids = clip_ids
        self.offsets = offsets
        self.values = values
        self.computed = computed
        self.reused = reused

    def columns(self, names: Sequence[str]) -> np.ndarray:
        """(M, len(names)) int8 columns of the given features."""
        cols = [self.names.index(n) for n in names]
        return self.values[:, cols]

    def split(self, matrix: np.ndarray) -> list[np.ndarray]:
        """Per-clip views of a (M, k) matrix laid out like :attr:`values`."""
        return np.split(matrix, self.offsets[1:-1]) if self.clip_ids.size else []


def _gather_rows(src_offsets: np.ndarray, src_index: np.ndarray) -> np.ndarray:
    """Row indices of clips ``src_index`` (in that order) of a table laid out by ``src_offsets``."""
    lo = src_offsets[src_index]
    return _ranges(lo, src_offsets[src_index + 1] - lo)


def clip_features(
    clips: pd.DataFrame,
    canonical: np.ndarray,
    analysis_fps: float,
    feature_names: Sequence[str],
    cache_dir: str | os.PathLike[str] | None = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
    known_digests: dict[str, str | None] | None = None,
) -> ClipFeatures:
    """Per-frame features of every clip with ``has_body``, through the per-feature cache.

    clips : clips table (clip_id, analysis_start, analysis_frames, has_body).
    canonical : (N, len(ROLES), 3) float32, the generation's canonical array.
    cache_dir : folder of the feature cache (created); None: compute everything, cache nothing.
    known_digests : the features' :func:`~workbench.retrieval.cache.feature_digest` values when
        the caller has them already (default: computed here).
    """
    body = clips_with_body(clips)
    ids = body["clip_id"].astype(str).to_numpy()
    starts = body["analysis_start"].to_numpy(np.int64)
    lengths = body["analysis_frames"].to_numpy(np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    names = tuple(dict.fromkeys(feature_names))
    values = np.empty((int(offsets[-1]), len(names)), dtype=np.int8)
    missing = np.ones((ids.size, len(names)), dtype=bool)      # clip x feature still to compute
    digests = [known_digests[n] if known_digests is not None else feature_digest(n, registry) for n in names]
    cache = Path(cache_dir) if cache_dir is not None else None
    keys = np.zeros(0, dtype=str)
    if cache is not None and ids.size:
        cache.mkdir(parents=True, exist_ok=True)
        keys = clip_content_keys(canonical, starts, lengths, analysis_fps)
        for j, (name, dig) in enumerate(zip(names, digests)):   # loop over features
            if dig is None:
                continue
            cached = read_feature_cache(feature_cache_path(cache, name, dig))
            if cached is None:
                continue
            c_keys, c_off, c_val = cached
            if np.array_equal(c_off, offsets) and np.array_equal(c_keys, keys):
                values[:, j] = c_val            # unchanged rebuild: the column as stored
                missing[:, j] = False
                continue
            # identical clips (same positions) share a key: look up each key's first entry
            uniq, first = np.unique(c_keys, return_index=True)
            where = pd.Index(uniq).get_indexer(pd.Index(keys))
            hit = where >= 0
            where = first[where]
            if hit.any():
                # a cached clip has the same length: its key digests the frame count
                values[_gather_rows(offsets, np.flatnonzero(hit)), j] = c_val[_gather_rows(c_off, where[hit])]
                missing[hit, j] = False
    # clips grouped by which features they lack (normally: none, or all)
    computed = int(missing.sum())
    if missing.any():
        patterns, group = np.unique(missing, axis=0, return_inverse=True)
        for g, pattern in enumerate(patterns):            # loop over patterns: one or two
            cols = np.flatnonzero(pattern)
            if cols.size == 0:
                continue
            sel = np.flatnonzero(group.reshape(-1) == g)
            block = compute_clip_features(canonical, starts[sel], lengths[sel], analysis_fps,
                                          [names[j] for j in cols], registry)
            values[np.ix_(_gather_rows(offsets, sel), cols)] = block
        if cache is not None:
            for j in np.flatnonzero(missing.any(axis=0)).tolist():
                digest = digests[j]
                if digest is not None:
                    write_feature_cache(feature_cache_path(cache, names[j], digest), keys, offsets, values[:, j])
    if cache is not None:
        prune_feature_cache(cache, names, digests)
    return ClipFeatures(names, ids, offsets, values, computed=computed, reused=int(missing.size - computed))


# ----------------------------------------------------------------------------------------
# segments and index per set
# ----------------------------------------------------------------------------------------
def segments_for_set(
    fs: FeatureSet,
    features: ClipFeatures,
    clips: pd.DataFrame,
    analysis_fps: float,
) -> pd.DataFrame:
    """Segments table of one feature set for every clip in ``features``, in one pass.

    Columns :data:`workbench.segments.SEGMENT_COLUMNS` plus one int8 column per feature;
    frames inclusive, at the analysis rate and (``*_native``) at the clip's own rate."""
    return _segments(fs, features, analysis_fps, *_native_rates(features, clips))


def _native_rates(features: ClipFeatures, clips: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(C,) float64 native frame rate and (C,) int64 native frame count of the clips of
    ``features``, from the clips table (looked up once for all of a build's sets)."""
    info = clips.drop_duplicates("clip_id").set_index(clips.drop_duplicates("clip_id")["clip_id"].astype(str))
    ids = features.clip_ids
    return info["fps"].reindex(ids).to_numpy(np.float64), info["frames"].reindex(ids).to_numpy(np.int64)


def _segments(fs: FeatureSet, features: ClipFeatures, analysis_fps: float, native_fps: np.ndarray,
              native_frames: np.ndarray) -> pd.DataFrame:
    per_clip = features.split(features.columns(fs.features))
    return segments_from_clips(features.clip_ids, fs.name, per_clip, fs.cardinalities, fs.features,
                               analysis_fps, native_fps, native_frames)


def _set_tables(fs: FeatureSet, features: ClipFeatures, analysis_fps: float, native_fps: np.ndarray,
                native_frames: np.ndarray, sorted_ids: list[str],
                rank: np.ndarray) -> tuple[pa.Table, InvertedIndex]:
    """One set's segments (as the arrow table :func:`segments_for_set`'s DataFrame converts
    to) and its inverted lists (as :func:`index_for_set` builds them), from the segment
    columns directly: a build makes ~70 of these, and the DataFrame in between cost more
    than the segmentation. ``sorted_ids``: every clip id of the table, sorted; ``rank``:
    (C,) position in it of each of ``features.clip_ids``."""
    columns, seg_clip = segment_columns(features.clip_ids, fs.name, features.columns(fs.features), fs.cardinalities,
                                        fs.features, analysis_fps, native_fps, native_frames,
                                        lengths=np.diff(features.offsets))
    table = _arrow_columns(columns, strings={"clip_id": (features.clip_ids, seg_clip),
                                             "feature_set": (np.array([fs.name], dtype=object),
                                                             np.zeros(seg_clip.size, dtype=np.int64))})
    index = InvertedIndex.from_arrays(columns["code"], rank[seg_clip], columns["seg_no"], sorted_ids,
                                      fs.cardinalities, feature_set=fs.name, feature_names=fs.features)
    return table, index


_SCHEMAS: dict[tuple[tuple[str, str], ...], pa.Schema] = {}


def _arrow_columns(columns: dict[str, np.ndarray],
                   strings: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> pa.Table:
    """``_arrow(pd.DataFrame(columns))`` without the DataFrame: the arrow schema (types and
    pandas metadata) is the one pandas gives a table of these columns and dtypes, taken from
    a one-row table once per layout; the columns go to arrow directly. ``strings``: string
    columns given as (distinct values, (S,) index of each row's value), made by a take
    instead of converting S Python strings."""
    n = len(next(iter(columns.values())))
    if n == 0:                      # an empty object column has no string dtype to infer
        return _arrow(pd.DataFrame(columns))
    layout = tuple((name, a.dtype.str) for name, a in columns.items())
    schema = _SCHEMAS.get(layout)
    if schema is None:
        schema = _SCHEMAS[layout] = _arrow(pd.DataFrame({k: a[:1] for k, a in columns.items()})).schema
    arrays = []
    for f in schema:
        if strings is not None and f.name in strings:
            values, rows = strings[f.name]
            arrays.append(pa.array(values, type=f.type).take(pa.array(rows)))
        else:
            arrays.append(pa.array(columns[f.name], type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def index_for_set(fs: FeatureSet, segments: pd.DataFrame, clip_ids: Sequence[str]) -> InvertedIndex:
    """Inverted lists of a set's segments table over the clips ``clip_ids`` (clips without
    segments hold no positions), laid out in sorted clip-id order: ascending positions
    are then in hits-table order (clip_id, then start frame) and a search needs no sort."""
    return InvertedIndex.from_segments(segments, fs.cardinalities, feature_set=fs.name,
                                       feature_names=fs.features, clip_ids=sorted(str(c) for c in clip_ids))


def _write_parquet(table: pa.Table, path: Path) -> None:
    """Write ``table`` as ``df.to_parquet(path, index=False)`` would (same schema, snappy).

    Written in place, not through a temp name: every caller writes into a folder that is
    itself a temporary (a generation being built, or a partition's pieces), renamed or
    merged only when complete; the build fsyncs the generation once before it commits it."""
    pq.write_table(table, path)


def _arrow(segments: pd.DataFrame) -> pa.Table:
    """A segments table as the arrow table its parquet file holds (pandas metadata included)."""
    return pa.Table.from_pandas(segments, preserve_index=False)


class RetrievalTables:
    """The retrieval tables of some clips, in memory: what :func:`build_retrieval_tables`
    writes into a folder (and a build partition hands to the merge).

    segments : {set name: arrow table}, the set's segments table as its parquet file holds it.
    indexes : {set name: InvertedIndex} over the clips, in sorted clip-id order.
    report : what ``retrieval.json`` holds (see :func:`build_retrieval_tables`).
    """

    def __init__(self, segments: dict[str, pa.Table], indexes: dict[str, InvertedIndex],
                 report: dict[str, Any]):
        self.segments = segments
        self.indexes = indexes
        self.report = report

    def write(self, folder: str | os.PathLike[str]) -> None:
        """Write ``segments/<set>.parquet``, ``index/<set>.npz`` and ``retrieval.json``
        into ``folder`` (not fsynced: see :func:`_write_parquet`)."""
        gen = Path(folder)
        (gen / "segments").mkdir(parents=True, exist_ok=True)
        (gen / "index").mkdir(parents=True, exist_ok=True)
        for name in self.report["sets"]:
            _write_parquet(self.segments[name], gen / "segments" / f"{name}.parquet")
            self.indexes[name].save(gen / "index" / f"{name}.npz", durable=False)
        (gen / "retrieval.json").write_text(json.dumps(self.report, indent=1))

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> RetrievalTables:
        """Read back what :meth:`write` wrote into ``folder``."""
        gen = Path(folder)
        report = json.loads((gen / "retrieval.json").read_text())
        names = list(report["sets"])
        return cls({n: pq.read_table(gen / "segments" / f"{n}.parquet") for n in names},
                   {n: InvertedIndex.load(gen / "index" / f"{n}.npz") for n in names}, report)


def retrieval_tables(
    clips: pd.DataFrame,
    canonical: np.ndarray,
    analysis_fps: float,
    feature_sets: Sequence[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
    known: dict[str, str | None] | None = None,
) -> RetrievalTables:
    """Features, segments and inverted lists of every registered set over ``clips``, in memory.

    Parameters as :func:`build_retrieval_tables` (``cache_dir`` a folder or None);
    ``known``: :func:`feature_digests` of the sets, when the caller has them.
    """
    t0 = time.perf_counter()
    names = list(feature_sets) if feature_sets is not None else registry.feature_sets()
    sets = [registry.feature_set(n) for n in names]
    union = list(dict.fromkeys(f for fs in sets for f in fs.features))
    # one digest per feature per call: each costs a walk over its function's code and values
    digests = known if known is not None else feature_digests(names, registry)
    feats = clip_features(clips, canonical, analysis_fps, union, cache_dir, registry, known_digests=digests)
    t_feat = time.perf_counter()
    sorted_ids = sorted(clips["clip_id"].astype(str).tolist())      # index_for_set's clip order
    rank = pd.Index(sorted_ids).get_indexer(pd.Index(feats.clip_ids.astype(str))).astype(np.int64)
    native_fps, native_frames = _native_rates(feats, clips)
    segments: dict[str, pa.Table] = {}
    indexes: dict[str, InvertedIndex] = {}
    report_sets: dict[str, Any] = {}
    for fs in sets:   # loop over feature sets: a handful
        segments[fs.name], indexes[fs.name] = _set_tables(fs, feats, analysis_fps, native_fps, native_frames,
                                                          sorted_ids, rank)
        report_sets[fs.name] = {"features": list(fs.features), "cardinalities": list(fs.cardinalities),
                                "digest": feature_set_digest(fs, registry, known=digests),
                                "segments": int(segments[fs.name].num_rows)}
    report = {
        "format": RETRIEVAL_FORMAT,
        "analysis_fps": float(analysis_fps),
        "sets": report_sets,
        "frames": int(feats.offsets[-1]),
        "feature_columns_computed": feats.computed,
        "feature_columns_reused": feats.reused,
        "seconds_features": round(t_feat - t0, 4),
        "seconds_total": round(time.perf_counter() - t0, 4),
    }
    return RetrievalTables(segments, indexes, report)


def build_retrieval_tables(
    gen_dir: str | os.PathLike[str],
    clips: pd.DataFrame,
    canonical: np.ndarray,
    analysis_fps: float,
    feature_sets: Sequence[str] | None = None,
    cache_dir: str | os.PathLike[str] | None | bool = True,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> dict[str, Any]:
    """Write ``segments/<set>.parquet``, ``index/<set>.npz`` and ``retrieval.json`` into a generation.

    Parameters
    ----------
    gen_dir : the generation folder being built.
    clips : the clips table (clip_id, fps, frames, analysis_start, analysis_frames, has_body).
    canonical : (N, len(ROLES), 3) float32, every clip's canonical positions.
    analysis_fps : frame rate of ``canonical``.
    feature_sets : set names (default: every registered set).
    cache_dir : folder of the per-feature cache; ``True`` (default) means
        ``<gen_dir>/../cache/features`` when ``<gen_dir>/../cache`` exists (a database
        folder), ``None``/``False`` disables caching.
    registry : where the features and sets are registered.

    Returns
    -------
    The report also written to ``retrieval.json``: per set its features, cardinalities,
    digest, segment count; seconds spent; feature columns computed / reused.
    """
    t0 = time.perf_counter()
    gen = Path(gen_dir)
    if cache_dir is True:
        parent_cache = gen.parent / "cache"
        cache = parent_cache / "features" if parent_cache.is_dir() else None
    elif cache_dir is None or cache_dir is False:
        cache = None
    else:
        cache = Path(cache_dir)
    tables = retrieval_tables(clips, canonical, analysis_fps, feature_sets, cache, registry)
    tables.report["seconds_total"] = round(time.perf_counter() - t0, 4)    # with the writes
    tables.write(gen)
    return tables.report


#: Columns of a clips table that the retrieval tables of its clips depend on, besides the
#: feature-set definitions (``cache_key`` pins the canonical positions: file bytes and recipe).
TABLES_INPUT_COLUMNS = ["clip_id", "cache_key", "fps", "frames", "analysis_frames", "has_body"]

# the modules whose code makes segments and inverted lists out of feature values
_TABLES_CODE = ("tables.py", "segments.py", "index.py")


def feature_digests(feature_sets: Sequence[str] | None = None,
                    registry: FeatureRegistry = DEFAULT_REGISTRY) -> dict[str, str | None]:
    """:func:`~workbench.retrieval.cache.feature_digest` of every feature of the sets (default:
    every registered set), each computed once."""
    names = list(feature_sets) if feature_sets is not None else registry.feature_sets()
    union = dict.fromkeys(f for n in names for f in registry.feature_set(n).features)
    return {f: feature_digest(f, registry) for f in union}


def tables_key(clips: pd.DataFrame, analysis_fps: float, feature_sets: Sequence[str] | None = None,
               registry: FeatureRegistry = DEFAULT_REGISTRY,
               known: dict[str, str | None] | None = None) -> str | None:
    """Digest (32 hex characters) of everything :func:`retrieval_tables` of ``clips`` depends
    on: :data:`TABLES_INPUT_COLUMNS` of each clip in order, the analysis rate, each set's
    name and :func:`~workbench.retrieval.cache.feature_set_digest`, and the source of the
    modules that segment and index (:data:`RETRIEVAL_FORMAT` too). Equal keys give equal
    tables, so a build may take them from the generation that recorded the key. None when
    a set cannot be pinned down (a feature typed into a notebook): never reused. ``known``:
    :func:`feature_digests` of the sets, when the caller has them."""
    names = list(feature_sets) if feature_sets is not None else registry.feature_sets()
    sets = [registry.feature_set(n) for n in names]
    known = known if known is not None else feature_digests(names, registry)
    digests = [feature_set_digest(fs, registry, known=known) for fs in sets]
    if any(d is None for d in digests):
        return None
    here = Path(__file__).resolve().parent
    code = [source_digest(here / name) for name in _TABLES_CODE]
    rows = [clips[c].tolist() for c in TABLES_INPUT_COLUMNS]
    text = json.dumps([RETRIEVAL_FORMAT, float(analysis_fps), names, digests, code, rows])
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def reuse_retrieval_tables(gen_dir: str | os.PathLike[str], previous: str | os.PathLike[str],
                           pieces: list[list[str]]) -> dict[str, Any] | None:
    """Give the generation ``gen_dir`` the retrieval tables of the generation ``previous``
    when ``pieces`` (each partition's name and :func:`tables_key`, in order) equals what
    ``previous`` recorded: its ``segments/`` and ``index/`` files are hard-linked (copied
    where links are not possible; generations are never modified) and ``retrieval.json``
    written with nothing computed. Returns the report, or None (nothing written) when the
    pieces differ or a file is missing.
    """
    gen, prev = Path(gen_dir), Path(previous)
    try:
        before = json.loads((prev / "retrieval.json").read_text())
    except (OSError, ValueError):
        return None
    if before.get("pieces") != pieces:
        return None
    files = [Path(kind) / f"{name}.{ext}" for name in before["sets"]
             for kind, ext in (("segments", "parquet"), ("index", "npz"))]
    if not all((prev / f).is_file() for f in files):
        return None
    for f in files:
        (gen / f).parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(prev / f, gen / f)
        except OSError:                 # no hard links here (or another filesystem)
            shutil.copyfile(prev / f, gen / f)
    columns = int(before["feature_columns_computed"]) + int(before["feature_columns_reused"])
    report = dict(before, feature_columns_computed=0, feature_columns_reused=columns, seconds_features=0.0,
                  seconds_total=0.0, tables_from=prev.name)
    (gen / "retrieval.json").write_text(json.dumps(report, indent=1))
    return report


class RetrievalMerger:
    """Merges the retrieval tables of a build's partitions, handed over one at a time in
    clips-table order, into one generation (see :func:`merge_retrieval_tables`).

    Each set's segments go straight into its parquet file as one row group per partition,
    so no partition's segments stay in memory once added; the inverted lists are kept
    (they are what the merged index is made of) and concatenated by :meth:`finish`.
    Use it as a context manager: on an error its files are closed half-written, inside the
    generation being built, which the build then removes.
    """

    def __init__(self, gen_dir: str | os.PathLike[str]):
        self.gen = Path(gen_dir)
        self._files: dict[str, Any] = {}
        self._writers: dict[str, pq.ParquetWriter] = {}
        self._empty: dict[str, pa.Table] = {}
        self._indexes: dict[str, list[InvertedIndex]] = {}
        self._reports: list[dict[str, Any]] = []
        self._first: str | os.PathLike[str] = ""

    def __enter__(self) -> RetrievalMerger:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close()

    def close(self) -> None:
        for w in self._writers.values():
            w.close()
        for f in self._files.values():
            f.close()
        self._writers, self._files = {}, {}

    def add(self, tables: RetrievalTables, source: str | os.PathLike[str] = "") -> None:
        """Append one partition's tables (``source`` names it in errors).

        Raises
        ------
        FeatureError
            Its feature-set definitions (digests) differ from the first partition's, e.g.
            workers running different versions of a feature.
        """
        rep = tables.report
        if self._reports:
            ours = {k: v["digest"] for k, v in self._reports[0]["sets"].items()}
            theirs = {k: v["digest"] for k, v in rep["sets"].items()}
            if theirs != ours:
                raise FeatureError(f"{source}: built with feature sets {theirs}, {self._first} with {ours} "
                                   f"(workers with different feature definitions?)")
        else:
            self._first = source
            (self.gen / "segments").mkdir(parents=True, exist_ok=True)
            (self.gen / "index").mkdir(parents=True, exist_ok=True)
        self._reports.append(rep)
        for name in rep["sets"]:   # loop over feature sets: a handful
            table = tables.segments[name]
            self._indexes.setdefault(name, []).append(tables.indexes[name])
            if table.num_rows == 0:        # no segments (no clip with a body): no row group
                self._empty.setdefault(name, table)
                continue
            writer = self._writers.get(name)
            if writer is None:
                self._files[name] = open(self.gen / "segments" / f"{name}.parquet", "wb")
                writer = self._writers[name] = pq.ParquetWriter(self._files[name], table.schema)
            elif table.schema != writer.schema:   # e.g. pandas metadata of another partition
                table = table.cast(writer.schema)
            writer.write_table(table)

    def finish(self, clip_ids: Sequence[str], pieces: list[list[str]] | None = None) -> dict[str, Any]:
        """Close the segments files, write the concatenated indexes and ``retrieval.json``;
        the merged report. ``clip_ids``: the generation's clips (every partition's, in order);
        ``pieces``: each partition's name and :func:`tables_key` (recorded in the report, for
        :func:`reuse_retrieval_tables`)."""
        if not self._reports:
            raise FeatureError(f"{self.gen}: no partition to merge")
        sets = self._reports[0]["sets"]
        for name in sets:
            if name not in self._writers:          # no partition had a segment
                path = self.gen / "segments" / f"{name}.parquet"
                _write_parquet(self._empty[name], path)
        self.close()
        ordered_ids = sorted(str(c) for c in clip_ids)
        merged_sets: dict[str, Any] = {}
        for name, info in sets.items():   # loop over feature sets: a handful
            InvertedIndex.concatenate(self._indexes.pop(name), clip_ids=ordered_ids).save(
                self.gen / "index" / f"{name}.npz", durable=False)
            merged_sets[name] = dict(info, segments=int(sum(rep["sets"][name]["segments"] for rep in self._reports)))
        report = {
            "format": RETRIEVAL_FORMAT,
            "analysis_fps": self._reports[0]["analysis_fps"],
            "sets": merged_sets,
            "partitions": len(self._reports),
        }
        if pieces is not None:
            report["pieces"] = pieces
        for key in ("frames", "feature_columns_computed", "feature_columns_reused"):
            report[key] = int(sum(rep[key] for rep in self._reports))
        for key in ("seconds_features", "seconds_total"):
            report[key] = round(float(sum(rep[key] for rep in self._reports)), 4)
        (self.gen / "retrieval.json").write_text(json.dumps(report, indent=1))
        return report


def merge_retrieval_tables(
    gen_dir: str | os.PathLike[str],
    part_dirs: Sequence[str | os.PathLike[str]],
    clip_ids: Sequence[str],
) -> dict[str, Any]:
    """Merge the retrieval tables of a build's partitions into one generation.

    Parameters
    ----------
    gen_dir : the generation folder being built.
    part_dirs : folders each written by :func:`build_retrieval_tables` over one partition of
        the clips, in clips-table order (same feature sets, same definitions).
    clip_ids : the generation's clips table ``clip_id`` column (every partition's clips, in order).

    Writes ``segments/<set>.parquet`` (the partitions' tables one after another, one parquet
    row group each, so only one partition's segments are in memory at a time),
    ``index/<set>.npz`` (:meth:`~workbench.retrieval.index.InvertedIndex.concatenate`, clips
    in sorted clip-id order as :func:`index_for_set` lays them out) and ``retrieval.json``
    (the partitions' counts summed, plus ``partitions``). The result equals
    :func:`build_retrieval_tables` over all clips at once. A build run in one process hands
    its partitions' tables over in memory instead (:class:`RetrievalMerger`), the same merge.

    Raises
    ------
    FeatureError
        Two partitions were built with different feature-set definitions (digests), e.g. by
        workers running different versions of a feature.
    """
    with RetrievalMerger(gen_dir) as merger:
        for p in part_dirs:            # loop over partitions, one in memory at a time
            merger.add(RetrievalTables.load(p), source=p)
        return merger.finish(clip_ids)
