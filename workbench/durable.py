"""Durable file writes: nothing half-written ever stands under a final name.

Every writer in the package (BVH export, database generations, caches, indexes, fetched data,
build reports) goes through this module, and no other module calls ``os.fsync`` or
``os.replace`` itself:

* :func:`atomic_open` / :func:`atomic_write_bytes` / :func:`atomic_write_text`: write to a
  temp name in the same folder, flush, fsync, ``os.replace`` onto the final name, fsync the
  folder. A crash or Ctrl-C at any point leaves either the old file or the new one, never a mix.
* For batches written with ``durable=False`` (a build's cache entries and generation files):
  :func:`fsync_files` or :func:`fsync_tree` once before anything refers to them, then
  :func:`durable_replace` to move a finished file or folder onto its final name.

A missing destination folder is reported as :class:`~workbench.errors.MissingPathError`
naming that folder (not as the temp file's name, which is all ``open`` would say).
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from os import PathLike
from pathlib import Path
from typing import IO

from .errors import MissingPathError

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


def fsync_file(path: str | PathLike[str]) -> None:
    """fsync a file written earlier (its data and size reach the disk; its name needs
    :func:`fsync_dir` of its folder)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_files(paths: Iterable[str | PathLike[str]]) -> None:
    """fsync files written earlier without it, then each of their folders once.

    Done once per batch: by then the kernel has written most of the data back, so this costs
    far less than an fsync per file at write time.
    """
    folders: set[Path] = set()
    for p in paths:
        fsync_file(p)
        folders.add(Path(p).parent)
    for folder in sorted(folders):
        fsync_dir(folder)


def fsync_tree(folder: str | PathLike[str]) -> None:
    """fsync every file and folder under ``folder``, then ``folder`` itself (each file before
    the folder holding it), so the whole tree survives a power cut once renamed into place."""
    folder = Path(folder)
    for p in sorted(folder.rglob("*"), reverse=True):   # reversed: each path before its folder
        if p.is_dir():
            fsync_dir(p)
        else:
            fsync_file(p)
    fsync_dir(folder)


def durable_replace(src: str | PathLike[str], dst: str | PathLike[str]) -> None:
    """``os.replace(src, dst)`` (a file or a folder, same filesystem), then fsync the folder
    holding ``dst`` (and ``src``'s, when it differs) so the rename itself is durable.

    ``src`` must already be durable (written through :func:`atomic_open`, or fsynced with
    :func:`fsync_file` / :func:`fsync_tree`).
    """
    src, dst = Path(src), Path(dst)
    os.replace(src, dst)
    fsync_dir(dst.parent)
    if src.parent.resolve() != dst.parent.resolve():
        fsync_dir(src.parent)


def temp_name(path: str | PathLike[str]) -> Path:
    """A hidden temp name beside ``path``, unique to this process."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _missing_folder(path: Path, folder: Path) -> MissingPathError:
    return MissingPathError(f"folder {folder} does not exist (cannot write {path.name} into it); "
                            "create it first or choose another path")


@contextmanager
def atomic_open(path: str | PathLike[str], mode: str = "wb", durable: bool = True,
                temp_dir: str | PathLike[str] | None = None, **open_kwargs) -> Iterator[IO]:
    """Open ``path`` for writing through a temp file that replaces it only on success.

    ``durable``: fsync the file before the rename and the folder after it (set False when
    the caller fsyncs a batch of files later). ``temp_dir``: folder of the temp file (default
    ``path``'s own; it must be on the same filesystem). On an exception the temp file is
    removed and ``path`` is untouched.

    Raises:
        MissingPathError: ``path``'s folder (or ``temp_dir``) does not exist; the message
            names it.
    """
    path = Path(path)
    tmp = temp_name(path) if temp_dir is None else Path(temp_dir) / temp_name(path).name
    try:
        try:
            f = open(tmp, mode, **open_kwargs)
        except FileNotFoundError:
            if not tmp.parent.is_dir():
                raise _missing_folder(path, tmp.parent) from None
            raise
        with f:
            yield f
            if durable:
                f.flush()
                os.fsync(f.fileno())
        try:
            os.replace(tmp, path)
        except FileNotFoundError:
            if not path.parent.is_dir():      # removed while we wrote, or temp_dir elsewhere
                raise _missing_folder(path, path.parent) from None
            raise
    finally:
        if tmp.exists():
            tmp.unlink()
    if durable:
        fsync_dir(path.parent)
        if temp_dir is not None:
            fsync_dir(tmp.parent)


def atomic_write_bytes(path: str | PathLike[str], data: bytes, durable: bool = True,
                       temp_dir: str | PathLike[str] | None = None) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path, "wb", durable=durable, temp_dir=temp_dir) as f:
        f.write(data)


def atomic_write_text(path: str | PathLike[str], text: str, encoding: str = "utf-8", durable: bool = True,
                      temp_dir: str | PathLike[str] | None = None) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`), newlines as given."""
    with atomic_open(path, "w", durable=durable, temp_dir=temp_dir, encoding=encoding, newline="") as f:
        f.write(text)


def sha256_file(path: str | PathLike[str]) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_BLOCK), b""):
            digest.update(block)
    return digest.hexdigest()
