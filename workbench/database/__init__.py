"""The motion database: a folder of generations built from motion files, and what opens it.

- :mod:`.store` -- folder layout, cache entries, :class:`MotionStore` (the stored tables);
- :mod:`.build` -- :func:`build_database`: atomic, incremental generations;
- :mod:`.fetch` -- fetching the manifest's files from a mirror or their sources;
- :mod:`.search` -- retrieval against an opened database, tables cached by definition;
- :mod:`.export` -- hits tables as CSV, hits as BVH excerpts;
- :mod:`.db` -- :class:`MotionDatabase` and :func:`open_database`.
"""
from __future__ import annotations

from ..errors import BuildError, DatabaseError
from .build import BuildReport, build_database, clip_id_for
from .db import MotionDatabase, open_database
from .store import CLIP_COLUMNS, MotionStore

__all__ = ["CLIP_COLUMNS", "BuildError", "BuildReport", "DatabaseError", "MotionDatabase", "MotionStore",
           "build_database", "clip_id_for", "open_database"]
