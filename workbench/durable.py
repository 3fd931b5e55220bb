"""Durable file writes: nothing half-written ever stands under a final name.

Every writer in the package (BVH export, database generations, caches, indexes, fetched data)
goes through :func:`atomic_open`: write to a temp name in the same folder, flush, fsync,
``os.replace`` onto the final name, fsync the folder. A crash or Ctrl-C at any point leaves
either the old file or the new one, never a mix.
"""
from __future__ import annotations

import hashlib
import os
from contextlib import contextmanager
from os import PathLike
from pathlib import Path
from typing import IO, Iterator

_BLOCK = 1 << 20


def fsync_dir(path: str | PathLike[str]) -> None:
    """fsync a folder so a rename inside it survives a power cut (no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass            # some filesystems cannot fsync a folder; the files themselves were
    finally:
        os.close(fd)


def temp_name(path: str | PathLike[str]) -> Path:
    """A hidden temp name beside ``path``, unique to this process."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


@contextmanager
def atomic_open(path: str | PathLike[str], mode: str = "wb", durable: bool = True,
                **open_kwargs) -> Iterator[IO]:
    """Open ``path`` for writing through a temp file that replaces it only on success.

    ``durable``: fsync the file before the rename and the folder after it (set False when
    the caller fsyncs a batch of files later). On an exception the temp file is removed and
    ``path`` is untouched.
    """
    path = Path(path)
    tmp = temp_name(path)
    try:
        with open(tmp, mode, **open_kwargs) as f:
            yield f
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    if durable:
        fsync_dir(path.parent)


def atomic_write_bytes(path: str | PathLike[str], data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path, "wb", durable=durable) as f:
        f.write(data)


def sha256_file(path: str | PathLike[str]) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_BLOCK), b""):
            digest.update(block)
    return digest.hexdigest()
