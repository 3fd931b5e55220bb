"""Python-side tests of the 3D player (no browser): structure, timing, exact object placement."""
from __future__ import annotations

import ipywidgets as widgets
import numpy as np
import pytest
import pythreejs as three
from browser.synthetic import WALKER_JOINTS, WALKER_PARENTS, FakeMotion, walking_figure
from scipy.spatial.transform import Rotation

from workbench.viz.player import (
    CENTER_COLOR,
    LEFT_COLOR,
    RIGHT_COLOR,
    Player,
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
    tube_mesh,
)


def joint_vertices(player: Player, clip: int = 0) -> np.ndarray:
    """The joint-sphere vertex array last sent to the browser."""
    return player.joint_mesh[clip].geometry.attributes["position"].array


def joint_positions(player: Player, clip: int = 0) -> np.ndarray:
    """Centres of the drawn joint spheres, ``(J, 3)``."""
    n_joints = len(player.drawn_joints[clip])
    return joint_vertices(player, clip).astype(np.float64).reshape(n_joints, -1, 3).mean(axis=1)


def bone_ends(player: Player, clip: int = 0) -> np.ndarray:
    """Centres of each drawn bone tube's two end rings, ``(B, 2, 3)`` (parent end, child end)."""
    vertices = player.bone_mesh[clip].geometry.attributes["position"].array.astype(np.float64)
    return vertices.reshape(len(player.bone_children[clip]), 2, -1, 3).mean(axis=2)


def hex_rgb(color: str) -> tuple[float, float, float]:
    return tuple(int(color[k:k + 2], 16) / 255 for k in (1, 3, 5))


def y_to_z_up(p: np.ndarray) -> np.ndarray:
    """Inverse of the player's Z-up -> Y-up turn: (x, y, z) -> (x, -z, y)."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


@pytest.fixture(scope="module")
def walk() -> np.ndarray:
    return walking_figure(60, 30.0)


def test_widget_structure(walk):
    p = play(FakeMotion(walk))
    assert isinstance(p, Player) and isinstance(p, widgets.VBox)
    renderer, controls = p.children
    assert renderer is p.renderer and isinstance(renderer, three.Renderer)
    assert controls.children == (p.play, p.slider, p.time_label)
    assert isinstance(p.play, widgets.Play) and isinstance(p.slider, widgets.IntSlider)
    assert p.play_link.source == (p.play, "value") and p.play_link.target == (p.slider, "value")
    assert renderer.scene is p.scene and renderer.camera is p.camera
    assert list(renderer.controls) == [p.controls] and p.controls.controlling is p.camera
    assert (renderer.width, renderer.height) == (640, 400)
    n_sphere, n_tube = len(p.sphere_vertices), len(p.tube_vertices)
    joints, bones = p.joint_mesh[0].geometry, p.bone_mesh[0].geometry
    assert joints.attributes["position"].array.shape == (20 * n_sphere, 3)
    assert joints.attributes["position"].array.dtype == np.float32
    assert bones.attributes["position"].array.shape == (19 * n_tube, 3)
    assert bones.attributes["normal"].array.shape == (19 * n_tube, 3)
    # Index arrays reference every vertex of every copy and nothing beyond.
    assert joints.index.array.max() == 20 * n_sphere - 1 and bones.index.array.max() == 19 * n_tube - 1
    scene_objects = set(p.scene.children)
    assert {p.joint_mesh[0], p.bone_mesh[0]} <= scene_objects
    assert p.joint_mesh[0].frustumCulled is False
    assert p.camera in scene_objects
    grids = [c for c in p.scene.children if isinstance(c, three.GridHelper)]
    assert len(grids) == 1
    # The grid lies at the lowest joint over all frames.
    assert grids[0].position[1] == pytest.approx(float(walk[..., 1].min()), abs=1e-6)
    # A single clip without labels= gets no label sprite.
    assert not [c for c in p.scene.children if isinstance(c, three.Sprite)]


def test_slider_and_play_ranges(walk):
    p = play(positions=walk, parents=WALKER_PARENTS, fps=30.0)
    assert (p.slider.min, p.slider.max) == (0, 59)
    assert (p.play.min, p.play.max) == (0, 59)
    assert (p.play.interval, p.play.step) == (33, 1)


@pytest.mark.parametrize(
    "fps, step, interval", [(30.0, 1, 33), (25.0, 1, 40), (24.0, 1, 42), (60.0, 2, 33), (100.0, 3, 30), (120.0, 4, 33)]
)
def test_play_interval_from_fps(walk, fps, step, interval):
    assert playback_timing(fps) == (step, interval)
    p = play(positions=walk, parents=WALKER_PARENTS, fps=fps)
    assert (p.play.step, p.play.interval) == (step, interval)
    assert p.timeline_fps == fps


def test_set_frame_moves_objects_to_the_frame_positions(walk):
    p = play(FakeMotion(walk))
    sphere = p.sphere_vertices
    assert p.shown_frames == [0]
    np.testing.assert_array_equal(joint_vertices(p), (walk[0].astype(np.float32)[:, None] + sphere).reshape(-1, 3))
    p.set_frame(17)
    assert p.slider.value == 17 and p.shown_frames == [17]
    pos = walk[17].astype(np.float32)
    # Sphere j is the template moved to joint j of frame 17, exactly (float32 addition).
    np.testing.assert_array_equal(joint_vertices(p), (pos[:, None] + sphere).reshape(-1, 3))
    np.testing.assert_allclose(joint_positions(p), walk[17], atol=1e-6)
    # Bones: each tube's end rings circle its parent and child joints.
    children = np.flatnonzero(WALKER_PARENTS >= 0)
    assert p.bone_children[0].tolist() == children.tolist()
    ends = bone_ends(p)
    np.testing.assert_allclose(ends[:, 0], walk[17, WALKER_PARENTS[children]], atol=1e-5)
    np.testing.assert_allclose(ends[:, 1], walk[17, children], atol=1e-5)
    # Tube normals stay unit length and perpendicular to the bone.
    normals = p.bone_mesh[0].geometry.attributes["normal"].array.reshape(19, -1, 3)
    axis = walk[17, children] - walk[17, WALKER_PARENTS[children]]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.einsum("bvi,bi->bv", normals, axis), 0.0, atol=1e-6)
    # The frontend moving the slider (jslink from Play) has the same effect.
    p.slider.value = 42
    np.testing.assert_array_equal(joint_vertices(p), (walk[42].astype(np.float32)[:, None] + sphere).reshape(-1, 3))
    assert p.time_label.value == "  1.40 s   frame 42"
    with pytest.raises(IndexError, match="frame 60 out of range 0..59"):
        p.set_frame(60)


def test_motion_and_arrays_give_the_same_scene(walk):
    a = play(FakeMotion(walk))
    b = play(positions=walk, parents=WALKER_PARENTS, fps=30.0)
    for i in (0, 33):
        a.set_frame(i)
        b.set_frame(i)
        np.testing.assert_array_equal(joint_vertices(a), joint_vertices(b))
    np.testing.assert_array_equal(a.camera.position, b.camera.position)


def test_z_up_input_is_shown_y_up(walk):
    p = play(positions=y_to_z_up(walk), parents=WALKER_PARENTS, fps=30.0, up="z")
    p.set_frame(9)
    # (x, y, z) -> (x, -z, y) -> (x, y, z): both turns only swap and negate, so exact.
    np.testing.assert_array_equal(p.positions[0], walk.astype(np.float32))
    np.testing.assert_array_equal(
        joint_vertices(p), (walk[9].astype(np.float32)[:, None] + p.sphere_vertices).reshape(-1, 3)
    )
    np.testing.assert_array_equal(to_y_up(np.array([[1.0, 2.0, 3.0]]), "z"), [[1.0, 3.0, -2.0]])
    np.testing.assert_array_equal(to_y_up(np.array([[1.0, 2.0, 3.0]]), "Y"), [[1.0, 2.0, 3.0]])


def test_unit_scale(walk):
    p = play(positions=walk * 100.0, parents=WALKER_PARENTS, fps=30.0, unit_scale=0.01)
    np.testing.assert_allclose(joint_positions(p), walk[0], atol=1e-6)
    assert p.figure_height == pytest.approx(play(FakeMotion(walk)).figure_height)


def test_several_clips_side_by_side_share_one_timeline(walk):
    fast = walking_figure(240, 120.0)  # same 2 s walk, captured at 120 fps, Z-up, in cm
    p = play(
        FakeMotion(walk, source="/data/walk_a.bvh"),
        positions=y_to_z_up(fast) * 100.0,
        parents=WALKER_PARENTS,
        fps=120.0,
        up=["y", "z"],
        unit_scale=[1.0, 0.01],
    )
    assert p.labels == ["walk_a", "clip 1"]
    assert p.timeline_fps == 120.0 and (p.play.step, p.play.interval) == (4, 33)
    # Timeline reaches the 120 fps clip's last frame 239; the 30 fps clip holds its frame 59.
    assert p.slider.max == 239 and p.frame_map.shape == (240, 2)
    np.testing.assert_array_equal(p.frame_map[:, 1], np.arange(240))
    np.testing.assert_array_equal(p.frame_map[:, 0], np.minimum(np.arange(240) // 4, 59))
    # Offsets only along X; boxes over all frames do not overlap and are half a figure apart.
    assert np.all(p.offsets[:, 1:] == 0.0)
    x0 = p.positions[0][..., 0]
    x1 = p.positions[1][..., 0]
    assert x1.min() - x0.max() == pytest.approx(0.5 * p.figure_height, abs=1e-5)
    assert x0.min() == pytest.approx(-(x1.max()), abs=1e-5)  # row centred on X = 0
    p.set_frame(100)
    assert p.shown_frames == [25, 100]
    np.testing.assert_allclose(joint_positions(p, 0) - p.offsets[0], walk[25], atol=1e-5)
    np.testing.assert_allclose(joint_positions(p, 1) - p.offsets[1], fast[100], atol=1e-5)
    # Walkers at the same time (100/120 s vs 25/30 s) are in the same pose.
    np.testing.assert_allclose(
        joint_positions(p, 0) - p.offsets[0], joint_positions(p, 1) - p.offsets[1], atol=1e-5
    )
    sprites = [c for c in p.scene.children if isinstance(c, three.Sprite)]
    assert [s.material.map.string for s in sprites] == ["walk_a", "clip 1"]


def test_labels_and_side_colours(walk):
    p = play(FakeMotion(walk), labels=["walker"])
    assert [s.material.map.string for s in p.scene.children if isinstance(s, three.Sprite)] == ["walker"]
    n_sphere = len(p.sphere_vertices)
    colours = p.joint_mesh[0].geometry.attributes["color"].array.reshape(20, n_sphere, 3)
    assert np.all(colours == colours[:, :1])  # one colour per sphere
    expected = [
        LEFT_COLOR if n.startswith("Left") else RIGHT_COLOR if n.startswith("Right") else CENTER_COLOR
        for n in WALKER_JOINTS
    ]
    np.testing.assert_allclose(colours[:, 0], [hex_rgb(c) for c in expected], atol=1e-7)
    # A bone takes its child joint's colour.
    bone_colours = p.bone_mesh[0].geometry.attributes["color"].array.reshape(19, -1, 3)[:, 0]
    np.testing.assert_array_equal(bone_colours, colours[p.bone_children[0], 0])
    assert p.joint_mesh[0].material.vertexColors == "VertexColors"
    raw = play(positions=walk, parents=WALKER_PARENTS, fps=30.0)
    raw_colours = raw.joint_mesh[0].geometry.attributes["color"].array
    np.testing.assert_allclose(raw_colours, np.broadcast_to(hex_rgb(CENTER_COLOR), raw_colours.shape), atol=1e-7)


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
        (dict(positions=np.zeros((5, 3, 3)), parents=np.array([-1, 0, 1]), fps=30, up="x"), "up must be 'y' or 'z'"),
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


def test_single_joint_has_no_bone_mesh():
    p = play(positions=np.zeros((4, 1, 3)), parents=np.array([-1]), fps=30.0)
    assert p.bone_mesh == [None] and p.bone_children[0].size == 0
    p.set_frame(3)
    assert p.shown_frames == [3]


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


def test_ground_reference_root_is_not_drawn_or_framed(walk):
    positions, parents = with_ground_root(walk)
    p = play(positions=positions, parents=parents, fps=30.0)
    assert p.drawn_joints[0].tolist() == list(range(1, 21))
    assert p.bone_children[0].tolist() == list(range(2, 21))
    assert joint_vertices(p).shape == (20 * len(p.sphere_vertices), 3)
    np.testing.assert_allclose(joint_positions(p), walk[0] + [5.0, 0.0, 5.0], atol=1e-5)
    np.testing.assert_allclose(bone_ends(p)[:, 0], walk[0, WALKER_PARENTS[1:]] + [5.0, 0.0, 5.0], atol=1e-5)
    # The camera frames the walker, not the origin.
    lo = walk.reshape(-1, 3).min(axis=0) + [5.0, 0.0, 5.0]
    hi = walk.reshape(-1, 3).max(axis=0) + [5.0, 0.0, 5.0]
    np.testing.assert_allclose(p.target, 0.5 * (lo + hi), atol=1e-5)


def test_bone_transforms_of_chosen_bones():
    positions = np.array([[[0, 0, 0], [0, 2, 0], [0, 2, 3]]], dtype=float)
    children, mid, quat, length = bone_transforms(positions, np.array([-1, 0, 1]), np.array([2]))
    assert children.tolist() == [2]
    np.testing.assert_array_equal(mid[0], [[0, 2, 1.5]])
    np.testing.assert_array_equal(length[0], [3.0])
