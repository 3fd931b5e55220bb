"""Digests of definitions, and the per-feature column cache.

Every cached table is keyed by a digest of what made it. :func:`feature_digest` pins one
feature's definition (name, values, joints, its function's code, defaults and bound
arguments, the feature package's source); :func:`feature_set_digest` a set's; the cache
files ``cache/features/<feature>-<digest>.npz`` hold per-frame columns keyed by those and
by :func:`clip_content_keys`.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import os
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..durable import atomic_open
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet

FEATURE_CACHE_FORMAT = 1   # bump when the layout of cache/features/*.npz changes


# ----------------------------------------------------------------------------------------
# definition digests
# ----------------------------------------------------------------------------------------
@functools.cache
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        h.update(f.read())
    return h.hexdigest()


def _digest_of_file(path: str) -> str:
    st = os.stat(path)
    return _file_digest(path, st.st_mtime_ns, st.st_size)


def source_digest(path: str | os.PathLike[str]) -> str:
    """Digest (32 hex characters) of a source file's bytes, memoised by its mtime and size:
    what pins code a cached table was made by."""
    return _digest_of_file(str(path))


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


def _value_fingerprint(value: Any, depth: int = 0) -> str | None:
    """A string pinning a bound value (a partial argument, a default, a closure cell), or
    None when it cannot be pinned: plain scalars and strings by repr, sequences and dicts
    element by element, arrays by dtype, shape and bytes (an array's repr elides its
    middle), functions by :func:`_function_fingerprint`."""
    if depth > 8:
        return None
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return f"{type(value).__name__}:{value!r}"
    if isinstance(value, np.generic):
        return f"{value.dtype}:{value!r}"
    if isinstance(value, np.ndarray):
        body = hashlib.blake2b(np.ascontiguousarray(value).tobytes(), digest_size=16).hexdigest()
        return f"ndarray:{value.dtype}:{value.shape}:{body}"
    if isinstance(value, (tuple, list, frozenset, set)):
        items = sorted(value, key=repr) if isinstance(value, (set, frozenset)) else value
        parts = [_value_fingerprint(v, depth + 1) for v in items]
        return None if any(x is None for x in parts) else f"{type(value).__name__}({','.join(parts)})"  # type: ignore[arg-type]
    if isinstance(value, dict):
        entries = [
            f"{k!r}={_value_fingerprint(v, depth + 1)}" for k, v in sorted(value.items(), key=lambda kv: repr(kv[0]))
        ]
        return None if any(x.endswith("=None") for x in entries) else f"dict({','.join(entries)})"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # a catalogue function closes over its FeatureDef row: pin it field by field
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        inner = _value_fingerprint(fields, depth + 1)
        return None if inner is None else f"{type(value).__qualname__}{inner}"
    if callable(value):
        return _function_fingerprint(value, depth + 1)
    return None


def _function_fingerprint(fn: Any, depth: int = 0) -> str | None:
    """A string that changes when ``fn``'s behaviour can change; None if it cannot be pinned.

    A partial is its function plus its bound arguments. A plain function is its code, its
    defaults, the values its closure holds (``make(0.10)`` and ``make(0.30)`` of one factory
    differ only there) and the bytes of the file it was defined in (which holds the private
    helpers and module constants it uses). A function without a source file on disk (typed
    into a notebook cell), or one bound to a value that cannot be pinned, returns None: its
    feature is never cached on disk, and in memory it is told apart by its registration.
    """
    if depth > 8:
        return None
    if isinstance(fn, functools.partial):
        inner = _function_fingerprint(fn.func, depth + 1)
        bound = _value_fingerprint((tuple(fn.args), dict(fn.keywords)), depth + 1)
        if inner is None or bound is None:
            return None
        return f"partial({inner}, {bound})"
    if not inspect.isfunction(fn):
        return None
    filename = fn.__code__.co_filename
    if not os.path.isfile(filename):
        return None
    try:
        cells = tuple(c.cell_contents for c in (fn.__closure__ or ()))
    except ValueError:              # a cell not yet filled (a recursive inner function)
        return None
    bound = _value_fingerprint((fn.__defaults__ or (), fn.__kwdefaults__ or {}, cells), depth + 1)
    if bound is None:
        return None
    return "|".join([fn.__module__, fn.__qualname__, bound, _code_fingerprint(fn.__code__),
                     _digest_of_file(filename)])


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


def feature_set_digest(fs: FeatureSet, registry: FeatureRegistry = DEFAULT_REGISTRY,
                       known: Mapping[str, str | None] | None = None) -> str | None:
    """Digest of a feature set's definition: its features (in order) and their digests.

    None when any of its features cannot be pinned down (:func:`feature_digest`): such a
    set's tables are never taken from disk, since an equal marker could hide a changed
    function. ``known``: the features' :func:`feature_digest` values when the caller has
    them already (a build digests each feature once, not once per set holding it)."""
    digests = [known[n] if known is not None and n in known else feature_digest(n, registry)
               for n in fs.features]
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
    """Write one feature's column (atomically, not fsynced).

    Not fsynced: the file is a cache no generation depends on, and a column lost or torn by
    a power cut is caught when read (the zip's CRC, the keys and offsets must match; see
    :func:`read_feature_cache`) and computed again."""
    with atomic_open(path, durable=False) as f:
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
