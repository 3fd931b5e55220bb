"""The continuous quantity behind each feature, with its on/off thresholds.

A relational feature is a thresholded quantity: F1 is the signed distance of the right
ankle from a plane in humerus lengths, against ON 0.1 / OFF 0; F3 the right
elbow angle in degrees against 110 / 120. Tuning a threshold needs that quantity, so
:func:`feature_quantities` returns it per frame next to a table of the thresholds, for
every feature of a set whose function comes from the catalogue (:mod:`.catalogue`), also
through ``functools.partial`` with other ``on``/``off``/``window`` (the table then shows
the partial's thresholds). A feature registered by a user with its own function has no
quantity: its column is NaN and its table row has missing relation, unit and thresholds.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..core.body import ANALYSIS_FPS
from .catalogue import FeatureDef
from .context import PoseContext, check_positions
from .registry import DEFAULT_REGISTRY, FeatureRegistry, FeatureSet, FeatureSpec

__all__ = ["THRESHOLD_COLUMNS", "FeatureQuantities", "feature_quantities"]

#: Columns of :attr:`FeatureQuantities.thresholds`.
THRESHOLD_COLUMNS: tuple[str, ...] = ("relation", "quantity", "unit", "on", "off", "switches_on", "window", "values",
                                      "span")


@dataclass(frozen=True)
class FeatureQuantities:
    """Per-frame quantities of a feature set and their thresholds.

    values : DataFrame (F, n) float64, one column per feature in set order, index the
        frame number (row of ``pos``); NaN for features without a quantity and where the
        geometry is degenerate (zero-length bones).
    thresholds : DataFrame indexed by feature, columns :data:`THRESHOLD_COLUMNS`:
        relation kind, the quantity in words, unit ("hl", "hw/s", "deg", ...), on, off
        (floats in that unit), switches_on ("above": ON at ``q >= on``, OFF below ``off``;
        "below": ON at ``q <= on``, OFF above ``off``; "ternary": 1 at ``q >= on``, 0 at
        ``q <= -on``, 2 in between), the velocity window (frames, or None), the values and
        the span (frames over which the feature takes the quantity's extreme, or None).
        A feature without a quantity has missing values there (``pd.isna``).
    """

    values: pd.DataFrame
    thresholds: pd.DataFrame


def _definition(spec: FeatureSpec) -> tuple[FeatureDef | None, dict]:
    """The catalogue definition behind a registered function and the keyword arguments
    its partials bind (outer partials win), or (None, {})."""
    fn = spec.fn
    bound: dict = {}
    while isinstance(fn, functools.partial):
        bound = {**fn.keywords, **bound}
        fn = fn.func
    definition = getattr(fn, "definition", None)
    return (definition, bound) if isinstance(definition, FeatureDef) else (None, {})


def _threshold_row(definition: FeatureDef | None, bound: dict) -> dict:
    if definition is None:
        return {"relation": None, "quantity": None, "unit": None, "on": np.nan, "off": np.nan,
                "switches_on": None, "window": None, "values": None, "span": None}
    on, off = float(bound.get("on", definition.on)), float(bound.get("off", definition.off))
    switches = "ternary" if definition.ternary else ("above" if definition.on_above else "below")
    return {"relation": definition.relation, "quantity": definition.quantity_name, "unit": definition.unit,
            "on": on, "off": off, "switches_on": switches, "window": bound.get("window", definition.window),
            "values": definition.values, "span": bound.get("span", definition.span)}


def feature_quantities(
    pos: np.ndarray,
    fps: float = ANALYSIS_FPS,
    feature_set: str | FeatureSet = "table1",
    clip_starts: np.ndarray | None = None,
    registry: FeatureRegistry = DEFAULT_REGISTRY,
) -> FeatureQuantities:
    """The continuous quantity behind every feature of a set, per frame, and its thresholds.

    Parameters
    ----------
    pos : (F, len(ROLES), 3) float32/float64 canonical positions, Y-up, metres.
    fps : frame rate of ``pos`` (velocities are per second).
    feature_set : a registered set name or a :class:`FeatureSet`.
    clip_starts : (C,) first row of each clip when ``pos`` stacks clips (each clip with its
        own body units and velocity windows, as :func:`compute_features`); None: one clip.
    registry : where the set and its features are registered.

    Returns
    -------
    :class:`FeatureQuantities`: ``values`` (F, n) float64 in each feature's unit (lengths
    and rates divided by each clip's body unit, angles in degrees), ``thresholds`` one row
    per feature. Comparing ``values`` with the thresholds by the hysteresis rule gives the
    feature values of :func:`compute_features`, up to frames within a rounding error of a
    threshold (the features compare in metres and cosines).
    """
    fs = registry.feature_set(feature_set)
    pos = check_positions(pos, fps)
    ctx = PoseContext(pos, fps, clip_starts)
    columns, rows = {}, {}
    for name in fs.features:
        definition, bound = _definition(registry.feature(name))
        rows[name] = _threshold_row(definition, bound)
        columns[name] = (np.full(ctx.n_frames, np.nan) if definition is None
                         else definition.quantity(ctx, bound.get("window"), bound.get("span")))
    values = pd.DataFrame(columns, index=pd.RangeIndex(ctx.n_frames, name="frame"), columns=list(fs.features))
    thresholds = pd.DataFrame.from_dict(rows, orient="index", columns=list(THRESHOLD_COLUMNS))
    thresholds["window"] = thresholds["window"].astype("Int64")
    thresholds["span"] = thresholds["span"].astype("Int64")
    thresholds.index.name = "feature"
    return FeatureQuantities(values, thresholds)
