"""Key-frame sequences (workbench.ops.keyframes): interpolation, editing, JSON, real poses.

Interpolation is checked against formulas written out here (slerp's sine form; a scalar
cubic Hermite for a one-axis spline), FK of copied poses against the reference BVH reader
(tests/_reference.py), role edits against hand-written rig names (tests/_rig_names.py).
"""
from __future__ import annotations

import json

import _reference as ref
import _rig_names as rigs
import numpy as np
import pytest
from _mocap import MOCAP, missing_data, require
from scipy.spatial.transform import Rotation

from workbench.core.motion import Motion
from workbench.errors import MotionError, MotionFileError, OutOfRangeError, UnknownNameError, WorkbenchError
from workbench.ops.keyframes import FORMAT, KeyframeSequence, standard_skeleton

KEYS = (5, 20, 31, 60)


def random_sequence(interpolation: str = "slerp", seed: int = 0, keys=KEYS, n_frames: int = 70) -> KeyframeSequence:
    rng = np.random.default_rng(seed)
    sk = standard_skeleton()
    rot = Rotation.random(len(keys) * sk.n_joints, random_state=seed).as_quat().reshape(len(keys), sk.n_joints, 4)
    root = sk.offsets[0] + rng.normal(0, 0.3, (len(keys), 3))
    return KeyframeSequence(sk, np.array(keys), rot, root, n_frames, interpolation=interpolation, name="random")


def oracle_slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    """Shoemake's slerp, shortest arc: sin((1-a)θ)/sin θ · q0 + sin(aθ)/sin θ · q1."""
    if np.dot(q0, q1) < 0:
        q1 = -q1
    theta = np.arccos(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if theta < 1e-12:
        return q0
    return (np.sin((1 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)


def same_rotation(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    """Quaternions equal up to sign, ``(..., 4)``."""
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    return bool(np.all(d <= atol))


# --- interpolation ---------------------------------------------------------------------
@pytest.mark.parametrize("method", ["slerp", "spline"])
def test_every_key_pose_is_hit_exactly_at_its_frame(method) -> None:
    seq = random_sequence(method)
    m = seq.to_motion()
    assert m.n_frames == seq.n_frames and m.fps == seq.fps
    for k, f in enumerate(seq.key_frames):
        assert np.array_equal(m.rotations[f], seq.rotations[k])                 # bit for bit
        assert np.array_equal(m.translations[f, seq.root_joint], seq.root_positions[k])
        assert np.array_equal(m.translations[f], seq.joint_translations[k])


@pytest.mark.parametrize("method", ["slerp", "spline"])
def test_the_first_and_last_key_poses_hold_outside_the_keys(method) -> None:
    seq = random_sequence(method)
    m = seq.to_motion()
    first, last = seq.key_frames[0], seq.key_frames[-1]
    assert np.array_equal(m.rotations[:first], np.broadcast_to(seq.rotations[0], m.rotations[:first].shape))
    assert np.array_equal(m.rotations[last + 1:], np.broadcast_to(seq.rotations[-1], m.rotations[last + 1:].shape))
    assert np.array_equal(m.translations[last + 1:],
                          np.broadcast_to(seq.joint_translations[-1], m.translations[last + 1:].shape))


def test_slerp_between_keys_is_shoemakes_slerp_and_unit_norm() -> None:
    seq = random_sequence("slerp")
    m = seq.to_motion()
    assert np.allclose(np.linalg.norm(m.rotations, axis=-1), 1.0, atol=1e-12, rtol=0)
    for k in range(seq.n_keys - 1):
        f0, f1 = seq.key_frames[k], seq.key_frames[k + 1]
        for f in range(f0, f1 + 1):
            a = (f - f0) / (f1 - f0)
            for j in range(seq.skeleton.n_joints):
                want = oracle_slerp(seq.rotations[k, j], seq.rotations[k + 1, j], a)
                assert same_rotation(m.rotations[f, j], want, 1e-12), (f, j)
            want_root = (1 - a) * seq.root_positions[k] + a * seq.root_positions[k + 1]
            assert np.allclose(m.translations[f, seq.root_joint], want_root, atol=1e-12)


def test_a_one_axis_spline_is_the_scalar_hermite_with_bessel_tangents() -> None:
    """Rotations about one fixed axis: the spline's angle is the scalar cubic Hermite through
    the key angles, slopes zero at the ends and the interval-length-weighted mean inside."""
    sk = standard_skeleton()
    keys = np.array([0, 10, 30, 36])
    angles = np.array([0.0, 40.0, 100.0, 70.0])                   # degrees about X
    rot = np.zeros((len(keys), sk.n_joints, 4))
    rot[..., 3] = 1.0
    j = sk.joint_names.index("R_Elbow")
    rot[:, j] = Rotation.from_euler("X", angles[:, None], degrees=True).as_quat()
    seq = KeyframeSequence(sk, keys, rot, np.tile(sk.offsets[0], (4, 1)), 40, interpolation="spline")
    m = seq.to_motion()
    got = Rotation.from_quat(m.rotations[:, j]).as_rotvec()
    assert np.allclose(got[:, 1:], 0.0, atol=1e-12)
    dt = np.diff(keys).astype(float)
    rate = np.diff(angles) / dt
    slope = np.zeros(4)
    slope[1:-1] = (dt[1:] * rate[:-1] + dt[:-1] * rate[1:]) / (dt[1:] + dt[:-1])
    for f in range(40):
        k = min(max(np.searchsorted(keys, f, side="right") - 1, 0), 2)
        s = np.clip((f - keys[k]) / dt[k], 0, 1)
        want = ((2 * s**3 - 3 * s**2 + 1) * angles[k] + (s**3 - 2 * s**2 + s) * dt[k] * slope[k]
                + (-2 * s**3 + 3 * s**2) * angles[k + 1] + (s**3 - s**2) * dt[k] * slope[k + 1])
        assert np.degrees(got[f, 0]) == pytest.approx(want, abs=1e-9), f


def angular_velocity(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Body angular velocity at ``t`` from a fine central difference of the rotation path."""
    r0, r1 = Rotation.from_quat(q[0]), Rotation.from_quat(q[1])
    return (r0.inv() * r1).as_rotvec() / t


def test_the_spline_is_c1_at_the_keys_and_into_the_holds() -> None:
    """Evaluated off the integer frames (the private sampler takes any times): left and right
    angular velocities agree at every key, and are zero at the first and last key."""
    from workbench.ops.keyframes import _spline

    seq = random_sequence("spline")
    times = seq.key_frames.astype(float)
    eps = 1e-5
    for k, t in enumerate(times):
        rot, _ = _spline(times, seq.rotations, seq.joint_translations, np.array([t - eps, t, t + eps]))
        left = angular_velocity(rot[[0, 1]], eps)
        right = angular_velocity(rot[[1, 2]], eps)
        if k in (0, len(times) - 1):
            assert np.abs(left if k else right).max() < 1e-3
        assert np.abs(left - right).max() < 1e-3 * max(1.0, np.abs(left).max()), k
        # a wrong tangent at the far end of an interval shows as a jump of order the rate itself
    m = seq.to_motion()
    assert np.allclose(np.linalg.norm(m.rotations, axis=-1), 1.0, atol=1e-12, rtol=0)


def test_one_key_holds_for_the_whole_motion() -> None:
    seq = random_sequence(keys=(12,), n_frames=30)
    for method in ("slerp", "spline"):
        m = seq.with_interpolation(method).to_motion()
        assert np.array_equal(m.rotations, np.broadcast_to(seq.rotations[0], m.rotations.shape))


# --- editing ---------------------------------------------------------------------------
def test_edits_return_new_sequences_and_leave_the_old_one_alone() -> None:
    seq = random_sequence()
    before = seq.rotations.copy()
    edited = seq.with_joint_euler(20, "right elbow", [10.0, -80.0, 5.0])
    assert edited is not seq and np.array_equal(seq.rotations, before)
    assert not seq.rotations.flags.writeable
    j = seq.joint_index("R_Elbow")
    assert np.allclose(edited.joint_euler(20, "right_elbow"), [10.0, -80.0, 5.0], atol=1e-9)
    assert edited.skeleton.rotation_order(j) == "ZXY"
    want = Rotation.from_euler("ZXY", [10.0, -80.0, 5.0], degrees=True).as_quat()
    assert same_rotation(edited.rotations[1, j], want, 1e-15)
    changed = np.argwhere(np.any(edited.rotations != seq.rotations, axis=-1))
    assert changed.tolist() == [[1, j]]
    moved = seq.with_root_position(31, [1.0, 2.0, 3.0])
    assert moved.root_position(31).tolist() == [1.0, 2.0, 3.0]
    assert moved.to_motion().translations[31, moved.root_joint].tolist() == [1.0, 2.0, 3.0]


def test_adding_moving_and_removing_keys() -> None:
    seq = random_sequence()
    m = seq.to_motion()
    added = seq.with_key(40)
    assert added.key_frames.tolist() == [5, 20, 31, 40, 60]
    assert np.array_equal(added.rotations[3], m.rotations[40])     # the pose the motion had there
    assert np.allclose(added.to_motion().global_positions(), m.global_positions(), atol=1e-9)
    dup = seq.with_key(45, copy_from=20)
    assert np.array_equal(dup.rotations[dup.key_index(45)], seq.rotations[seq.key_index(20)])
    moved = seq.moved_key(5, 50)
    assert moved.key_frames.tolist() == [20, 31, 50, 60]
    assert np.array_equal(moved.rotations[2], seq.rotations[0])
    assert np.array_equal(moved.rotations[0], seq.rotations[1])
    gone = seq.without_key(31)
    assert gone.key_frames.tolist() == [5, 20, 60] and np.array_equal(gone.rotations[2], seq.rotations[3])
    shorter = seq.with_length(40)
    assert shorter.n_frames == 40 and shorter.key_frames.tolist() == [5, 20, 31]
    assert shorter.to_motion().n_frames == 40
    assert seq.with_interpolation("spline").interpolation == "spline"


def test_editing_errors_are_clear() -> None:
    seq = random_sequence()
    with pytest.raises(OutOfRangeError, match=r"frame 7 is not a key frame.*\[5, 20, 31, 60\]"):
        seq.with_joint_euler(7, "right elbow", [0, 0, 0])
    with pytest.raises(UnknownNameError, match="neither a joint of this rig nor a canonical role"):
        seq.joint_index("Elbow")                        # no substring matching
    with pytest.raises(UnknownNameError):
        seq.joint_index("r_elbo")
    with pytest.raises(OutOfRangeError, match="joint index 99"):
        seq.joint_index(99)
    with pytest.raises(MotionError, match="only key"):
        random_sequence(keys=(3,), n_frames=10).without_key(3)
    with pytest.raises(MotionError, match="already a key frame"):
        seq.moved_key(5, 20)
    with pytest.raises(MotionError, match="already a key frame"):
        seq.with_key(31)
    with pytest.raises(OutOfRangeError, match="outside the motion"):
        seq.with_key(70)
    with pytest.raises(MotionError, match="drop every key"):
        seq.with_length(5)
    with pytest.raises(MotionError, match="three finite angles"):
        seq.with_joint_euler(5, 0, [1.0, 2.0])
    with pytest.raises(MotionError, match="interpolation must be one of"):
        seq.with_interpolation("linear")
    with pytest.raises(MotionError, match="strictly increasing"):
        KeyframeSequence(seq.skeleton, [5, 5], seq.rotations[:2], seq.root_positions[:2], 10)
    with pytest.raises(MotionError, match="not a unit quaternion"):
        KeyframeSequence(seq.skeleton, [0], seq.rotations[:1] * 2, seq.root_positions[:1], 10)


@pytest.mark.parametrize("rig", sorted(rigs.NAMES))
def test_role_edits_reach_the_same_joint_on_every_rig_convention(rig) -> None:
    names = rigs.NAMES[rig]
    sk = rigs.skeleton(names)
    rot = np.zeros((2, sk.n_joints, 4))
    rot[..., 3] = 1.0
    seq = KeyframeSequence(sk, [0, 10], rot, np.tile(sk.offsets[0], (2, 1)), 20)
    assert seq.body_map is not None
    for spelled, key in (("right elbow", "r_elbow"), ("right_elbow", "r_elbow"), ("Left Knee", "l_knee"),
                         ("r_shoulder", "r_shoulder"), ("head", "head")):
        assert sk.joint_names[seq.joint_index(spelled)] == names[key], spelled
    edited = seq.with_joint_euler(10, "right elbow", [0.0, 90.0, 0.0]).with_joint_euler(0, "left knee", [0, 30, 0])
    changed = {(int(k), sk.joint_names[j]) for k, j in np.argwhere(np.any(edited.rotations != rot, axis=-1))}
    assert changed == {(1, names["r_elbow"]), (0, names["l_knee"])}
    assert seq.joint_index(names["r_wrist"]) == sk.joint_names.index(names["r_wrist"])   # the rig's own name


# --- JSON ------------------------------------------------------------------------------
def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


@pytest.mark.parametrize("method", ["slerp", "spline"])
def test_json_round_trip_is_exact(tmp_path, method) -> None:
    seq = random_sequence(method, seed=3).with_root_position(20, [0.1 + 0.2, 1 / 3, -2.5e-17])
    path = tmp_path / "q.json"
    seq.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT
    assert {"skeleton", "key_frames", "rotations", "root_positions", "n_frames", "fps", "interpolation", "name",
            "body_map"} <= set(doc)
    back = KeyframeSequence.load(path)
    for field in ("key_frames", "rotations", "root_positions", "joint_translations"):
        assert np.array_equal(bits(getattr(back, field)), bits(getattr(seq, field))), field
    assert np.array_equal(bits(back.skeleton.offsets), bits(seq.skeleton.offsets))
    assert back.skeleton.joint_names == seq.skeleton.joint_names
    assert back.skeleton.channels == seq.skeleton.channels
    assert np.array_equal(back.skeleton.parents, seq.skeleton.parents)
    assert {k: v.tolist() for k, v in back.skeleton.end_sites.items()} == \
        {k: v.tolist() for k, v in seq.skeleton.end_sites.items()}
    assert (back.n_frames, back.fps, back.interpolation, back.name, back.root_joint) == \
        (seq.n_frames, seq.fps, seq.interpolation, seq.name, seq.root_joint)
    assert back.body_map == seq.body_map
    assert np.array_equal(bits(back.to_motion().rotations), bits(seq.to_motion().rotations))
    assert path.read_text() == back.to_json()


def test_bad_json_names_the_file_and_the_field(tmp_path) -> None:
    good = json.loads(random_sequence().to_json())
    path = tmp_path / "bad.json"
    path.write_text('{\n  "format": "workbench.keyframes/1",\n  "name": oops\n}\n')
    with pytest.raises(MotionFileError, match=r"bad\.json:3: not valid JSON"):
        KeyframeSequence.load(path)
    cases = [
        (lambda d: d.pop("rotations"), "field 'rotations' is missing"),
        (lambda d: d.__setitem__("format", "other/2"), "field 'format'"),
        (lambda d: d["rotations"][0].pop(), r"field 'rotations' must have shape \(4, 22, 4\)"),
        (lambda d: d["skeleton"].pop("offsets"), "field 'skeleton.offsets' is missing"),
        (lambda d: d.__setitem__("key_frames", [0, 1.5, 2, 3]), "field 'key_frames'"),
        (lambda d: d["skeleton"].__setitem__("rotation_orders", ["XYZ"] * 22), "skeleton.rotation_orders"),
        (lambda d: d["body_map"]["roles"].__setitem__("r_elbow", "Nope"), "field 'body_map.roles'"),
        (lambda d: d.__setitem__("n_frames", 30), "must lie in 0 .. 29"),
    ]
    for change, message in cases:
        doc = json.loads(json.dumps(good))
        change(doc)
        path.write_text(json.dumps(doc))
        with pytest.raises(MotionFileError, match=message) as info:
            KeyframeSequence.load(path)
        assert str(path) in str(info.value) and isinstance(info.value, WorkbenchError)


# --- real poses ------------------------------------------------------------------------
BANDAI_PUNCH = "bandai_ds1/dataset-1_punch_normal_002.bvh"
CMU_BOX = "cmu_bfa_m21/content_box-1.bvh"


@pytest.mark.realdata
@pytest.mark.parametrize("path, frame", [(BANDAI_PUNCH, 77), (CMU_BOX, 400)])
def test_a_pose_copied_from_a_clip_reproduces_its_fk_positions(path, frame) -> None:
    require(missing_data())
    from workbench.io import load_motion

    motion = load_motion(MOCAP / path)
    text = (MOCAP / path).read_text()
    want = ref.positions(ref.parse(text, [frame, frame + 9]), [frame, frame + 9])
    seq = KeyframeSequence.from_pose(motion, frame, n_frames=30, key_frames=(0, 12))
    got = seq.to_motion().global_positions()
    assert np.abs(got[0] - want[0]).max() <= 1e-9
    assert np.abs(got[12] - want[0]).max() <= 1e-9
    assert seq.body_map is not None and seq.joint_index("right elbow") == motion.skeleton.index(
        seq.body_map.roles["r_elbow"])
    copied = seq.with_pose_from(12, motion, frame + 9)
    got = copied.to_motion().global_positions()
    assert np.abs(got[12] - want[1]).max() <= 1e-9
    assert np.abs(got[0] - want[0]).max() <= 1e-9
    other = Motion(standard_skeleton(), np.tile([0, 0, 0, 1.0], (1, 22, 1)), np.zeros((1, 22, 3)), 30)
    with pytest.raises(MotionError, match="another rig"):
        seq.with_pose_from(0, other, 0)


@pytest.mark.realdata
def test_standing_takes_the_first_frame_of_a_walk_clip(corpus_db) -> None:
    """The corpus has no 'stand' class, so the default is its first walk clip with a body."""
    clips = corpus_db.clips[corpus_db.clips["has_body"].astype(bool)]
    first_walk = clips[clips["action_class"] == "walk"]["clip_id"].iloc[0]
    seq = KeyframeSequence.standing(corpus_db, n_frames=50)
    motion = corpus_db.motion(first_walk)
    assert seq.n_frames == 50 and seq.key_frames.tolist() == [0]
    assert np.abs(seq.to_motion().global_positions()[0] - motion.global_positions()[0]).max() <= 1e-9
    assert seq.role_joints()["r_elbow"] == motion.skeleton.index(seq.body_map.roles["r_elbow"])
    chosen = KeyframeSequence.standing(corpus_db, "bandai_ds1/dataset-1_punch_normal_002")
    assert np.array_equal(chosen.rotations[0], corpus_db.motion("bandai_ds1/dataset-1_punch_normal_002").rotations[0])
