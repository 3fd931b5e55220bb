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
import io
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

from .body import ANALYSIS_FPS, ROLES, BodyMap, canonical_positions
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
def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder, fsync, rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _read_cache_meta(path: Path) -> dict | None:
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
    except Exception:
        return None                 # unreadable or stale cache entry: rebuild it
    return meta if meta.get("cache_format") == CACHE_FORMAT else None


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


def _read_cache_canonical(path: Path) -> np.ndarray | None:
    with np.load(path) as z:
        return z["canonical"] if "canonical" in z.files else None


# ----------------------------------------------------------------------------------------
# build
# ----------------------------------------------------------------------------------------
@dataclass
class BuildReport:
    """What a build did. ``skipped`` entries are ``{"file": path, "reason": message}``."""

    built: list[str] = field(default_factory=list)      # clip ids read from their files now
    reused: list[str] = field(default_factory=list)     # clip ids taken unchanged from the cache
    skipped: list[dict[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    generation: str = ""
    clips: int = 0
    analysis_frames: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        return (f"{self.clips} clips ({len(self.built)} read, {len(self.reused)} unchanged), "
                f"{len(self.skipped)} skipped, {self.analysis_frames} analysis frames, "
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
    out = []
    for p in data_dir.rglob("*"):
        if p.suffix.lower() in MOTION_SUFFIXES and p.is_file():
            out.append(p.relative_to(data_dir).as_posix())
    return sorted(out)


def _new_generation_name(db_dir: Path) -> str:
    numbers = [int(p.name[4:]) for p in db_dir.glob("gen-*") if p.name[4:].isdigit()]
    return f"gen-{max(numbers, default=0) + 1:06d}"


def build_database(
    data_dir: str | PathLike[str],
    db_dir: str | PathLike[str],
    manifest: Manifest | str | PathLike[str] | None = None,
    progress: bool = True,
    analysis_fps: float = ANALYSIS_FPS,
) -> BuildReport:
    """Build (or incrementally rebuild) the database of every motion file in ``data_dir``.

    Files are matched to ``manifest`` entries by their path inside ``data_dir`` (the layout
    ``workbench data fetch`` makes); the manifest gives labels, frame rate overrides and the
    body map. A motion file the manifest does not list still builds (labels empty; no
    canonical positions unless its folder is a manifest source). A file that fails to read,
    or whose sha256 differs from the manifest's, is skipped and listed with its reason; the
    rest builds. Unchanged files (same sha256) are taken from the cache without re-reading.

    Returns the :class:`BuildReport` (also written as ``build_report.json`` in the generation).
    """
    t0 = time.perf_counter()
    data_dir, db_dir = Path(data_dir), Path(db_dir)
    if not data_dir.is_dir():
        raise FileNotFoundError(f"data folder {data_dir} does not exist (run `workbench data fetch` first)")
    man = _find_manifest(data_dir, manifest)
    cache_dir = db_dir / "cache"
    cache_dir.mkdir(parents=True, exist_ok=True)
    report = BuildReport()

    listed = {e.path for e in man.motion_files()}
    present = _scan(data_dir)
    for rel in sorted(listed - set(present)):
        report.skipped.append({"file": rel, "reason": "listed in the manifest but missing from the data folder"})

    rows: list[dict[str, Any]] = []
    canon_paths: list[Path | None] = []
    iterator: Iterable[str] = present
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(present, desc="build", unit="file", disable=None)  # quiet when not a terminal
    for rel in iterator:
        try:
            row, cache_path, was_cached = _build_one(data_dir, rel, man, cache_dir, analysis_fps)
        except (MotionFileError, ValueError, KeyError, OSError) as exc:
            report.skipped.append({"file": rel, "reason": str(exc)})
            continue
        except Exception as exc:  # one bad file never aborts a build
            report.skipped.append({"file": rel, "reason": f"internal error {type(exc).__name__}: {exc}"})
            continue
        (report.reused if was_cached else report.built).append(row["clip_id"])
        rows.append(row)
        canon_paths.append(cache_path if row["analysis_frames"] > 0 else None)

    clips = pd.DataFrame(rows, columns=CLIP_COLUMNS + ["sha256", "analysis_frames", "has_body"])
    starts = np.concatenate([[0], np.cumsum(clips["analysis_frames"].to_numpy())]).astype(np.int64)
    clips["analysis_start"] = starts[:-1]
    total = int(starts[-1])
    canonical = np.empty((total, len(ROLES), 3), dtype=np.float32)
    for i, path in enumerate(canon_paths):
        if path is not None:
            canonical[starts[i]:starts[i + 1]] = _read_cache_canonical(path)
    report.clips = len(clips)
    report.analysis_frames = total

    gen = _new_generation_name(db_dir)
    report.generation = gen
    tmp = db_dir / f".{gen}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        clips.to_parquet(tmp / "clips.parquet", index=False)
        np.save(tmp / "canonical.npy", canonical)
        (tmp / "meta.json").write_text(json.dumps({
            "analysis_fps": analysis_fps, "roles": list(ROLES), "manifest": man.path,
            "data_dir": str(data_dir.resolve())}))
        _build_retrieval(tmp, clips, canonical, analysis_fps)
        report.seconds = round(time.perf_counter() - t0, 3)
        (tmp / "build_report.json").write_text(json.dumps(report.to_json(), indent=1))
        for p in tmp.rglob("*"):
            if p.is_file():
                with open(p, "rb") as f:
                    os.fsync(f.fileno())
        _fsync_dir(tmp)
        os.replace(tmp, db_dir / gen)
        _fsync_dir(db_dir)
        atomic_write_bytes(db_dir / "CURRENT", gen.encode())
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    _remove_old_generations(db_dir, keep=gen)
    return report


def _remove_old_generations(db_dir: Path, keep: str) -> None:
    for p in db_dir.glob("gen-*"):
        if p.name != keep and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
    for p in db_dir.glob(".gen-*.tmp*"):
        shutil.rmtree(p, ignore_errors=True)


def _build_one(data_dir: Path, rel: str, man: Manifest, cache_dir: Path,
               analysis_fps: float) -> tuple[dict[str, Any], Path, bool]:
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
    cache_path = cache_dir / f"{sha}.npz"
    meta = _read_cache_meta(cache_path) if cache_path.exists() else None
    was_cached = meta is not None and meta.get("analysis_fps") == analysis_fps
    if not was_cached:
        meta = _read_and_cache(path, rel, entry, man, spec, sha, cache_path, analysis_fps)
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
        "analysis_frames": meta["analysis_frames"],
        "has_body": meta["analysis_frames"] > 0,
    }
    return row, cache_path, was_cached


def _read_and_cache(path: Path, rel: str, entry: FileEntry | None, man: Manifest,
                    spec: SourceSpec | None, sha: str, cache_path: Path, analysis_fps: float) -> dict:
    fps = man.fps_for(entry) if entry is not None else (spec.fps_override if spec is not None else None)
    asf = None
    if entry is not None and entry.asf:
        asf = path.parent / Path(entry.asf).name
        if not asf.exists():
            asf = path.parents[len(Path(rel).parts) - 1] / entry.asf
    motion = load_motion(path, fps=fps, asf=asf)
    canonical = None
    if spec is not None:
        unit = man.unit_for(entry) if entry is not None else spec.unit
        canonical = canonical_positions(motion, body_map_for(spec, unit), fps=analysis_fps)
    meta = {"cache_format": CACHE_FORMAT, "path": rel, "sha256": sha, "fps": motion.fps,
            "frames": motion.n_frames, "joints": motion.n_joints, "analysis_fps": analysis_fps,
            "analysis_frames": 0 if canonical is None else int(canonical.shape[0])}
    _write_cache(cache_path, motion, canonical, meta)
    return meta


def _build_retrieval(gen_dir: Path, clips: pd.DataFrame, canonical: np.ndarray, analysis_fps: float) -> None:
    """Segments and inverted lists per feature set (see :mod:`workbench.retrieval_build`)."""
    try:
        from .retrieval_build import build_retrieval_tables
    except ImportError:          # retrieval not installed in this build of the package
        return
    build_retrieval_tables(gen_dir, clips, canonical, analysis_fps)


# ----------------------------------------------------------------------------------------
# open
# ----------------------------------------------------------------------------------------
class MotionDatabase:
    """An opened database: the clips table, motions, canonical positions, segments, search.

    Attributes:
        clips: DataFrame, one row per clip (columns :data:`CLIP_COLUMNS` plus ``sha256``,
            ``analysis_frames``, ``analysis_start``, ``has_body``).
        root: the database folder; ``generation`` the live generation's folder.
    """

    def __init__(self, root: str | PathLike[str]):
        self.root = Path(root)
        current = self.root / "CURRENT"
        if not current.exists():
            raise DatabaseError(f"{self.root}: no database here (no CURRENT file); run `workbench build`")
        self.generation = self.root / current.read_text().strip()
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
        return _read_cache_motion(self.root / "cache" / f"{row['sha256']}.npz")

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


def open_database(db_dir: str | PathLike[str]) -> MotionDatabase:
    """Open a database folder built by :func:`build_database`."""
    return MotionDatabase(db_dir)
