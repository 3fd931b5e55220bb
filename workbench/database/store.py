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
temporaries a killed build left behind. After a build the live generation and the one it
replaced are kept (so a notebook that opened the database before the rebuild keeps
working), older ones and cache entries neither of them uses are removed.
"""
from __future__ import annotations

import json
import re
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


def write_cache_entry(path: Path, motion: Motion, canonical: np.ndarray | None, meta: dict) -> None:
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


def read_cache_entry(path: Path) -> tuple[dict, np.ndarray | None] | None:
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
        from ..data import thesis_motion_classes

        ours = self.clips.groupby("action_class").size().rename("clips")
        thesis = thesis_motion_classes().set_index("class")["motions"].rename("thesis_table2")
        table = pd.concat([ours, thesis], axis=1).fillna(0).astype(int)
        table.index.name = "class"
        return table.sort_values(["clips", "thesis_table2"], ascending=False)
