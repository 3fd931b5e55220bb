"""Skeleton and Motion on small synthetic skeletons with hand-computed expectations."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import workbench as wb
from workbench.core import kinematics
from workbench.core.motion import resample_times

SIX = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
ZXY = ("Zrotation", "Xrotation", "Yrotation")


def figure() -> wb.Skeleton:
    """A symmetric upper body: Hips -> Spine -> {LeftArm -> LeftHand, RightArm -> RightHand}."""
    return wb.Skeleton(
        ("Hips", "Spine", "LeftArm", "LeftHand", "RightArm", "RightHand"),
        np.array([-1, 0, 1, 2, 1, 4]),
        np.array([[0, 0, 0], [0, 10, 0], [5, 2, 0], [8, 0, 0], [-5, 2, 0], [-8, 0, 0]], dtype=float),
        (SIX, ZXY, ZXY, ZXY, ZXY, ZXY),
    )


def still(skeleton: wb.Skeleton, n_frames: int, root=(0.0, 90.0, 0.0), fps: float = 30.0) -> wb.Motion:
    """All joints unrotated, the root at ``root``."""
    trans = np.tile(skeleton.offsets, (n_frames, 1, 1))
    trans[:, 0] = root
    return wb.Motion.from_euler(skeleton, np.zeros((n_frames, skeleton.n_joints, 3)), trans, fps)


def random_motion(skeleton: wb.Skeleton, n_frames: int, seed: int, fps: float = 30.0) -> wb.Motion:
    rng = np.random.default_rng(seed)
    euler = rng.uniform(-180, 180, (n_frames, skeleton.n_joints, 3))
    trans = np.tile(skeleton.offsets, (n_frames, 1, 1))
    trans[:, 0] = rng.uniform(-50, 50, (n_frames, 3))
    return wb.Motion.from_euler(skeleton, euler, trans, fps)


def matrices(quat: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(quat.shape[:-1] + (3, 3))


# ------------------------------------------------------------------------------------------
# Skeleton
# ------------------------------------------------------------------------------------------
def test_skeleton_facts():
    sk = figure()
    assert sk.n_joints == 6 and sk.n_channels == 6 + 5 * 3
    assert sk.index("RightArm") == 4
    with pytest.raises(KeyError, match="no joint named 'Arm'"):
        sk.index("Arm")
    assert sk.children(1) == [2, 4] and sk.children(3) == []
    assert sk.has_position(0) and not sk.has_position(1)
    assert sk.rotation_order(0) == "ZXY"
    assert sk.rotation_orders == ("ZXY",) * 6
    with pytest.raises(ValueError):
        sk.parents[0] = 3                   # read-only
    with pytest.raises(ValueError):
        sk.offsets[0, 0] = 1.0


def test_rotation_order_padding():
    sk = wb.Skeleton(("a", "b", "c", "d"), [-1, 0, 1, 2], np.zeros((4, 3)),
                     (("Yrotation",), ("Zrotation", "Xrotation"), (), ("Xposition", "Yrotation", "Zposition")))
    assert [sk.rotation_axes(j) for j in range(4)] == ["Y", "ZX", "", "Y"]
    assert [sk.rotation_order(j) for j in range(4)] == ["YXZ", "ZXY", "XYZ", "YXZ"]


def test_skeleton_validation():
    with pytest.raises(ValueError, match="one entry per joint"):
        wb.Skeleton(("a", "b"), [-1], np.zeros((2, 3)), ((), ()))
    with pytest.raises(ValueError, match="unique"):
        wb.Skeleton(("a", "a"), [-1, 0], np.zeros((2, 3)), ((), ()))
    with pytest.raises(ValueError, match="parents"):
        wb.Skeleton(("a", "b"), [-1, 1], np.zeros((2, 3)), ((), ()))
    # A parent below -1 would be a root to FK but lost by everything walking down from -1.
    with pytest.raises(ValueError, match="parents"):
        wb.Skeleton(("a", "b"), [-1, -2], np.zeros((2, 3)), ((), ()))
    with pytest.raises(ValueError, match="channels"):
        wb.Skeleton(("a",), [-1], np.zeros((1, 3)), (("Wrotation",),))
    with pytest.raises(ValueError, match="channels"):
        wb.Skeleton(("a",), [-1], np.zeros((1, 3)), (("Xrotation", "Xrotation"),))


# ------------------------------------------------------------------------------------------
# construction, euler and quaternion forms
# ------------------------------------------------------------------------------------------
def test_global_positions_by_hand():
    sk = figure()
    m = still(sk, 1)
    euler = np.zeros((1, 6, 3))
    euler[0, 2, 0] = 90.0          # LeftArm Zrotation +90: the arm (along +X) points up (+Y)
    m = wb.Motion.from_euler(sk, euler, m.translations, 30.0)
    np.testing.assert_allclose(m.global_positions()[0], [
        [0, 90, 0], [0, 100, 0], [5, 102, 0], [5, 110, 0], [-5, 102, 0], [-13, 102, 0]], atol=1e-12)


def test_from_euler_and_constructor_agree():
    sk = wb.Skeleton(("r", "a", "b", "c"), [-1, 0, 1, 1], np.array([[0, 0, 0], [1, 2, 3], [0, 4, 0], [2, 0, 1.]]),
                     (SIX, ("Xrotation", "Yrotation", "Zrotation"), ("Yrotation", "Zrotation", "Xrotation"),
                      ("Zrotation", "Yrotation", "Xrotation")))
    rng = np.random.default_rng(1)
    euler = rng.uniform(-180, 180, (7, 4, 3))
    trans = np.tile(sk.offsets, (7, 1, 1))
    trans[:, 0] = rng.uniform(-10, 10, (7, 3))
    from_euler = wb.Motion.from_euler(sk, euler, trans, 60.0)
    quat = np.stack([Rotation.from_euler(sk.rotation_order(j), euler[:, j], degrees=True).as_quat()
                     for j in range(4)], axis=1)
    built = wb.Motion(sk, quat, trans, 60.0)
    np.testing.assert_allclose(from_euler.local_matrices(), built.local_matrices(), atol=1e-12)
    np.testing.assert_allclose(matrices(from_euler.rotations), matrices(quat), atol=1e-12)
    np.testing.assert_allclose(from_euler.global_positions(), built.global_positions(), atol=1e-9)
    np.testing.assert_allclose(matrices(from_euler.global_rotations()), matrices(built.global_rotations()),
                               atol=1e-12)
    # euler_angles: the stored angles as given; from quaternions, angles of the same rotation.
    np.testing.assert_array_equal(from_euler.euler_angles(), euler)
    back = built.euler_angles()
    for j in range(4):
        np.testing.assert_allclose(Rotation.from_euler(sk.rotation_order(j), back[:, j], degrees=True).as_matrix(),
                                   Rotation.from_euler(sk.rotation_order(j), euler[:, j], degrees=True).as_matrix(),
                                   atol=1e-12)
    np.testing.assert_array_equal(from_euler.euler_angles("b"), euler[:, 2])
    np.testing.assert_array_equal(from_euler.euler_angles(3), euler[:, 3])
    assert built.euler_angles("a").shape == (7, 3)


def test_euler_angles_of_known_rotation():
    sk = figure()
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (1, 6, 1))
    # 30 deg about Z, then 20 about X (intrinsic ZXY, the channel order).
    quat[0, 2] = Rotation.from_euler("ZXY", [30, 20, 0], degrees=True).as_quat()
    m = wb.Motion(sk, quat, still(sk, 1).translations, 30.0)
    np.testing.assert_allclose(m.euler_angles("LeftArm")[0], [30, 20, 0], atol=1e-12)
    np.testing.assert_allclose(m.euler_angles()[0, 1], [0, 0, 0], atol=1e-12)


def test_global_rotations_match_scipy_chain():
    sk = figure()
    m = random_motion(sk, 5, seed=2)
    local = [Rotation.from_euler("ZXY", m.euler_angles()[:, j], degrees=True) for j in range(6)]
    expected = []
    for j, p in enumerate(sk.parents):
        expected.append(local[j] if p < 0 else expected[p] * local[j])
    got = m.global_rotations()
    assert got.shape == (5, 6, 4)
    for j in range(6):
        np.testing.assert_allclose(matrices(got[:, j]), expected[j].as_matrix(), atol=1e-12)
    # And positions from the same chain: p_j = p_parent + R_parent · t_j.
    pos = m.global_positions()
    for j, p in enumerate(sk.parents):
        if p >= 0:
            np.testing.assert_allclose(pos[:, j], pos[:, p] + expected[p].apply(m.translations[:, j]), atol=1e-9)


@pytest.mark.parametrize("levelwise_max_frames", [-1, 1 << 30], ids=["joint_walk", "level_by_level"])
def test_positions_match_scipy_chain_on_both_fk_paths(monkeypatch, levelwise_max_frames: int):
    """Short clips take the level-by-level FK, long ones the per-joint walk: both must be right."""
    monkeypatch.setattr(kinematics, "_FK_LEVELWISE_MAX_FRAMES", levelwise_max_frames)
    # Two roots, several rotation orders, a two-channel joint, leaves at different depths,
    # and a level whose joints have different parents.
    sk = wb.Skeleton(
        ("r", "a", "b", "c", "d", "leaf_a", "r2", "e", "leaf_e"),
        [-1, 0, 1, 1, 3, 1, -1, 6, 7],
        np.array([[0, 0, 0], [1, 2, 3], [0, 4, 0], [2, 0, 1], [0, 0, 3], [1, 1, 1], [5, 0, 0], [0, 2, 2],
                  [3, 0, 0.]]),
        (SIX, ("Xrotation", "Yrotation", "Zrotation"), ("Yrotation", "Zrotation", "Xrotation"),
         ("Zrotation", "Yrotation", "Xrotation"), ("Yrotation", "Xrotation"), ZXY, SIX, ZXY, ZXY))
    rng = np.random.default_rng(7)
    n_frames = 9
    euler = rng.uniform(-180, 180, (n_frames, sk.n_joints, 3))
    euler[:, 4, 2] = 0.0                 # the two-channel joint's padded axis
    trans = np.tile(sk.offsets, (n_frames, 1, 1))
    trans[:, [0, 6]] = rng.uniform(-10, 10, (n_frames, 2, 3))
    local = [Rotation.from_euler(sk.rotation_order(j), euler[:, j], degrees=True) for j in range(sk.n_joints)]
    glob_r, expected = [], np.empty((n_frames, sk.n_joints, 3))
    for j, p in enumerate(sk.parents):
        glob_r.append(local[j] if p < 0 else glob_r[p] * local[j])
        expected[:, j] = trans[:, j] if p < 0 else expected[:, p] + glob_r[p].apply(trans[:, j])
    from_euler = wb.Motion.from_euler(sk, euler, trans, 30.0)
    from_quat = wb.Motion(sk, np.stack([r.as_quat() for r in local], axis=1), trans, 30.0)
    for motion in (from_euler, from_quat):
        got = motion.global_positions()
        assert got.shape == (n_frames, sk.n_joints, 3) and got.flags["C_CONTIGUOUS"]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_rotation_setter_replaces_euler_form():
    sk = figure()
    m = random_motion(sk, 4, seed=3)
    new = Rotation.random(4 * 6, random_state=4).as_quat().reshape(4, 6, 4)
    m.rotations = new
    np.testing.assert_array_equal(m.rotations, new)
    np.testing.assert_allclose(m.local_matrices(), matrices(new), atol=1e-12)
    fresh = wb.Motion(sk, new, m.translations, m.fps)
    np.testing.assert_allclose(m.global_positions(), fresh.global_positions(), atol=1e-9)
    np.testing.assert_allclose(m.euler_angles(), fresh.euler_angles(), atol=1e-9)
    with pytest.raises(ValueError):
        m.rotations = new[:2]


def test_shapes_are_checked():
    sk = figure()
    with pytest.raises(ValueError, match="rotations must be"):
        wb.Motion(sk, np.zeros((2, 5, 4)), np.zeros((2, 6, 3)), 30)
    with pytest.raises(ValueError, match="translations must be"):
        wb.Motion(sk, np.zeros((2, 6, 4)), np.zeros((3, 6, 3)), 30)
    with pytest.raises(ValueError, match="euler angles must be"):
        wb.Motion.from_euler(sk, np.zeros((2, 6, 2)), np.zeros((2, 6, 3)), 30)
    with pytest.raises(ValueError, match="fps"):
        still(sk, 2, fps=0.0)


# ------------------------------------------------------------------------------------------
# slicing
# ------------------------------------------------------------------------------------------
def test_slicing():
    sk = figure()
    m = random_motion(sk, 10, seed=5)
    assert len(m) == 10 and m.duration_s == pytest.approx(10 / 30)
    part = m[2:6]
    assert part.n_frames == 4 and part.fps == 30.0 and part.skeleton is sk
    np.testing.assert_array_equal(part.translations, m.translations[2:6])
    np.testing.assert_array_equal(part.euler_angles(), m.euler_angles()[2:6])
    np.testing.assert_allclose(part.global_positions(), m.global_positions()[2:6], atol=1e-12)
    every_other = m[::2]
    assert every_other.n_frames == 5 and every_other.fps == 15.0
    np.testing.assert_array_equal(every_other.translations, m.translations[::2])
    assert m.slice(7).n_frames == 3 and m[-3:].n_frames == 3
    # Copies, not views.
    part.translations[:] = 0
    assert np.any(m.translations[2:6] != 0)
    with pytest.raises(ValueError, match="forward"):
        m[::-1]
    with pytest.raises(TypeError, match="frame slice"):
        m[3]
    # The quaternion form slices the same way.
    q = wb.Motion(sk, m.rotations, m.translations, m.fps)
    np.testing.assert_array_equal(q[2:6].rotations, m.rotations[2:6])


# ------------------------------------------------------------------------------------------
# resampling
# ------------------------------------------------------------------------------------------
def test_resample_times():
    np.testing.assert_allclose(resample_times(4, 30, 60), np.arange(7) / 60)
    np.testing.assert_allclose(resample_times(4, 30, 45), np.arange(5) / 45)   # last sample 0.1 s
    assert len(resample_times(1, 30, 60)) == 1 and len(resample_times(0, 30, 60)) == 0


def test_resample_up_and_down_keeps_poses():
    sk = figure()
    m = random_motion(sk, 6, seed=6)
    up = m.resample(60.0)
    assert up.n_frames == 11 and up.fps == 60.0
    np.testing.assert_allclose(matrices(up.rotations[::2]), m.local_matrices(), atol=1e-9)
    np.testing.assert_allclose(up.translations[::2], m.translations, atol=1e-12)
    down = up.resample(30.0)
    assert down.n_frames == 6
    np.testing.assert_allclose(matrices(down.rotations), m.local_matrices(), atol=1e-9)
    np.testing.assert_allclose(down.global_positions(), m.global_positions(), atol=1e-8)


def test_resample_slerp_midpoint():
    sk = figure()
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (2, 6, 1))
    # Frame 0: Rx(10); frame 1: Rx(10)·Ry(80). Their slerp midpoint is Rx(10)·Ry(40).
    quat[0, 1] = Rotation.from_euler("X", 10, degrees=True).as_quat()
    quat[1, 1] = (Rotation.from_euler("X", 10, degrees=True) * Rotation.from_euler("Y", 80, degrees=True)).as_quat()
    # Frame 1 stored with the opposite sign: slerp must still take the short way.
    quat[1, 2] = -Rotation.from_euler("Z", 60, degrees=True).as_quat()
    trans = np.tile(sk.offsets, (2, 1, 1))
    trans[:, 0] = [[0, 90, 0], [4, 96, -2]]
    m = wb.Motion(sk, quat, trans, 30.0)
    mid = m.resample(60.0)
    assert mid.n_frames == 3
    expected = Rotation.from_euler("X", 10, degrees=True) * Rotation.from_euler("Y", 40, degrees=True)
    np.testing.assert_allclose(matrices(mid.rotations[1, 1]), expected.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(matrices(mid.rotations[1, 2]), Rotation.from_euler("Z", 30, degrees=True).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(mid.translations[1, 0], [2, 93, -1], atol=1e-12)
    np.testing.assert_allclose(mid.translations[1, 1:], sk.offsets[1:], atol=1e-12)


def test_resample_to_non_multiple_rate():
    sk = figure()
    m = still(sk, 4)
    trans = m.translations.copy()
    trans[:, 0, 0] = [0, 3, 6, 9]                        # 3 units a frame at 30 fps
    m = wb.Motion.from_euler(sk, np.zeros((4, 6, 3)), trans, 30.0)
    r = m.resample(45.0)
    # Samples at 0, 1/45, ... 4/45 s = frames 0, 2/3, 4/3, 2, 8/3.
    np.testing.assert_allclose(r.translations[:, 0, 0], [0, 2, 4, 6, 8], atol=1e-9)


@pytest.mark.parametrize("order", ["XYZ", "ZXY", "YX", "Z", "xyz", "zyx", "zx", "y"])
def test_euler_to_quaternions_matches_scipy(order: str):
    """The written-out products give scipy's quaternions, sign of w included, for
    intrinsic (upper-case) and extrinsic (lower-case) orders of 1 to 3 axes."""
    angles = np.random.default_rng(7).uniform(-400, 400, (500, 2, len(order)))
    expected = Rotation.from_euler(order, angles.reshape(-1, len(order)), degrees=True).as_quat()
    got = kinematics.euler_to_quaternions(angles, order)
    assert got.shape == (500, 2, 4)
    np.testing.assert_allclose(got.reshape(-1, 4), expected, rtol=0, atol=1e-15)


def test_euler_to_quaternions_refuses_bad_orders():
    for order in ("XyZ", "XX", "W", "", "XYZX"):
        with pytest.raises(ValueError):
            kinematics.euler_to_quaternions(np.zeros((1, max(len(order), 1))), order)
    with pytest.raises(ValueError):
        kinematics.euler_to_quaternions(np.zeros((1, 2)), "XYZ")


def test_chain_plan_is_shared_per_rig_and_keyed_by_values():
    """Two skeletons with equal parents and orders share one FK set-up; different ones do not."""
    parents = np.array([-1, 0, 1, 1, 0])
    a = kinematics._chain_plan(parents, ("ZXY",) * 5)
    assert kinematics._chain_plan(parents.astype(np.int32).copy(), ["ZXY"] * 5) is a
    assert kinematics._chain_plan(np.array([-1, 0, 1, 2, 0]), ("ZXY",) * 5) is not a
    assert kinematics._chain_plan(parents, ("ZXY",) * 4 + ("XYZ",)) is not a
    # joints by level (roots, then [1, 4], then [2, 3]), each level a slice; parents as rows
    assert a.joint_order.tolist() == [0, 1, 4, 2, 3]
    assert [(s, e, par.tolist()) for s, e, par in a.pos_levels] == [(1, 3, [0, 0]), (3, 5, [1, 1])]
    assert a.inner_order.tolist() == [0, 1] and [(s, e, p.tolist()) for s, e, p in a.rot_levels] == [(1, 2, [0])]
    assert a.inner.tolist() == [True, True, False, False, False]
