"""Every BVH file of the shared corpus against the reference FK, clips.csv and a round trip.

The reference (``tests/_reference.py``) is a plain-Python per-frame 4x4-matrix FK with its own
line parser; being slow, it is compared on a subset of frames per file: the first, the last
and 8 evenly spaced frames between them. The round trip (read -> ``wb.save_bvh`` -> read) is
checked on every frame.
"""
from __future__ import annotations

import csv
import functools
from pathlib import Path

import _reference as ref
import numpy as np
import pytest
from _mocap import MOCAP, motion_paths
from scipy.spatial.transform import Rotation

import workbench as wb
from workbench.io import bvh as bvh_module

FPS_FOR_ZERO_FRAME_TIME = 100.0      # hachaj_karate is captured at 100 fps (DESIGN.md)

# What must be there comes from the manifest, not from the folder: a missing file is a
# failing case (see tests/_mocap.py).
BVH_FILES = motion_paths(fmt="bvh")
KARATE_FILES = motion_paths("hachaj_karate")
realdata = pytest.mark.realdata


@functools.lru_cache(maxsize=1)
def _clips() -> dict[str, dict[str, str]]:
    with open(MOCAP / "clips.csv", newline="") as f:
        return {row["path"]: row for row in csv.DictReader(f) if row["format"] == "bvh"}


def _zero_frame_time(rel: str) -> bool:
    return float(_clips()[rel]["frame_time"]) == 0.0


def _load(rel: str) -> wb.Motion:
    fps = FPS_FOR_ZERO_FRAME_TIME if _zero_frame_time(rel) else None
    return wb.load_motion(MOCAP / rel, fps=fps)


# Module-scoped and parametrized: pytest groups the per-file tests by file, so each file is
# read once for all of them.
@pytest.fixture(scope="module", params=BVH_FILES, ids=BVH_FILES)
def rel(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def motion(rel: str) -> wb.Motion:
    return _load(rel)


@realdata
def test_corpus_is_complete():
    assert len(BVH_FILES) == 606 and sorted(_clips()) == BVH_FILES
    assert all((MOCAP / rel).is_file() for rel in BVH_FILES)


@realdata
def test_reads_and_matches_reference_fk(rel: str, motion: wb.Motion):
    path = MOCAP / rel
    row = _clips()[rel]
    assert motion.n_frames == int(row["frames"])
    assert motion.n_joints == int(row["joints"])
    frames = ref.sample_frames(motion.n_frames)
    expected_ref = ref.parse(path.read_text(), frames)
    assert [j.name for j in expected_ref.joints] == motion.joint_names
    assert expected_ref.n_data_lines == motion.n_frames
    got = motion.global_positions()[frames]
    np.testing.assert_allclose(got, ref.positions(expected_ref, frames), rtol=0, atol=1e-4)
    if not _zero_frame_time(rel):
        assert motion.fps == pytest.approx(1.0 / float(row["frame_time"]), rel=1e-3)


@realdata
@pytest.mark.parametrize("threshold", [1 << 62, -1], ids=["small_block_path", "large_block_path"])
def test_both_frame_paths_read_identically(rel: str, motion: wb.Motion, threshold: int, monkeypatch):
    """Whichever path the block's size picks, the other one reads the same bits; and the
    hierarchy parsed afresh (cache emptied) is the one the module's read took, most
    likely from the cache (files of a rig share their header)."""
    monkeypatch.setattr(bvh_module, "SMALL_BLOCK_BYTES", threshold)
    monkeypatch.setattr(bvh_module, "_SKELETON_CACHE", {})
    other = _load(rel)
    np.testing.assert_array_equal(other.euler_angles(), motion.euler_angles())
    np.testing.assert_array_equal(other.translations, motion.translations)
    fresh, shared = other.skeleton, motion.skeleton
    assert fresh.joint_names == shared.joint_names and fresh.channels == shared.channels
    np.testing.assert_array_equal(fresh.parents, shared.parents)
    np.testing.assert_array_equal(fresh.offsets, shared.offsets)
    assert fresh.end_sites.keys() == shared.end_sites.keys()
    for j, end in fresh.end_sites.items():
        np.testing.assert_array_equal(end, shared.end_sites[j])


@realdata
def test_zero_frame_time_files_are_the_karate_ones():
    zero = [rel for rel in BVH_FILES if _zero_frame_time(rel)]
    assert len(zero) == 340
    assert all(rel.startswith("hachaj_karate/") for rel in zero)


@realdata
@pytest.mark.parametrize("rel", KARATE_FILES, ids=KARATE_FILES)
def test_zero_frame_time_needs_fps(rel: str):
    # Every karate file of the manifest: the 340 saying "Frame Time: 0" need fps=, the 20
    # saying 0.01 read at their own 100 fps.
    path = MOCAP / rel
    lines = path.read_text().splitlines()
    frame_time_line = next(k for k, line in enumerate(lines, 1) if line.startswith("Frame Time"))
    if not _zero_frame_time(rel):
        assert float(lines[frame_time_line - 1].split(":")[1]) == pytest.approx(0.01)
        assert wb.load_motion(path).fps == pytest.approx(100.0)
        return
    with pytest.raises(wb.MotionFileError) as info:
        wb.load_motion(path)
    assert type(info.value) is wb.MotionFileError
    assert f"{path}:{frame_time_line}:" in str(info.value)
    assert "Frame Time" in str(info.value) and "fps" in str(info.value)
    motion = wb.load_motion(path, fps=100)
    assert motion.fps == 100.0
    assert motion.n_frames == int(_clips()[rel]["frames"])


@realdata
def test_round_trip(rel: str, motion: wb.Motion, tmp_path: Path):
    out = tmp_path / Path(rel).name
    wb.save_bvh(motion, out)
    back = wb.load_motion(out)
    sk, sk2 = motion.skeleton, back.skeleton
    assert sk2.joint_names == sk.joint_names
    assert sk2.channels == sk.channels
    np.testing.assert_array_equal(sk2.parents, sk.parents)
    np.testing.assert_allclose(sk2.offsets, sk.offsets, rtol=0, atol=1e-9)
    assert sorted(sk2.end_sites) == sorted(sk.end_sites)
    for j, e in sk.end_sites.items():
        np.testing.assert_allclose(sk2.end_sites[j], e, rtol=0, atol=1e-9)
    assert back.fps == motion.fps
    np.testing.assert_allclose(back.local_matrices(), motion.local_matrices(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.translations, motion.translations, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.global_positions(), motion.global_positions(), rtol=0, atol=1e-6)


# ------------------------------------------------------------------------------------------
# golden frame-0 values, computed by hand from the numbers in each file
# ------------------------------------------------------------------------------------------
def _euler(order: str, *deg: float) -> Rotation:
    return Rotation.from_euler(order, deg, degrees=True)


@realdata
def test_golden_bandai_spine_not_doubled():
    m = wb.load_motion(MOCAP / "bandai_ds1/dataset-1_bow_active_001.bvh")
    pos = m.global_positions()[0]
    # Frame 0: joint_Root channels "0 0 0 0 0 -0" (at the origin, unrotated); Hips channels
    # "-0.53398 93.523 -9.02016 | Z 88.9893 X -5.14473 Y 4.5493"; Spine channels
    # "15.7357 5.1072e-06 -5.51765e-07 | ..." (the same as its OFFSET 15.7357 0 0).
    hips = np.array([-0.53398, 93.523, -9.02016])
    spine = hips + _euler("ZXY", 88.9893, -5.14473, 4.5493).apply([15.7357, 5.1072e-06, -5.51765e-07])
    np.testing.assert_allclose(pos[m.skeleton.index("joint_Root")], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(pos[m.skeleton.index("Hips")], hips, atol=1e-9)
    np.testing.assert_allclose(pos[m.skeleton.index("Spine")], spine, atol=1e-6)
    np.testing.assert_allclose(spine, [-0.145393, 109.204709, -10.263239], atol=1e-6)
    # The channels replace the offset: 15.7357, not 31.4714 (offset + channels).
    bone = np.linalg.norm(pos[m.skeleton.index("Spine")] - pos[m.skeleton.index("Hips")])
    assert bone == pytest.approx(15.7357, abs=1e-6)


@realdata
def test_golden_cmu_style_walk():
    m = wb.load_motion(MOCAP / "cmu_style_walks/120_05_EDIT_LOOP.bvh")
    assert all(len(c) == 6 for c in m.skeleton.channels)
    pos = m.global_positions()[0]
    # Frame 0: root "-11.8126 78.2704 2.09876 | Z -4.34368 X 10.6641 Y 26.9847";
    # lowerback "0 0 0 | Z 3.27613 X 32.8829 Y -3.37831";
    # upperback position channels "-0.214371 12.3768 -1.12219".
    root = np.array([-11.8126, 78.2704, 2.09876])
    r_root = _euler("ZXY", -4.34368, 10.6641, 26.9847)
    r_lowerback = _euler("ZXY", 3.27613, 32.8829, -3.37831)
    upperback = root + (r_root * r_lowerback).apply([-0.214371, 12.3768, -1.12219])
    np.testing.assert_allclose(pos[m.skeleton.index("root")], root, atol=1e-9)
    np.testing.assert_allclose(pos[m.skeleton.index("lowerback")], root, atol=1e-9)
    np.testing.assert_allclose(pos[m.skeleton.index("upperback")], upperback, atol=1e-6)
    np.testing.assert_allclose(upperback, [-9.1525, 87.872827, 9.528949], atol=1e-6)


@realdata
def test_golden_karate_z_up():
    path = MOCAP / "hachaj_karate/sr1_age_uke_left_00.bvh"
    m = wb.load_motion(path, fps=100)
    sk = m.skeleton
    assert sk.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    assert all(c == ("Zrotation", "Yrotation", "Xrotation") for c in sk.channels[1:])
    # Lying rest pose, Z-up offsets: the spine and the head point along +Z.
    np.testing.assert_allclose(sk.offsets[sk.index("SpineLow")], [0, 0, 4.719101])
    np.testing.assert_allclose(sk.end_sites[sk.index("Head")], [0, 0, 14.157303])
    pos = m.global_positions()[0]
    # Frame 0: Hips "0.0 93.25843 0.0 | Z -0.981275 Y -13.136984 X -89.941161";
    # LeftThigh OFFSET "8.409438 0 -5.917753", channels "Z 11.331225 Y -14.300744 X 1.558453";
    # LeftLeg OFFSET "0 0 -42.358652".
    hips = np.array([0.0, 93.25843, 0.0])
    r_hips = _euler("ZYX", -0.981275, -13.136984, -89.941161)
    thigh = hips + r_hips.apply([8.409438, 0, -5.917753])
    leg = thigh + (r_hips * _euler("ZYX", 11.331225, -14.300744, 1.558453)).apply([0, 0, -42.358652])
    np.testing.assert_allclose(pos[sk.index("Hips")], hips, atol=1e-9)
    np.testing.assert_allclose(pos[sk.index("LeftThigh")], thigh, atol=1e-6)
    np.testing.assert_allclose(pos[sk.index("LeftLeg")], leg, atol=1e-6)
    np.testing.assert_allclose(thigh, [8.088193, 87.201276, 1.905379], atol=1e-6)
    np.testing.assert_allclose(leg, [17.883921, 45.999886, 1.042482], atol=1e-6)
    # The root's -90 deg X rotation stands the figure up: the head is above the hips in +Y.
    assert pos[sk.index("Head")][1] > pos[sk.index("Hips")][1] + 30


@realdata
def test_golden_cmu_bfa_box():
    m = wb.load_motion(MOCAP / "cmu_bfa_m21/content_box-1.bvh")
    assert m.n_frames == 2795 and m.fps == 60.0
    pos = m.global_positions()[0]
    # Frame 0: Hips "17.266785 92.280861 -20.175909 | Z 3.3163 Y -39.2472 X 3.921003";
    # LeftUpLeg OFFSET "9.162498 -10.205075 3.799697", channels
    # "Z -18.455208 Y -6.297603 X -11.005898"; LeftLeg OFFSET "14.513953 -39.876781 0".
    hips = np.array([17.266785, 92.280861, -20.175909])
    r_hips = _euler("ZYX", 3.3163, -39.2472, 3.921003)
    up_leg = hips + r_hips.apply([9.162498, -10.205075, 3.799697])
    leg = up_leg + (r_hips * _euler("ZYX", -18.455208, -6.297603, -11.005898)).apply(
        [14.513953, -39.876781, 0])
    sk = m.skeleton
    np.testing.assert_allclose(pos[sk.index("Hips")], hips, atol=1e-9)
    np.testing.assert_allclose(pos[sk.index("LeftUpLeg")], up_leg, atol=1e-6)
    np.testing.assert_allclose(pos[sk.index("LeftLeg")], leg, atol=1e-6)
    np.testing.assert_allclose(up_leg, [23.001005, 82.154602, -11.983826], atol=1e-6)
    np.testing.assert_allclose(leg, [21.833856, 40.054499, -6.784635], atol=1e-6)


def test_sample_frames_helper():
    assert ref.sample_frames(1) == [0]
    assert ref.sample_frames(5) == [0, 1, 2, 3, 4]
    picks = ref.sample_frames(2795)
    assert picks[0] == 0 and picks[-1] == 2794 and len(picks) == 10
