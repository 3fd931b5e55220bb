"""MotionDatabase: a folder of motion files turned into tables every notebook opens.

Layout of a database folder::

    CURRENT                  name of the live generation (replaced atomically)
    .build.lock              held (``flock``) by a running build: a second build into the
                             same folder fails at once instead of racing it
    cache/<sha256>-<recipe>.npz   one per source file and reading recipe: the motion
                             (float32) and its canonical positions. ``recipe`` digests
                             everything besides the file's bytes that the entry depends on
                             (frame-rate override, ASF skeleton bytes, body map, analysis
                             rate, cache format), so a manifest change re-reads exactly the
                             files it affects. Shared by generations: a rebuild re-reads
                             only files whose bytes (or recipe) changed.
    gen-000007/              one complete, immutable generation
        clips.parquet        the clips table
        canonical.npy        float32 (N, len(ROLES), 3): every clip's canonical positions,
                             clip ``i`` at rows ``analysis_start .. analysis_start+analysis_frames``
        segments/<set>.parquet, index/<set>.npz   retrieval tables per feature set
        build_report.json

A build writes a new generation under a temporary name, fsyncs it, renames it, and only then
points ``CURRENT`` at it (write + fsync + ``os.replace``). A crash, SIGKILL or Ctrl-C at any
moment therefore leaves the previous generation live and intact; the next build removes the
temporaries a killed build left behind. After a build the live generation and the one it
replaced are kept (so a notebook that opened the database before the rebuild keeps
working), older ones and cache entries neither of them uses are removed.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Iterable, Iterator

try:                         # POSIX; elsewhere concurrent builds are not detected
    import fcntl
except ImportError:          # pragma: no cover
    fcntl = None

import numpy as np
import pandas as pd

from .body import ANALYSIS_FPS, ROLES, BodyMap, body_problem, canonical_positions
from .durable import atomic_open, atomic_write_bytes, fsync_dir, sha256_file
from .errors import MotionFileError
from .io import load_motion
from .io.manifest import FileEntry, Manifest, SourceSpec, default_manifest_path, load_manifest
from .motion import Motion, Skeleton

CACHE_FORMAT = 1          # bump when the cache content changes; old entries are rebuilt
DB_FORMAT = 2             # meta.json "format": 2 adds the clips table's cache_key column
MOTION_SUFFIXES = (".bvh", ".amc")
LOCK_FILE = ".build.lock"
_GENERATION = re.compile(r"gen-\d{6,}")

CLIP_COLUMNS = [
    "clip_id", "source", "path", "action_class", "content", "style", "side", "subject",
    "fps", "frames", "duration_s", "joints", "skeleton", "licence",
]


class DatabaseError(RuntimeError):
    """A database folder that cannot be opened (missing, or from an incompatible build), or
    a build that cannot run (another build holds the folder)."""


class BuildError(DatabaseError):
    """A build that produced nothing (no file could be read); ``report`` says why per file.
    The previous generation stays live."""

    def __init__(self, message: str, report: "BuildReport"):
        super().__init__(message)
        self.report = report


# ----------------------------------------------------------------------------------------
# small durable-file helpers
# ----------------------------------------------------------------------------------------
def _fsync_files(paths: Iterable[Path]) -> None:
    """fsync files written earlier without it, then their folders. Done once per build
    before the commit, the kernel has meanwhile written most of the data back, so this
    costs far less than an fsync per file at write time."""
    folders = set()
    for p in paths:
        with open(p, "rb") as f:
            os.fsync(f.fileno())
        folders.add(p.parent)
    for folder in folders:
        fsync_dir(folder)


# ----------------------------------------------------------------------------------------
# per-file cache: motion arrays (float32) + canonical positions
# ----------------------------------------------------------------------------------------
def _skeleton_to_json(sk: Skeleton) -> str:
    return json.dumps({
        "joint_names": list(sk.joint_names),
        "parents": sk.parents.tolist(),
        "offsets": sk.offsets.tolist(),
        "channels": [list(c) for c in sk.channels],
        "end_sites": {str(k): v.tolist() for k, v in sk.end_sites.items()},
    })


def _skeleton_from_json(text: str) -> Skeleton:
    d = json.loads(text)
    return Skeleton(tuple(d["joint_names"]), np.array(d["parents"], dtype=np.int64),
                    np.array(d["offsets"], dtype=np.float64), tuple(tuple(c) for c in d["channels"]),
                    {int(k): np.array(v) for k, v in d["end_sites"].items()})


def _write_cache(path: Path, motion: Motion, canonical: np.ndarray | None, meta: dict) -> None:
    sk = motion.skeleton
    pos_joints = np.array([j for j in range(sk.n_joints) if sk.has_position(j)], dtype=np.int64)
    arrays = {
        "skeleton": np.array(_skeleton_to_json(sk)),
        "meta": np.array(json.dumps(meta)),
        "euler": motion.euler_angles().astype(np.float32),
        "pos_joints": pos_joints,
        "translations": motion.translations[:, pos_joints].astype(np.float32),
    }
    if canonical is not None:
        arrays["canonical"] = canonical.astype(np.float32)
    # not fsynced here: the build fsyncs every new entry once, before a generation uses it
    with atomic_open(path, durable=False) as f:
        np.savez(f, **arrays)


def _read_cache_entry(path: Path) -> tuple[dict, np.ndarray | None] | None:
    """(meta, canonical or None) of a cache entry; None if it is unreadable or stale."""
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("cache_format") != CACHE_FORMAT:
                return None
            canonical = z["canonical"] if "canonical" in z.files else None
    except Exception:
        return None                 # unreadable (e.g. a crash before the data hit disk): rebuild it
    if canonical is None and meta.get("analysis_frames"):
        return None
    return meta, canonical


def _read_cache_motion(path: Path, source: str | None = None) -> Motion:
    """The cached motion; ``source`` names the clip's file (identical files share an entry)."""
    with np.load(path) as z:
        sk = _skeleton_from_json(str(z["skeleton"]))
        meta = json.loads(str(z["meta"]))
        euler = z["euler"].astype(np.float64)
        translations = np.empty(euler.shape)
        translations[:] = sk.offsets
        translations[:, z["pos_joints"]] = z["translations"]
    return Motion.from_euler(sk, euler, translations, meta["fps"], source=source or meta.get("path"))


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


def body_map_for(spec: SourceSpec, unit: float | None = None) -> BodyMap:
    """The :class:`BodyMap` of a manifest source (``unit`` overrides the source's)."""
    rest = None
    if spec.rest_fix is not None:
        rest = (spec.rest_fix.euler_order, tuple(spec.rest_fix.angles_deg))
    return BodyMap(roles=dict(spec.roles), up=spec.up_axis,
                   unit_to_metres=float(unit if unit is not None else spec.unit),
                   rest_fix_euler_deg=rest, name=spec.name)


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


def _current_generation(db_dir: Path) -> str | None:
    try:
        name = (db_dir / "CURRENT").read_text().strip()
    except OSError:
        return None
    return name if _GENERATION.fullmatch(name) else None


def _new_generation_name(db_dir: Path) -> str:
    numbers = [int(p.name[4:]) for p in db_dir.glob("gen-*") if p.name[4:].isdigit()]
    current = _current_generation(db_dir)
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
        raise FileNotFoundError(f"data folder {data_dir} does not exist (run `workbench data fetch` first)")
    man = _find_manifest(data_dir, manifest)
    present = _scan(data_dir)
    if not present:
        raise FileNotFoundError(f"data folder {data_dir} holds no motion files (.bvh, .amc)")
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
        previous = _current_generation(db_dir)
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
    _fsync_files(written)   # before any generation can refer to them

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
        from .retrieval_build import build_retrieval_tables

        build_retrieval_tables(tmp, clips, canonical, analysis_fps)
        report.seconds = round(time.perf_counter() - t0, 3)
        (tmp / "build_report.json").write_text(json.dumps(report.to_json(), indent=1))
        for p in sorted(tmp.rglob("*"), reverse=True):   # files before the folders holding them
            if p.is_file():
                with open(p, "rb") as f:
                    os.fsync(f.fileno())
            else:
                fsync_dir(p)
        fsync_dir(tmp)
        os.replace(tmp, db_dir / gen)
        fsync_dir(db_dir)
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
                raise MotionFileError(rel, None, f"its skeleton {entry.asf} (from the manifest) is not in the data folder")
        else:
            from .io.asfamc import asf_for_amc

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
    cached = _read_cache_entry(cache_path) if cache_path.exists() else None
    was_cached = cached is not None
    meta, canonical = cached if was_cached else _read_and_cache(path, rel, recipe, asf, spec, sha, cache_path)
    labels = entry.labels if entry is not None else {}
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
    _write_cache(cache_path, motion, canonical, meta)
    return meta, canonical


# ----------------------------------------------------------------------------------------
# open
# ----------------------------------------------------------------------------------------
class MotionDatabase:
    """An opened database: the clips table, motions, canonical positions, segments, search.

    Attributes:
        clips: DataFrame, one row per clip (columns :data:`CLIP_COLUMNS` plus ``sha256``,
            ``cache_key``, ``analysis_frames``, ``analysis_start``, ``has_body``); strings
            are pandas ``str`` columns (missing labels NaN), ``fps``/``duration_s`` float64,
            ``frames``/``joints``/``analysis_*`` int64.
        root: the database folder; ``generation`` the live generation's folder.
    """

    def __init__(self, root: str | PathLike[str]):
        self.root = Path(root)
        name = _current_generation(self.root)
        if name is None:
            if (self.root / "CURRENT").exists():
                raise DatabaseError(f"{self.root / 'CURRENT'}: does not name a generation (gen-NNNNNN)")
            raise DatabaseError(f"{self.root}: no database here (no CURRENT file); run `workbench build`")
        self.generation = self.root / name
        if not (self.generation / "clips.parquet").exists():
            raise DatabaseError(f"{self.generation}: generation named by CURRENT is missing or incomplete")
        self.clips: pd.DataFrame = pd.read_parquet(self.generation / "clips.parquet")
        self.meta = json.loads((self.generation / "meta.json").read_text())
        self.analysis_fps = float(self.meta["analysis_fps"])
        self._canonical = np.load(self.generation / "canonical.npy", mmap_mode="r")
        self._row = {cid: i for i, cid in enumerate(self.clips["clip_id"])}
        self._segments: dict[str, pd.DataFrame] = {}
        self._indexes: dict[str, Any] = {}

    def __repr__(self) -> str:
        return f"MotionDatabase({str(self.root)!r}: {len(self.clips)} clips, {self._canonical.shape[0]} analysis frames)"

    def __len__(self) -> int:
        return len(self.clips)

    def clip(self, clip_id: str) -> pd.Series:
        """The clips-table row of ``clip_id`` (KeyError with close matches if unknown)."""
        try:
            return self.clips.iloc[self._row[clip_id]]
        except KeyError:
            import difflib

            close = difflib.get_close_matches(clip_id, list(self._row), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise KeyError(f"no clip {clip_id!r} in {self.root}{hint}") from None

    def motion(self, clip_id: str) -> Motion:
        """The clip's motion (native skeleton, rotations, frame rate; float32-stored)."""
        row = self.clip(clip_id)
        key = row["cache_key"] if "cache_key" in row.index else row["sha256"]   # format 1 databases
        path = self.root / "cache" / f"{key}.npz"
        if not path.exists():
            raise DatabaseError(f"{path}: cache entry of {clip_id!r} is missing; run `workbench build` again")
        return _read_cache_motion(path, source=row["path"])

    def canonical(self, clip_id: str) -> np.ndarray:
        """Canonical positions ``(F, len(ROLES), 3)`` float32, Y-up metres, analysis rate."""
        row = self.clip(clip_id)
        start, n = int(row["analysis_start"]), int(row["analysis_frames"])
        return np.asarray(self._canonical[start:start + n])

    @property
    def canonical_all(self) -> np.ndarray:
        """Every clip's canonical positions, concatenated (memory-mapped)."""
        return self._canonical

    def build_report(self) -> dict:
        return json.loads((self.generation / "build_report.json").read_text())

    def class_table(self) -> pd.DataFrame:
        """Clips per action class, side by side with the thesis's Table 2."""
        from .data import thesis_motion_classes

        ours = self.clips.groupby("action_class").size().rename("clips")
        thesis = thesis_motion_classes().set_index("class")["motions"].rename("thesis_table2")
        table = pd.concat([ours, thesis], axis=1).fillna(0).astype(int)
        table.index.name = "class"
        return table.sort_values(["clips", "thesis_table2"], ascending=False)

    # --- relational retrieval (thin; the work is in workbench.retrieval) ------------------
    def segments(self, feature_set: str) -> pd.DataFrame:
        """Segments table of a feature set: clip_id, feature_set, seg_no, start_frame,
        end_frame (analysis frames, inclusive), start_frame_native, end_frame_native, code,
        one int8 column per feature. See :func:`workbench.retrieval.database_segments`."""
        from .retrieval import database_segments

        return database_segments(self, feature_set)

    def index(self, feature_set: str):
        """The stored :class:`workbench.index.InvertedIndex` of a feature set (exact segments)."""
        from .retrieval import database_index

        return database_index(self, feature_set)[0]

    def features(self, clip_id: str, feature_set: str) -> np.ndarray:
        """Per-frame features ``(analysis_frames, n)`` int8 of one clip, at the analysis rate."""
        from .retrieval import clip_feature_values

        return clip_feature_values(self, clip_id, feature_set)

    def query_from_clip(self, clip_id: str, feature_set: str, start_frame: int | None = None,
                        end_frame: int | None = None, fuzzy: bool = True, **kwargs: Any):
        """Query from native frames ``start_frame .. end_frame`` (inclusive) of a clip; see
        :func:`workbench.retrieval.query_from_clip` (``mask=``, ``min_frames=``)."""
        from .retrieval import query_from_clip

        return query_from_clip(self, clip_id, feature_set, start_frame, end_frame, fuzzy, **kwargs)

    def search(self, query: Any, feature_set: str | None = None, *, max_hits: int | None = None,
               min_duration_s: float | None = None, max_duration_s: float | None = None,
               exclude_clip: Any = None, min_frames: int | None = None) -> pd.DataFrame:
        """Hits of ``query`` (clip_id, action_class, style, source, start/end segment, native
        start/end frame, duration_s); see :func:`workbench.retrieval.search_database`.
        ``exclude_clip=True`` drops the query's own clip."""
        from .retrieval import search_database

        return search_database(self, query, feature_set, max_hits=max_hits, min_duration_s=min_duration_s,
                               max_duration_s=max_duration_s, exclude_clip=exclude_clip, min_frames=min_frames)


def open_database(db_dir: str | PathLike[str]) -> MotionDatabase:
    """Open a database folder built by :func:`build_database`."""
    return MotionDatabase(db_dir)
