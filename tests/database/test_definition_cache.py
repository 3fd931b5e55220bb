"""Derived tables are cached by the digest of their definition (issue 8, point 2).

The oracle for "fresh" is a database opened anew after the redefinition: it has no cached
tables, so its counts are what the new definition gives. The cached database must agree
with it without being reopened, and must serve an unchanged definition from its cache.
"""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial

import numpy as np
import pytest

import workbench as wb
from workbench.core.roles import ROLE_INDEX
from workbench.features import DEFAULT_REGISTRY, F1
from workbench.retrieval.cache import definition_key, feature_digest

pytestmark = pytest.mark.realdata

R_ANKLE = ROLE_INDEX["r_ankle"]
WALK = "bandai_ds1/dataset-1_walk_normal_001"


@contextmanager
def registered(name: str, fn, joints, set_name: str | None = None) -> Iterator[None]:
    """Register ``fn`` as feature ``name`` (and a one-feature set), restoring what was there."""
    before = DEFAULT_REGISTRY._features.get(name)
    before_set = DEFAULT_REGISTRY._sets.get(set_name) if set_name else None
    try:
        wb.register_feature(name, fn, joints=joints, replace=True)
        if set_name:
            wb.register_feature_set(set_name, [name], replace=True)
        yield
    finally:
        if before is not None:
            wb.register_feature(name, before.fn, joints=before.joints, values=before.values,
                                description=before.description, replace=True)
        else:
            DEFAULT_REGISTRY._features.pop(name, None)
        if set_name:
            if before_set is not None:
                DEFAULT_REGISTRY._sets[set_name] = before_set
            else:
                DEFAULT_REGISTRY._sets.pop(set_name, None)
            DEFAULT_REGISTRY.version += 1


def ankle_height_feature(height_m: float):
    """A feature of one's own: right ankle more than ``height_m`` above the lowest joint."""
    def right_ankle_high(pos, fps):
        return (pos[:, R_ANKLE, 1] - pos[:, :, 1].min(axis=1) > height_m).astype(np.int8)
    return right_ankle_high


def test_redefined_thesis_feature_gives_fresh_segments_without_reopening(corpus_build) -> None:
    db = wb.open_database(corpus_build[0])
    before = db.segments("legs")
    joints = wb.features.feature("F1").joints
    with registered("F1", partial(F1, on=0.5, off=0.4), joints):
        after = db.segments("legs")
        fresh = wb.open_database(corpus_build[0]).segments("legs")
        assert len(after) == len(fresh)
        assert len(after) != len(before)           # the redefinition changes the segmentation
        np.testing.assert_array_equal(after["code"].to_numpy(), fresh["code"].to_numpy())
        q = db.query_from_clip(WALK, "legs", 3, 51)
        q_fresh = wb.open_database(corpus_build[0]).query_from_clip(WALK, "legs", 3, 51)
        assert db.search(q, exclude_clip=True).equals(
            wb.open_database(corpus_build[0]).search(q_fresh, exclude_clip=True))
    # the original definition back: the stored table again, identical to the first
    assert db.segments("legs").equals(before)


def test_own_feature_redefined_from_the_same_factory(corpus_build) -> None:
    """Two closures of one factory differ only in a closure cell: still told apart."""
    db = wb.open_database(corpus_build[0])
    counts = {}
    for h in (0.10, 0.30):
        with registered("right_ankle_high", ankle_height_feature(h), ("r_ankle",), "ankle_test"):
            got = len(db.segments("ankle_test"))
            fresh = len(wb.open_database(corpus_build[0]).segments("ankle_test"))
            assert got == fresh
            counts[h] = got
    assert counts[0.10] != counts[0.30]


def test_feature_typed_into_a_notebook_is_told_apart_by_its_registration(corpus_build) -> None:
    """A function with no source file cannot be digested; each registration is new."""
    db = wb.open_database(corpus_build[0])
    counts = {}
    for h in (0.10, 0.30):
        namespace: dict = {"np": np, "R": R_ANKLE}
        exec(compile("def f(pos, fps):\n"
                     f"    return (pos[:, R, 1] - pos[:, :, 1].min(axis=1) > {h}).astype(np.int8)\n",
                     "<notebook cell>", "exec"), namespace)
        with registered("right_ankle_cell", namespace["f"], ("r_ankle",), "ankle_cell"):
            assert feature_digest("right_ankle_cell") is None
            got = len(db.segments("ankle_cell"))
            assert got == len(wb.open_database(corpus_build[0]).segments("ankle_cell"))
            counts[h] = got
    assert counts[0.10] != counts[0.30]


def test_unchanged_definition_is_served_from_the_cache(corpus_build) -> None:
    db = wb.open_database(corpus_build[0])
    seg = db.segments("legs")
    key = definition_key(wb.feature_set("legs"))
    assert db.segments("legs") is seg                       # the same object, not recomputed
    index_a = db.index("legs")
    assert db.index("legs") is index_a
    q = db.query_from_clip(WALK, "legs", 3, 51)
    db.search(q)
    mappers = [k for k in db.tables if k[0] == "hit_mapper"]
    db.search(q)
    assert [k for k in db.tables if k[0] == "hit_mapper"] == mappers   # no new mapper
    # registering an unrelated feature bumps the registry version but not this set's key
    with registered("unrelated_test_feature", ankle_height_feature(0.2), ("r_ankle",)):
        assert definition_key(wb.feature_set("legs")) == key
        assert db.segments("legs") is seg


def test_digest_changes_with_thresholds_and_closure_values() -> None:
    reg = DEFAULT_REGISTRY.copy()
    joints = reg.feature("F1").joints
    base = feature_digest("F1", reg)
    reg.register_feature("F1", partial(F1, on=0.1, off=0.0), joints=joints, replace=True)
    same_values = feature_digest("F1", reg)
    reg.register_feature("F1", partial(F1, on=0.5, off=0.4), joints=joints, replace=True)
    other = feature_digest("F1", reg)
    assert base is not None and same_values is not None and other is not None
    assert other != same_values
    reg.register_feature("mine", ankle_height_feature(0.1), joints=("r_ankle",))
    d1 = feature_digest("mine", reg)
    reg.register_feature("mine", ankle_height_feature(0.1), joints=("r_ankle",), replace=True)
    assert feature_digest("mine", reg) == d1              # equal definitions, equal digests
    reg.register_feature("mine", ankle_height_feature(0.3), joints=("r_ankle",), replace=True)
    assert feature_digest("mine", reg) != d1
