"""Digests of definitions, and the per-feature column cache.

Every cached table is keyed by a digest of what made it. :func:`feature_digest` pins one
feature's definition (name, values, joints, its function's code, defaults and bound
arguments, the feature package's source); :func:`feature_set_digest` a set's; the cache
files ``cache/features/<feature>-<digest>.npz`` hold per-frame columns keyed by those and
by :func:`clip_content_keys`.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import json
import os
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..durable import atomic_open
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet

FEATURE_CACHE_FORMAT = 1   # bump when the layout of cache/features/*.npz changes


# ----------------------------------------------------------------------------------------
# definition digests
# ----------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        h.update(f.read())
    return h.hexdigest()


def _digest_of_file(path: str) -> str:
    st = os.stat(path)
    return _file_digest(path, st.st_mtime_ns, st.st_size)


def _package_digest() -> str:
    """Digest of the feature package's source files (context, hysteresis, catalogue, ...)."""
    pkg = Path(__file__).resolve().parent / "features"
    return hashlib.blake2b("".join(_digest_of_file(str(p)) for p in sorted(pkg.glob("*.py"))).encode(),
                           digest_size=16).hexdigest()


def _code_fingerprint(code) -> str:
    parts = [code.co_code.hex(), repr(code.co_names)]
    for c in code.co_consts:
        parts.append(_code_fingerprint(c) if inspect.iscode(c) else repr(c))
    return "|".join(parts)


def _function_fingerprint(fn) -> str | None:
    """A string that changes when ``fn``'s behaviour can change; None if it cannot be pinned.

    A partial is its function plus its bound arguments. A plain function is its code, its
    defaults and the bytes of the file it was defined in (which holds the private helpers it
    calls); a function without a source file on disk (defined in a notebook cell) cannot be
    pinned, so its feature is never cached.
    """
    if isinstance(fn, functools.partial):
        inner = _function_fingerprint(fn.func)
        if inner is None:
            return None
        return f"partial({inner}, {fn.args!r}, {sorted(fn.keywords.items())!r})"
    if not inspect.isfunction(fn):
        return None
    filename = fn.__code__.co_filename
    if not os.path.isfile(filename):
        return None
    closure = _closure_fingerprint(fn)
    if closure is None:
        return None
    return "|".join([fn.__module__, fn.__qualname__, repr(fn.__defaults__),
                     repr(sorted((fn.__kwdefaults__ or {}).items())), _code_fingerprint(fn.__code__),
                     _digest_of_file(filename), closure])


def _closure_fingerprint(fn) -> str | None:
    """The values a function closes over (a catalogue function its :class:`FeatureDef` row,
    a factory-made feature its arguments); None when one is an object whose repr names
    only its address, which cannot be told apart from another of its kind."""
    parts = []
    for cell in fn.__closure__ or ():
        value = cell.cell_contents
        text = _function_fingerprint(value) if inspect.isfunction(value) else repr(value)
        if text is None or " at 0x" in text:
            return None
        parts.append(text)
    return repr(parts)


def feature_digest(name: str, registry: FeatureRegistry = DEFAULT_REGISTRY) -> str | None:
    """Definition digest (32 hex characters) of one registered feature, or None when its
    function cannot be pinned down (then its values are recomputed on every build).

    Covers the feature's name, values, joints, its function (code, defaults, defining file,
    bound partial arguments) and every source file of :mod:`workbench.features`."""
    spec = registry.feature(name)
    fp = _function_fingerprint(spec.fn)
    if fp is None:
        return None
    text = json.dumps([FEATURE_CACHE_FORMAT, spec.name, list(spec.values), list(spec.joints), fp,
                       _package_digest()])
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def feature_set_digest(fs: FeatureSet, registry: FeatureRegistry = DEFAULT_REGISTRY) -> str | None:
    """Digest of a feature set's definition: its features (in order) and their digests.

    None when any of its features cannot be pinned down (:func:`feature_digest`): such a
    set's tables are never taken from disk, since an equal marker could hide a changed
    function."""
    digests = [feature_digest(n, registry) for n in fs.features]
    if any(d is None for d in digests):
        return None
    parts = [fs.name, list(fs.features), list(fs.cardinalities), digests]
    return hashlib.blake2b(json.dumps(parts).encode(), digest_size=16).hexdigest()


# registry -> {(registry.version, feature set): key}; weak, so a dropped registry's go too
_DEFINITION_KEYS: weakref.WeakKeyDictionary[FeatureRegistry, dict[tuple[int, FeatureSet], str]] = (
    weakref.WeakKeyDictionary())


def definition_key(fs: FeatureSet, registry: FeatureRegistry = DEFAULT_REGISTRY) -> str:
    """Key (32 hex characters) of a feature set's current definition, for in-memory caches.

    Equal to the key of any earlier call exactly when the set's features, their order and
    values, and each feature's definition are unchanged: a pinned feature contributes its
    :func:`feature_digest`, one that cannot be pinned (a notebook function) the serial of
    its registration, so redefining it always gives a new key. Memoised per registry
    version, so the hot path (a repeated query) costs two dictionary look-ups."""
    per_registry = _DEFINITION_KEYS.setdefault(registry, {})
    memo = (registry.version, fs)
    key = per_registry.get(memo)
    if key is None:
        parts: list[Any] = [fs.name, list(fs.features), list(fs.cardinalities)]
        for name in fs.features:
            parts.append(feature_digest(name, registry) or f"unpinned-{registry.feature(name).serial}")
        key = hashlib.blake2b(json.dumps(parts).encode(), digest_size=16).hexdigest()
        if len(per_registry) > 1024:              # old versions: never asked for again
            per_registry.clear()
        per_registry[memo] = key
    return key


# ----------------------------------------------------------------------------------------
# per-clip features
# ----------------------------------------------------------------------------------------
def clip_content_keys(canonical: np.ndarray, starts: np.ndarray, lengths: np.ndarray,
                      analysis_fps: float) -> np.ndarray:
    """Cache key of each clip: blake2b-128 of its canonical positions and the analysis rate.

    canonical : (N, len(ROLES), 3) float32; clip ``c`` at rows ``starts[c] .. starts[c] + lengths[c]``.
    Returns (C,) str, 32 hex characters each.
    """
    keys = []
    for a, n in zip(np.asarray(starts, np.int64), np.asarray(lengths, np.int64)):   # loop over clips: hashing
        h = hashlib.blake2b(digest_size=16)
        h.update(f"{float(analysis_fps)!r}|{int(n)}|".encode())
        h.update(np.ascontiguousarray(canonical[a:a + n], dtype=np.float32).tobytes())
        keys.append(h.hexdigest())
    return np.array(keys, dtype=str)


def feature_cache_path(cache_dir: Path, name: str, digest: str) -> Path:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
    return cache_dir / f"{safe}-{digest}.npz"


def read_feature_cache(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["format"]) != FEATURE_CACHE_FORMAT:
                return None
            return z["keys"], z["offsets"], z["values"]
    except Exception:       # unreadable, truncated or foreign: recompute that column
        return None


def write_feature_cache(path: Path, keys: np.ndarray, offsets: np.ndarray, values: np.ndarray) -> None:
    with atomic_open(path) as f:
        np.savez(f, format=np.array(FEATURE_CACHE_FORMAT), keys=keys, offsets=offsets, values=values)


def prune_feature_cache(cache: Path, names: Sequence[str], digests: Sequence[str | None]) -> None:
    """Drop the cache files of these features whose digest is no longer current."""
    current = {feature_cache_path(cache, n, d).name for n, d in zip(names, digests) if d is not None}
    for n in names:
        prefix = feature_cache_path(cache, n, "").name[:-len(".npz")]          # "<name>-"
        for p in cache.glob(f"{prefix}*.npz"):
            tail = p.name[len(prefix):-len(".npz")]
            # exactly "<name>-<32 hex>": a longer feature name sharing the prefix is left alone
            if p.name not in current and len(tail) == 32 and all(c in "0123456789abcdef" for c in tail):
                p.unlink(missing_ok=True)
