"""Building a database generation from a folder of motion files (see :mod:`.store` for the layout).

A build scans the data folder, cuts its motion files into partitions (:mod:`.partition`),
runs one task per partition -- in this process, or as Dask tasks (:mod:`.cluster`) -- and
merges the partitions' pieces into a new generation, which it commits atomically. The
generation is the same wherever the tasks ran.
"""
from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

try:                         # POSIX; elsewhere concurrent builds are not detected
    import fcntl
except ImportError:          # pragma: no cover
    fcntl = None  # type: ignore[assignment]  # checked before every use

import pandas as pd

from ..core.body import ANALYSIS_FPS, ROLES
from ..durable import atomic_write_bytes, durable_replace, fsync_tree
from ..errors import BuildError, DatabaseError, MissingPathError
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry
from ..io.manifest import Manifest, default_manifest_path, load_manifest
from .cluster import Scheduler, describe_scheduler, run_partitions
from .files import CASE_FOLDED_LABELS, MOTION_SUFFIXES, clip_id_for, clip_labels, scan_motion_files
from .partition import PARTITION_BYTES, PartitionContext, PartitionMerger, PartitionResult, plan_partitions
from .store import DB_FORMAT, ENTRY_SUFFIX, LEGACY_SUFFIX, current_generation

__all__ = ["BUILD_STAGES", "CASE_FOLDED_LABELS", "LOCK_FILE", "MOTION_SUFFIXES", "BuildReport", "build_database",
           "clip_id_for", "clip_labels"]

LOCK_FILE = ".build.lock"

#: The stages of :attr:`BuildReport.stage_seconds`, in the order a build runs them.
BUILD_STAGES = ("plan", "read", "cache", "tables", "merge")
#: The stages the partition tasks time (:attr:`.partition.PartitionResult.seconds`).
_TASK_STAGES = ("read", "cache", "tables")


# ----------------------------------------------------------------------------------------
# build
# ----------------------------------------------------------------------------------------
@dataclass
class BuildReport:
    """What a build did.

    ``built``: clip ids read from their files now; ``reused``: clip ids taken from the cache
    (their bytes and recipe unchanged); ``skipped``: ``{"file": path, "reason": message}`` per
    motion file that could not be used; ``missing``: motion files the manifest lists but the
    data folder lacks (a partial fetch is not an error, so they are not ``skipped``);
    ``scheduler``: where the tasks ran (``in-process``, ``local:N`` or the scheduler's
    address); ``partitions``: how many tasks; ``feature_caches``: the ``cache/features/``
    folders the generation's partitions used (kept while the generation is).

    ``stage_seconds``: where the time went, wall seconds by stage (:data:`BUILD_STAGES`):

    * ``plan``: reading the manifest, scanning the data folder, taking the lock, cutting
      the partitions;
    * ``read``: parsing the files read now and computing their canonical positions (0 for
      files taken from the cache);
    * ``cache``: every other step per file: its sha256, the manifest checks, the cache
      look-up, reading or writing its cache entry;
    * ``tables``: each partition's clips rows, canonical positions, features, segments and
      inverted lists;
    * ``merge``: the partitions' pieces merged into the generation.

    In a build in this process the stages add up to ``seconds`` but for the bookkeeping
    between them (a few milliseconds). On a cluster the tasks run side by side: there ``read``,
    ``cache`` and ``tables`` are the tasks' seconds summed, which may exceed ``seconds``.
    """

    built: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    seconds: float = 0.0
    generation: str = ""
    clips: int = 0
    analysis_frames: int = 0
    scheduler: str = "in-process"
    partitions: int = 0
    feature_caches: list[str] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        missing = f", {len(self.missing)} listed files not in the data folder" if self.missing else ""
        return (f"{self.clips} clips ({len(self.built)} read, {len(self.reused)} unchanged), "
                f"{len(self.skipped)} skipped{missing}, {self.analysis_frames} analysis frames, "
                f"{self.seconds:.1f} s")

    def stages(self) -> str:
        """``stage_seconds`` in a line: ``plan 0.1 s, read 0.9 s, ...``."""
        return ", ".join(f"{name} {self.stage_seconds[name]:.2f} s" for name in BUILD_STAGES
                         if name in self.stage_seconds)


def _find_manifest(data_dir: Path, manifest: Manifest | str | PathLike[str] | None) -> Manifest:
    if isinstance(manifest, Manifest):
        return manifest
    if manifest is not None:
        return load_manifest(manifest)
    beside = data_dir / "data_manifest.yaml"
    return load_manifest(beside if beside.exists() else default_manifest_path())


def _new_generation_name(db_dir: Path) -> str:
    numbers = [int(p.name[4:]) for p in db_dir.glob("gen-*") if p.name[4:].isdigit()]
    current = current_generation(db_dir)
    if current is not None:
        numbers.append(int(current[4:]))
    return f"gen-{max(numbers, default=0) + 1:06d}"


@contextmanager
def _build_lock(db_dir: Path) -> Iterator[None]:
    """Hold ``db_dir/.build.lock`` exclusively for the duration (released by the OS when the
    process dies, so a killed build never leaves the folder locked)."""
    if fcntl is None:      # pragma: no cover
        yield
        return
    fd = os.open(db_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise DatabaseError(f"{db_dir}: another build (pid {holder}) is writing this database; "
                                f"wait for it to finish") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)


def _remove_temporaries(db_dir: Path) -> None:
    """Delete what killed builds left: half-written generations and cache temp files.
    Only called under the build lock, so no live build owns them."""
    for p in db_dir.glob(".gen-*.tmp*"):
        shutil.rmtree(p, ignore_errors=True)
    for p in (db_dir / "cache").glob(".*.tmp*"):
        p.unlink(missing_ok=True)
    for p in db_dir.glob(".CURRENT.tmp*"):
        p.unlink(missing_ok=True)


def build_database(
    data_dir: str | PathLike[str],
    db_dir: str | PathLike[str],
    manifest: Manifest | str | PathLike[str] | None = None,
    progress: bool = True,
    analysis_fps: float = ANALYSIS_FPS,
    *,
    scheduler: Scheduler = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
    partition_bytes: int = PARTITION_BYTES,
) -> BuildReport:
    """Build (or incrementally rebuild) the database of every motion file in ``data_dir``.

    Files are matched to ``manifest`` entries by their path inside ``data_dir`` (the layout
    ``workbench data fetch`` makes); the manifest (default: ``data_dir/data_manifest.yaml``,
    else the project's) gives labels, frame rate overrides and the body map. A motion file
    the manifest does not list still builds (labels empty; no canonical positions unless its
    folder is a manifest source). A file that fails to read, or whose sha256 (or its ASF
    skeleton's) differs from the manifest's, is skipped and listed with its reason; the rest
    builds. Files whose bytes and reading recipe are unchanged come from the cache without
    being parsed again.

    Parameters
    ----------
    scheduler : where the partition tasks run: None (this process), ``"local"`` /
        ``"local:N"`` (a local Dask cluster of N worker processes), a Dask scheduler's
        address, or a ``distributed.Client`` (see :mod:`.cluster`). The generation is the
        same in every case. Workers must see ``data_dir`` and ``db_dir`` at the same paths.
    registry : the features and feature sets to store segments and indexes of (every
        registered set); sent to the workers with the features' functions.
    partition_bytes : bytes of motion files per task (:data:`.partition.PARTITION_BYTES`).

    Returns the :class:`BuildReport` (also written as ``build_report.json`` in the generation).

    Raises:
        FileNotFoundError: ``data_dir`` does not exist or holds no ``.bvh``/``.amc`` file.
        BuildError: no file could be read, or the scheduler cannot be reached (the previous
            generation stays live).
        DatabaseError: another build is writing ``db_dir``.
    """
    t0 = time.perf_counter()
    data_dir, db_dir = Path(data_dir), Path(db_dir)
    if not data_dir.is_dir():
        raise MissingPathError(f"data folder {data_dir} does not exist (run `workbench data fetch` first)")
    man = _find_manifest(data_dir, manifest)
    present = scan_motion_files(data_dir)
    if not present:
        raise MissingPathError(f"data folder {data_dir} holds no motion files (.bvh, .amc)")
    db_dir.mkdir(parents=True, exist_ok=True)
    with _build_lock(db_dir):
        _remove_temporaries(db_dir)
        report = BuildReport(scheduler=describe_scheduler(scheduler))
        report.missing = sorted({e.path for e in man.motion_files()} - set(present))
        previous = current_generation(db_dir)
        report.generation = _new_generation_name(db_dir)
        tmp = db_dir / f".{report.generation}.tmp{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        try:
            specs = plan_partitions(data_dir, present, partition_bytes)
            report.partitions = len(specs)
            in_process = scheduler is None
            # in this process, partitions the live generation holds unchanged skip their
            # retrieval tables (on a cluster the merge would have to compute them all here)
            live = db_dir / previous if in_process and previous else None
            before = _pieces_of(live) if live is not None else []
            context = PartitionContext(
                data_dir=str(data_dir.resolve()), cache_dir=str((db_dir / "cache").resolve()),
                parts_dir=str((tmp / "parts").resolve()), manifest=man, analysis_fps=float(analysis_fps),
                registry=None if registry is DEFAULT_REGISTRY else registry, in_memory=in_process,
                reuse_tables=frozenset(before))
            t_plan = time.perf_counter()
            merge_seconds = 0.0
            with PartitionMerger(tmp, context, live if before else None) as merger:
                def merge(r: PartitionResult) -> None:
                    nonlocal merge_seconds
                    t = time.perf_counter()
                    merger.add(r)
                    merge_seconds += time.perf_counter() - t

                # in this process the tasks finish in clips-table order: merge each at once
                results = _run(specs, context, scheduler, progress, len(present),
                               on_result=merge if in_process else None)
                for r in results:
                    report.built += r.built
                    report.reused += r.reused
                    report.skipped += r.skipped
                    if r.feature_cache:
                        report.feature_caches.append(r.feature_cache)
                if not any(r.part_dir for r in results):
                    first = report.skipped[0]
                    raise BuildError(f"none of the {len(present)} motion files in {data_dir} could be read "
                                     f"(first: {first['reason']})", report)
                if not in_process:
                    for r in results:
                        merge(r)
                t_finish = time.perf_counter()
                clips, report.analysis_frames = merger.finish()
                merge_seconds += time.perf_counter() - t_finish
            report.clips = len(clips)
            stages = {"plan": t_plan - t0, "merge": merge_seconds,
                      **{name: sum(r.seconds.get(name, 0.0) for r in results) for name in _TASK_STAGES}}
            report.stage_seconds = {name: round(stages[name], 3) for name in BUILD_STAGES}
            _commit_generation(db_dir, tmp, report, analysis_fps, man, data_dir, t0)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        _prune(db_dir, keep=[g for g in (report.generation, previous) if g])
    return report


def _run(specs: list, context: PartitionContext, scheduler: Scheduler, progress: bool,
         n_files: int, on_result: Callable[[PartitionResult], None] | None = None) -> list[PartitionResult]:
    """The partitions' results, with a progress bar over files when ``progress``;
    ``on_result`` is called with each result as it arrives."""
    take = on_result or (lambda r: None)
    if not progress:
        return run_partitions(specs, context, scheduler, on_done=take)
    from tqdm.auto import tqdm

    with tqdm(total=n_files, desc="build", unit="file", disable=None) as bar:  # quiet when not a terminal
        def done(r: PartitionResult) -> None:
            take(r)
            bar.update(len(r.spec.files))
        return run_partitions(specs, context, scheduler, on_done=done)


def _pieces_of(gen_dir: Path) -> list[tuple[str, str]]:
    """(partition name, tables key) pairs a generation's ``retrieval.json`` recorded (none
    for a generation built before they were)."""
    try:
        pieces = json.loads((gen_dir / "retrieval.json").read_text()).get("pieces") or []
        return [(str(name), str(key)) for name, key in pieces]
    except (OSError, ValueError, TypeError):
        return []


def _commit_generation(db_dir: Path, tmp: Path, report: BuildReport, analysis_fps: float, man: Manifest,
                       data_dir: Path, t0: float) -> None:
    """Finish the generation written in ``tmp``, fsync it, rename it, point CURRENT at it."""
    (tmp / "meta.json").write_text(json.dumps({
        "format": DB_FORMAT, "analysis_fps": analysis_fps, "roles": list(ROLES),
        "manifest": man.path, "data_dir": str(data_dir.resolve())}))
    report.seconds = round(time.perf_counter() - t0, 3)
    (tmp / "build_report.json").write_text(json.dumps(report.to_json(), indent=1))
    fsync_tree(tmp)
    durable_replace(tmp, db_dir / report.generation)
    atomic_write_bytes(db_dir / "CURRENT", report.generation.encode())


def _cache_keys_of(gen_dir: Path) -> set[str] | None:
    """Cache entries a generation uses (None if its clips table cannot be read)."""
    try:
        clips = pd.read_parquet(gen_dir / "clips.parquet", columns=None)
    except Exception:
        return None
    column = "cache_key" if "cache_key" in clips.columns else "sha256"   # format 1 databases
    return set(clips[column])


def _feature_caches_of(gen_dir: Path) -> set[str]:
    """``cache/features/`` folders a generation's partitions used (none for a generation
    built before partitions, whose per-feature files no build reads any more)."""
    try:
        return set(json.loads((gen_dir / "build_report.json").read_text()).get("feature_caches", []))
    except (OSError, ValueError):
        return set()


def _prune(db_dir: Path, keep: list[str]) -> None:
    """Remove generations not in ``keep``, and cache entries and feature-cache folders no
    kept generation uses."""
    for p in db_dir.glob("gen-*"):
        if p.name not in keep and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
    used: set[str] = set()
    features: set[str] = set()
    for name in keep:
        keys = _cache_keys_of(db_dir / name)
        if keys is None:          # cannot tell what an older generation needs: keep everything
            return
        used |= keys
        features |= _feature_caches_of(db_dir / name)
    for p in (db_dir / "cache").glob("*"):
        if p.suffix == ENTRY_SUFFIX or p.suffix == LEGACY_SUFFIX:
            # an .npz of the earlier layout goes too once the same key's entry replaced it
            superseded = p.suffix == LEGACY_SUFFIX and p.with_suffix(ENTRY_SUFFIX).exists()
            if p.stem not in used or superseded:
                p.unlink(missing_ok=True)
    for p in (db_dir / "cache" / "features").glob("*"):
        if p.name in features:
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        elif p.suffix == ".npz":        # a per-feature file of the layout before partitions
            p.unlink(missing_ok=True)
