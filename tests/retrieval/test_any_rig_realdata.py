"""Acceptance for "any rig": a real Bandai motion with its joints renamed to each of six rig
conventions (and to bare j0..jN) gives the original's query and hits, with no body map passed.

The renaming tables are tests/_rig_names.py (written by hand); the original goes through the
manifest's bandai_ds1 body map, the renamed copies through name conventions or geometry.
"""
from __future__ import annotations

import pandas as pd
import pytest
from _rig_names import BANDAI_KEYS, CONVENTION_OF, NAMES

import workbench as wb
from workbench.core.motion import Motion
from workbench.core.skeleton import Skeleton
from workbench.errors import BodyMapError
from workbench.retrieval.query import infer_body_map, query_from_motion

pytestmark = pytest.mark.realdata

FILES = {"legs": "bandai_ds1/dataset-1_walk_normal_001", "arms": "bandai_ds1/dataset-1_punch_normal_002"}


def renamed(motion: Motion, names: dict[str, str]) -> Motion:
    """The same motion on a skeleton whose joint ``j`` is called ``names[j]`` (nothing else changes)."""
    s = motion.skeleton
    skel = Skeleton(tuple(names[n] for n in s.joint_names), s.parents, s.offsets, s.channels, dict(s.end_sites))
    return Motion.from_euler(skel, motion.euler_angles(), motion.translations, motion.fps, motion.source)


@pytest.fixture(scope="module")
def originals(mocap_dir):
    return {fs: wb.load_motion(mocap_dir / f"{clip}.bvh") for fs, clip in FILES.items()}


def _same_query(a, b) -> None:
    assert [s.tolist() for s in a.sets] == [s.tolist() for s in b.sets]
    assert list(a.feature_names) == list(b.feature_names) and a.min_frames == b.min_frames
    pd.testing.assert_frame_equal(a.segments, b.segments)


@pytest.mark.parametrize("convention", [*NAMES, "nameless"])
@pytest.mark.parametrize("feature_set", list(FILES))
def test_renamed_bandai_gives_the_same_query_and_hits(corpus_db, originals, convention, feature_set) -> None:
    original = originals[feature_set]
    if convention == "nameless":
        names = {n: f"j{i}" for i, n in enumerate(original.joint_names)}
    else:
        names = {n: NAMES[convention][BANDAI_KEYS[n]] for n in original.joint_names}
    motion = renamed(original, names)
    assert infer_body_map(original).name == "bandai_ds1"
    bm = infer_body_map(motion)
    if convention != "bandai":   # Bandai's own names: the manifest source itself
        assert bm.name == ("geometry" if convention == "nameless" else f"names: {CONVENTION_OF[convention]}")
    manifest_roles = infer_body_map(original).roles
    assert {r: j for r, j in bm.roles.items() if j} == {r: names[j] for r, j in manifest_roles.items() if j}
    assert (bm.up, bm.unit_to_metres) == ("y", 0.01)
    want = query_from_motion(original, feature_set)
    got = query_from_motion(motion, feature_set)
    _same_query(got, want)
    want_hits = corpus_db.search(want, exclude_clip=FILES[feature_set])
    got_hits = corpus_db.search(got, exclude_clip=FILES[feature_set])
    assert len(want_hits) > 0
    pd.testing.assert_frame_equal(got_hits, want_hits)


def without_leaves(motion: Motion, drop: set[str]) -> Motion:
    """The motion without the named leaf joints."""
    s = motion.skeleton
    keep = [j for j, n in enumerate(s.joint_names) if n not in drop]
    assert all(int(p) in keep or p < 0 for p in s.parents[keep])
    new_index = {j: i for i, j in enumerate(keep)}
    skel = Skeleton(tuple(s.joint_names[j] for j in keep), [new_index.get(int(s.parents[j]), -1) for j in keep],
                    s.offsets[keep], tuple(s.channels[j] for j in keep))
    return Motion.from_euler(skel, motion.euler_angles()[:, keep], motion.translations[:, keep], motion.fps)


def test_partly_named_rig_falls_back_to_geometry(originals) -> None:
    original = originals["legs"]
    names = {n: NAMES["unreal"][BANDAI_KEYS[n]] for n in original.joint_names}
    names.update({"LowerLeg_L": "shin_l", "LowerLeg_R": "shin_r"})     # no convention's knees
    bm = infer_body_map(renamed(original, names))
    assert bm.name == "geometry"
    assert dict(bm.roles) == {r: names[j] for r, j in infer_body_map(original).roles.items() if j}


def test_an_unknown_rig_gets_a_short_error_with_the_fix(originals) -> None:
    original = originals["legs"]
    # Unreal names with the knees called 'shin_*' and no toes: neither names nor geometry fit
    names = {n: NAMES["unreal"][BANDAI_KEYS[n]] for n in original.joint_names}
    names.update({"LowerLeg_L": "shin_l", "LowerLeg_R": "shin_r"})
    motion = without_leaves(renamed(original, names), {"ball_l", "ball_r"})
    with pytest.raises(BodyMapError, match="missing roles l_knee, r_knee") as err:
        query_from_motion(motion, "legs")
    assert "body_map=bm" in str(err.value) and "no toes" in str(err.value)
    # the fix it shows, filled in, gives the original's legs query (the legs features use no toes)
    roles = {r: names[j] for r, j in infer_body_map(original).roles.items() if j and not r.endswith("_toes")}
    bm = wb.BodyMap.from_mapping(roles, skeleton_or_motion=motion)
    assert (bm.up, bm.unit_to_metres) == ("y", 0.01)
    _same_query(query_from_motion(motion, "legs", body_map=bm), query_from_motion(original, "legs"))
