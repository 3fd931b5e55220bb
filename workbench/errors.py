"""Every error the workbench raises on purpose, under one base class.

``except workbench.WorkbenchError`` catches them all. Each also derives from the built-in
exception it used to be (``ValueError``, ``RuntimeError``), so code written against those
keeps working. Messages name the file and line, the manifest field, the clip or the
role that is wrong, and say what to do where one call fixes it.
"""
from __future__ import annotations

from os import PathLike
from typing import Any


class WorkbenchError(Exception):
    """Base of every error the workbench raises on purpose."""


class MotionFileError(WorkbenchError, ValueError):
    """A motion file that cannot be read.

    The message always starts with ``FILE:LINE:`` (``FILE`` alone when no line applies) so a
    researcher can jump straight to the offending place. ``path``, ``line`` and ``reason``
    keep the parts. Picklable, so errors raised in worker processes (multiprocessing, dask)
    arrive intact.
    """

    def __init__(self, path: str | PathLike[str] | None, line: int | None, message: str):
        self.path = None if path is None else str(path)
        self.line = line
        self.reason = message
        where = self.path or "<motion>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        # The default rebuilds from self.args (the formatted message alone), which does not
        # match __init__'s signature.
        return (type(self), (self.path, self.line, self.reason))


class ManifestError(WorkbenchError, ValueError):
    """A manifest that cannot be used.

    The message reads ``MANIFEST: ENTRY: FIELD: what is wrong`` (parts that do not apply are
    left out); ``manifest``, ``entry`` and ``field`` keep the parts.
    """

    def __init__(self, manifest: str | None, entry: str | None, field: str | None, message: str):
        self.manifest = manifest
        self.entry = entry
        self.field = field
        self.reason = message
        parts = [p for p in (manifest, entry, field) if p]
        super().__init__(": ".join([*parts, message]))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.manifest, self.entry, self.field, self.reason))


class BodyMapError(WorkbenchError, ValueError):
    """A skeleton whose joints cannot be mapped onto the canonical body roles, or a body map
    that makes no sense for it (head below the feet, left and right swapped, unknown role)."""


class FeatureError(WorkbenchError, ValueError):
    """A feature or feature set that cannot be registered or evaluated as asked."""


class QueryError(WorkbenchError, ValueError):
    """A query that cannot be built or run (empty excerpt, frames outside the clip, a feature
    set that does not match the query)."""


class DatabaseError(WorkbenchError, RuntimeError):
    """A database folder that cannot be opened (missing, or from an incompatible build), or
    a build that cannot run (another build holds the folder)."""


class BuildError(DatabaseError):
    """A build that produced nothing (no file could be read); ``report`` says why per file.
    The previous generation stays live."""

    def __init__(self, message: str, report: Any):
        super().__init__(message)
        self.report = report


class FetchError(WorkbenchError, RuntimeError):
    """The fetch cannot start (unknown source, no such mirror, destination not writable)."""


class AssemblyError(WorkbenchError, ValueError):
    """A partial-figure assembly that cannot be made (other rig, other segment sequence, ...)."""
