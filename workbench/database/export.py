"""Hit lists out of the workbench: a hits table as CSV, its hits as BVH excerpts.

* :func:`export_hits` -- the table as it is (every column, a header row), one CSV file;
* :func:`export_hits_bvh` -- one BVH file per hit: the hit's NATIVE frames ``start_frame ..
  end_frame`` (inclusive) of its source clip, on the clip's own skeleton and frame rate
  (ASF/AMC sources too: the motion is written with :func:`workbench.io.bvh.write_bvh`).

Every file is written atomically (:mod:`workbench.durable`: a temp file renamed over the
target), so an interrupted export never leaves a half-written file. All hits are checked
before the first BVH file is written; an error names the hit (its row) and its clip.
"""
from __future__ import annotations

import re
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ..core.motion import Motion
from ..durable import atomic_open
from ..errors import MissingPathError, MotionError, OutOfRangeError, TableError, UnknownNameError, WrongTypeError
from ..io.bvh import write_bvh

if TYPE_CHECKING:  # pragma: no cover
    from .store import MotionStore

__all__ = ["export_hits", "export_hits_bvh", "hit_file_name"]

#: Columns a hits table needs for BVH excerpts.
_BVH_COLUMNS = ("clip_id", "start_frame", "end_frame")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _check_table(hits: object, columns: tuple[str, ...]) -> pd.DataFrame:
    if not isinstance(hits, pd.DataFrame):
        raise WrongTypeError(f"hits: expected a hits table (DataFrame), got {type(hits).__name__}")
    missing = [c for c in columns if c not in hits.columns]
    if missing:
        raise TableError(f"hits table lacks column(s) {missing} (has {list(hits.columns)})")
    return hits


def export_hits(hits: pd.DataFrame, path: str | PathLike[str]) -> Path:
    """Write a hits table (``db.search``'s, any columns) to ``path`` as CSV.

    One header row of the column names, one row per hit in table order, no index column;
    missing labels as empty fields, an inf score as ``inf``. Written atomically; the folder
    must exist. Returns the path.
    """
    table = _check_table(hits, ())
    path = Path(path)
    if path.is_dir():
        raise MissingPathError(f"{path} is a folder; give the CSV file's path")
    with atomic_open(path, "w", newline="", encoding="utf-8") as f:
        table.to_csv(f, index=False)
    return path


def hit_file_name(row: int, clip_id: str, start_frame: int, end_frame: int) -> str:
    """File name of hit ``row``'s excerpt: ``0007_bandai_ds1__dataset-1_walk_normal_001_35-83.bvh``
    (the row number first, so files list in table order; ``/`` in the clip id becomes ``__``)."""
    safe = _UNSAFE.sub("_", str(clip_id).replace("/", "__"))
    return f"{row:04d}_{safe}_{int(start_frame)}-{int(end_frame)}.bvh"


def export_hits_bvh(hits: pd.DataFrame, folder: str | PathLike[str], db: MotionStore) -> list[Path]:
    """Write every hit of ``hits`` as a BVH excerpt of its clip into ``folder``.

    Parameters
    ----------
    hits : a hits table (columns ``clip_id``, ``start_frame``, ``end_frame``: NATIVE frames,
        inclusive, as ``db.search`` gives them).
    folder : created if missing (its parent must exist). Files are named by
        :func:`hit_file_name`; an existing file of that name is replaced.
    db : the database the hits are from (their motions).

    Returns
    -------
    The written paths, one per hit, in table order. Each excerpt has ``end_frame -
    start_frame + 1`` frames at the clip's native frame rate.

    Raises UnknownNameError (a clip not in ``db``), OutOfRangeError (frames outside the clip)
    or TableError (frames missing or not whole numbers), naming the hit's row and clip, before
    any file is written; a motion the BVH writer cannot hold fails naming its hit the same way.
    """
    table = _check_table(hits, _BVH_COLUMNS)
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise MissingPathError(f"{folder} is a file; give a folder for the BVH excerpts")
    if not folder.parent.is_dir():
        raise MissingPathError(f"folder {folder.parent} does not exist (cannot create {folder.name} in it)")
    ids = table["clip_id"].astype(str).tolist()
    try:
        starts = table["start_frame"].to_numpy(np.float64)
        ends = table["end_frame"].to_numpy(np.float64)
    except (TypeError, ValueError):
        raise TableError("hits table: start_frame and end_frame must be numbers") from None
    plan: list[tuple[int, str, int, int]] = []
    for row, (clip_id, s, e) in enumerate(zip(ids, starts, ends)):     # loop over hits: checks only
        what = f"hit {row} (clip {clip_id!r})"
        if not (np.isfinite(s) and np.isfinite(e) and s.is_integer() and e.is_integer()):
            raise TableError(f"{what}: frames {s}..{e} are not whole numbers")
        try:
            frames = int(db.clip(clip_id)["frames"])
        except UnknownNameError as exc:
            raise UnknownNameError(f"{what}: {exc.args[0]}") from None
        if not 0 <= s <= e < frames:
            raise OutOfRangeError(f"{what}: frames {int(s)}..{int(e)} outside the clip's 0..{frames - 1}")
        plan.append((row, clip_id, int(s), int(e)))
    folder.mkdir(exist_ok=True)
    written: list[Path] = []
    motions: dict[str, Motion] = {}
    for row, clip_id, s, e in plan:                     # loop over hits: one file each
        if clip_id not in motions:
            motions = {clip_id: db.motion(clip_id)}     # hits of a clip are adjacent in id order
        motion = motions[clip_id]
        path = folder / hit_file_name(row, clip_id, s, e)
        try:
            write_bvh(motion[s:e + 1], path)
        except MotionError as exc:
            raise MotionError(f"hit {row} (clip {clip_id!r}, frames {s}..{e}): {exc}") from exc
        written.append(path)
    return written
