"""Every built-in feature on every clip of the real corpus equals the stored values.

``data/catalogue_corpus_digests.json`` holds digests (not the values) of the per-frame
int8 columns computed by the catalogue as it stood at commit e377bed, before it became a
declarative table (its 40 features; the rows added after them, issue 12's, are checked against
the oracle and on the corpus elsewhere): one sha256 per clip (all features) and one per feature (all clips),
plus each feature's registered joints, values, description and defaults. Any change of a
threshold, a relation, a role or a body unit that flips one frame of one clip fails here,
and the two digest lists say which feature and which clips.
"""
from __future__ import annotations

import hashlib
import inspect
import json
from pathlib import Path

import numpy as np
import pytest

from workbench.features import CATALOGUE_FEATURES, DEFAULT_REGISTRY, FeatureRegistry

pytestmark = pytest.mark.realdata

#: Features added to the catalogue after the stored digests (issue 12), in column order.
ADDED = ("flight_phase", "right_arm_stretched_forward", "left_arm_stretched_forward")
STORED = json.loads((Path(__file__).parent / "data" / "catalogue_corpus_digests.json").read_text())


def _digest(arr: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(arr, dtype=np.int8).tobytes()).hexdigest()[:16]


def _corpus_values(db, registry: FeatureRegistry = DEFAULT_REGISTRY) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(clip ids sorted, (C + 1,) row bounds, (N, 40) int8 of the stored features) of every
    clip with a body, one batched call over the stacked clips (each clip evaluated as if alone)."""
    ids = sorted(STORED["clips"])
    canon = [db.canonical(cid) for cid in ids]
    bounds = np.concatenate([[0], np.cumsum([c.shape[0] for c in canon])])
    stored = registry.copy()
    stored.register_feature_set("stored_catalogue", STORED["features"])
    values = stored.compute_features(np.concatenate(canon), db.analysis_fps, "stored_catalogue",
                                     clip_starts=bounds[:-1])
    return ids, bounds, values


def _mismatches(ids, bounds, values) -> tuple[list[str], list[str]]:
    clips = [cid for cid, a, b in zip(ids, bounds[:-1], bounds[1:]) if _digest(values[a:b]) != STORED["clips"][cid]]
    feats = [name for j, name in enumerate(STORED["features"])
             if _digest(values[:, j]) != STORED["feature_digests"][name]]
    return clips, feats


def test_corpus_has_the_stored_clips(corpus_db) -> None:
    body = corpus_db.clips[corpus_db.clips["has_body"].astype(bool) & (corpus_db.clips["analysis_frames"] > 0)]
    assert sorted(body["clip_id"].astype(str)) == sorted(STORED["clips"])
    assert corpus_db.analysis_fps == STORED["analysis_fps"]


def test_every_builtin_feature_on_every_clip_equals_the_stored_values(corpus_db) -> None:
    assert list(CATALOGUE_FEATURES[:len(STORED["features"])]) == STORED["features"]
    ids, bounds, values = _corpus_values(corpus_db)
    assert values.shape == (STORED["frames"], len(STORED["features"]))
    clips, feats = _mismatches(ids, bounds, values)
    assert feats == [], f"features whose corpus values changed: {feats}"
    assert clips == [], f"{len(clips)} clips whose values changed, e.g. {clips[:5]}"
    counts = {name: np.bincount(values[:, j], minlength=3).tolist() for j, name in enumerate(STORED["features"])}
    assert counts == STORED["value_counts"]


@pytest.mark.parametrize("name, on, off", [("F1", 0.1 + 1e-3, 0.0), ("F3", 110.0, 120.0 - 0.05),
                                           ("root_slow", 0.5, 1.0 + 1e-3)])
def test_a_slightly_other_threshold_fails_the_comparison(corpus_db, name, on, off) -> None:
    """The comparison is sharp: moving one threshold by a hair flips frames somewhere."""
    from functools import partial

    registry = DEFAULT_REGISTRY.copy()
    registry.register_feature(name, partial(DEFAULT_REGISTRY.feature(name).fn, on=on, off=off),
                              joints=DEFAULT_REGISTRY.feature(name).joints, replace=True)
    _, feats = _mismatches(*_corpus_values(corpus_db, registry))
    assert feats == [name]


def test_registered_definitions_equal_the_stored_ones() -> None:
    """Names, joints, values, descriptions and default thresholds of the built-ins, and
    the feature sets, are those of the catalogue before the table."""
    for name, stored in STORED["definitions"].items():
        spec = DEFAULT_REGISTRY.feature(name)
        assert list(spec.joints) == stored["joints"], name
        assert list(spec.values) == stored["values"], name
        assert spec.description == stored["description"], name
        params = inspect.signature(spec.fn).parameters
        defaults = {k: p.default for k, p in params.items()
                    if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in ("clip_starts", "ctx")}
        assert defaults == stored["defaults"], name
    for set_name, features in STORED["sets"].items():
        fs = DEFAULT_REGISTRY.feature_set(set_name)
        # "catalogue" is every built-in feature: the stored ones, then issue 12's rows
        assert list(fs.features) == features + (list(ADDED) if set_name == "catalogue" else [])
        assert list(fs.joints) == STORED["set_joints"][set_name]


def test_database_feature_quantities_of_a_walk(corpus_db) -> None:
    """db.feature_quantities is the quantity of the clip's canonical positions, and the
    legs' plane distances go past F1/F2's thresholds where db.features says so."""
    from workbench.features import feature_quantities

    clip = "bandai_ds1/dataset-1_walk_normal_001"
    q = corpus_db.feature_quantities(clip, "legs")
    expected = feature_quantities(corpus_db.canonical(clip), corpus_db.analysis_fps, "legs")
    assert q.values.equals(expected.values) and q.thresholds.equals(expected.thresholds)
    values = corpus_db.features(clip, "legs")
    assert q.values.shape == values.shape == (corpus_db.canonical(clip).shape[0], 2)
    x = q.values.to_numpy()
    on = q.thresholds["on"].to_numpy()
    off = q.thresholds["off"].to_numpy()
    assert (values[x >= on + 1e-9] == 1).all() and (values[x < off - 1e-9] == 0).all()
    assert 0 < values.mean() < 1                       # a walk alternates both feet
