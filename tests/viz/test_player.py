"""Python-side tests of the 3D player (no browser): structure, units, layout, colours, timing,
what the three.js tracks pose at each frame, and the contract the editor and rater rely on."""
from __future__ import annotations

import time

import ipywidgets as widgets
import numpy as np
import pytest
import pythreejs as three
from _projection import project
from browser.synthetic import WALKER_JOINTS, WALKER_PARENTS, FakeMotion, walking_figure
from scipy.spatial.transform import Rotation

from workbench.core.body import BodyMap
from workbench.viz.player import (
    COLORS,
    HIGHLIGHT_COLOR,
    MAX_TICK_HZ,
    Player,
    body_parts,
    bone_transforms,
    drawn_parts,
    fit_distance,
    joint_side,
    look_at_quaternion,
    play,
    playback_timing,
    side_by_side_offsets,
    sphere_mesh,
    timeline,
    to_y_up,
    travel_axis,
    tube_mesh,
)

# The walker's joints renamed to the MotionBuilder/CMU-BVH convention, so that a body map
# (roles, unit, up) can be inferred from the names as for a real BVH file.
MB_NAMES = [
    "Hips", "Spine", "Spine1", "Neck", "Head", "HeadTop_End",
    "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
]
WALKER_ROLES = {
    "root": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    "l_shoulder": "LeftShoulder", "l_elbow": "LeftElbow", "l_wrist": "LeftWrist",
    "r_shoulder": "RightShoulder", "r_elbow": "RightElbow", "r_wrist": "RightWrist",
    "l_hip": "LeftHip", "l_knee": "LeftKnee", "l_ankle": "LeftAnkle", "l_toes": "LeftToes",
    "r_hip": "RightHip", "r_knee": "RightKnee", "r_ankle": "RightAnkle", "r_toes": "RightToes",
}
WALKER_MAP = BodyMap(WALKER_ROLES, "y", 1.0, name="walker")


def joint_world(p: Player, c: int = 0, i: int | None = None) -> np.ndarray:
    """``(K, 3)`` where the tracks put clip ``c``'s drawn joints at timeline frame ``i``
    (default: the slider's)."""
    i = p.slider.value if i is None else i
    values = p.track_values(c, i)
    return np.array([values[f"c{c}j{j}.position"] for j in p.drawn_joints[c]], dtype=np.float64)


def bone_tips(p: Player, c: int = 0, i: int | None = None) -> np.ndarray:
    """``(B, 3)`` where each bone tube's far end (local (0, 1, 0)) lands at frame ``i``:
    parent joint + R(quaternion) (0, scale_y, 0), as three.js composes a child's matrix."""
    i = p.slider.value if i is None else i
    values = p.track_values(c, i)
    parents = p._clips[c].parents
    tips = []
    for b, j in enumerate(p.bone_children[c]):
        q = values[f"c{c}b{j}.quaternion"]
        scale = values.get(f"c{c}b{j}.scale", np.asarray(p.bone_objects[c][b].scale))
        base = values[f"c{c}j{parents[j]}.position"]
        tips.append(base + Rotation.from_quat(q).apply([0.0, float(scale[1]), 0.0]))
    return np.array(tips)


def y_to_z_up(p: np.ndarray) -> np.ndarray:
    """Inverse of the player's Z-up -> Y-up turn: (x, y, z) -> (x, -z, y)."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


@pytest.fixture(scope="module")
def walk() -> np.ndarray:
    return walking_figure(60, 30.0)


def test_widget_structure_and_tooltips(walk):
    p = play(FakeMotion(walk))
    assert isinstance(p, Player) and isinstance(p, widgets.VBox)
    renderer, controls, readout = p.children
    assert renderer is p.renderer and isinstance(renderer, three.Renderer)
    assert controls.children == (p.play, p.slider, p.follow, p.view_button) and readout is p.time_label
    assert isinstance(p.play, widgets.Play) and isinstance(p.slider, widgets.IntSlider)
    for control in (p.play, p.slider, p.follow, p.view_button):
        assert control.tooltip and len(control.tooltip) > 10
    assert p.play_link.source == (p.play, "value") and p.play_link.target == (p.slider, "value")
    assert renderer.scene is p.scene and renderer.camera is p.camera
    # one sphere per drawn joint, one tube per bone hung under its parent joint's sphere
    assert len(p.joint_objects[0]) == 20 and len(p.bone_objects[0]) == 19
    by_name = {o.name: o for o in p.joint_objects[0]}
    for b, j in enumerate(p.bone_children[0]):
        assert p.bone_objects[0][b] in by_name[f"c0j{WALKER_PARENTS[j]}"].children
    assert set(p.joint_objects[0]) <= set(p.scene.children)
    # an action per clip, each on a mixer of its own rooted at the scene, stopped in time while paused
    assert p.mixer.rootObject is p.scene
    assert p.actions[0].clip is p.animation_clips[0] and p.actions[0].timeScale == 0.0
    assert {t.name for t in p.animation_clips[0].tracks} == {t.name for t in p.tracks[0]}
    grids = [c for c in p.scene.children if isinstance(c, three.GridHelper)]
    assert len(grids) == 1 and grids[0].position[1] == pytest.approx(float(walk[..., 1].min()), abs=1e-6)
    assert not [c for c in p.scene.children if isinstance(c, three.Sprite)]


def test_tracks_pose_every_joint_and_bone_at_its_frame(walk):
    p = play(FakeMotion(walk))
    children = np.flatnonzero(WALKER_PARENTS >= 0)
    for i in (0, 17, 59):
        p.set_frame(i)
        assert p.slider.value == i and p.shown_frames == [i]
        np.testing.assert_allclose(joint_world(p), walk[i], atol=1e-6)
        # every tube ends at its child joint
        np.testing.assert_allclose(bone_tips(p), walk[i, children], atol=1e-5)
    # discrete keys at the clip's frames: between keys nothing is blended
    track = p.tracks[0][0]
    assert track.interpolation == "InterpolateDiscrete"
    np.testing.assert_array_equal(track.times, np.arange(60, dtype=np.float32))
    assert p.actions[0].time == 59.0
    p.slider.value = 42  # the frontend moving the slider does the same
    assert p.actions[0].time == 42.0 and p.time_label.value == "t 1.40 s · frame 42 / 59"
    with pytest.raises(IndexError, match="frame 60 out of range 0..59"):
        p.set_frame(60)


def test_z_up_input_is_shown_y_up(walk):
    p = play(positions=y_to_z_up(walk), parents=WALKER_PARENTS, fps=30.0, up="z")
    # (x, y, z) -> (x, -z, y) -> (x, y, z): both turns only swap and negate, so exact.
    np.testing.assert_array_equal(p.positions[0], walk.astype(np.float32))
    np.testing.assert_array_equal(to_y_up(np.array([[1.0, 2.0, 3.0]]), "z"), [[1.0, 3.0, -2.0]])
    np.testing.assert_array_equal(to_y_up(np.array([[1.0, 2.0, 3.0]]), "Y"), [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(to_y_up(np.array([[1.0, 2.0, 3.0]]), "x"), [[-2.0, 1.0, 3.0]])


def test_unit_scale_overrides(walk):
    p = play(positions=walk * 100.0, parents=WALKER_PARENTS, fps=30.0, unit_scale=0.01)
    np.testing.assert_allclose(joint_world(p), walk[0], atol=1e-5)
    assert p.unit_scales == [0.01]


def standing_height(positions: np.ndarray) -> float:
    """Independent measure: median over frames of head-top height above the lowest toe, metres."""
    return float(np.median(positions[:, 5, 1] - positions[:, [15, 19], 1].min(axis=1)))


def test_two_sources_in_other_units_and_axes_stand_at_the_same_height(walk):
    metres = FakeMotion(walk, joint_names=MB_NAMES, source="a_m.bvh")
    centimetres_z_up = FakeMotion(y_to_z_up(walk) * 100.0, joint_names=MB_NAMES, source="b_cm.bvh")
    p = play(metres, centimetres_z_up)
    assert p.unit_scales == [1.0, 0.01] and p.ups == ["y", "z"]      # inferred from femur and head
    expected = standing_height(walk[::5])
    for c in (0, 1):
        shown = np.stack([joint_world(p, c, i) for i in range(0, 60, 5)])
        assert standing_height(shown) == pytest.approx(expected, rel=1e-4)
    # without a fitting body map the clip is shown as given
    raw = play(positions=walk * 100.0, parents=WALKER_PARENTS, fps=30.0)
    assert raw.body_maps == [None] and raw.unit_scales == [1.0]


def test_side_by_side_figures_never_overlap(walk):
    towards = walk.copy()
    towards[..., 0] = 3.0 - walk[..., 0]                 # walking along -X into the other's path
    p = play(FakeMotion(walk, source="a.bvh"), FakeMotion(towards, source="b.bvh"))
    boxes = []
    for c in (0, 1):
        x = np.stack([joint_world(p, c, i)[:, 0] for i in range(len(p.frame_map))])
        boxes.append((x.min(), x.max()))
    (a_lo, a_hi), (b_lo, b_hi) = boxes
    assert a_hi < b_lo, f"clip boxes overlap over the clip: {boxes}"
    assert b_lo - a_hi == pytest.approx(0.5 * p.figure_height, abs=1e-4)
    # the camera sees every joint of both clips at every frame
    rotation = Rotation.from_quat(p.camera.quaternion)
    for c in (0, 1):
        pts = np.concatenate([joint_world(p, c, i) for i in range(len(p.frame_map))])
        rel = rotation.inv().apply(pts - np.array(p.camera.position))
        depth = -rel[:, 2]
        tan_v = np.tan(np.radians(p.camera.fov) / 2)
        assert np.all(np.abs(rel[:, 1]) / depth < tan_v) and np.all(np.abs(rel[:, 0]) / depth < tan_v * 640 / 400)


def test_several_clips_share_one_timeline_and_read_out_each_frame(walk):
    fast = walking_figure(240, 120.0)
    p = play(FakeMotion(walk, source="/data/walk_a.bvh"), positions=fast, parents=WALKER_PARENTS, fps=120.0,
             unit_scale=[1.0, 1.0])
    assert p.labels == ["walk_a", "clip 1"]
    assert p.timeline_fps == 120.0 and (p.play.step, p.play.interval) == (24, 200)
    assert p.slider.max == 239 and p.frame_map.shape == (240, 2)
    p.set_frame(100)
    assert p.shown_frames == [25, 100]
    assert p.time_label.value == "t 0.83 s · walk_a 25 / 59 · clip 1 100 / 239"
    # the 30 fps clip's keys sit every 4 timeline frames: frame 101..103 still show its frame 25
    for i in (100, 103):
        np.testing.assert_allclose(joint_world(p, 0, i) - p.offsets[0], walk[25], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 0, 104) - p.offsets[0], walk[26], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 1, 100) - p.offsets[1], fast[100], atol=1e-5)


def test_labels_move_with_their_figure(walk):
    p = play(FakeMotion(walk), labels=["walker"])
    sprite = p.label_sprites[0]
    assert sprite.material.map.string == "walker"
    for i in (0, 30, 59):
        at = p.track_values(0, i)["c0label.position"]
        np.testing.assert_allclose(at[[0, 2]], walk[i].mean(axis=0)[[0, 2]], atol=1e-5)   # over the figure
        assert at[1] > walk[i, :, 1].max()                                                   # above its head
    assert p.track_values(0, 59)["c0label.position"][0] - p.track_values(0, 0)["c0label.position"][0] > 1.5


def material_hex(mesh: three.Mesh) -> str:
    return mesh.material.color.lower()


def test_colours_by_side_and_partial_figure(walk):
    p = play(FakeMotion(walk), body_map=WALKER_MAP)
    expected = {}
    for name in WALKER_JOINTS:                       # from the names, independently of body_parts
        side = "left" if name.startswith("Left") else "right" if name.startswith("Right") else None
        limb = "arm" if any(k in name for k in ("Shoulder", "Elbow", "Wrist")) else "leg"
        expected[name] = COLORS[f"{side} {limb}"] if side else COLORS["trunk"]
    for obj in p.joint_objects[0]:
        j = int(obj.name.split("j")[1])
        assert material_hex(obj) == expected[WALKER_JOINTS[j]].lower(), WALKER_JOINTS[j]
    for b, j in enumerate(p.bone_children[0]):       # a bone takes its child joint's colour
        assert material_hex(p.bone_objects[0][b]) == expected[WALKER_JOINTS[j]].lower()
    assert len({COLORS[k] for k in ("left arm", "left leg", "right arm", "right leg", "trunk")}) == 5
    # no body map: sides from the names only
    plain = play(positions=walk, parents=WALKER_PARENTS, fps=30.0)
    assert {material_hex(o) for o in plain.joint_objects[0]} == {COLORS["trunk"].lower()}


def test_body_parts_follow_the_branches_leaving_the_trunk():
    # root 0 - spine 1 - head 2; clavicle 3 - shoulder 4 - hand 5 - finger 6 off the spine;
    # hip 7 - knee 8 off the root; a prop 9 on the root
    parents = np.array([-1, 0, 1, 1, 3, 4, 5, 0, 7, 0])
    roles = {"head": 2, "l_shoulder": 4, "r_shoulder": 4, "l_hip": 7, "r_hip": 7}
    names = ["root", "spine", "head", "Lclav", "Lsh", "Lhand", "Lfinger", "Lhip", "Lknee", "RightProp"]
    parts = body_parts(parents, roles, names)
    assert parts[:3] == ["trunk"] * 3
    assert parts[3:7] == ["right arm"] * 4      # r_ roles given last win on the shared joints
    assert parts[7:9] == ["right leg"] * 2
    assert parts[9] == "right"                   # no role places it: its name's side


def test_set_clip_positions_replaces_frames_fast(walk):
    other = walking_figure(90, 30.0)
    p = play(FakeMotion(walk, source="a.bvh"), FakeMotion(other, source="b.bvh"))
    p.highlight_joint(0, 7)
    p.set_frame(20)
    before_other = joint_world(p, 1, 20)
    longer = walking_figure(120, 30.0) + [0.0, 0.1, 0.0]   # F differs, raised 10 cm
    p.set_clip_positions(0, longer)
    assert p.slider.max == 119 and p.play.max == 119 and p.slider.value == 20
    np.testing.assert_allclose(joint_world(p, 0, 20) - p.offsets[0], longer[20], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 0, 119) - p.offsets[0], longer[119], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 1, 20), before_other, atol=0)     # the other clip untouched
    assert p.highlighted == (0, 7)
    assert p.actions[0].clip.tracks == tuple(p.tracks[0])
    # kernel time for 120 frames of a 25-joint figure (the contract says ~30 ms)
    big = np.concatenate([longer, longer[:, 15:20] + [0.0, 0.0, 0.3]], axis=1)
    parents = np.concatenate([WALKER_PARENTS, [15, 20, 21, 22, 23]])
    q = play(positions=big, parents=parents, fps=30.0)
    q.set_clip_positions(0, big)
    started = time.perf_counter()
    for _ in range(5):
        q.set_clip_positions(0, big)
    ms = (time.perf_counter() - started) / 5 * 1000
    print(f"set_clip_positions 120 frames x 25 joints: {ms:.1f} ms")
    assert ms < 150
    with pytest.raises(ValueError, match=r"shape \(frames, 20, 3\)"):
        p.set_clip_positions(0, longer[:, :5])
    with pytest.raises(IndexError, match="clip 2 out of range"):
        p.set_clip_positions(2, longer)


def test_highlight_joint_marks_one_joint_and_clears(walk):
    p = play(FakeMotion(walk, source="a.bvh"), FakeMotion(walk, source="b.bvh"))
    marker = p._marker
    assert marker.material.color.lower() == HIGHLIGHT_COLOR.lower()
    assert marker.geometry.attributes["position"].array.max() > p._sphere_geometry.attributes["position"].array.max()
    p.highlight_joint(1, 7)
    holders = [o for objs in p.joint_objects for o in objs if marker in o.children]
    assert [o.name for o in holders] == ["c1j7"] and p.highlighted == (1, 7)
    p.highlight_joint(0, 3)                     # moves, never two marks
    holders = [o for objs in p.joint_objects for o in objs if marker in o.children]
    assert [o.name for o in holders] == ["c0j3"]
    p.highlight_joint(0, None)
    assert not [o for objs in p.joint_objects for o in objs if marker in o.children] and p.highlighted is None
    with pytest.raises(IndexError, match="joint out of range 0..19"):
        p.highlight_joint(0, 20)


def test_follow_root_camera_moves_with_the_root(walk):
    p = play(FakeMotion(walk), follow_root=True)
    assert p.follow.value is True
    eyes = np.asarray(p.camera_track.values).reshape(-1, 3)
    root = walk[:, 0]
    np.testing.assert_allclose(eyes[:, [0, 2]] - eyes[0, [0, 2]], (walk.mean(axis=1) - walk[0].mean(axis=0))[:, [0, 2]],
                               atol=1e-5)
    assert np.ptp(eyes[:, 1]) == 0.0 and np.ptp(root[:, 0]) > 1.0
    assert p.camera_action in p._live_actions()
    p.follow.value = False
    assert p.camera_action not in p._live_actions()
    np.testing.assert_allclose(p.camera.position, p.eye)


def test_slider_and_play_ranges(walk):
    p = play(positions=walk, parents=WALKER_PARENTS, fps=30.0)
    assert (p.slider.min, p.slider.max) == (0, 59)
    assert (p.play.min, p.play.max) == (0, 59)
    assert (p.play.interval, p.play.step) == (200, 6)


@pytest.mark.parametrize(
    "fps, step, interval", [(30.0, 1, 33), (25.0, 1, 40), (24.0, 1, 42), (60.0, 2, 33), (100.0, 3, 30), (120.0, 4, 33)]
)
def test_playback_timing_at_30_ticks_a_second(fps, step, interval):
    assert playback_timing(fps, max_tick_hz=30.0) == (step, interval)


@pytest.mark.parametrize(
    "fps, step, interval",
    [(30.0, 6, 200), (25.0, 5, 200), (24.0, 5, 208), (60.0, 12, 200), (100.0, 20, 200), (120.0, 24, 200),
     (4.0, 1, 250)],
)
def test_play_interval_from_fps(walk, fps, step, interval):
    # Play ticks the slider (the readout) 5 times a second; the pose runs on the browser's clock
    assert MAX_TICK_HZ == 5.0
    assert playback_timing(fps) == (step, interval)
    p = play(positions=walk, parents=WALKER_PARENTS, fps=fps)
    assert (p.play.step, p.play.interval) == (step, interval)
    assert p.timeline_fps == fps


@pytest.mark.parametrize(
    "name, side",
    [
        ("LeftUpLeg", "left"), ("Shoulder_L", "left"), ("lhumerus", "left"), ("LHipJoint", "left"),
        ("l_hip", "left"), ("RightToeBase", "right"), ("rfemur", "right"), ("Hand_R", "right"),
        ("lowerback", "center"), ("Root", "center"), ("Hips", "center"), ("joint_Root", "center"),
    ],
)
def test_joint_side(name, side):
    assert joint_side(name) == side


def test_camera_sees_every_frame(walk):
    p = play(FakeMotion(walk), width=500, height=300)
    eye = np.array(p.camera.position)
    rotation = Rotation.from_quat(p.camera.quaternion)
    # Camera looks at the box centre: its -Z axis points from the eye to the target.
    forward = rotation.apply([0.0, 0.0, -1.0])
    np.testing.assert_allclose(forward, (p.target - eye) / np.linalg.norm(p.target - eye), atol=1e-9)
    assert p.controls.target == pytest.approx(tuple(p.target))
    # Every joint of every frame projects inside the view.
    rel = rotation.inv().apply(walk.reshape(-1, 3) - eye)
    depth = -rel[:, 2]
    tan_v = np.tan(np.radians(p.camera.fov) / 2)
    assert np.all(depth > p.camera.near)
    assert np.all(np.abs(rel[:, 1]) / depth < tan_v)
    assert np.all(np.abs(rel[:, 0]) / depth < tan_v * 500 / 300)


def test_bone_transforms_known_cases():
    positions = np.array([[[0, 0, 0], [0, 0, 2], [0, -1, 0], [0, 0, 0], [3, 0, 0]]], dtype=float)
    parents = np.array([-1, 0, 0, 0, 0])
    children, mid, quat, length = bone_transforms(positions, parents)
    assert children.tolist() == [1, 2, 3, 4]
    np.testing.assert_array_equal(length[0], [2.0, 1.0, 0.0, 3.0])
    np.testing.assert_array_equal(mid[0], [[0, 0, 1], [0, -0.5, 0], [0, 0, 0], [1.5, 0, 0]])
    s = np.float32(np.sqrt(0.5))
    np.testing.assert_allclose(quat[0, 0], [s, 0, 0, s], atol=1e-7)  # +90 deg about X: Y -> Z
    np.testing.assert_allclose(quat[0, 1], [1, 0, 0, 0], atol=1e-7)  # 180 deg about X: Y -> -Y
    np.testing.assert_allclose(quat[0, 2], [0, 0, 0, 1], atol=1e-7)  # zero length: identity
    np.testing.assert_allclose(quat[0, 3], [0, 0, -s, s], atol=1e-7)  # -90 deg about Z: Y -> X
    assert mid.dtype == quat.dtype == length.dtype == np.float32


def test_timeline_mapping():
    fps, frame_map = timeline([3, 5], [10.0, 20.0])
    assert fps == 20.0
    np.testing.assert_array_equal(frame_map, [[0, 0], [0, 1], [1, 2], [1, 3], [2, 4]])
    # 25 fps clip of 50 frames against 30 fps: its last frame (1.96 s) is reached at tick 59.
    fps, frame_map = timeline([50, 10], [25.0, 30.0])
    assert fps == 30.0 and frame_map.shape == (60, 2)
    assert frame_map[-1].tolist() == [49, 9] and frame_map[58, 0] == 48
    np.testing.assert_array_equal(timeline([7], [30.0])[1][:, 0], np.arange(7))


def test_side_by_side_offsets():
    a = np.array([[[0.0, 0, 0], [1.0, 2, 3]]])
    b = np.array([[[5.0, 1, 1]], [[7.0, 1, 1]]])
    offsets = side_by_side_offsets([a, b], gap=0.5)
    np.testing.assert_array_equal(offsets, [[-1.75, 0, 0], [-5.25, 0, 0]])
    np.testing.assert_array_equal(side_by_side_offsets([a], gap=0.5), [[0, 0, 0]])


def test_side_by_side_offsets_along_an_axis():
    a = np.array([[[0.0, 0, 0], [1.0, 2, 3]]])
    b = np.array([[[1.0, 1, 5]], [[1.0, 1, 7]]])
    # along +Z: a spans z 0..3, b 5..7; 0.5 apart and centred: a at -2.75..0.25, b at 0.75..2.75
    offsets = side_by_side_offsets([a, b], gap=0.5, axis=(0.0, 0.0, 1.0))
    np.testing.assert_array_equal(offsets, [[0, 0, -2.75], [0, 0, -4.25]])


def test_travel_axis():
    walk = walking_figure(60, 30.0)                         # along +X at 1.2 m/s
    along_z = walk[..., [2, 1, 0]]                          # the same walk along +Z
    backwards = walk * [-1.0, 1.0, 1.0]                     # along -X
    still = np.repeat(walk[:1], 60, axis=0)
    np.testing.assert_allclose(travel_axis([walk]), [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(travel_axis([along_z]), [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(travel_axis([backwards]), [-1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(travel_axis([still, along_z]), [0, 0, 1], atol=1e-9)   # the walk decides
    np.testing.assert_array_equal(travel_axis([still]), [1, 0, 0])
    diagonal = walk @ Rotation.from_euler("y", -45, degrees=True).as_matrix().T
    np.testing.assert_allclose(travel_axis([diagonal]), [np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-9)


def test_a_walk_away_from_the_camera_is_seen_from_the_side_beside_the_other_figure():
    # A walk along +Z (toward a camera in front) beside a figure standing still: the camera
    # turns to see the walk cross the view, and the two figures never overlap on screen.
    walk = walking_figure(120, 30.0)[..., [2, 1, 0]]
    still = np.repeat(walking_figure(1, 30.0), 120, axis=0)
    p = play(FakeMotion(walk), FakeMotion(still))
    np.testing.assert_allclose(p.travel_axis, [0, 0, 1], atol=1e-9)
    root = project(p, p.positions[0][[0, -1], 0])
    assert abs(root[1, 0] - root[0, 0]) > 200 and abs(root[1, 1] - root[0, 1]) < 60   # across, not into, the view
    boxes = [project(p, p.positions[c].reshape(-1, 3)) for c in range(2)]
    assert boxes[0][:, 0].max() < boxes[1][:, 0].min()       # the walk's whole path left of the other figure
    for c in range(2):                                        # both fit the canvas
        assert (boxes[c] >= 0).all() and (boxes[c][:, 0] <= 640).all() and (boxes[c][:, 1] <= 400).all()


def test_look_at_and_fit_distance():
    np.testing.assert_allclose(
        look_at_quaternion(np.array([0, 0, 5.0]), np.zeros(3), np.array([0, 1.0, 0])), [0, 0, 0, 1], atol=1e-12
    )
    s = np.sqrt(0.5)
    np.testing.assert_allclose(
        look_at_quaternion(np.array([5.0, 0, 0]), np.zeros(3), np.array([0, 1.0, 0])), [0, s, 0, s], atol=1e-12
    )
    square = np.array([[x, y, 0.0] for x in (-1, 1) for y in (-1, 1)])
    # 90 deg field of view: tan(45 deg) = 1, so a unit half-width needs distance 1 (+1 if nearer).
    assert fit_distance(square, np.zeros(3), np.array([0, 0, 1.0]), 90.0, 1.0, margin=1.0) == pytest.approx(1.0)
    assert fit_distance(square + [0, 0, 1], np.zeros(3), np.array([0, 0, 1.0]), 90.0, 1.0, margin=1.0) == pytest.approx(
        2.0
    )
    assert fit_distance(square * [2, 1, 1], np.zeros(3), np.array([0, 0, 1.0]), 90.0, 2.0, margin=1.0) == pytest.approx(
        1.0
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(positions=np.zeros((5, 3)), parents=np.array([-1, 0, 1]), fps=30), r"shape \(frames, joints, 3\)"),
        (
            dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0]), fps=30),
            r"parents must be an integer array of shape \(3,\)",
        ),
        (dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 2]), fps=30), r"parents\[2\] = 2"),
        (dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1]), fps=0), "fps must be > 0"),
        (dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1])), "needs parents= and fps="),
        (dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1]), fps=30, up="w"),
         "up must be 'x', 'y' or 'z'"),
        (
            dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1]), fps=30, unit_scale=-1),
            "unit_scale must be > 0",
        ),
        (
            dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1]), fps=30, labels=["a", "b"]),
            "2 labels for 1 clips",
        ),
        (dict(), "nothing to show"),
    ],
)
def test_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        play(**kwargs)


def test_bad_input_names_the_frame_and_argument(walk):
    bad = walk.copy()
    bad[7, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"positions\[0\]: positions contain NaN/inf \(first at frame 7\)"):
        play(positions=bad, parents=WALKER_PARENTS, fps=30)
    with pytest.raises(TypeError, match="argument 0 is a ndarray"):
        play(walk)
    with pytest.raises(ValueError, match="only apply to positions= arrays"):
        play(FakeMotion(walk), fps=60)
    with pytest.raises(ValueError, match="motion 0: 3 joint_names for 20 joints"):
        play(FakeMotion(walk, joint_names=["a", "b", "c"]))


def outward_faces(vertices: np.ndarray, faces: np.ndarray, outward: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[faces[:, k]].astype(np.float64) for k in range(3))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), outward) > 0


def test_sphere_template():
    vertices, faces = sphere_mesh(0.5, width_segments=10, height_segments=6)
    assert vertices.shape == (52, 3) and faces.shape == (100, 3)
    np.testing.assert_allclose(np.linalg.norm(vertices, axis=1), 0.5, rtol=1e-6)
    np.testing.assert_allclose(vertices.mean(axis=0), 0.0, atol=1e-7)  # centred: mean = centre
    assert np.all(outward_faces(vertices, faces, vertices[faces].mean(axis=1)))
    # Closed surface: every edge is shared by exactly two faces.
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    assert np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2)


def test_tube_template():
    vertices, normals, faces = tube_mesh(0.1, radial_segments=8)
    assert vertices.shape == normals.shape == (16, 3) and faces.shape == (16, 3)
    np.testing.assert_array_equal(vertices[:8, 1], -0.5)
    np.testing.assert_array_equal(vertices[8:, 1], 0.5)
    np.testing.assert_allclose(np.hypot(vertices[:, 0], vertices[:, 2]), 0.1, rtol=1e-6)
    np.testing.assert_allclose(normals, vertices * [10, 0, 10], atol=1e-6)
    assert np.all(outward_faces(vertices, faces, vertices[faces].mean(axis=1) * [1, 0, 1]))


def test_camera_is_pointed_again_when_a_view_appears(walk):
    p = play(FakeMotion(walk))
    calls = []
    p.camera.exec_three_obj_method = lambda name, *args: calls.append((name, args))
    assert p.renderer._view_count == 0  # view tracking on
    p.renderer._view_count = 1  # what the frontend reports when the renderer is displayed
    assert calls == [("lookAt", (tuple(p.target.tolist()),))]
    p.renderer._view_count = 0  # view closed: nothing to point
    assert len(calls) == 1


def with_ground_root(walk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walker 5 m away under an extra root joint fixed at the world origin (as Bandai's
    ``joint_Root``): joint 0 is the origin, joint 1 the hips, the rest follow."""
    positions = np.concatenate([np.zeros((len(walk), 1, 3)), walk + [5.0, 0.0, 5.0]], axis=1)
    parents = np.concatenate([[-1], np.where(WALKER_PARENTS >= 0, WALKER_PARENTS + 1, 0)])
    return positions, parents


def test_drawn_parts_drop_non_rigid_bones(walk):
    positions, parents = with_ground_root(walk)
    bones, joints = drawn_parts(positions, parents, tolerance=0.17)
    # The origin -> hips "bone" stretches as the walker moves: neither it nor the origin joint.
    assert bones.tolist() == list(range(2, 21)) and joints.tolist() == list(range(1, 21))
    # Without a bone, a joint is drawn; a walker alone keeps everything.
    assert drawn_parts(np.zeros((3, 1, 3)), np.array([-1]), 0.1)[1].tolist() == [0]
    bones, joints = drawn_parts(walk, WALKER_PARENTS, 0.17)
    assert bones.tolist() == list(range(1, 20)) and joints.tolist() == list(range(20))


def test_drawn_parts_drop_the_ground_reference_above_the_body_root(walk):
    # Standing still, the origin -> hips "bone" keeps its length (Bandai's joint_Root under a
    # figure that does not walk away): only the body map's root says it is no body segment.
    positions, parents = with_ground_root(np.repeat(walk[:1], 5, axis=0))
    bones, joints = drawn_parts(positions, parents, tolerance=0.17)
    assert 1 in bones.tolist() and 0 in joints.tolist()          # by rigidity alone: drawn
    bones, joints = drawn_parts(positions, parents, tolerance=0.17, body_root=1)
    assert bones.tolist() == list(range(2, 21)) and joints.tolist() == list(range(1, 21))


def test_bone_transforms_of_chosen_bones():
    positions = np.array([[[0, 0, 0], [0, 2, 0], [0, 2, 3]]], dtype=float)
    children, mid, quat, length = bone_transforms(positions, np.array([-1, 0, 1]), np.array([2]))
    assert children.tolist() == [2]
    np.testing.assert_array_equal(mid[0], [[0, 2, 1.5]])
    np.testing.assert_array_equal(length[0], [3.0])



def test_view_button_frames_the_figures_where_they_are_now(walk):
    p = play(FakeMotion(walk))
    moved = walk + [6.0, 0.0, 0.0]                        # the editor copied a pose 6 m away
    p.set_clip_positions(0, moved)
    outside = project(p, p.positions[0].reshape(-1, 3))
    assert outside[:, 0].max() > 640                     # off the canvas: the old framing
    p.view_button.click()
    inside = project(p, p.positions[0].reshape(-1, 3))
    assert (inside >= 0).all() and (inside[:, 0] <= 640).all() and (inside[:, 1] <= 400).all()
    np.testing.assert_allclose(p.camera.position, p.eye)
