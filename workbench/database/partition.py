"""Build partitions: the tasks a build runs (in-process or as Dask tasks) and how their pieces merge.

A build (:func:`workbench.database.build_database`) cuts the data folder's motion files, in
clips-table order, into partitions of about :data:`PARTITION_BYTES` of file each
(:func:`plan_partitions`). One partition is one task, :func:`build_partition`: it reads its
files (:func:`.files.read_clip_file`, through the per-file cache), computes their features,
segments and inverted lists (:func:`workbench.retrieval.tables.retrieval_tables`) and
writes them into its own folder inside the generation being built::

    .gen-NNNNNN.tmpPID/parts/part-00012/
        canonical.npy          float32 (F_p, len(ROLES), 3): the partition's clips back to back
        segments/<set>.parquet, index/<set>.npz, retrieval.json     as in a generation

and returns a small :class:`PartitionResult` (its clips-table rows, skipped files, counts).
The build then merges the pieces (:class:`PartitionMerger`, :func:`merge_partitions`) into
the generation's usual layout (:mod:`.store`): the clips table, ``canonical.npy`` copied
partition by partition through a fixed buffer, each feature set's segments table written
partition by partition as parquet row groups, and the inverted lists concatenated
(:meth:`workbench.retrieval.index.InvertedIndex.concatenate`). A build in one process
skips the round trip through files for the retrieval tables: each task hands them over in
its result and the build appends them to the generation's files as soon as the task
returns (tasks run there in clips-table order). So the generation is the same however the
files were partitioned or wherever the tasks ran, and no process holds more than one
partition's frames: a task holds its own files, the build process the clips table, one
partition's segments and the inverted lists.

Features, body units, velocity windows and hysteresis belong to one clip, so a clip's values
do not depend on which partition computed them (see :mod:`workbench.retrieval.tables`).
Each partition caches its feature columns in ``cache/features/<digest>/``, the digest naming
the partition's number and its files' cache keys: an unchanged rebuild reuses every column.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..core.body import ROLES
from ..errors import DatabaseError, OutOfRangeError
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry
from ..io.manifest import Manifest
from ..retrieval.tables import (
    RetrievalMerger,
    RetrievalTables,
    feature_digests,
    retrieval_tables,
    reuse_retrieval_tables,
    tables_key,
)
from .files import read_clip_file, skip_reason
from .store import CLIP_COLUMNS

__all__ = [
    "PARTITION_BYTES",
    "PartitionContext",
    "PartitionMerger",
    "PartitionResult",
    "PartitionSpec",
    "build_partition",
    "clips_frame",
    "merge_partitions",
    "plan_partitions",
]

#: Bytes of motion files per partition. A BVH frame of a ~25-joint skeleton is ~0.6-1 kB of
#: text, so a partition is ~20,000 frames: a few seconds of one core, a few tens of MB of
#: memory while it runs, and enough of them for two workers to share the 95 MB shared corpus
#: (7 partitions) or a 10^7-frame corpus (~450).
PARTITION_BYTES = 16 * 2**20

#: Columns of the clips table beyond :data:`~.store.CLIP_COLUMNS`, in order.
EXTRA_COLUMNS = ["sha256", "cache_key", "analysis_frames", "has_body"]


@dataclass(frozen=True)
class PartitionSpec:
    """One build task: ``files`` (paths inside the data folder, clips-table order).
    ``order`` sorts partitions (and the single-file retries of a failed one) into clips-table
    order; ``name`` names its folder (``part-00012``, a retry ``part-00012-003``)."""

    name: str
    order: tuple[int, int]
    files: tuple[str, ...]

    def singles(self) -> list[PartitionSpec]:
        """One partition per file, in order: how a failed partition is retried."""
        return [PartitionSpec(f"{self.name}-{i:03d}", (self.order[0], i + 1), (rel,))
                for i, rel in enumerate(self.files)]


@dataclass(frozen=True)
class PartitionContext:
    """What every task of one build shares (sent to each Dask worker once).

    ``parts_dir``: folder of the partitions' pieces (inside the generation being built);
    ``cache_dir``: the database's ``cache/``; ``registry``: None for the default feature
    registry (every worker has its own copy), else the registry itself (pickled with its
    feature functions, so features defined in a notebook reach the workers);
    ``feature_sets``: set names (None: every registered set); ``in_memory``: the tasks run
    in the build's own process, so each hands its retrieval tables over in its result
    rather than writing them into its folder for the merge to read back; ``reuse_tables``:
    (partition name, :func:`~workbench.retrieval.tables.tables_key`) pairs the live
    generation recorded; a task whose own pair is among them skips its tables (see
    :class:`PartitionMerger`).
    """

    data_dir: str
    cache_dir: str
    parts_dir: str
    manifest: Manifest
    analysis_fps: float
    registry: FeatureRegistry | None = None
    feature_sets: tuple[str, ...] | None = None
    in_memory: bool = False
    reuse_tables: frozenset[tuple[str, str]] = frozenset()


@dataclass
class PartitionResult:
    """What a task returns: its clips-table rows (``clips``, :func:`clips_frame`, in file
    order, ``analysis_start`` counted within the partition), the files it skipped
    (``{"file", "reason"}``), clip ids read now / taken from the cache, the folder of its
    pieces (None when none of its files could be read) and the feature-cache folder it used;
    ``tables``: its retrieval tables, when they stay in memory (``PartitionContext.in_memory``);
    ``tables_key``: what they depend on (:func:`~workbench.retrieval.tables.tables_key`);
    ``tables_skipped``: not computed, as the live generation recorded the same key;
    ``seconds``: the task's wall time by stage, ``"read"``, ``"cache"`` and ``"tables"`` (as
    :attr:`~workbench.database.build.BuildReport.stage_seconds` defines them)."""

    spec: PartitionSpec
    clips: pd.DataFrame
    skipped: list[dict[str, str]] = field(default_factory=list)
    built: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    part_dir: str | None = None
    feature_cache: str | None = None
    tables: RetrievalTables | None = None
    tables_key: str | None = None
    tables_skipped: bool = False
    seconds: dict[str, float] = field(default_factory=dict)


def plan_partitions(data_dir: Path, files: list[str], partition_bytes: int = PARTITION_BYTES) -> list[PartitionSpec]:
    """Cut ``files`` (clips-table order) into consecutive partitions of about
    ``partition_bytes`` of file each; a file larger than that is a partition of its own.

    The cut depends only on the files' sizes, so a rebuild of unchanged files makes the same
    partitions (and reuses their feature caches)."""
    if partition_bytes < 1:
        raise OutOfRangeError(f"partition_bytes: expected a positive number of bytes, got {partition_bytes!r}")
    sizes = np.array([_size(data_dir / rel) for rel in files], dtype=np.int64)
    starts = np.cumsum(sizes) - sizes
    bucket = starts // partition_bytes
    cuts = np.flatnonzero(np.diff(bucket)) + 1
    bounds = np.concatenate([[0], cuts, [len(files)]]).astype(np.int64).tolist()
    return [PartitionSpec(f"part-{i:05d}", (i, 0), tuple(files[a:b]))
            for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])) if b > a]


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:        # vanished since the scan: its task reports it
        return 0


def clips_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Clips-table rows (from :func:`.files.read_clip_file`) as a table with the clips
    table's columns and dtypes; ``analysis_start`` counts clips back to back from 0."""
    clips = pd.DataFrame(rows, columns=CLIP_COLUMNS + EXTRA_COLUMNS)
    clips = clips.astype({"fps": "float64", "frames": "int64", "duration_s": "float64", "joints": "int64",
                          "analysis_frames": "int64", "has_body": "bool"})
    return with_analysis_starts(clips)


def with_analysis_starts(clips: pd.DataFrame) -> pd.DataFrame:
    """``clips`` with ``analysis_start`` = first row of each clip in canonical positions laid
    back to back in table order."""
    lengths = clips["analysis_frames"].to_numpy(np.int64)
    clips["analysis_start"] = (np.cumsum(lengths) - lengths).astype(np.int64)
    return clips


def build_partition(spec: PartitionSpec, context: PartitionContext) -> PartitionResult:
    """Read, canonicalise, featurise and segment one partition's files; write its pieces.

    A file that cannot be used is listed in ``skipped`` with its reason (as a build lists
    it); anything else that fails raises, and the build retries the partition file by file.
    New per-file cache entries are not fsynced (see :func:`.store.write_cache_entry`). With
    ``context.in_memory`` the retrieval tables stay in the result (``tables``) instead of
    being written into the partition's folder.
    """
    data_dir, cache_dir = Path(context.data_dir), Path(context.cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    canonicals: list[np.ndarray] = []
    result = PartitionResult(spec, clips_frame([]))
    seconds = result.seconds
    seconds["read"] = 0.0
    t_files = time.perf_counter()
    for rel in spec.files:
        try:
            row, canon, was_cached = read_clip_file(data_dir, rel, context.manifest, cache_dir, context.analysis_fps,
                                                    seconds=seconds)
        except Exception as exc:  # one bad file never aborts a build
            result.skipped.append({"file": rel, "reason": skip_reason(exc)})
            continue
        (result.reused if was_cached else result.built).append(row["clip_id"])
        rows.append(row)
        if canon is not None:
            canonicals.append(canon)
    t_tables = time.perf_counter()
    seconds["cache"] = max(t_tables - t_files - seconds["read"], 0.0)   # everything per file but the parse
    _partition_pieces(spec, context, result, rows, canonicals)
    seconds["tables"] = time.perf_counter() - t_tables
    return result


def _partition_pieces(spec: PartitionSpec, context: PartitionContext, result: PartitionResult,
                      rows: list[dict[str, Any]], canonicals: list[np.ndarray]) -> None:
    """The second half of :func:`build_partition`: the partition's clips table, canonical
    positions and retrieval tables, into ``result`` and the partition's folder."""
    if not rows:
        return
    clips = clips_frame(rows)
    canonical = (np.concatenate(canonicals, axis=0, dtype=np.float32) if canonicals
                 else np.empty((0, len(ROLES), 3), dtype=np.float32))
    part_dir = Path(context.parts_dir) / spec.name
    if part_dir.exists():                 # a retry after a task that died half-way
        shutil.rmtree(part_dir)
    part_dir.mkdir(parents=True)
    np.save(part_dir / "canonical.npy", canonical)
    digest = hashlib.sha256(json.dumps([spec.name, clips["cache_key"].tolist()]).encode()).hexdigest()[:16]
    result.clips = clips
    result.part_dir, result.feature_cache = str(part_dir), digest
    known = feature_digests(context.feature_sets, context.registry or DEFAULT_REGISTRY)
    result.tables_key = tables_key(clips, context.analysis_fps, context.feature_sets,
                                   context.registry or DEFAULT_REGISTRY, known=known)
    if result.tables_key is not None and (spec.name, result.tables_key) in context.reuse_tables:
        result.tables_skipped = True    # the previous generation holds them; the merge decides
        return
    tables = partition_tables(clips, canonical, context, digest, known=known)
    if context.in_memory:
        result.tables = tables
    else:
        tables.write(part_dir)


def partition_tables(clips: pd.DataFrame, canonical: np.ndarray, context: PartitionContext,
                     feature_cache: str, known: dict[str, str | None] | None = None) -> RetrievalTables:
    """The retrieval tables of one partition's clips (feature columns through its cache folder
    ``cache/features/<feature_cache>/``; ``known``: the features' digests, if computed)."""
    return retrieval_tables(clips, canonical, context.analysis_fps, feature_sets=context.feature_sets,
                            cache_dir=Path(context.cache_dir) / "features" / feature_cache,
                            registry=context.registry or DEFAULT_REGISTRY, known=known)


def _copy_npy_rows(dst, src: Path) -> tuple[int, ...]:
    """Append the data of the .npy file ``src`` (C order) to the open file ``dst``; its shape."""
    with open(src, "rb") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise DatabaseError(f"{src}: .npy format {version} not written by a partition")
        if fortran or dtype != np.float32:
            raise DatabaseError(f"{src}: expected float32 rows in C order, found {dtype} "
                             f"{'Fortran' if fortran else 'C'} order")
        shutil.copyfileobj(f, dst, 8 * 2**20)
    return tuple(shape)


class PartitionMerger:
    """Merges the partitions' pieces into the generation ``gen_dir`` as they are added
    (:meth:`add`, in clips-table order), then :meth:`finish` writes ``clips.parquet`` and
    ``canonical.npy`` (:mod:`.store`) and removes ``parts/``.

    A partition's retrieval tables come from its result when it ran in this process
    (``tables``, dropped once merged) or else from its folder; either way each set's
    segments are appended to the generation's file right away
    (:class:`~workbench.retrieval.tables.RetrievalMerger`).

    ``previous``: the live generation's folder, when the tasks were told to skip the tables
    of partitions whose :func:`~workbench.retrieval.tables.tables_key` it recorded
    (``PartitionContext.reuse_tables``). Such partitions are held back; if every partition
    was skipped, in the same order, the generation takes the previous one's tables
    (:func:`~workbench.retrieval.tables.reuse_retrieval_tables`), else the held ones'
    tables are computed here (``context``) as soon as one partition differs.

    A context manager: leaving it on an error closes the half-written files (inside the
    generation being built, which the build removes).
    """

    def __init__(self, gen_dir: Path, context: PartitionContext | None = None, previous: Path | None = None):
        self.gen = gen_dir
        self.parts: list[PartitionResult] = []
        self._retrieval = RetrievalMerger(gen_dir)
        self._context = context
        self._previous = previous
        self._held: list[PartitionResult] | None = [] if previous is not None else None

    def __enter__(self) -> PartitionMerger:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self._retrieval.close()

    def add(self, result: PartitionResult) -> None:
        """Merge one partition's result (the next in clips-table order)."""
        if result.part_dir is None:          # none of its files could be read
            return
        self.parts.append(result)
        if result.tables_skipped and self._held is not None:
            self._held.append(result)        # maybe every partition is unchanged: wait and see
            return
        self._compute_held()
        self._merge_tables(result)

    def _compute_held(self) -> None:
        """Stop waiting: merge the held partitions (computing their tables)."""
        held, self._held = self._held or [], None
        for r in held:
            self._merge_tables(r)

    def _merge_tables(self, result: PartitionResult) -> None:
        part = Path(str(result.part_dir))
        if result.tables is not None:
            tables = result.tables
        elif result.tables_skipped:          # skipped by its task, but the generation changed
            if self._context is None or result.feature_cache is None:
                raise DatabaseError(f"{part}: its task skipped the retrieval tables, and there is no "
                                    f"build context to compute them")
            canonical = np.load(part / "canonical.npy")
            tables = partition_tables(result.clips, canonical, self._context, result.feature_cache)
        else:
            tables = RetrievalTables.load(part)
        self._retrieval.add(tables, source=part)
        result.tables = None

    def finish(self) -> tuple[pd.DataFrame, int]:
        """Write the clips table, the canonical positions, the indexes and ``retrieval.json``;
        (the clips table, the analysis frame count)."""
        gen_dir = self.gen
        parts = self.parts
        clips = with_analysis_starts(pd.concat([r.clips for r in parts], ignore_index=True))
        frames = int(clips["analysis_frames"].sum())
        clips.to_parquet(gen_dir / "clips.parquet", index=False)
        with open(gen_dir / "canonical.npy", "wb") as out:
            np.lib.format.write_array_header_1_0(out, {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float32)),
                                                       "fortran_order": False, "shape": (frames, len(ROLES), 3)})
            copied = 0
            for r in parts:          # loop over partitions: one file copied at a time
                copied += int(_copy_npy_rows(out, Path(str(r.part_dir)) / "canonical.npy")[0])
        if copied != frames:
            raise DatabaseError(f"{gen_dir}: partitions hold {copied} analysis frames, their clips {frames}")
        keys = [r.tables_key for r in parts]
        pieces = [[r.spec.name, k] for r, k in zip(parts, keys) if k is not None] if None not in keys else None
        reused = None
        if self._held is not None and self._previous is not None and pieces is not None:
            # every partition skipped its tables: the previous generation's are these
            reused = reuse_retrieval_tables(gen_dir, self._previous, pieces)
        if reused is None:
            self._compute_held()
            self._retrieval.finish(clips["clip_id"].astype(str).tolist(), pieces=pieces)
        shutil.rmtree(gen_dir / "parts", ignore_errors=True)
        return clips, frames


def merge_partitions(gen_dir: Path, results: list[PartitionResult]) -> tuple[pd.DataFrame, int]:
    """Merge the partitions' pieces into the generation ``gen_dir``: ``clips.parquet``,
    ``canonical.npy``, ``segments/``, ``index/``, ``retrieval.json`` (:mod:`.store`).

    ``results`` in clips-table order. Returns the clips table and the analysis frame count.
    The ``parts/`` folder is removed afterwards. (:class:`PartitionMerger` does the same
    with results handed over one at a time, as an in-process build produces them.)
    """
    with PartitionMerger(gen_dir) as merger:
        for r in results:
            merger.add(r)
        return merger.finish()
