"""Registry of relational features and named feature sets (partial figures).

A *feature* is a pure function ``fn(pos, fps) -> (F,) int`` of canonical positions
(frames, len(ROLES), 3), Y-up, metres, returning one small integer per frame. A function
that also accepts a keyword ``ctx`` receives the call's shared :class:`PoseContext`, so
quantities several features need (facing direction, body units, velocities) are computed
once per :func:`compute_features` call.

Many clips at once: ``compute_features(pos, fps, set, clip_starts)`` evaluates clips
stacked along the frame axis (clip ``c`` from row ``clip_starts[c]``) with every clip's
result exactly that of computing it alone. A function that accepts a keyword
``clip_starts`` (every built-in feature does) is called once for all clips and must keep
per-clip semantics itself (the helpers of :mod:`.clips`, :mod:`.hysteresis` and the
context's per-clip body units and velocities do); any other function -- a per-frame
test needs nothing more, but the registry cannot know that -- is called clip by clip.

A *feature set* is a named, ordered list of features plus the joint roles it covers (a
partial figure in the thesis's sense, e.g. ``legs = [F1, F2]`` over hips, knees, ankles and
toes). Segmenting and indexing work on one feature set at a time.

Adding a feature::

    from workbench.features import register_feature, register_feature_set, compute_features

    @register_feature("right_wrist_below_hip", joints=("r_wrist", "r_hip"),
                      description="right wrist lower than the right hip joint")
    def right_wrist_below_hip(pos, fps):
        return (pos[:, ROLE_INDEX["r_wrist"], 1] < pos[:, ROLE_INDEX["r_hip"], 1]).astype("int8")

    register_feature_set("my_arms", ["F3", "right_wrist_below_hip"])
    compute_features(pos, 30.0, "my_arms")        # (F, 2) int8

Catalogue features with other thresholds register through ``functools.partial``, e.g.
``register_feature("right_knee_deep_bent", partial(right_knee_bent, on=80, off=90), ...)``.

The module-level functions act on one default registry (:data:`DEFAULT_REGISTRY`) which
the built-in catalogue fills on import; :meth:`FeatureRegistry.copy` gives an independent
registry to experiment in.
"""
from __future__ import annotations

import inspect
import itertools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.body import ANALYSIS_FPS, ROLES
from ..core.clips import check_clip_starts
from ..errors import FeatureError, UnknownNameError, WrongTypeError
from .context import PoseContext, check_positions, roles_exist

__all__ = [
    "DEFAULT_REGISTRY",
    "FeatureRegistry",
    "FeatureSet",
    "FeatureSpec",
    "compute_features",
    "feature",
    "feature_names",
    "feature_set",
    "feature_sets",
    "register_feature",
    "register_feature_set",
]

FeatureFunction = Callable[..., np.ndarray]

# Serial numbers of registrations, unique in the process (see FeatureSpec.serial).
_REGISTRATIONS = itertools.count(1)


def _accepts_keyword(fn: FeatureFunction, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):  # builtins without a signature
        return False
    return name in params and params[name].kind in (
        inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)


def _accepts_ctx(fn: FeatureFunction) -> bool:
    return _accepts_keyword(fn, "ctx")


def _check_values(values: Sequence[int], name: str) -> tuple[int, ...]:
    vals = tuple(int(v) for v in values)
    if len(vals) < 2 or vals != tuple(range(len(vals))) or len(vals) > 127:
        raise FeatureError(
            f"feature {name!r}: values must be 0, 1, ..., k-1 with 2 <= k <= 127 "
            f"(e.g. (0, 1) or (0, 1, 2)), got {tuple(values)!r}")
    return vals


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not name or name != name.strip() or any(c.isspace() for c in name):
        raise FeatureError(f"{what} name must be a non-empty string without spaces, got {name!r}")
    return name


def _in_role_order(roles: Iterable[str]) -> tuple[str, ...]:
    wanted = set(roles)
    return tuple(r for r in ROLES if r in wanted)


@dataclass(frozen=True)
class FeatureSpec:
    """One registered feature.

    name : unique name ("F1" .. "F4" for the thesis's Table 1, snake_case otherwise).
    fn : ``fn(pos, fps[, clip_starts=...][, ctx=...]) -> (F,)`` integer array.
    joints : roles whose positions the feature reads (``workbench.body.ROLES`` names).
    values : the values it takes, ``(0, 1)`` for boolean, ``(0, 1, 2)`` for ternary.
    description : one line, shown in tables and the feature browser.
    uses_context : ``fn`` takes the shared :class:`PoseContext` as keyword ``ctx``.
    batched : ``fn`` takes ``clip_starts`` and evaluates stacked clips in one call.
    """

    name: str
    fn: FeatureFunction = field(repr=False)
    joints: tuple[str, ...]
    values: tuple[int, ...] = (0, 1)
    description: str = ""
    uses_context: bool = field(default=False, repr=False)
    batched: bool = field(default=False, repr=False)
    #: Unique number of this registration: a feature whose definition cannot be digested
    #: (a function typed into a notebook) is told apart from its redefinition by it.
    serial: int = field(default=0, compare=False, repr=False)

    @property
    def cardinality(self) -> int:
        """Number of values (2 boolean, 3 ternary)."""
        return len(self.values)


@dataclass(frozen=True)
class FeatureSet:
    """A named, ordered list of features and the joint roles it covers (a partial figure).

    name : set name, e.g. "legs".
    features : feature names in column order of :func:`compute_features`.
    joints : roles the partial figure covers (``ROLES`` order), e.g. hips, knees, ankles, toes.
    cardinalities : number of values of each feature, same order as ``features``.
    description : one line.
    """

    name: str
    features: tuple[str, ...]
    joints: tuple[str, ...]
    cardinalities: tuple[int, ...]
    description: str = ""

    @property
    def n_features(self) -> int:
        return len(self.features)

    def __len__(self) -> int:
        return len(self.features)


class FeatureRegistry:
    """Features and feature sets by name. Not thread-safe for concurrent registration."""

    def __init__(self) -> None:
        self._features: dict[str, FeatureSpec] = {}
        self._sets: dict[str, FeatureSet] = {}
        #: Bumped by every registration: caches of derived tables check it before trusting
        #: a memoised definition digest.
        self.version = 0

    def copy(self) -> FeatureRegistry:
        """An independent registry with the same features and sets."""
        other = FeatureRegistry()
        other._features = dict(self._features)
        other._sets = dict(self._sets)
        other.version = self.version
        return other

    # --- features ------------------------------------------------------------------
    def register_feature(
        self,
        name: str,
        fn: FeatureFunction | None = None,
        *,
        joints: Sequence[str],
        values: Sequence[int] = (0, 1),
        description: str = "",
        replace: bool = False,
    ):
        """Register ``fn`` under ``name``; without ``fn`` returns a decorator.

        Parameters
        ----------
        name : unique feature name.
        fn : ``fn(pos, fps) -> (F,)`` integers (may take keywords ``ctx`` and
            ``clip_starts``, see module doc).
        joints : roles the feature reads.
        values : ``(0, 1)`` (boolean, default) or ``(0, 1, ..., k-1)``.
        description : one line.
        replace : allow replacing an existing feature of that name (else ValueError).

        Returns
        -------
        ``fn`` itself (so it works as a decorator), or the decorator when ``fn`` is None.
        """
        _check_name(name, "feature")
        joints = roles_exist(joints, f"feature {name!r}: joints")
        vals = _check_values(values, name)

        def decorate(func: FeatureFunction) -> FeatureFunction:
            if not callable(func):
                raise WrongTypeError(f"feature {name!r}: fn must be callable, got {type(func).__name__}")
            if name in self._features and not replace:
                raise FeatureError(f"feature {name!r} is already registered; pass replace=True to replace it")
            self._features[name] = FeatureSpec(
                name=name, fn=func, joints=joints, values=vals,
                description=str(description), uses_context=_accepts_ctx(func),
                batched=_accepts_keyword(func, "clip_starts"), serial=next(_REGISTRATIONS))
            self.version += 1
            return func

        return decorate if fn is None else decorate(fn)

    def feature(self, name: str) -> FeatureSpec:
        """The :class:`FeatureSpec` of one feature."""
        try:
            return self._features[name]
        except KeyError:
            raise UnknownNameError(f"unknown feature {name!r}; registered: {sorted(self._features)}") from None

    def feature_names(self) -> list[str]:
        """All feature names in registration order."""
        return list(self._features)

    # --- feature sets --------------------------------------------------------------
    def register_feature_set(
        self,
        name: str,
        feature_names: Sequence[str],
        joints: Sequence[str] | None = None,
        *,
        description: str = "",
        replace: bool = False,
    ) -> FeatureSet:
        """Register a named feature set.

        Parameters
        ----------
        name : unique set name.
        feature_names : registered feature names, in column order (no duplicates).
        joints : roles the partial figure covers; default: the union of the features' joints.
        description : one line.
        replace : allow replacing an existing set of that name (else ValueError).
        """
        _check_name(name, "feature set")
        if isinstance(feature_names, str):
            raise WrongTypeError(f"feature set {name!r}: feature_names must be a list of names, not a string")
        names = tuple(feature_names)
        if not names:
            raise FeatureError(f"feature set {name!r}: needs at least one feature")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise FeatureError(f"feature set {name!r}: duplicate feature(s) {dup}")
        specs = [self.feature(n) for n in names]
        if joints is None:
            joint_roles = _in_role_order(j for s in specs for j in s.joints)
        else:
            joint_roles = _in_role_order(roles_exist(joints, f"feature set {name!r}: joints"))
        if name in self._sets and not replace:
            raise FeatureError(f"feature set {name!r} is already registered; pass replace=True to replace it")
        fs = FeatureSet(name=name, features=names, joints=joint_roles,
                        cardinalities=tuple(s.cardinality for s in specs), description=str(description))
        self._sets[name] = fs
        self.version += 1
        return fs

    def feature_sets(self) -> list[str]:
        """All feature set names in registration order."""
        return list(self._sets)

    def feature_set(self, name: str | FeatureSet) -> FeatureSet:
        """The :class:`FeatureSet` called ``name`` (a FeatureSet is returned as is)."""
        if isinstance(name, FeatureSet):
            return name
        try:
            return self._sets[name]
        except KeyError:
            raise UnknownNameError(f"unknown feature set {name!r}; registered: {list(self._sets)}") from None

    # --- evaluation ----------------------------------------------------------------
    def compute_features(
        self,
        pos: np.ndarray,
        fps: float = ANALYSIS_FPS,
        feature_set: str | FeatureSet = "table1",
        clip_starts: np.ndarray | None = None,
    ) -> np.ndarray:
        """Evaluate a feature set on canonical positions of one clip or many stacked clips.

        Parameters
        ----------
        pos : (F, len(ROLES), 3) float32 or float64, Y-up, metres, roles in ``ROLES`` order.
        fps : frame rate of ``pos`` (frames per second; the analysis rate is 30).
        feature_set : a registered set name or a :class:`FeatureSet`.
        clip_starts : (C,) int first row of each clip when ``pos`` is the concatenation of
            several clips (first 0, strictly increasing, every clip >= 1 frame); None: one
            clip. Rows of clip ``c`` equal ``compute_features`` of that clip alone.

        Returns
        -------
        (F, n_features) int8, column ``j`` is feature ``feature_set.features[j]`` with values
        in ``0 .. cardinalities[j] - 1``.
        """
        fs = self.feature_set(feature_set)
        specs = [self.feature(n) for n in fs.features]
        pos = check_positions(pos, fps)
        n = pos.shape[0]
        starts = check_clip_starts(clip_starts, n)
        out = np.empty((n, len(specs)), dtype=np.int8)
        if n == 0:
            return out
        one_clip = starts.size == 1
        whole = [j for j, s in enumerate(specs) if one_clip or s.batched]
        ctx = PoseContext(pos, fps, starts) if any(specs[j].uses_context for j in whole) else None
        for j in whole:
            out[:, j] = self._evaluate(specs[j], pos, fps, None if one_clip else starts, ctx)
        rest = [j for j in range(len(specs)) if j not in whole]
        if rest:
            # Features that cannot take clip_starts: clip by clip, one context per clip.
            bounds = np.append(starts, n)
            needs_ctx = any(specs[j].uses_context for j in rest)
            for a, b in zip(bounds[:-1], bounds[1:]):       # loop over clips: fallback only
                clip = pos[a:b]
                clip_ctx = PoseContext(clip, fps) if needs_ctx else None
                for j in rest:
                    out[a:b, j] = self._evaluate(specs[j], clip, fps, None, clip_ctx)
        return out

    @staticmethod
    def _evaluate(spec: FeatureSpec, pos: np.ndarray, fps: float, starts: np.ndarray | None,
                  ctx: PoseContext | None) -> np.ndarray:
        kwargs: dict = {}
        if spec.uses_context:
            kwargs["ctx"] = ctx
        if spec.batched and starts is not None:
            kwargs["clip_starts"] = starts
        return _checked_column(spec.fn(pos, fps, **kwargs), spec, pos.shape[0])


def _checked_column(col, spec: FeatureSpec, n: int) -> np.ndarray:
    """Validate one feature's output: shape (F,), integers within the declared values."""
    arr = np.asarray(col)
    if arr.shape != (n,):
        raise FeatureError(f"feature {spec.name!r} returned shape {arr.shape}, expected ({n},)")
    if not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
        raise FeatureError(f"feature {spec.name!r} returned dtype {arr.dtype}, expected integers")
    # Values are 0..k-1, so the range check is exact.
    lo, hi = arr.min(), arr.max()
    if lo < 0 or hi >= spec.cardinality:
        bad = int(np.flatnonzero((arr < 0) | (arr >= spec.cardinality))[0])
        raise FeatureError(
            f"feature {spec.name!r} returned {int(arr[bad])} at frame {bad}, "
            f"outside its declared values {spec.values}")
    return arr


DEFAULT_REGISTRY = FeatureRegistry()


def register_feature(name: str, fn: FeatureFunction | None = None, *, joints: Sequence[str],
                     values: Sequence[int] = (0, 1), description: str = "", replace: bool = False):
    """Register a feature in the default registry (see :meth:`FeatureRegistry.register_feature`).

    Usable directly, ``register_feature("name", fn, joints=...)``, or as a decorator,
    ``@register_feature("name", joints=...)``."""
    return DEFAULT_REGISTRY.register_feature(name, fn, joints=joints, values=values,
                                             description=description, replace=replace)


def register_feature_set(name: str, feature_names: Sequence[str], joints: Sequence[str] | None = None,
                         *, description: str = "", replace: bool = False) -> FeatureSet:
    """Register a feature set in the default registry (see :meth:`FeatureRegistry.register_feature_set`)."""
    return DEFAULT_REGISTRY.register_feature_set(name, feature_names, joints,
                                                 description=description, replace=replace)


def feature(name: str) -> FeatureSpec:
    """The :class:`FeatureSpec` of a feature in the default registry."""
    return DEFAULT_REGISTRY.feature(name)


def feature_names() -> list[str]:
    """Names of all features in the default registry, registration order."""
    return DEFAULT_REGISTRY.feature_names()


def feature_sets() -> list[str]:
    """Names of all feature sets in the default registry, registration order."""
    return DEFAULT_REGISTRY.feature_sets()


def feature_set(name: str | FeatureSet) -> FeatureSet:
    """A feature set of the default registry by name."""
    return DEFAULT_REGISTRY.feature_set(name)


def compute_features(pos: np.ndarray, fps: float = ANALYSIS_FPS,
                     feature_set: str | FeatureSet = "table1",
                     clip_starts: np.ndarray | None = None) -> np.ndarray:
    """Evaluate a feature set of the default registry: (F, n_features) int8.

    ``clip_starts`` (C,): first row of each clip when ``pos`` stacks several clips, each
    evaluated as if alone. See :meth:`FeatureRegistry.compute_features`."""
    return DEFAULT_REGISTRY.compute_features(pos, fps, feature_set, clip_starts)
