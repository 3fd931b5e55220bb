"""workbench.ops.mirror: left/right mirroring of motions."""
from __future__ import annotations

import numpy as np
from core.test_motion import figure, matrices, random_motion, still  # shared synthetic skeletons

import workbench as wb
from workbench.ops.mirror import mirror_pairs


def test_mirror_pairs():
    assert mirror_pairs(figure().joint_names) == [("LeftArm", "RightArm"), ("LeftHand", "RightHand")]
    assert mirror_pairs(["root", "lhumerus", "rhumerus", "lowerback"]) == [("lhumerus", "rhumerus")]
    assert mirror_pairs(["Hips", "Thigh_L", "Thigh_R"]) == [("Thigh_L", "Thigh_R")]


def test_mirror_left_arm_raise_becomes_right_arm_raise():
    sk = figure()
    euler = np.zeros((1, 6, 3))
    euler[0, 2, 0] = 90.0                        # left arm raised (see test_global_positions_by_hand)
    m = wb.Motion.from_euler(sk, euler, still(sk, 1).translations, 30.0)
    mirrored = wb.mirror(m)
    np.testing.assert_allclose(mirrored.global_positions()[0], [
        [0, 90, 0], [0, 100, 0], [5, 102, 0], [13, 102, 0], [-5, 102, 0], [-5, 110, 0]], atol=1e-12)
    np.testing.assert_allclose(mirrored.euler_angles("RightArm")[0], [-90, 0, 0], atol=1e-12)
    np.testing.assert_allclose(mirrored.euler_angles("LeftArm")[0], [0, 0, 0], atol=1e-12)


def test_mirror_reflects_positions_and_twice_is_identity():
    sk = figure()
    m = random_motion(sk, 8, seed=7)
    mirrored = wb.mirror(m)
    swap = [0, 1, 4, 5, 2, 3]
    reflected = m.global_positions() * [-1, 1, 1]
    np.testing.assert_allclose(mirrored.global_positions()[:, swap], reflected, atol=1e-9)
    twice = wb.mirror(mirrored)
    np.testing.assert_allclose(matrices(twice.rotations), m.local_matrices(), atol=1e-12)
    np.testing.assert_allclose(twice.translations, m.translations, atol=1e-12)
    np.testing.assert_allclose(twice.global_positions(), m.global_positions(), atol=1e-9)
    # Mirroring across Z (a skeleton facing X) works the same way.
    side = wb.Skeleton(sk.joint_names, sk.parents, sk.offsets[:, [2, 1, 0]], sk.channels)
    m_side = wb.Motion(side, m.rotations, m.translations[..., [2, 1, 0]], m.fps)
    np.testing.assert_allclose(wb.mirror(m_side, axis="z").global_positions()[:, swap],
                               m_side.global_positions() * [1, 1, -1], atol=1e-9)
