"""Fetch the motion data listed in ``data_manifest.yaml`` and verify every file's sha256.

Two ways to get the files, both verified against the manifest:

* from a local mirror laid out like ``../shared/mocap`` (``from_dir``): each file is
  copied (never hard-linked, so the mirror stays untouched);
* from the source URLs (public repositories at pinned commits) with :mod:`pooch`.

Nothing half-written is ever left under a file's final name: data goes to a staging folder
``DEST/.partial/`` on the same filesystem, is fsynced, checked, and only then moved into place
(:mod:`workbench.durable`: ``os.replace`` and an fsync of the folder); failed temporaries are
deleted. Files already at the destination are
checked by size and sha256; the verified hashes are cached in ``DEST/.fetch-state.json`` keyed
by size and mtime, so a second run reads nothing and writes nothing.

Each source's licence files are stored in its folder at the destination, and ``LICENCES.md``
at the destination summarises the licences of every source present there.

The CLI (``workbench data fetch [--from DIR] [--dest DIR] [--source NAME]``) should call
:func:`add_fetch_arguments` on its sub-parser and :func:`main_fetch` with the parsed args;
``python -m workbench.fetch`` runs the same command standalone.
"""
from __future__ import annotations

import argparse
import enum
import errno
import hashlib
import json
import logging
import os
import shutil
import sys
import textwrap
import uuid
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from ..durable import atomic_open, atomic_write_text, durable_replace, fsync_file, sha256_file
from ..errors import FetchError, ManifestError
from ..io.manifest import FileEntry, Manifest, default_manifest_path, load_manifest

STATE_FILE = ".fetch-state.json"
STAGING_DIR = ".partial"
LICENCES_FILE = "LICENCES.md"
DOWNLOAD_WORKERS = 4
DOWNLOAD_TIMEOUT_S = 60.0
_BLOCK = 1 << 20


class Status(str, enum.Enum):  # noqa: UP042 - StrEnum would change str() of members
    """What happened to one file."""

    FETCHED = "fetched"
    PRESENT = "already present"
    MISMATCH = "checksum mismatch"
    MISSING = "missing"
    ERROR = "download error"
    COPY_ERROR = "copy error"  # the mirror file could not be read or the copy not written
    SKIPPED = "skipped"  # a licence file with no public URL, when downloading

    @property
    def is_failure(self) -> bool:
        return self in (Status.MISMATCH, Status.MISSING, Status.ERROR, Status.COPY_ERROR)


@dataclass(frozen=True)
class FileResult:
    """The outcome for one manifest entry; ``detail`` says why for anything but success."""

    path: str
    source: str
    status: Status
    detail: str = ""


@dataclass(frozen=True)
class FetchReport:
    """Per-file results of one :func:`fetch` run, in manifest order."""

    dest: Path
    origin: str  # the mirror folder, or "source URLs"
    results: tuple[FileResult, ...]

    @property
    def ok(self) -> bool:
        """True when no file is missing, mismatching or failed to download."""
        return not any(r.status.is_failure for r in self.results)

    @property
    def failures(self) -> list[FileResult]:
        return [r for r in self.results if r.status.is_failure]

    def counts(self) -> dict[Status, int]:
        """Number of files per status, in :class:`Status` order, zero counts left out."""
        out = {s: sum(r.status is s for r in self.results) for s in Status}
        return {s: n for s, n in out.items() if n}

    def of_status(self, status: Status) -> list[FileResult]:
        return [r for r in self.results if r.status is status]

    def summary_line(self) -> str:
        """One line for the CLI, naming up to three files per kind of problem."""
        counts = self.counts()
        parts = [f"{n} {s.value}" for s, n in counts.items()]
        head = (f"fetch into {self.dest} from {self.origin}: " + ", ".join(parts)
                if parts else f"fetch into {self.dest}: nothing to do (no files selected)")
        problems = []
        for status in (Status.MISMATCH, Status.MISSING, Status.ERROR, Status.COPY_ERROR):
            bad = self.of_status(status)
            if bad:
                shown = ", ".join(r.path for r in bad[:3]) + (f" +{len(bad) - 3} more" if len(bad) > 3 else "")
                problems.append(f"{status.value}: {shown}")
        return head + (" -- FAILED " + "; ".join(problems) if problems else "")


# ------------------------------------------------------------------------------- helpers

def _unlink_quietly(path: Path | None) -> None:
    if path is not None:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def _short(sha: str) -> str:
    return sha[:12] + "..."


class _State:
    """sha256 of files already verified at the destination, keyed by path, size and mtime."""

    def __init__(self, path: Path):
        self.path = path
        self.files: dict[str, dict[str, object]] = {}
        self.changed = False
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if isinstance(data, dict) and isinstance(data.get("files"), dict):
                self.files = data["files"]
        except (OSError, ValueError):
            pass  # no state or a damaged one: everything is re-verified, nothing is lost

    def verified(self, rel: str, st: os.stat_result, sha: str) -> bool:
        rec = self.files.get(rel)
        return (isinstance(rec, dict) and rec.get("size") == st.st_size
                and rec.get("mtime_ns") == st.st_mtime_ns and rec.get("sha256") == sha)

    def record(self, rel: str, st: os.stat_result, sha: str) -> None:
        rec = {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": sha}
        if self.files.get(rel) != rec:
            self.files[rel] = rec
            self.changed = True

    def save(self, staging: Path) -> None:
        if not self.changed:
            return
        text = json.dumps({"version": 1, "files": dict(sorted(self.files.items()))}, indent=1)
        _write_text(self.path, text, staging)
        self.changed = False


def _write_text(path: Path, text: str, staging: Path) -> None:
    """Atomic, durable text file at the destination; its temp file lives in ``staging``, so a
    killed run leaves nothing stray beside the data."""
    staging.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text, temp_dir=staging)


# ------------------------------------------------------------------------ one file

@dataclass
class _Job:
    entry: FileEntry
    target: Path
    staging: Path


def _already_there(job: _Job, state: _State) -> tuple[bool, os.stat_result | None]:
    """(verified, stat) of the file at the destination; hashes only when the cache misses."""
    try:
        st = job.target.stat()
    except FileNotFoundError:
        return False, None
    if not job.target.is_file() or st.st_size != job.entry.size:
        return False, None
    if state.verified(job.entry.path, st, job.entry.sha256):
        return True, st
    if sha256_file(job.target) == job.entry.sha256:
        return True, st
    return False, None


def _install(tmp: Path, job: _Job) -> os.stat_result:
    """Move a verified, fsynced temporary into place and sync the folders."""
    job.target.parent.mkdir(parents=True, exist_ok=True)
    try:
        durable_replace(tmp, job.target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        # the source folder at dest is a mount point elsewhere: copy through a temp beside
        # the target (written, fsynced and renamed by atomic_open)
        with open(tmp, "rb") as fin, atomic_open(job.target, "wb") as fout:
            shutil.copyfileobj(fin, fout, _BLOCK)
    return job.target.stat()


def _from_mirror(job: _Job, mirror: Path) -> tuple[FileResult, os.stat_result | None]:
    entry = job.entry
    src = mirror / entry.path
    if not src.is_file():
        return FileResult(entry.path, entry.source, Status.MISSING, f"not in the mirror: {src}"), None
    size = src.stat().st_size
    if size != entry.size:
        return FileResult(entry.path, entry.source, Status.MISMATCH,
                          f"{src} has {size} bytes, the manifest says {entry.size}"), None
    if src.resolve() == job.target.resolve():
        return FileResult(entry.path, entry.source, Status.MISMATCH,
                          f"{src} is the destination file itself and its sha256 differs"), None
    job.staging.mkdir(parents=True, exist_ok=True)
    tmp = job.staging / f"{src.name}.{uuid.uuid4().hex}.part"
    try:
        # Always a real copy, never a hard link: editing the data folder must not
        # change the mirror (which may be shared, or read-only).
        digest = hashlib.sha256()
        with open(src, "rb") as fin, open(tmp, "wb") as fout:
            for block in iter(lambda: fin.read(_BLOCK), b""):
                digest.update(block)
                fout.write(block)
        sha = digest.hexdigest()
        if sha != entry.sha256:
            return FileResult(entry.path, entry.source, Status.MISMATCH,
                              f"{src} has sha256 {_short(sha)}, the manifest says "
                              f"{_short(entry.sha256)}"), None
        fsync_file(tmp)
        st = _install(tmp, job)
        return FileResult(entry.path, entry.source, Status.FETCHED), st
    except OSError as exc:  # unreadable mirror file, full disk: this file only
        return FileResult(entry.path, entry.source, Status.COPY_ERROR,
                          f"{src}: {exc.strerror or exc}"), None
    finally:
        _unlink_quietly(tmp)


def _download(job: _Job) -> tuple[FileResult, os.stat_result | None]:
    import pooch
    import requests

    entry = job.entry
    if entry.url is None:
        return FileResult(entry.path, entry.source, Status.SKIPPED,
                          "no public URL (licence text kept by the mirror); use --from DIR"), None
    job.staging.mkdir(parents=True, exist_ok=True)
    name = f"{Path(entry.path).name}.{uuid.uuid4().hex}.part"
    tmp = job.staging / name
    try:
        downloader = pooch.HTTPDownloader(progressbar=False, timeout=DOWNLOAD_TIMEOUT_S)
        pooch.retrieve(entry.url, known_hash=f"sha256:{entry.sha256}", fname=name,
                       path=job.staging, downloader=downloader, progressbar=False)
        size = tmp.stat().st_size
        if size != entry.size:  # pooch checked the hash; a size mismatch means a bad manifest
            return FileResult(entry.path, entry.source, Status.MISMATCH,
                              f"downloaded {size} bytes, the manifest says {entry.size}"), None
        fsync_file(tmp)
        st = _install(tmp, job)
        return FileResult(entry.path, entry.source, Status.FETCHED), st
    except ValueError as exc:  # pooch's hash check raises ValueError
        status = Status.MISMATCH if "hash" in str(exc).lower() else Status.ERROR
        return FileResult(entry.path, entry.source, status, f"{entry.url}: {exc}"), None
    except requests.RequestException as exc:
        return FileResult(entry.path, entry.source, Status.ERROR, f"{entry.url}: {exc}"), None
    except OSError as exc:
        return FileResult(entry.path, entry.source, Status.ERROR,
                          f"{entry.url}: {exc.strerror or exc}"), None
    except Exception as exc:  # noqa: BLE001 -- one bad download must not stop the others
        return FileResult(entry.path, entry.source, Status.ERROR,
                          f"{entry.url}: {type(exc).__name__}: {exc}"), None
    finally:
        _unlink_quietly(tmp)


# ---------------------------------------------------------------------------- licences

def licence_summary(manifest: Manifest, sources: Iterable[str]) -> str:
    """Short text: each source's licence and summary, as printed before fetching."""
    lines = ["Licences of the data being fetched:"]
    for name in sources:
        spec = manifest.sources[name]
        lines.append(f"  {name}: {spec.licence}")
        lines += textwrap.wrap(spec.licence_summary, 88, initial_indent="      ",
                               subsequent_indent="      ")
    return "\n".join(lines)


def _licences_markdown(manifest: Manifest, dest: Path) -> str | None:
    """``LICENCES.md`` for every source with at least one file at ``dest`` (None: none)."""
    present: dict[str, int] = {}
    for entry in manifest.files:
        if entry.is_motion and (dest / entry.path).is_file():
            present[entry.source] = present.get(entry.source, 0) + 1
    if not present:
        return None
    out = ["# Licences of the motion data in this folder", "",
           "Written by `workbench data fetch` from `data_manifest.yaml`. Each source's licence",
           "files are stored in its folder; read them before using or sharing the data.", ""]
    for name in sorted(present):
        spec = manifest.sources[name]
        out += [f"## {name}: {spec.title}", "",
                f"- Licence: {spec.licence}",
                f"- Origin: {spec.homepage or spec.repository} ({spec.repository} at {spec.commit})",
                f"- Motion files here: {present[name]}"]
        for rel in spec.licence_paths():
            there = (dest / rel).is_file()
            out.append(f"- Licence file: `{rel}`" + ("" if there else
                       " (not here: it is kept only in the mirror; fetch with --from DIR)"))
        out += ["", textwrap.fill(spec.licence_summary, 90), ""]
    return "\n".join(out)


# ------------------------------------------------------------------------------- fetch

def fetch(manifest: Manifest, dest: str | PathLike[str], from_dir: str | PathLike[str] | None = None,
          source: str | None = None, progress: bool = True) -> FetchReport:
    """Bring every file of the manifest (or of one source) to ``dest`` and verify it.

    Args:
        manifest: the loaded manifest (:func:`workbench.io.manifest.load_manifest`).
        dest: the data directory; files go to ``dest / entry.path``.
        from_dir: a local mirror laid out like ``../shared/mocap``; ``None`` downloads each
            file's URL with pooch.
        source: only this source's files.
        progress: print the licence summary, a progress bar (stderr) and the summary line.

    Returns:
        A :class:`FetchReport` with one :class:`FileResult` per selected entry. A missing or
        mismatching file, or a failed download, is reported there and does not stop the
        other files; ``report.ok`` is False then.

    Raises:
        FetchError: unknown ``source``, ``from_dir`` is not a folder, ``dest`` cannot be
            created.
    """
    dest = Path(dest)
    if source is not None and source not in manifest.sources:
        raise FetchError(f"unknown source {source!r} (known: {', '.join(sorted(manifest.sources))})")
    mirror = None if from_dir is None else Path(from_dir)
    if mirror is not None and not mirror.is_dir():
        raise FetchError(f"mirror folder not found: {mirror}")
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FetchError(f"cannot create the destination {dest}: {exc.strerror or exc}") from exc
    staging = dest / STAGING_DIR
    shutil.rmtree(staging, ignore_errors=True)  # leftovers of a killed run are never data

    entries = [e for e in manifest.files if source in (None, e.source)]
    chosen_sources = sorted({e.source for e in entries})
    if progress:
        print(licence_summary(manifest, chosen_sources), flush=True)

    state = _State(dest / STATE_FILE)
    jobs = [_Job(e, dest / e.path, staging) for e in entries]
    results: list[FileResult | None] = [None] * len(jobs)
    pending: list[int] = []
    for i, job in enumerate(jobs):
        there, st = _already_there(job, state)
        if there:
            assert st is not None, "_already_there gives a stat with every verified file"
            state.record(job.entry.path, st, job.entry.sha256)
            results[i] = FileResult(job.entry.path, job.entry.source, Status.PRESENT)
        else:
            pending.append(i)

    bar = _progress_bar(len(pending), progress, "mirror" if mirror else "download")
    try:
        def finish(i: int, outcome: tuple[FileResult, os.stat_result | None]) -> None:
            result, st = outcome
            results[i] = result
            if st is not None:
                state.record(jobs[i].entry.path, st, jobs[i].entry.sha256)
            bar.update(1)

        if mirror is not None:
            for i in pending:
                finish(i, _from_mirror(jobs[i], mirror))
        elif pending:
            with _QuietPooch(), ThreadPoolExecutor(DOWNLOAD_WORKERS) as pool:
                for i, outcome in zip(pending, pool.map(_download, [jobs[i] for i in pending])):
                    finish(i, outcome)
    finally:
        bar.close()
        state.save(staging)
        text = _licences_markdown(manifest, dest)
        target = dest / LICENCES_FILE
        if text is not None and (not target.is_file() or target.read_text(encoding="utf-8") != text):
            _write_text(target, text, staging)
        shutil.rmtree(staging, ignore_errors=True)

    report = FetchReport(dest=dest, origin=str(mirror) if mirror else "source URLs",
                         results=tuple(r for r in results if r is not None))
    if progress:
        print(report.summary_line(), flush=True)
    return report


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, enabled: bool, what: str):
    if not enabled or total == 0:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="file", desc=f"fetch ({what})", file=sys.stderr, disable=None)


class _QuietPooch:
    """Silence pooch's per-file 'Downloading ...' log lines for the duration."""

    def __enter__(self):
        import pooch

        self.logger = pooch.get_logger()
        self.level = self.logger.level
        self.logger.setLevel(logging.WARNING)
        return self

    def __exit__(self, *exc) -> None:
        self.logger.setLevel(self.level)


# --------------------------------------------------------------------------------- CLI

def default_data_dir() -> Path:
    """``$WORKBENCH_DATA`` if set, else ``data/mocap`` in the repository (git-ignored)."""
    env = os.environ.get("WORKBENCH_DATA")
    # parents[2]: the checkout (this file is workbench/database/fetch.py), never the package
    return Path(env) if env else Path(__file__).resolve().parents[2] / "data" / "mocap"


def add_fetch_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``--from DIR --dest DIR --source NAME --manifest FILE --quiet`` to ``parser``."""
    parser.add_argument("--from", dest="from_dir", metavar="DIR", type=Path, default=None,
                        help="copy from a local mirror laid out like ../shared/mocap "
                             "instead of downloading")
    parser.add_argument("--dest", metavar="DIR", type=Path, default=None,
                        help="data directory (default: $WORKBENCH_DATA or data/mocap in the repo)")
    parser.add_argument("--source", metavar="NAME", default=None,
                        help="fetch only this source (e.g. cmu_asfamc)")
    parser.add_argument("--manifest", metavar="FILE", type=Path, default=None,
                        help="manifest to use (default: data_manifest.yaml in the repo)")
    parser.add_argument("--quiet", action="store_true",
                        help="no licence text or progress bar, only the summary line")
    return parser


def main_fetch(args: argparse.Namespace) -> int:
    """Run the fetch for parsed CLI args; prints one summary line.

    Returns:
        0 when every file is present and verified, 1 when some file is missing, mismatching
        or failed to download (the line names them), 2 when the fetch cannot start (bad
        manifest, unknown source, no such mirror); then the line starts with ``error:``.
    """
    manifest_path = getattr(args, "manifest", None) or default_manifest_path()
    dest = getattr(args, "dest", None) or default_data_dir()
    quiet = bool(getattr(args, "quiet", False))
    try:
        manifest = load_manifest(manifest_path)
        report = fetch(manifest, dest, from_dir=getattr(args, "from_dir", None),
                       source=getattr(args, "source", None), progress=not quiet)
    except (ManifestError, FetchError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if quiet:
        print(report.summary_line())
    return 0 if report.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    parser = add_fetch_arguments(argparse.ArgumentParser(
        prog="python -m workbench.fetch", description="Fetch and verify the motion data."))
    return main_fetch(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["fetch", "FetchReport", "FileResult", "Status", "FetchError", "main_fetch",
           "add_fetch_arguments", "default_data_dir", "licence_summary", "sha256_file"]
