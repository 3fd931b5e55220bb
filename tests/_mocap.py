"""Where the tests find the shared corpus, and what the manifest says must be there.

``MOCAP`` is ``../shared/mocap`` beside the repository unless the environment variable
``WORKBENCH_MOCAP`` names another folder (e.g. a folder of symlinks to all but one source,
to check that a missing source fails under ``CI``). Real-data parameter lists come from
``data_manifest.yaml`` (the files that must be there), never from a listing of the folder or
from ``clips.csv`` in it, so a missing file is a failing case rather than a vanished one.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MOCAP = Path(os.environ.get("WORKBENCH_MOCAP") or REPO.parent / "shared" / "mocap")
MANIFEST = REPO / "data_manifest.yaml"


def in_ci() -> bool:
    """Whether missing data or tools must fail (``CI`` set to anything but "", "0", "false")."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


@functools.lru_cache(maxsize=1)
def manifest():
    """The project's manifest (``workbench.io.manifest.Manifest``), read once."""
    from workbench.io.manifest import load_manifest

    return load_manifest(MANIFEST)


def linked_subset(folder: Path, paths: list[str]) -> Path:
    """``folder`` made a data folder of symlinks to some of the shared corpus's files, at the
    same relative paths (so the project's manifest, and its sha256 checks, apply); ``folder``."""
    for rel in paths:
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        os.symlink(MOCAP / rel, folder / rel)
    return folder


def motion_paths(source: str | None = None, fmt: str | None = None) -> list[str]:
    """Data-relative paths of the manifest's motion files (optionally one source / format), sorted."""
    return sorted(f.path for f in manifest().motion_files(source) if fmt in (None, f.format))


@functools.lru_cache(maxsize=1)
def missing_data() -> str | None:
    """What of the manifest is absent from ``MOCAP``, in one line, or None when all is there.

    Whole source folders are named as folders (with how many files the manifest lists in
    them), other absent files by path (the first few)."""
    if not MOCAP.is_dir():
        return f"real data not found at {MOCAP} (set WORKBENCH_MOCAP or put the corpus at ../shared/mocap)"
    files = manifest().files
    absent = [f for f in files if not (MOCAP / f.path).is_file()]
    if not absent:
        return None
    parts = []
    for source in sorted({f.source for f in absent}):
        listed = [f for f in files if f.source == source]
        gone = [f.path for f in absent if f.source == source]
        if not (MOCAP / source).is_dir():
            parts.append(f"source folder {source}/ ({len(listed)} files listed in data_manifest.yaml)")
        else:
            shown = ", ".join(gone[:3]) + (f" and {len(gone) - 3} more" if len(gone) > 3 else "")
            parts.append(f"{len(gone)} of {len(listed)} {source} files ({shown})")
    return f"real data incomplete at {MOCAP}: missing " + "; ".join(parts)


def require(missing: str | None, what: str = "") -> None:
    """Go on when ``missing`` is None; otherwise fail under CI (a test that cannot run there
    is a failure, not a skip) and skip elsewhere, naming what is missing either way."""
    if missing is None:
        return
    import pytest

    if in_ci():
        pytest.fail(f"CI: {what}{missing}", pytrace=False)
    pytest.skip(missing)
