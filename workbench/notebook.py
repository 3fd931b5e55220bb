"""Helpers the notebooks share: find or build the database the way `make lab` does."""
from __future__ import annotations

import os
from pathlib import Path

from .database.build import build_database
from .database.db import MotionDatabase, open_database
from .errors import MissingPathError


def project_root(start: Path | None = None) -> Path:
    """The checkout's top folder (the one with data_manifest.yaml), from a notebook's cwd."""
    here = (start or Path.cwd()).resolve()
    for p in (here, *here.parents):
        if (p / "data_manifest.yaml").exists():
            return p
    return Path(__file__).resolve().parents[1]


def notebook_database(progress: bool = False) -> MotionDatabase:
    """Open the project's database (``$WORKBENCH_DB`` or ``<root>/db``), building it first
    when it does not exist yet, from ``$WORKBENCH_DATA``, ``<root>/data`` or the shared mirror
    ``<root>/../shared/mocap``."""
    root = project_root()
    db_dir = Path(os.environ.get("WORKBENCH_DB", root / "db"))
    if not (db_dir / "CURRENT").exists():
        candidates = [os.environ.get("WORKBENCH_DATA"), root / "data", root.parent / "shared" / "mocap"]
        data = next((Path(c) for c in candidates if c and Path(c).is_dir()), None)
        if data is None:
            raise MissingPathError("no database and no data: run `make lab` (or `workbench data fetch`) first")
        build_database(data, db_dir, progress=progress)
    return open_database(db_dir)
