"""The player's two editing methods (the key-frame editor's contract): ``set_clip_positions``
and ``highlight_joint``. Expected positions are the input arrays themselves (a single Y-up
clip in metres is drawn unmoved)."""
from __future__ import annotations

import numpy as np
import pytest
from browser.synthetic import FakeMotion, walking_figure
from viz.test_player import bone_tips, joint_world

from workbench.errors import MotionError
from workbench.viz.player import play


def sphere_centres(player, clip: int = 0) -> np.ndarray:
    """Where the clip's keyframe tracks put its drawn joints at the slider's frame."""
    return joint_world(player, clip)


def bone_ends(player, clip: int = 0) -> np.ndarray:
    """``(B, 2, 3)`` parent end (the parent joint's sphere, where the tube hangs) and far end."""
    children = player.bone_children[clip]
    drawn = player.drawn_joints[clip].tolist()
    joints = joint_world(player, clip)
    parents = np.array([joints[drawn.index(j)] for j in p_parents(children)])
    return np.stack([parents, bone_tips(player, clip)], axis=1)


def test_set_clip_positions_redraws_the_current_frame_and_resizes_the_timeline():
    walk = walking_figure(60, 30.0)
    p = play(FakeMotion(walk))
    p.set_frame(10)
    raised = walking_figure(40, 30.0) + np.array([0.0, 0.3, 0.0])   # fewer frames, 30 cm higher
    p.set_clip_positions(0, raised)
    assert p.slider.max == 39 and p.play.max == 39 and p.slider.value == 10
    np.testing.assert_allclose(sphere_centres(p), raised[10][p.drawn_joints[0]], atol=1e-5)
    children = p.bone_children[0]
    np.testing.assert_allclose(bone_ends(p)[:, 1], raised[10][children], atol=1e-4)
    np.testing.assert_allclose(bone_ends(p)[:, 0], raised[10][p_parents(children)], atol=1e-4)
    # past the new end: the slider moves to the last frame and shows it
    p.set_frame(39)
    p.set_clip_positions(0, raised[:20])
    assert p.slider.value == 19 and p.slider.max == 19
    np.testing.assert_allclose(sphere_centres(p), raised[19][p.drawn_joints[0]], atol=1e-5)
    # longer again: the timeline grows
    p.set_clip_positions(0, walk)
    assert p.slider.max == 59
    p.set_frame(50)
    np.testing.assert_allclose(sphere_centres(p), walk[50][p.drawn_joints[0]], atol=1e-5)


def p_parents(children: np.ndarray) -> np.ndarray:
    from browser.synthetic import WALKER_PARENTS

    return WALKER_PARENTS[children]


def test_set_clip_positions_of_the_second_clip_keeps_its_offset():
    walk = walking_figure(30, 30.0)
    p = play(FakeMotion(walk), FakeMotion(walk))
    offset = p.offsets[1]
    moved = walk * np.array([1.0, 0.9, 1.0])
    p.set_clip_positions(1, moved)
    np.testing.assert_allclose(sphere_centres(p, 1), moved[0][p.drawn_joints[1]] + offset, atol=1e-5)
    np.testing.assert_allclose(sphere_centres(p, 0), walk[0][p.drawn_joints[0]] + p.offsets[0], atol=1e-5)


def test_set_clip_positions_rejects_another_joint_count():
    p = play(FakeMotion(walking_figure(10, 30.0)))
    with pytest.raises(MotionError, match="20, 3"):
        p.set_clip_positions(0, np.zeros((10, 19, 3)))


def test_highlight_joint_follows_the_frame_and_clears():
    walk = walking_figure(30, 30.0)
    p = play(FakeMotion(walk))
    marker = p._marker
    def holder():
        held = [o for o in p.joint_objects[0] if marker in o.children]
        assert len(held) <= 1                     # one marker, reused
        return held[0] if held else None
    p.highlight_joint(0, 10)                     # RightElbow
    # the marker is a child of the joint's sphere, so it moves with the joint's track
    assert holder() is p.joint_objects[0][p.drawn_joints[0].tolist().index(10)]
    p.set_frame(12)
    np.testing.assert_allclose(sphere_centres(p)[p.drawn_joints[0].tolist().index(10)], walk[12, 10], atol=1e-5)
    p.set_clip_positions(0, walk + 1.0)
    assert p.highlighted == (0, 10) and holder().name == "c0j10"
    np.testing.assert_allclose(sphere_centres(p)[p.drawn_joints[0].tolist().index(10)], walk[12, 10] + 1.0, atol=1e-5)
    p.highlight_joint(0, 3)
    assert holder().name == "c0j3" and p.highlighted == (0, 3)
    p.highlight_joint(0, None)
    assert holder() is None and p.highlighted is None
