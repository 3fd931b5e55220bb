"""MotionDatabase: a folder of motion files turned into tables every notebook opens.

Layout of a database folder::

    CURRENT                  name of the live generation (replaced atomically)
    .build.lock              held (``flock``) by a running build: a second build into the
                             same folder fails at once instead of racing it
    cache/<sha256>-<recipe>.entry  one per source file and reading recipe: the motion
                             (float32) and its canonical positions, one blob ending in a
                             crc32, checked when read, not fsynced (:func:`write_cache_entry`).
                             ``recipe`` digests
                             everything besides the file's bytes that the entry depends on
                             (frame-rate override, ASF skeleton bytes, body map, analysis
                             rate, cache format), so a manifest change re-reads exactly the
                             files it affects. Shared by generations: a rebuild re-reads
                             only files whose bytes (or recipe) changed. (Entries an
                             earlier version wrote as ``<key>.npz`` are read as well.)
    cache/features/<digest>/ one per build partition: its per-frame feature columns
                             (:mod:`workbench.retrieval.tables`); ``digest`` names the
                             partition and its files' cache keys (:mod:`.partition`)
    gen-000007/              one complete, immutable generation
        clips.parquet        the clips table
        canonical.npy        float32 (N, len(ROLES), 3): every clip's canonical positions,
                             clip ``i`` at rows ``analysis_start .. analysis_start+analysis_frames``
        segments/<set>.parquet, index/<set>.npz   retrieval tables per feature set
        build_report.json

A build runs one task per partition of the files (in-process or on Dask, :mod:`.partition`,
:mod:`.cluster`); the tasks write their pieces into ``parts/`` of the generation being
built, and the build merges them into the tables above and removes ``parts/``.
A build writes a new generation under a temporary name, fsyncs it, renames it, and only then
points ``CURRENT`` at it (write + fsync + ``os.replace``). A crash, SIGKILL or Ctrl-C at any
moment therefore leaves the previous generation live and intact; the next build removes the
temporaries a killed build left behind. (Cache entries are a cache, checked when read and
not fsynced: after a power cut, :meth:`MotionStore.motion` of a clip whose entry was lost
asks for a rebuild, which parses that file again; see :func:`write_cache_entry`.) After a
build the live generation and the one it replaced are kept (so a notebook that opened the
database before the rebuild keeps working), older ones and cache entries neither of them
uses are removed.
"""
from __future__ import annotations

import json
import re
import struct
import zlib
from os import PathLike
from pathlib import Path
from typing import Any

from ..errors import DatabaseError, UnknownNameError

try:                         # POSIX; elsewhere concurrent builds are not detected
    import fcntl
except ImportError:          # pragma: no cover
    fcntl = None  # type: ignore[assignment]

import numpy as np
import pandas as pd

from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..durable import atomic_open

CACHE_FORMAT = 1          # bump when the cache content changes; old entries are rebuilt
DB_FORMAT = 2             # meta.json "format": 2 adds the clips table's cache_key column
_GENERATION = re.compile(r"gen-\d{6,}")

CLIP_COLUMNS = [
    "clip_id", "source", "path", "action_class", "content", "style", "side", "subject",
    "fps", "frames", "duration_s", "joints", "skeleton", "licence",
]


# ----------------------------------------------------------------------------------------
# per-file cache: motion arrays (float32) + canonical positions
# ----------------------------------------------------------------------------------------
#: Suffix of a cache entry: one blob (:func:`write_cache_entry`). Entries of the earlier
#: layout, an ``.npz`` per entry under the same key, are still read (:func:`find_cache_entry`).
ENTRY_SUFFIX = ".entry"
LEGACY_SUFFIX = ".npz"
_MAGIC = b"MWENTRY1"             # first 8 bytes of an entry
_TRAILER = struct.Struct("<I4s")   # crc32 of everything before it, then b"END."
_HEADER_LEN = struct.Struct("<Q")


def _skeleton_dict(sk: Skeleton) -> dict[str, Any]:
    return {
        "joint_names": list(sk.joint_names),
        "parents": sk.parents.tolist(),
        "offsets": sk.offsets.tolist(),
        "channels": [list(c) for c in sk.channels],
        "end_sites": {str(k): v.tolist() for k, v in sk.end_sites.items()},
    }


def _skeleton_from_dict(d: dict[str, Any]) -> Skeleton:
    return Skeleton(tuple(d["joint_names"]), np.array(d["parents"], dtype=np.int64),
                    np.array(d["offsets"], dtype=np.float64), tuple(tuple(c) for c in d["channels"]),
                    {int(k): np.array(v) for k, v in d["end_sites"].items()})


def cache_entry_path(cache_dir: Path, key: str) -> Path:
    """Where a build writes the cache entry of ``key`` (``cache/<key>.entry``)."""
    return cache_dir / f"{key}{ENTRY_SUFFIX}"


def find_cache_entry(cache_dir: Path, key: str) -> Path | None:
    """The cache entry of ``key`` on disk (this layout first, else an ``.npz`` of the
    earlier one), or None."""
    for path in (cache_entry_path(cache_dir, key), cache_dir / f"{key}{LEGACY_SUFFIX}"):
        if path.exists():
            return path
    return None


def write_cache_entry(path: Path, motion: Motion, canonical: np.ndarray | None, meta: dict) -> None:
    """Write one file's cache entry: a JSON header (meta, skeleton, array layout) and the
    arrays' bytes, ending in a crc32 of all of it.

    Layout: ``MWENTRY1``, the header's length (uint64 LE), the header, the arrays back to
    back (C order: ``euler`` float32 (F, J, 3) degrees, ``translations`` float32 (F, P, 3)
    of the ``pos_joints`` (P,) int64 that carry a position channel, ``canonical`` float32
    (A, len(ROLES), 3) if the clip has a body map), then the crc32 (uint32 LE) and ``END.``.
    One write instead of a zip of six members: a build writes ~600 of them.

    Written atomically (temp name, rename) but not fsynced: an entry is a cache, keyed by
    what made it and checked when read, not the database. A kill or Ctrl-C cannot tear it
    (the kernel still holds the bytes); a power cut within the kernel's writeback delay
    (~30 s) can leave it torn, zero-filled or missing, which the length, magic and crc
    checks catch (:func:`read_cache_entry`): the next build parses that file again, and
    until then :meth:`MotionStore.motion` of its clip says so. The generation itself (clips
    table, canonical positions, segments, indexes) is fsynced before it is committed, so
    search never depends on an entry. An fsync per entry cost a cold build 0.5-1.5 s.
    """
    sk = motion.skeleton
    pos_joints = np.array([j for j in range(sk.n_joints) if sk.has_position(j)], dtype=np.int64)
    arrays = {
        "euler": motion.euler_angles().astype(np.float32),
        "pos_joints": pos_joints,
        "translations": motion.translations[:, pos_joints].astype(np.float32),
    }
    if canonical is not None:
        arrays["canonical"] = canonical.astype(np.float32)
    layout, offset, chunks = {}, 0, []
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        layout[name] = [a.dtype.str, list(a.shape), offset]
        chunks.append(a.tobytes())
        offset += a.nbytes
    header = json.dumps({"meta": meta, "skeleton": _skeleton_dict(sk), "arrays": layout}).encode()
    body = b"".join([_MAGIC, _HEADER_LEN.pack(len(header)), header, *chunks])
    with atomic_open(path, durable=False) as f:
        f.write(body)
        f.write(_TRAILER.pack(zlib.crc32(body), b"END."))


def _read_entry(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """(header, arrays) of an entry written by :func:`write_cache_entry`; None if it is torn,
    corrupt or not one."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    n = len(data) - _TRAILER.size
    if n < len(_MAGIC) + _HEADER_LEN.size or data[:len(_MAGIC)] != _MAGIC:
        return None
    crc, end = _TRAILER.unpack_from(data, n)
    if end != b"END." or crc != zlib.crc32(memoryview(data)[:n]):
        return None
    start = len(_MAGIC) + _HEADER_LEN.size
    (h_len,) = _HEADER_LEN.unpack_from(data, len(_MAGIC))
    try:
        header = json.loads(data[start:start + h_len])
        if not isinstance(header.get("meta"), dict) or not isinstance(header.get("skeleton"), dict):
            return None
        base = start + h_len
        arrays = {}
        for name, (dtype, shape, offset) in header["arrays"].items():
            count = int(np.prod(shape, dtype=np.int64))
            arrays[name] = np.frombuffer(data, dtype=np.dtype(dtype), count=count,
                                         offset=base + offset).reshape(shape)
    except (ValueError, KeyError, TypeError, AttributeError):
        return None
    return header, arrays


def read_cache_entry(path: Path) -> tuple[dict, np.ndarray | None] | None:
    """(meta, canonical or None) of a cache entry; None if it is unreadable or stale."""
    if path.suffix == ENTRY_SUFFIX:
        entry = _read_entry(path)
        if entry is None:
            return None              # torn or corrupt (e.g. a crash before the data hit disk): rebuild it
        header, arrays = entry
        meta = header["meta"]
        canonical = arrays.get("canonical")
    else:
        try:
            with np.load(path) as z:
                meta = json.loads(str(z["meta"]))
                canonical = z["canonical"] if "canonical" in z.files else None
        except Exception:
            return None                 # unreadable (e.g. a crash before the data hit disk): rebuild it
    if meta.get("cache_format") != CACHE_FORMAT:
        return None
    if canonical is None and meta.get("analysis_frames"):
        return None
    return meta, canonical


def _read_cache_motion(path: Path, source: str | None = None) -> Motion:
    """The cached motion; ``source`` names the clip's file (identical files share an entry)."""
    if path.suffix == ENTRY_SUFFIX:
        entry = _read_entry(path)
        if entry is None:
            raise DatabaseError(f"{path}: cache entry is torn or corrupt; run `workbench build` again")
        header, arrays = entry
        sk = _skeleton_from_dict(header["skeleton"])
        meta = header["meta"]
        euler = arrays["euler"].astype(np.float64)
        pos_joints, stored = arrays["pos_joints"], arrays["translations"]
    else:
        with np.load(path) as z:
            sk = _skeleton_from_dict(json.loads(str(z["skeleton"])))
            meta = json.loads(str(z["meta"]))
            euler = z["euler"].astype(np.float64)
            pos_joints, stored = z["pos_joints"], z["translations"]
    translations = np.empty(euler.shape)
    translations[:] = sk.offsets
    translations[:, pos_joints] = stored
    return Motion.from_euler(sk, euler, translations, meta["fps"], source=source or meta.get("path"))


def current_generation(db_dir: Path) -> str | None:
    try:
        name = (db_dir / "CURRENT").read_text().strip()
    except OSError:
        return None
    return name if _GENERATION.fullmatch(name) else None


# ----------------------------------------------------------------------------------------
# open
# ----------------------------------------------------------------------------------------
class MotionStore:
    """An opened database generation's stored tables: the clips table, motions, canonical positions.

    :class:`workbench.database.db.MotionDatabase` adds retrieval on top; open one with
    :func:`workbench.open_database`.

    Attributes:
        clips: DataFrame, one row per clip (columns :data:`CLIP_COLUMNS` plus ``sha256``,
            ``cache_key``, ``analysis_frames``, ``analysis_start``, ``has_body``); strings
            are pandas ``str`` columns (missing labels NaN), ``fps``/``duration_s`` float64,
            ``frames``/``joints``/``analysis_*`` int64.
        root: the database folder; ``generation`` the live generation's folder.
    """

    def __init__(self, root: str | PathLike[str]):
        self.root = Path(root)
        name = current_generation(self.root)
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
        #: Derived tables (segments, indexes, hit mappers, DTW trajectories), each under a
        #: key that digests its definition (see workbench.database.search).
        self.tables: dict[tuple, Any] = {}

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({str(self.root)!r}: {len(self.clips)} clips, "
                f"{self._canonical.shape[0]} analysis frames)")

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
            raise UnknownNameError(f"no clip {clip_id!r} in {self.root}{hint}") from None

    def motion(self, clip_id: str) -> Motion:
        """The clip's motion (native skeleton, rotations, frame rate; float32-stored)."""
        row = self.clip(clip_id)
        key = row["cache_key"] if "cache_key" in row.index else row["sha256"]   # format 1 databases
        path = find_cache_entry(self.root / "cache", key)
        if path is None:
            raise DatabaseError(f"{cache_entry_path(self.root / 'cache', key)}: cache entry of {clip_id!r} is "
                                f"missing; run `workbench build` again")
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
        from ..data import thesis_motion_classes

        ours = self.clips.groupby("action_class").size().rename("clips")
        thesis = thesis_motion_classes().set_index("class")["motions"].rename("thesis_table2")
        table = pd.concat([ours, thesis], axis=1).fillna(0).astype(int)
        table.index.name = "class"
        return table.sort_values(["clips", "thesis_table2"], ascending=False)
