"""Durable file writes: nothing half-written ever stands under a final name.

Every writer in the package (BVH export, database generations, caches, indexes, fetched data,
build reports) goes through this module, and no other module calls ``os.fsync`` or
``os.replace`` itself:

* :func:`atomic_open` / :func:`atomic_write_bytes` / :func:`atomic_write_text`: write to a
  temp name in the same folder, flush, fsync, ``os.replace`` onto the final name, fsync the
  folder. A crash or Ctrl-C at any point leaves either the old file or the new one, never a mix.
* :func:`append_line`: append one line to a log (flush + fsync before it returns), after
  cutting off a torn last line a crash left mid-write (:func:`cut_torn_tail`).
* For batches written with ``durable=False`` (e.g. a build's generation files):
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

from .errors import MissingPathError, TableError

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


def cut_torn_tail(path: str | PathLike[str]) -> int:
    """Cut a torn last line (bytes after the last ``\\n``, a record a crash left half-written)
    off a line log, fsync it, and return how many bytes were cut (0: none, or no file).

    The torn record never reached the disk whole, so its writer never heard back that it was
    saved: dropping it loses nothing that was acknowledged.
    """
    path = Path(path)
    try:
        f = open(path, "r+b")
    except FileNotFoundError:
        return 0
    with f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        keep, block = size, 4096
        while keep > 0:                          # find the last newline, reading backwards
            start = max(0, keep - block)
            f.seek(start)
            chunk = f.read(keep - start)
            nl = chunk.rfind(b"\n")
            if nl >= 0:
                keep = start + nl + 1
                break
            keep = start
        if keep == size:
            return 0
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    return size - keep


def append_line(path: str | PathLike[str], line: str, encoding: str = "utf-8") -> None:
    """Append ``line`` (one record, without a newline) plus ``\\n`` to the log ``path``:
    flushed and fsynced before this returns, so an acknowledged record survives a kill or a
    power cut. A new file's folder is fsynced too (its name must survive). A torn last line
    left by an earlier crash is cut first (:func:`cut_torn_tail`), so the new record starts
    on a line of its own.

    Raises:
        MissingPathError: ``path``'s folder does not exist.
        TableError: ``line`` holds a line break (a record must be one line).
    """
    if "\n" in line or "\r" in line:
        raise TableError(f"append_line: a record for {Path(path).name} must be one line, got {line[:60]!r}")
    path = Path(path)
    new = not path.exists()
    if not new:
        cut_torn_tail(path)
    try:
        f = open(path, "ab")
    except FileNotFoundError:
        raise _missing_folder(path, path.parent) from None
    with f:
        f.write(line.encode(encoding) + b"\n")
        f.flush()
        os.fsync(f.fileno())
    if new:
        fsync_dir(path.parent)
