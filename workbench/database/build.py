"""Building a database generation from a folder of motion files (see :mod:`.store` for the layout)."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from ..core.body import body_map_for
from ..errors import BuildError, DatabaseError, MissingPathError
from .store import CACHE_FORMAT, CLIP_COLUMNS, DB_FORMAT, current_generation, read_cache_entry, write_cache_entry

try:                         # POSIX; elsewhere concurrent builds are not detected
    import fcntl
except ImportError:          # pragma: no cover
    fcntl = None  # type: ignore[assignment]  # checked before every use

import numpy as np
import pandas as pd

from ..core.body import ANALYSIS_FPS, ROLES, body_problem, canonical_positions
from ..durable import atomic_write_bytes, durable_replace, fsync_files, fsync_tree, sha256_file
from ..errors import MotionFileError
from ..io import load_motion
from ..io.manifest import FileEntry, Manifest, SourceSpec, default_manifest_path, load_manifest

MOTION_SUFFIXES = (".bvh", ".amc")


LOCK_FILE = ".build.lock"


# ----------------------------------------------------------------------------------------
# build
# ----------------------------------------------------------------------------------------
@dataclass
class BuildReport:
    """What a build did.

    ``built``: clip ids read from their files now; ``reused``: clip ids taken from the cache
    (their bytes and recipe unchanged); ``skipped``: ``{"file": path, "reason": message}`` per
    motion file that could not be used; ``missing``: motion files the manifest lists but the
    data folder lacks (a partial fetch is not an error, so they are not ``skipped``).
    """

    built: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    seconds: float = 0.0
    generation: str = ""
    clips: int = 0
    analysis_frames: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        missing = f", {len(self.missing)} listed files not in the data folder" if self.missing else ""
        return (f"{self.clips} clips ({len(self.built)} read, {len(self.reused)} unchanged), "
                f"{len(self.skipped)} skipped{missing}, {self.analysis_frames} analysis frames, "
                f"{self.seconds:.1f} s")


CASE_FOLDED_LABELS = ("action_class", "style", "side")
"""Label columns of the clips table written in lower case. They are vocabularies a researcher
filters on (``clips[clips["style"] == "sad"]``), and the sources spell the same word with and
without a capital ("Sad" in CMU BFA, "sad" in Bandai; "Zombie"/"zombie", "Happy"/"happy", ...),
so one spelling per word is the lower-case one (the one most labels already use). ``content``
and ``subject`` are free-text descriptions with proper names ("CMU subject 07", "Heiansyodan
karate kata") and are kept as the manifest gives them. The manifest itself keeps the labels
exactly as the mirror's ``clips.csv`` has them (it records provenance)."""


def clip_labels(labels: dict[str, str | None]) -> dict[str, str | None]:
    """A manifest entry's labels as the clips table holds them (:data:`CASE_FOLDED_LABELS`
    lower-cased, the rest unchanged; ``None`` stays ``None``)."""
    return {k: v.lower() if k in CASE_FOLDED_LABELS and isinstance(v, str) else v
            for k, v in labels.items()}


def clip_id_for(rel_path: str) -> str:
    """Stable clip id: the path inside the data folder without its extension."""
    return str(Path(rel_path).with_suffix("")).replace(os.sep, "/")


def _find_manifest(data_dir: Path, manifest: Manifest | str | PathLike[str] | None) -> Manifest:
    if isinstance(manifest, Manifest):
        return manifest
    if manifest is not None:
        return load_manifest(manifest)
    beside = data_dir / "data_manifest.yaml"
    return load_manifest(beside if beside.exists() else default_manifest_path())


def _scan(data_dir: Path) -> list[str]:
    """Motion files under ``data_dir`` (posix paths relative to it, sorted); hidden folders
    such as the fetch's ``.partial/`` staging area are not data."""
    out = []
    for p in data_dir.rglob("*"):
        if p.suffix.lower() in MOTION_SUFFIXES and p.is_file():
            rel = p.relative_to(data_dir)
            if not any(part.startswith(".") for part in rel.parts):
                out.append(rel.as_posix())
    return sorted(out)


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

    Returns the :class:`BuildReport` (also written as ``build_report.json`` in the generation).

    Raises:
        FileNotFoundError: ``data_dir`` does not exist or holds no ``.bvh``/``.amc`` file.
        BuildError: no file could be read (the previous generation stays live).
        DatabaseError: another build is writing ``db_dir``.
    """
    t0 = time.perf_counter()
    data_dir, db_dir = Path(data_dir), Path(db_dir)
    if not data_dir.is_dir():
        raise MissingPathError(f"data folder {data_dir} does not exist (run `workbench data fetch` first)")
    man = _find_manifest(data_dir, manifest)
    present = _scan(data_dir)
    if not present:
        raise MissingPathError(f"data folder {data_dir} holds no motion files (.bvh, .amc)")
    db_dir.mkdir(parents=True, exist_ok=True)
    with _build_lock(db_dir):
        _remove_temporaries(db_dir)
        report = BuildReport()
        report.missing = sorted({e.path for e in man.motion_files()} - set(present))
        clips, canonical = _read_all(data_dir, present, man, db_dir / "cache", analysis_fps,
                                     report, progress)
        if clips.empty:
            first = report.skipped[0]
            raise BuildError(f"none of the {len(present)} motion files in {data_dir} could be read "
                             f"(first: {first['reason']})", report)
        report.clips = len(clips)
        report.analysis_frames = int(canonical.shape[0])
        previous = current_generation(db_dir)
        report.generation = _new_generation_name(db_dir)
        _commit_generation(db_dir, report, clips, canonical, analysis_fps, man, data_dir, t0)
        _prune(db_dir, keep=[g for g in (report.generation, previous) if g])
    return report


def _read_all(data_dir: Path, present: list[str], man: Manifest, cache_dir: Path,
              analysis_fps: float, report: BuildReport, progress: bool) -> tuple[pd.DataFrame, np.ndarray]:
    """Clips table and concatenated canonical positions of every readable file; fills
    ``report.built/reused/skipped``."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    canonicals: list[np.ndarray] = []
    written: list[Path] = []
    iterator: Iterable[str] = present
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(present, desc="build", unit="file", disable=None)  # quiet when not a terminal
    for rel in iterator:
        try:
            row, canon, was_cached = _build_one(data_dir, rel, man, cache_dir, analysis_fps)
        except (MotionFileError, ValueError, KeyError, OSError) as exc:
            reason = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            report.skipped.append({"file": rel, "reason": str(reason)})
            continue
        except Exception as exc:  # one bad file never aborts a build
            report.skipped.append({"file": rel, "reason": f"internal error {type(exc).__name__}: {exc}"})
            continue
        (report.reused if was_cached else report.built).append(row["clip_id"])
        if not was_cached:
            written.append(cache_dir / f"{row['cache_key']}.npz")
        rows.append(row)
        if canon is not None:
            canonicals.append(canon)
    fsync_files(written)   # once, before any generation can refer to them

    clips = pd.DataFrame(rows, columns=CLIP_COLUMNS + ["sha256", "cache_key", "analysis_frames", "has_body"])
    clips = clips.astype({"fps": "float64", "frames": "int64", "duration_s": "float64", "joints": "int64",
                          "analysis_frames": "int64", "has_body": "bool"})
    starts = np.concatenate([[0], np.cumsum(clips["analysis_frames"].to_numpy())]).astype(np.int64)
    clips["analysis_start"] = starts[:-1]
    if canonicals:
        canonical = np.concatenate(canonicals, axis=0, dtype=np.float32)
    else:
        canonical = np.empty((0, len(ROLES), 3), dtype=np.float32)
    return clips, canonical


def _commit_generation(db_dir: Path, report: BuildReport, clips: pd.DataFrame, canonical: np.ndarray,
                       analysis_fps: float, man: Manifest, data_dir: Path, t0: float) -> None:
    """Write the generation under a temporary name, fsync it, rename it, point CURRENT at it."""
    gen = report.generation
    tmp = db_dir / f".{gen}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        clips.to_parquet(tmp / "clips.parquet", index=False)
        np.save(tmp / "canonical.npy", canonical)
        (tmp / "meta.json").write_text(json.dumps({
            "format": DB_FORMAT, "analysis_fps": analysis_fps, "roles": list(ROLES),
            "manifest": man.path, "data_dir": str(data_dir.resolve())}))
        # segments and inverted lists per feature set, beside the clips table
        from ..retrieval.tables import build_retrieval_tables

        build_retrieval_tables(tmp, clips, canonical, analysis_fps)
        report.seconds = round(time.perf_counter() - t0, 3)
        (tmp / "build_report.json").write_text(json.dumps(report.to_json(), indent=1))
        fsync_tree(tmp)
        durable_replace(tmp, db_dir / gen)
        atomic_write_bytes(db_dir / "CURRENT", gen.encode())
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _cache_keys_of(gen_dir: Path) -> set[str] | None:
    """Cache entries a generation uses (None if its clips table cannot be read)."""
    try:
        clips = pd.read_parquet(gen_dir / "clips.parquet", columns=None)
    except Exception:
        return None
    column = "cache_key" if "cache_key" in clips.columns else "sha256"   # format 1 databases
    return set(clips[column])


def _prune(db_dir: Path, keep: list[str]) -> None:
    """Remove generations not in ``keep`` and cache entries no kept generation uses."""
    for p in db_dir.glob("gen-*"):
        if p.name not in keep and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
    used: set[str] = set()
    for name in keep:
        keys = _cache_keys_of(db_dir / name)
        if keys is None:          # cannot tell what an older generation needs: keep everything
            return
        used |= keys
    for p in (db_dir / "cache").glob("*.npz"):
        if p.stem not in used:
            p.unlink(missing_ok=True)


def _recipe(data_dir: Path, rel: str, entry: FileEntry | None, man: Manifest,
            spec: SourceSpec | None, analysis_fps: float) -> tuple[dict[str, Any], Path | None]:
    """Everything besides the file's bytes that its cache entry depends on, and the ASF
    skeleton of an AMC file. Raises MotionFileError for a missing or changed skeleton."""
    path = data_dir / rel
    asf: Path | None = None
    asf_sha = None
    if path.suffix.lower() == ".amc":
        if entry is not None and entry.asf:
            asf = data_dir / entry.asf
            if not asf.is_file():
                raise MotionFileError(
                    rel, None, f"its skeleton {entry.asf} (from the manifest) is not in the data folder"
                )
        else:
            from ..io.asfamc import asf_for_amc

            asf = asf_for_amc(path)
        asf_sha = sha256_file(asf)
        asf_rel = asf.relative_to(data_dir).as_posix() if asf.is_relative_to(data_dir) else str(asf)
        try:
            asf_entry = man.entry(asf_rel)
        except KeyError:
            asf_entry = None
        if asf_entry is not None and asf_entry.sha256 != asf_sha:
            raise MotionFileError(rel, None, f"its skeleton {asf_rel} has sha256 {asf_sha[:12]}..., "
                                             f"which differs from the manifest's {asf_entry.sha256[:12]}...")
    fps = man.fps_for(entry) if entry is not None else (spec.fps_override if spec is not None else None)
    body = None
    if spec is not None:
        unit = man.unit_for(entry) if entry is not None else spec.unit
        body = {"roles": dict(spec.roles), "up": spec.up_axis, "unit": unit}
    recipe = {"cache_format": CACHE_FORMAT, "fps": fps, "asf_sha256": asf_sha, "body": body,
              "analysis_fps": analysis_fps}
    return recipe, asf


def _build_one(data_dir: Path, rel: str, man: Manifest, cache_dir: Path,
               analysis_fps: float) -> tuple[dict[str, Any], np.ndarray | None, bool]:
    """One clips-table row for ``rel``, its canonical positions (None without a body map)
    and whether it came from the cache."""
    path = data_dir / rel
    sha = sha256_file(path)
    try:
        entry: FileEntry | None = man.entry(rel)
    except KeyError:
        entry = None
    if entry is not None and entry.sha256 != sha:
        raise MotionFileError(rel, None, f"sha256 {sha[:12]}... differs from the manifest's "
                                         f"{entry.sha256[:12]}... (file changed or corrupt)")
    source = entry.source if entry is not None else rel.split("/", 1)[0]
    spec = man.sources.get(source)
    recipe, asf = _recipe(data_dir, rel, entry, man, spec, analysis_fps)
    digest = hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:16]
    cache_key = f"{sha}-{digest}"
    cache_path = cache_dir / f"{cache_key}.npz"
    cached = read_cache_entry(cache_path) if cache_path.exists() else None
    was_cached = cached is not None
    meta, canonical = cached if cached is not None else _read_and_cache(path, rel, recipe, asf, spec, sha, cache_path)
    labels = clip_labels(entry.labels) if entry is not None else {}
    row = {
        "clip_id": clip_id_for(rel),
        "source": source,
        "path": rel,
        "action_class": labels.get("action_class"),
        "content": labels.get("content"),
        "style": labels.get("style"),
        "side": labels.get("side"),
        "subject": labels.get("subject"),
        "fps": meta["fps"],
        "frames": meta["frames"],
        "duration_s": meta["frames"] / meta["fps"],
        "joints": meta["joints"],
        "skeleton": spec.skeleton if spec is not None else None,
        "licence": entry.licence if entry is not None else (spec.licence if spec is not None else None),
        "sha256": sha,
        "cache_key": cache_key,
        "analysis_frames": meta["analysis_frames"],
        "has_body": meta["analysis_frames"] > 0,
    }
    return row, canonical, was_cached


def _read_and_cache(path: Path, rel: str, recipe: dict[str, Any], asf: Path | None,
                    spec: SourceSpec | None, sha: str, cache_path: Path) -> tuple[dict, np.ndarray | None]:
    """Parse the file, compute its canonical positions, write the cache entry (not yet
    fsynced); (meta, canonical)."""
    motion = load_motion(path, fps=recipe["fps"], asf=asf)
    canonical = None
    if spec is not None:
        body = recipe["body"]
        canonical = canonical_positions(motion, body_map_for(spec, body["unit"]), fps=recipe["analysis_fps"])
        problem = body_problem(canonical)
        if problem is not None:
            raise MotionFileError(rel, None, f"cannot compute features: {problem}")
    meta = {"cache_format": CACHE_FORMAT, "path": rel, "sha256": sha, "fps": motion.fps,
            "frames": motion.n_frames, "joints": motion.n_joints, "analysis_fps": recipe["analysis_fps"],
            "analysis_frames": 0 if canonical is None else int(canonical.shape[0])}
    write_cache_entry(cache_path, motion, canonical, meta)
    return meta, canonical
