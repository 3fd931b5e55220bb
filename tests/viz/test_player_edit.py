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


def sphere_centres(player, clip: int = 0, i: int | None = None) -> np.ndarray:
    """Where the clip's keyframe tracks put its drawn joints at timeline frame ``i``
    (default the slider's)."""
    return joint_world(player, clip, i)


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


def opened_widgets(monkeypatch, action) -> list:
    """Widgets opened (new browser models) while ``action()`` runs."""
    from ipywidgets import Widget

    opened: list = []
    original = Widget.open
    with monkeypatch.context() as m:
        m.setattr(Widget, "open", lambda self: (opened.append(self), original(self))[1])
        action()
    return opened


def test_an_edit_while_paused_poses_the_objects_and_play_sends_the_tracks(monkeypatch):
    """Paused: set_clip_positions opens no widget (no new clip or action) and puts every
    drawn object where the new frames put it; Play then starts a new action on the new
    tracks, so the browser plays the edited motion."""
    walk = walking_figure(40, 30.0)
    p = play(FakeMotion(walk))
    p.set_frame(7)
    action = p.actions[0]
    raised = walk + np.array([0.0, 0.25, 0.1])
    assert opened_widgets(monkeypatch, lambda: p.set_clip_positions(0, raised)) == []
    assert p.actions[0] is action
    drawn = p.drawn_joints[0]
    centres = np.array([o.position for o in p.joint_objects[0]])
    np.testing.assert_allclose(centres, raised[7][drawn], atol=1e-5)
    # bone tubes: parent joint + R(quaternion) (0, scale_y, 0) reaches the child joint
    from scipy.spatial.transform import Rotation

    for bone, j in zip(p.bone_objects[0], p.bone_children[0]):
        tip = raised[7][p_parents(np.array([j]))[0]] + Rotation.from_quat(bone.quaternion).apply(
            [0.0, bone.scale[1], 0.0])
        np.testing.assert_allclose(tip, raised[7][j], atol=1e-4)
    p.set_frame(20)                                # scrubbing while paused poses the edit too
    np.testing.assert_allclose(np.array([o.position for o in p.joint_objects[0]]), raised[20][drawn], atol=1e-5)
    p.play.playing = True
    assert p.actions[0] is not action and p.actions[0].clip.tracks == tuple(p.tracks[0])
    assert p.actions[0].timeScale == p.timeline_fps
    np.testing.assert_allclose(sphere_centres(p, 0, 20), raised[20][drawn], atol=1e-5)
    p.play.playing = False


def test_a_paused_pose_sends_the_objects_that_moved_and_all_after_a_mixer_ran(monkeypatch):
    """Posing directly sends only objects whose pose changed since the last direct pose;
    once a mixer has run (Play, or a paused draw through the action) every object is sent,
    since the browser's objects are where the old tracks put them."""
    walk = walking_figure(30, 30.0)
    p = play(FakeMotion(walk))
    objects = {id(o) for o in [*p.joint_objects[0], *p.bone_objects[0]]}
    sent: list = []
    original = type(p.joint_objects[0][0]).send_state

    def counting(self, key=None):
        if id(self) in objects:
            sent.append(self.name)
        return original(self, key)

    monkeypatch.setattr(type(p.joint_objects[0][0]), "send_state", counting)
    p.set_clip_positions(0, walk + 0.1)             # the mixer posed the figure: all are sent
    assert set(sent) == {o.name for o in [*p.joint_objects[0], *p.bone_objects[0]]}, sorted(sent)
    sent.clear()
    moved = walk + 0.1
    moved[:, 11] = moved[:, 10] + 1.2 * (moved[:, 11] - moved[:, 10])   # the right hand's bone 20 % longer
    p.set_clip_positions(0, moved)
    assert p._unsent_tracks == {0}
    assert "c0j11" in sent and set(sent) <= {"c0j11", "c0b11"}, sent
    sent.clear()
    p.play.playing = True
    p.play.playing = False                          # no view: the kernel draws the slider's frame
    sent.clear()
    p.set_clip_positions(0, moved)                  # same frames, but the mixer moved the objects
    assert set(sent) == {o.name for o in [*p.joint_objects[0], *p.bone_objects[0]]}, sorted(sent)
