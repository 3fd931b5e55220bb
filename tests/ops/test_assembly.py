"""Partial-figure assembly on synthetic motions (issue 10 acceptance, unit part).

Oracles are independent of the code under test: segment knots themselves, ``numpy.unwrap``
and plain moments of the input angles, scipy's rotations for positions.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.core.motion import Motion
from workbench.core.skeleton import Skeleton
from workbench.eval.naturalness import frame_steps_deg
from workbench.ops.adjust import adjust_statistics
from workbench.ops.align import bezier_sample
from workbench.ops.assemble import assemble_motions, subtree_mask
from workbench.ops.correspond import correspond

ROT = ("Zrotation", "Xrotation", "Yrotation")


def _skeleton() -> Skeleton:
    # root -> spine -> (arm: shoulder -> elbow -> wrist) and (leg: hip -> knee)
    parents = [-1, 0, 1, 2, 3, 0, 5]
    offsets = np.array([[0, 90, 0], [0, 10, 0], [15, 20, 0], [25, 0, 0], [25, 0, 0], [8, -8, 0], [0, -40, 0]], float)
    channels = [("Xposition", "Yposition", "Zposition") + ROT] + [ROT] * 6
    return Skeleton(("root", "spine", "shoulder", "elbow", "wrist", "hip", "knee"), np.array(parents), offsets,
                    tuple(channels))


def _motion(n: int, seed: int, fps: float = 30.0, amplitude: float = 40.0) -> Motion:
    sk = _skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None, None] / fps
    phase = rng.uniform(0, 2 * np.pi, (1, sk.n_joints, 3))
    freq = rng.uniform(0.3, 1.2, (1, sk.n_joints, 3))
    euler = amplitude * np.sin(2 * np.pi * freq * t + phase) + rng.uniform(-30, 30, (1, sk.n_joints, 3))
    trans = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    trans[:, 0] = [0, 90, 0] + np.c_[np.arange(n) * 1.5, np.zeros(n), np.zeros(n)]
    return Motion.from_euler(sk, euler, trans, fps)


def _same_rotations(a: np.ndarray, b: np.ndarray) -> float:
    """Largest angle (rad) between corresponding rotations (sign of q ignored)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return float(np.max(2 * np.arccos(np.clip(dot, 0, 1))))


def test_segment_borders_map_to_segment_borders_exactly() -> None:
    base = np.array([12, 19, 40, 41, 77, 90])
    donor = np.array([300, 330, 351, 400, 402, 470])          # 120 fps donor, 30 fps base
    for smooth in (False, True):
        c = correspond(base, donor, 30.0, 120.0, trim=False)
        pos = c.time_map(smooth=smooth)
        assert pos.shape == (90 - 12 + 1,)
        assert pos[base - 12].tolist() == donor.astype(float).tolist()
        assert np.all(np.diff(pos) >= 0)          # monotone: time runs forward
        assert c.borders.tolist() == (base[1:-1] - 12).tolist()


@pytest.mark.parametrize(("base_fps", "donor_fps"), [(30.0, 30.0), (30.0, 60.0)])
def test_a_compressed_border_steps_at_the_donors_own_speed(base_fps: float, donor_fps: float) -> None:
    """Where the base plays a donor segment faster, the frame before a border and the one
    after map to the donor exactly one base frame's worth of donor time away (rate = donor
    fps / base fps); so with whole-frame knots, the step across the border is the donor's own
    step between those frames. Oracle: the knots and the rate themselves."""
    rate = donor_fps / base_fps
    base = np.array([0, 10, 16, 40, 50])
    donor = np.array([0, 12, 60, 84, 96]) * rate              # segment 2: 48 donor frames in 6 base frames
    c = correspond(base, donor, base_fps, donor_fps, trim=False)
    pos = c.time_map()
    assert pos[base].tolist() == donor.tolist()            # knots still map to knots
    assert np.all(np.diff(pos) > 0)
    for k in (1, 2, 3):                                     # each side of a faster segment
        left = (donor[k] - donor[k - 1]) / (base[k] - base[k - 1])
        right = (donor[k + 1] - donor[k]) / (base[k + 1] - base[k])
        if left > rate:
            assert pos[base[k] - 1] == pytest.approx(donor[k] - rate, abs=1e-9)
        if right > rate:
            assert pos[base[k] + 1] == pytest.approx(donor[k] + rate, abs=1e-9)
    # the donor's joint angles at those positions are its own frames (Bezier through frames):
    # the aligned step into border 2 equals the donor's native step there, however fast it is
    m = _motion(int(donor[-1]) + 1, seed=5, fps=donor_fps, amplitude=80.0)
    aligned = bezier_sample(m.euler_angles(), pos)
    b, d = int(base[2]), int(donor[2])
    assert np.allclose(aligned[b] - aligned[b - 1], m.euler_angles()[d] - m.euler_angles()[d - int(rate)], atol=1e-9)
    # and the linear map (no easing) takes a step of the whole 8x speed-up there
    lin = c.time_map(smooth=False)
    assert lin[b] - lin[b - 1] == pytest.approx(8.0 * rate)


def test_easing_needs_room_inside_the_segment() -> None:
    """A faster segment only one base frame long has no frame inside to ease into: its knots
    keep the plain monotone map, which still passes through every knot."""
    base, donor = np.array([0, 10, 11, 20]), np.array([0.0, 10.0, 30.0, 39.0])
    pos = correspond(base, donor, 30.0, 30.0, trim=False).time_map()
    assert pos[base].tolist() == donor.tolist() and np.all(np.diff(pos) > 0)


def test_long_outer_segments_are_trimmed_to_the_base_and_reported() -> None:
    c = correspond(np.array([0, 10, 20, 30]), np.array([0, 200, 220, 600]), 30.0, 60.0)
    # the base's first/last segments last 10 frames at 30 fps = 20 donor frames at 60 fps
    assert c.donor_knots.tolist() == [180.0, 200.0, 220.0, 240.0]
    assert c.trimmed_start_s == pytest.approx(180 / 60) and c.trimmed_end_s == pytest.approx(360 / 60)
    assert "trimmed" in c.note()
    with pytest.raises(ValueError, match="segments"):
        correspond(np.array([0, 10, 20]), np.array([0, 5, 9, 12]), 30.0, 30.0)


def test_bezier_passes_through_every_frame() -> None:
    v = np.random.default_rng(1).normal(size=(20, 2, 3))
    assert np.array_equal(bezier_sample(v, np.arange(20.0)), v)
    mid = bezier_sample(v, np.array([4.5]))[0]
    # Catmull-Rom midpoint: (-P3 + 9 P4 + 9 P5 - P6) / 16
    assert np.allclose(mid, (-v[3] + 9 * v[4] + 9 * v[5] - v[6]) / 16)


@pytest.mark.parametrize("method", ["bezier", "slerp"])
@pytest.mark.parametrize("adjust", [False, True])
def test_donor_equal_to_base_reproduces_the_base(method: str, adjust: bool) -> None:
    m = _motion(90, seed=3)
    knots = np.array([5, 20, 33, 60, 80])
    c = correspond(knots, knots, m.fps, m.fps)
    arm = np.flatnonzero(subtree_mask(m.parents, [2]))
    out = assemble_motions(m, m, c, arm, np.array([2]), method, adjust)
    assert out.n_frames == 76
    assert _same_rotations(out.rotations, m.rotations[5:81]) < 1e-6
    assert np.allclose(out.global_positions(), m.global_positions()[5:81], atol=1e-6)


TAIT_BRYAN = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _adjusted_coordinates(space: str, *motions: Motion, joint: int = 2):
    """The coordinates each adjustment space promises its statistics in, computed with numpy
    and scipy alone: (result, base, donor) ``(F, 3)`` each."""
    if space == "euler":          # the channel order's angles, as written
        return tuple(np.unwrap(m.euler_angles(joint), period=360, axis=0) for m in motions)
    out, base, donor = (Rotation.from_quat(m.rotations[:, joint]) for m in motions)
    if space == "rotvec":
        mb, md = base.mean(), donor.mean()
        return ((mb.inv() * out).as_rotvec(), (mb.inv() * base).as_rotvec(), (md.inv() * donor).as_rotvec())
    # euler_auto: the order whose middle angle stays farthest from +-90 over base and donor
    margins = [90 - max(np.abs(r.as_euler(o, degrees=True)[:, 1]).max() for r in (base, donor)) for o in TAIT_BRYAN]
    order = TAIT_BRYAN[int(np.argmax(margins))]
    return tuple(np.unwrap(r.as_euler(order, degrees=True), period=360, axis=0) for r in (out, base, donor))


@pytest.mark.parametrize("space", ["rotvec", "euler", "euler_auto"])
def test_adjusted_critical_joint_has_the_base_statistics_and_the_donor_shape(space: str) -> None:
    base, donor = _motion(80, seed=4), _motion(80, seed=5, amplitude=70)
    knots = np.array([0, 20, 45, 79])
    c = correspond(knots, knots, 30.0, 30.0)                  # identity time map: aligned donor = donor
    arm = np.flatnonzero(subtree_mask(base.parents, [2]))
    out = assemble_motions(base, donor, c, arm, np.array([2]), "bezier", adjust=True, adjust_space=space)
    got, q, r = _adjusted_coordinates(space, out, base, donor)
    assert np.allclose(got.mean(axis=0), q.mean(axis=0), atol=1e-6)
    assert np.allclose(got.std(axis=0), q.std(axis=0), atol=1e-6)
    for k in range(3):
        assert np.corrcoef(got[:, k], r[:, k])[0, 1] > 0.999
    # the rest of the figure is the donor's, the rest of the body the base's
    assert np.allclose(out.euler_angles(3), np.unwrap(donor.euler_angles(3), period=360, axis=0), atol=1e-9)
    assert np.allclose(out.euler_angles(5), base.euler_angles(5), atol=1e-9)
    assert np.allclose(out.translations, base.translations)


def test_assembly_defaults_to_the_rotation_vector_adjustment() -> None:
    base, donor = _motion(60, seed=12), _motion(60, seed=13, amplitude=60)
    c = correspond(np.array([0, 30, 59]), np.array([0, 30, 59]), 30.0, 30.0)
    arm = np.flatnonzero(subtree_mask(base.parents, [2]))
    default = assemble_motions(base, donor, c, arm, np.array([2]))
    rotvec = assemble_motions(base, donor, c, arm, np.array([2]), adjust_space="rotvec")
    assert np.array_equal(default.rotations, rotvec.rotations)


def _shoulder_motion(seed: int, first: np.ndarray, middle: np.ndarray, third: np.ndarray) -> Motion:
    m = _motion(len(first), seed=seed, amplitude=5)
    e = m.euler_angles()
    e[:, 2] = np.c_[first, middle, third]
    return Motion.from_euler(m.skeleton, e, m.translations, m.fps)


def test_gimbal_lock_in_the_channel_order_is_what_the_rotation_vector_space_avoids() -> None:
    """The CMU boxing shoulders' situation in miniature: the donor's middle (X) angle passes
    within 0.5 deg of 90 while first and third angle swing 180 deg in opposite senses (the
    rotation hardly moves: at X = 90 only their sum counts). Scaling the two axes by the base's
    different spreads (the thesis's "euler") turns that swing into a real rotation; the
    default rotation-vector space moves no faster than the sources."""
    t = np.linspace(0, 1, 90)
    swing = 90 * np.tanh((t - 0.5) / 0.03)
    donor = _shoulder_motion(2, swing, 89.5 - 400 * (t - 0.5) ** 2, -swing)
    base = _shoulder_motion(1, 60 * np.sin(4 * t), 30 + 10 * np.sin(3 * t), 15 * np.sin(5 * t))
    c = correspond(np.array([0, 45, 89]), np.array([0, 45, 89]), 30.0, 30.0)
    sources = max(frame_steps_deg(m, np.array([2])).max() for m in (base, donor))
    steps = {space: frame_steps_deg(assemble_motions(base, donor, c, np.array([2, 3, 4]), np.array([2]),
                                                     adjust_space=space), np.array([2])).max()
             for space in ("euler", "rotvec")}
    assert steps["euler"] > 2 * sources
    assert steps["rotvec"] <= sources


def test_constant_donor_rotation_gives_the_base_mean_rotation() -> None:
    base, donor = _motion(50, seed=14), _motion(50, seed=15)
    e = donor.euler_angles()
    e[:, 2] = [10.0, -20.0, 30.0]
    donor = Motion.from_euler(donor.skeleton, e, donor.translations, donor.fps)
    c = correspond(np.array([0, 25, 49]), np.array([0, 25, 49]), 30.0, 30.0)
    with np.errstate(divide="raise", invalid="raise"):
        out = assemble_motions(base, donor, c, np.array([2, 3, 4]), np.array([2]))
    rb = Rotation.from_quat(base.rotations[:, 2])
    mean = rb.mean()          # S = M_Q: the base's mean rotation vector about its mean rotation
    expected = mean * Rotation.from_rotvec((mean.inv() * rb).as_rotvec().mean(axis=0))
    assert _same_rotations(out.rotations[:, 2], np.broadcast_to(expected.as_quat(), (50, 4))) < 1e-6


def test_constant_donor_axis_does_not_divide_by_zero() -> None:
    r = np.zeros((50, 3))
    r[:, 1] = np.linspace(0, 10, 50)
    q = np.random.default_rng(6).normal(20, 5, (50, 3))
    with np.errstate(all="raise"):
        s = adjust_statistics(r, q)
    assert np.all(np.isfinite(s))
    assert np.allclose(s[:, [0, 2]], q[:, [0, 2]].mean(axis=0))       # no variation: the base's mean
    assert s[:, 1].std() == pytest.approx(q[:, 1].std())


def test_wrap_around_180_creates_no_spike() -> None:
    m = _motion(67, seed=7, amplitude=5)
    euler = m.euler_angles()
    # the shoulder's first axis sweeps through +-180 deg, written wrapped, as files do
    euler[:, 2, 0] = (170 + np.arange(67) * 0.7 + 180) % 360 - 180
    whole = Motion.from_euler(m.skeleton, euler, m.translations, m.fps)
    wrapped, donor = whole.slice(0, 60), whole.slice(7, 67)      # both cross the wrap, at other frames
    knots = np.array([0, 10, 30, 59])
    out = assemble_motions(wrapped, donor, correspond(knots, np.array([0, 14, 28, 59]), 30.0, 30.0),
                           np.array([2, 3, 4]), np.array([2]), "bezier", adjust=True)
    steps = frame_steps_deg(out, np.array([2]))
    sources = max(frame_steps_deg(wrapped, np.array([2])).max(), frame_steps_deg(donor, np.array([2])).max())
    assert steps.max() < 3 * sources            # a wrap would make a ~360 deg swing somewhere
    assert np.all(np.isfinite(out.euler_angles()))


def test_an_unmappable_other_rig_is_refused_with_a_clear_message() -> None:
    """Across rigs the figure goes through the canonical roles: a rig whose roles cannot be
    found is refused, naming the missing roles and the call that fixes it."""
    m = _motion(30, seed=8)
    sk = m.skeleton
    other = Skeleton(tuple(n + "_x" for n in sk.joint_names), sk.parents, sk.offsets, sk.channels)
    donor = Motion.from_euler(other, m.euler_angles(), m.translations, m.fps)
    from workbench.errors import AssemblyError, BodyMapError, WorkbenchError

    with pytest.raises(BodyMapError, match="missing roles root, l_shoulder"):
        assemble_motions(m, donor, correspond(np.array([0, 29]), np.array([0, 29]), 30.0, 30.0),
                         np.array([2]), np.array([2]))
    assert issubclass(AssemblyError, WorkbenchError) and issubclass(BodyMapError, WorkbenchError)


def test_rotation_oracle_agrees_with_scipy() -> None:
    m = _motion(5, seed=9)
    ref = Rotation.from_euler("ZXY", m.euler_angles(2), degrees=True).as_quat()
    assert _same_rotations(m.rotations[:, 2], ref) < 1e-6


def test_rotation_vector_adjustment_has_the_base_statistics() -> None:
    from workbench.ops.adjust import adjust_rotations

    base, donor = _motion(70, seed=10), _motion(70, seed=11, amplitude=60)
    out = adjust_rotations(donor.rotations[:, [2, 3]], base.rotations[:, [2, 3]])
    for k, j in enumerate((2, 3)):
        rb, ro, rd = (Rotation.from_quat(x) for x in (base.rotations[:, j], out[:, k], donor.rotations[:, j]))
        vb = (rb.mean().inv() * rb).as_rotvec()
        vo = (rb.mean().inv() * ro).as_rotvec()
        vd = (rd.mean().inv() * rd).as_rotvec()
        assert np.allclose(vo.mean(axis=0), vb.mean(axis=0), atol=1e-6)
        assert np.allclose(vo.std(axis=0), vb.std(axis=0), atol=1e-6)
        assert all(np.corrcoef(vo[:, a], vd[:, a])[0, 1] > 0.999 for a in range(3))
