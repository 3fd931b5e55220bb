"""The error types every reader raises."""
from __future__ import annotations

from os import PathLike


class MotionFileError(ValueError):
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

    def __reduce__(self):
        # The default rebuilds from self.args (the formatted message alone), which does not
        # match __init__'s signature.
        return (type(self), (self.path, self.line, self.reason))
