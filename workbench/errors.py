"""The error types every reader raises."""
from __future__ import annotations

from os import PathLike


class MotionFileError(ValueError):
    """A motion file that cannot be read.

    The message always starts with ``FILE:LINE:`` (``FILE`` alone when no line applies) so a
    researcher can jump straight to the offending place. ``path`` and ``line`` keep the parts.
    """

    def __init__(self, path: str | PathLike[str] | None, line: int | None, message: str):
        self.path = None if path is None else str(path)
        self.line = line
        self.reason = message
        where = self.path or "<motion>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")
