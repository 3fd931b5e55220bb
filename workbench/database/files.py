"""Reading one motion file into a clips-table row and its canonical positions, through the cache.

The unit of work of a build (:mod:`.build`) and of a build partition (:mod:`.partition`):
:func:`read_clip_file` checks the file against the manifest (sha256, ASF skeleton), reads it
or takes it from the per-file cache (``cache/<sha256>-<recipe>.entry``, see :mod:`.store`),
and returns its clips-table row. Every failure is a :class:`~workbench.errors.MotionFileError`
(or ``ValueError``/``KeyError``/``OSError``) naming the file, which a build reports as a
skipped file.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core.body import body_map_for, body_problem, canonical_positions
from ..durable import sha256_file
from ..errors import MotionFileError
from ..io import load_motion
from ..io.manifest import FileEntry, Manifest, SourceSpec
from .store import CACHE_FORMAT, cache_entry_path, find_cache_entry, read_cache_entry, write_cache_entry

MOTION_SUFFIXES = (".bvh", ".amc")

#: What a file that cannot be used raises (a build lists it as skipped with the message).
FILE_ERRORS = (MotionFileError, ValueError, KeyError, OSError)


def skip_reason(exc: BaseException) -> str:
    """The reason a build lists for a file whose reading raised ``exc``."""
    if isinstance(exc, FILE_ERRORS):
        return str(exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
    return f"internal error {type(exc).__name__}: {exc}"


CASE_FOLDED_LABELS = ("action_class", "style", "side")
"""Label columns of the clips table written in lower case. They are vocabularies a researcher
filters on (``clips[clips["style"] == "sad"]``), and the sources spell the same word with and
without a capital ("Sad" in CMU BFA, "sad" in Bandai; "Zombie"/"zombie", "Happy"/"happy", ...),
so one spelling per word is the lower-case one (the one most labels already use). ``content``
and ``subject`` are free-text descriptions with proper names ("CMU subject 07", "Heiansyodan
karate kata") and are kept as the manifest gives them. The manifest itself keeps the labels
exactly as the mirror's ``clips.csv`` has them (it records provenance)."""


def clip_labels(labels: dict[str, str | None]) -> dict[str, str | None]:
    """A manifest entry's labels as the clips table holds them (:data:`CASE_FOLDED_LABELS`
    lower-cased, the rest unchanged; ``None`` stays ``None``)."""
    return {k: v.lower() if k in CASE_FOLDED_LABELS and isinstance(v, str) else v
            for k, v in labels.items()}


def clip_id_for(rel_path: str) -> str:
    """Stable clip id: the path inside the data folder without its extension."""
    return str(Path(rel_path).with_suffix("")).replace(os.sep, "/")



def scan_motion_files(data_dir: Path) -> list[str]:
    """Motion files under ``data_dir`` (posix paths relative to it, sorted); hidden folders
    such as the fetch's ``.partial/`` staging area are not data."""
    out = []
    for p in data_dir.rglob("*"):
        if p.suffix.lower() in MOTION_SUFFIXES and p.is_file():
            rel = p.relative_to(data_dir)
            if not any(part.startswith(".") for part in rel.parts):
                out.append(rel.as_posix())
    return sorted(out)



def _recipe(data_dir: Path, rel: str, entry: FileEntry | None, man: Manifest,
            spec: SourceSpec | None, analysis_fps: float) -> tuple[dict[str, Any], Path | None]:
    """Everything besides the file's bytes that its cache entry depends on, and the ASF
    skeleton of an AMC file. Raises MotionFileError for a missing or changed skeleton."""
    path = data_dir / rel
    asf: Path | None = None
    asf_sha = None
    if path.suffix.lower() == ".amc":
        if entry is not None and entry.asf:
            asf = data_dir / entry.asf
            if not asf.is_file():
                raise MotionFileError(
                    rel, None, f"its skeleton {entry.asf} (from the manifest) is not in the data folder"
                )
        else:
            from ..io.asfamc import asf_for_amc

            asf = asf_for_amc(path)
        asf_sha = sha256_file(asf)
        asf_rel = asf.relative_to(data_dir).as_posix() if asf.is_relative_to(data_dir) else str(asf)
        try:
            asf_entry = man.entry(asf_rel)
        except KeyError:
            asf_entry = None
        if asf_entry is not None and asf_entry.sha256 != asf_sha:
            raise MotionFileError(rel, None, f"its skeleton {asf_rel} has sha256 {asf_sha[:12]}..., "
                                             f"which differs from the manifest's {asf_entry.sha256[:12]}...")
    fps = man.fps_for(entry) if entry is not None else (spec.fps_override if spec is not None else None)
    body = None
    if spec is not None:
        unit = man.unit_for(entry) if entry is not None else spec.unit
        body = {"roles": dict(spec.roles), "up": spec.up_axis, "unit": unit}
    recipe = {"cache_format": CACHE_FORMAT, "fps": fps, "asf_sha256": asf_sha, "body": body,
              "analysis_fps": analysis_fps}
    return recipe, asf


def read_clip_file(data_dir: Path, rel: str, man: Manifest, cache_dir: Path, analysis_fps: float,
                   seconds: dict[str, float] | None = None) -> tuple[dict[str, Any], np.ndarray | None, bool]:
    """One clips-table row for ``rel``, its canonical positions (None without a body map)
    and whether it came from the cache.

    ``seconds``: if given, the wall time spent reading the file now -- parsing it and
    computing its canonical positions, when it is not taken from the cache -- is added to
    its ``"read"`` entry (a build's stage times, :class:`~workbench.database.build.BuildReport`)."""
    path = data_dir / rel
    sha = sha256_file(path)
    try:
        entry: FileEntry | None = man.entry(rel)
    except KeyError:
        entry = None
    if entry is not None and entry.sha256 != sha:
        raise MotionFileError(rel, None, f"sha256 {sha[:12]}... differs from the manifest's "
                                         f"{entry.sha256[:12]}... (file changed or corrupt)")
    source = entry.source if entry is not None else rel.split("/", 1)[0]
    spec = man.sources.get(source)
    recipe, asf = _recipe(data_dir, rel, entry, man, spec, analysis_fps)
    digest = hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:16]
    cache_key = f"{sha}-{digest}"
    found = find_cache_entry(cache_dir, cache_key)
    cached = read_cache_entry(found) if found is not None else None     # None: torn, corrupt or stale
    was_cached = cached is not None
    meta, canonical = cached if cached is not None else _read_and_cache(
        path, rel, recipe, asf, spec, sha, cache_entry_path(cache_dir, cache_key), seconds=seconds)
    labels = clip_labels(entry.labels) if entry is not None else {}
    row = {
        "clip_id": clip_id_for(rel),
        "source": source,
        "path": rel,
        "action_class": labels.get("action_class"),
        "content": labels.get("content"),
        "style": labels.get("style"),
        "side": labels.get("side"),
        "subject": labels.get("subject"),
        "fps": meta["fps"],
        "frames": meta["frames"],
        "duration_s": meta["frames"] / meta["fps"],
        "joints": meta["joints"],
        "skeleton": spec.skeleton if spec is not None else None,
        "licence": entry.licence if entry is not None else (spec.licence if spec is not None else None),
        "sha256": sha,
        "cache_key": cache_key,
        "analysis_frames": meta["analysis_frames"],
        "has_body": meta["analysis_frames"] > 0,
    }
    return row, canonical, was_cached


def _read_and_cache(path: Path, rel: str, recipe: dict[str, Any], asf: Path | None,
                    spec: SourceSpec | None, sha: str, cache_path: Path,
                    seconds: dict[str, float] | None = None) -> tuple[dict, np.ndarray | None]:
    """Parse the file, compute its canonical positions, write the cache entry (not yet
    fsynced); (meta, canonical). ``seconds`` as :func:`read_clip_file`'s."""
    t0 = time.perf_counter()
    try:
        motion = load_motion(path, fps=recipe["fps"], asf=asf)
        canonical = None
        if spec is not None:
            body = recipe["body"]
            canonical = canonical_positions(motion, body_map_for(spec, body["unit"]), fps=recipe["analysis_fps"])
            problem = body_problem(canonical)
            if problem is not None:
                raise MotionFileError(rel, None, f"cannot compute features: {problem}")
    finally:
        if seconds is not None:
            seconds["read"] = seconds.get("read", 0.0) + (time.perf_counter() - t0)
    meta = {"cache_format": CACHE_FORMAT, "path": rel, "sha256": sha, "fps": motion.fps,
            "frames": motion.n_frames, "joints": motion.n_joints, "analysis_fps": recipe["analysis_fps"],
            "analysis_frames": 0 if canonical is None else int(canonical.shape[0])}
    write_cache_entry(cache_path, motion, canonical, meta)
    return meta, canonical
