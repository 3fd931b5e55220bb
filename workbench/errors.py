"""Every error the workbench raises on purpose, under one base class.

``except workbench.WorkbenchError`` catches them all. Each also derives from the built-in
exception it used to be (``ValueError``, ``KeyError``, ``IndexError``, ``TypeError``,
``RuntimeError``, ``FileNotFoundError``), so code written against those keeps working.
Messages name the file and line, the manifest field, the clip or the role that is wrong,
and say what to do where one call fixes it.

The rule for which error a ``raise`` uses:

* Anything that reports what the caller handed in -- an argument's value *or type*, a file,
  a table, a name, a folder -- raises a class from this module, chosen by what is wrong
  (a motion file, a manifest, a body map, a feature, a query, a table, a database, a fetch,
  a display option), or by the kind of look-up that failed (:class:`UnknownNameError`,
  :class:`OutOfRangeError`, :class:`WrongTypeError`, :class:`MissingPathError`). A wrong
  type from a user is a user's mistake like a wrong value, so it is a workbench error too.
* Built-in exceptions are raised directly only where a Python protocol demands them
  (``AttributeError`` from a module's ``__getattr__``, ``StopIteration``) or for a broken
  invariant that only a bug in the workbench itself can cause (``assert``).
* An ``OSError`` from the operating system (permission denied, disk full) passes through
  unchanged: it is not the workbench's to rename.

``tests/test_errors.py`` checks that every exception class in the package derives from
:class:`WorkbenchError` and that no module raises a bare built-in outside that rule.
"""
from __future__ import annotations

from os import PathLike
from typing import Any


class WorkbenchError(Exception):
    """Base of every error the workbench raises on purpose."""


class UnknownNameError(WorkbenchError, KeyError):
    """A name that is not there: a clip id, joint, bone, feature or feature set.

    A ``KeyError`` too (``except KeyError`` and ``dict``-like look-ups keep working), but its
    message prints as plain text, not as the quoted repr ``KeyError`` gives.
    """

    def __str__(self) -> str:
        return str(self.args[0]) if len(self.args) == 1 else super().__str__()


class OutOfRangeError(WorkbenchError, IndexError):
    """A frame, segment or position outside the range there is (an ``IndexError`` too)."""


class WrongTypeError(WorkbenchError, TypeError):
    """An argument of the wrong kind, e.g. a file path where a frame rate belongs, or an array
    where a :class:`~workbench.Motion` belongs (a ``TypeError`` too)."""


class MissingPathError(WorkbenchError, FileNotFoundError):
    """A folder or file the workbench needs is not there: the data folder (or it holds no
    motion files), the folder an export or cache file should be written into. The message
    names the missing folder (a ``FileNotFoundError`` too)."""


class MotionError(WorkbenchError, ValueError):
    """A motion, skeleton or position array whose parts do not fit together (array shapes,
    frame rates, joint names, parents), or a motion operation asked for what it cannot do."""


class TableError(WorkbenchError, ValueError):
    """A table or array handed between stages -- segments, hits or clips table, feature values
    or codes, clip start rows, an inverted index or its file -- that lacks a column, has the
    wrong shape, or whose parts disagree."""


class DisplayError(WorkbenchError, ValueError):
    """A plot or player option that cannot be shown as asked (up axis, frame rate, counts)."""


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
    """The fetch cannot start (unknown source, no such mirror, destination not writable), or
    some files could not be fetched (``workbench data fetch`` exits with it)."""


class AssemblyError(WorkbenchError, ValueError):
    """A partial-figure assembly that cannot be made (other rig, other segment sequence, ...)."""


class StudyError(WorkbenchError, ValueError):
    """A rater study that cannot be read or run (a bad definition, ratings file or mark)."""
