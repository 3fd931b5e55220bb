"""The canonical body model on its own: axes, units and resampling, against independent expectations.

Expectations here come from the definitions, not from the code: a Z-up (or X-up) figure
built by hand must stand Y-up with its head above its feet and its left still on its left
(the frame (left hip - right hip, up, facing) stays right-handed); the documented facing
convention (a Z-up source facing -Y faces +Z after conversion, see ``data_manifest.yaml``);
body lengths of real files within anthropometric bands; resampled positions equal to hand
interpolation of the source frames.
"""
from __future__ import annotations

import numpy as np
import pytest
from _mocap import MOCAP, manifest

import workbench as wb
from workbench.core.body import (
    ANALYSIS_FPS,
    ROLE_INDEX,
    ROLES,
    BodyMap,
    body_map_for,
    canonical_positions,
    resample_positions,
)

ALL_ROLES = {r: r for r in ROLES}  # a skeleton whose joints are named after the roles

# A standing person, 1.7 m, written out per axis convention (metres). Each is right-handed:
# (left, up, facing) = (+X, +Z, -Y) for Z-up, (+Y, +X, -Z) for X-up, (+X, +Y, +Z) for Y-up
# (left x up = facing, as for any person in a right-handed frame).
_AXES = {"z": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
         "x": ((0, 1, 0), (1, 0, 0), (0, 0, -1)),
         "y": ((1, 0, 0), (0, 1, 0), (0, 0, 1))}
# (sideways to the left, height, forward) of each role, metres
_FIGURE = {
    "root": (0.0, 1.00, 0.0), "spine": (0.0, 1.12, 0.0), "chest": (0.0, 1.30, 0.0),
    "neck": (0.0, 1.50, 0.0), "head": (0.0, 1.62, 0.02),
    "l_shoulder": (0.19, 1.45, 0.0), "l_elbow": (0.22, 1.16, 0.0), "l_wrist": (0.24, 0.90, 0.05),
    "r_shoulder": (-0.19, 1.45, 0.0), "r_elbow": (-0.22, 1.16, 0.0), "r_wrist": (-0.24, 0.90, 0.05),
    "l_hip": (0.09, 0.95, 0.0), "l_knee": (0.10, 0.52, 0.02), "l_ankle": (0.10, 0.09, 0.0),
    "l_toes": (0.11, 0.02, 0.15),
    "r_hip": (-0.09, 0.95, 0.0), "r_knee": (-0.10, 0.52, 0.02), "r_ankle": (-0.10, 0.09, 0.0),
    "r_toes": (-0.11, 0.02, 0.15),
}


def figure(up: str, scale: float = 1.0) -> np.ndarray:
    """(len(ROLES), 3) the standing figure in the ``up`` convention, in units of ``1 / scale`` m."""
    left, vertical, facing = (np.array(a, float) for a in _AXES[up])
    rows = [s * left + h * vertical + f * facing for s, h, f in (_FIGURE[r] for r in ROLES)]
    return np.array(rows) / scale


def _p(pos: np.ndarray, role: str) -> np.ndarray:
    return pos[..., ROLE_INDEX[role], :]


def handedness(pos: np.ndarray, up: np.ndarray) -> float:
    """det(left hip - right hip, up, facing), facing = toes - ankle: > 0 for a true (unmirrored) body."""
    left = _p(pos, "l_hip") - _p(pos, "r_hip")
    facing = _p(pos, "l_toes") - _p(pos, "l_ankle")
    return float(np.linalg.det(np.stack([left, up, facing])))


# ------------------------------------------------------------------------------ up axes
@pytest.mark.parametrize("up", ["y", "z", "x"])
def test_figure_of_every_up_axis_stands_y_up_unmirrored(up):
    source = figure(up)
    assert handedness(source, np.array(_AXES[up][1], float)) > 0      # the hand-built figure is a true body
    pos = BodyMap(ALL_ROLES, up=up, unit_to_metres=1.0).to_y_up_metres(source)
    # head above the feet, by the figure's own height
    assert _p(pos, "head")[1] - _p(pos, "l_ankle")[1] == pytest.approx(1.62 - 0.09)
    assert _p(pos, "head")[1] > _p(pos, "neck")[1] > _p(pos, "root")[1] > _p(pos, "l_knee")[1]
    # left stays left: still right-handed in the Y-up frame
    assert handedness(pos, np.array([0.0, 1.0, 0.0])) > 0
    # lengths are unchanged by the change of axes
    np.testing.assert_allclose(np.linalg.norm(pos - _p(pos, "root"), axis=-1),
                               np.linalg.norm(source - _p(source, "root"), axis=-1), rtol=0, atol=1e-12)


def test_z_up_facing_minus_y_faces_plus_z():
    # data_manifest.yaml: a Z-up figure facing -Y faces +Z after conversion, as the others do.
    pos = BodyMap(ALL_ROLES, up="z", unit_to_metres=1.0).to_y_up_metres(figure("z"))
    np.testing.assert_allclose(pos, figure("y"), rtol=0, atol=1e-12)
    facing = _p(pos, "l_toes") - _p(pos, "l_ankle")
    assert facing[2] > 0.14 and abs(facing[0]) < 0.02


# ------------------------------------------------------------------------------ units
@pytest.mark.parametrize("unit, scale", [(0.01, 0.01), (0.0254, 0.0254), (0.45 * 0.0254, 0.45 * 0.0254), (1.0, 1.0)])
def test_unit_to_metres_by_hand(unit, scale):
    # The figure written in the file's unit (cm, inch, CMU ASF unit, m) comes out in metres.
    pos = BodyMap(ALL_ROLES, up="y", unit_to_metres=unit).to_y_up_metres(figure("y", scale))
    np.testing.assert_allclose(pos, figure("y"), rtol=1e-12, atol=1e-12)
    assert float(np.linalg.norm(_p(pos, "l_hip") - _p(pos, "l_knee"))) == pytest.approx(0.431, abs=1e-3)


def test_centimetres_by_hand():
    bm = BodyMap(ALL_ROLES, up="z", unit_to_metres=0.01)
    np.testing.assert_allclose(bm.to_y_up_metres(np.array([[100.0, 200.0, 300.0]])), [[1.0, 3.0, -2.0]],
                               rtol=0, atol=1e-12)


# One standing or walking clip per source. Bands (metres): femur (hip joint centre to knee
# joint centre) of an adult of 1.55-1.90 m is about 0.245 x stature = 0.38-0.47; the head
# joint (skull base to mid-head) lies 0.1-0.3 m below the vertex, so 1.25-1.65 m above the
# lowest foot point. A unit off by 25% leaves at least one band.
FEMUR_M = (0.36, 0.46)
HEAD_HEIGHT_M = (1.25, 1.65)
REAL_CLIPS = ["bandai_ds1/dataset-1_walk_normal_001.bvh", "cmu_asfamc/07_05.amc", "cmu_asfamc/09_06.amc",
              "cmu_bfa_m21/content_walk.bvh", "cmu_bfa_m21/style_HAPPY.bvh",
              "cmu_style_walks/neutral_1_EDIT_LOOP.bvh", "hachaj_karate/sr1_age_uke_left_00.bvh"]


def _real(rel: str) -> tuple[wb.Motion, BodyMap]:
    entry = manifest().entry(rel)
    spec = manifest().sources[entry.source]
    return wb.load_motion(MOCAP / rel, fps=spec.fps_override), body_map_for(spec, manifest().unit_for(entry))


@pytest.mark.realdata
@pytest.mark.parametrize("rel", REAL_CLIPS)
def test_real_bodies_have_adult_lengths_in_metres_and_stand_upright(rel):
    motion, body_map = _real(rel)
    pos = canonical_positions(motion, body_map).astype(np.float64)
    femur = np.median(np.linalg.norm(_p(pos, "l_hip") - _p(pos, "l_knee"), axis=-1))
    head = np.median(_p(pos, "head")[:, 1] - pos[:, :, 1].min(axis=1))
    assert FEMUR_M[0] <= femur <= FEMUR_M[1], f"{rel}: femur {femur:.3f} m"
    assert HEAD_HEIGHT_M[0] <= head <= HEAD_HEIGHT_M[1], f"{rel}: head joint {head:.3f} m above the feet"
    # standing: the head above the root above the ankles in nearly every frame
    above = (_p(pos, "head")[:, 1] > _p(pos, "root")[:, 1]) & (_p(pos, "root")[:, 1] > _p(pos, "l_ankle")[:, 1])
    assert above.mean() > 0.95


def _forward(pos: np.ndarray) -> np.ndarray:
    """(F, 3) left x up: where a true (unmirrored) body faces."""
    left = _p(pos, "l_hip") - _p(pos, "r_hip") + _p(pos, "l_shoulder") - _p(pos, "r_shoulder")
    return np.cross(left, [0.0, 1.0, 0.0])


@pytest.mark.realdata
@pytest.mark.parametrize("rel", ["bandai_ds1/dataset-1_walk_normal_001.bvh", "cmu_asfamc/07_05.amc",
                                 "cmu_bfa_m21/content_walk.bvh", "cmu_style_walks/neutral_1_EDIT_LOOP.bvh"])
def test_real_walks_go_where_the_body_faces(rel):
    # Left stays left: a walk moves along left x up (a mirrored body would walk backward).
    pos = canonical_positions(*_real(rel)).astype(np.float64)
    step = np.diff(_p(pos, "root"), axis=0) * [1.0, 0.0, 1.0]
    forward = _forward(pos)[:-1]
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    # most of the horizontal path is covered along the facing direction
    assert np.einsum("fi,fi->f", step, forward).sum() > 0.8 * np.linalg.norm(step, axis=1).sum()


@pytest.mark.realdata
@pytest.mark.parametrize("rel, side", [("hachaj_karate/sr1_mae_geri_left_00.bvh", "l"),
                                       ("hachaj_karate/sr1_mae_geri_right_00.bvh", "r")])
def test_karate_front_kick_goes_forward_with_the_named_foot(rel, side):
    # The named foot of a front kick (mae geri) reaches well in front of the root.
    pos = canonical_positions(*_real(rel)).astype(np.float64)
    forward = _forward(pos)
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    reach = np.einsum("fi,fi->f", _p(pos, f"{side}_ankle") - _p(pos, "root"), forward)
    other = np.einsum("fi,fi->f", _p(pos, f"{'r' if side == 'l' else 'l'}_ankle") - _p(pos, "root"), forward)
    assert reach.max() > 0.5 and reach.max() > other.max() + 0.2


# ------------------------------------------------------------------------------ resampling
def _samples(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 4, 3))


def test_resampling_keeps_the_source_frame_times_exactly():
    x = _samples(41)
    # 120 -> 30 fps: output frame i is source frame 4 i
    np.testing.assert_array_equal(resample_positions(x, 120.0, 30.0), x[::4])
    # 100 -> 30 fps: output frames 0, 3, 6, ... are at source frames 0, 10, 20, ...
    out = resample_positions(x, 100.0, 30.0)
    np.testing.assert_allclose(out[::3], x[::10], rtol=0, atol=1e-12)
    # 60 -> 30 fps: every other frame
    np.testing.assert_array_equal(resample_positions(x, 60.0, 30.0), x[::2])


def test_resampling_interpolates_linearly_between_frames_by_hand():
    x = _samples(41, seed=1)
    # 100 -> 30 fps: output frame 1 is at 1/30 s = source frame 3 + 1/3, frame 2 at 6 + 2/3
    out = resample_positions(x, 100.0, 30.0)
    np.testing.assert_allclose(out[1], (2 * x[3] + x[4]) / 3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[2], (x[6] + 2 * x[7]) / 3, rtol=0, atol=1e-12)
    # 41 frames at 100 fps last 0.40 s: frames 0 .. 12 at 30 fps (12/30 = 0.40 s)
    assert out.shape == (13, 4, 3)
    np.testing.assert_allclose(out[12], x[40], rtol=0, atol=1e-12)
    # 60 -> 120 fps: odd frames are the midpoints
    up = resample_positions(x, 60.0, 120.0)
    assert up.shape == (81, 4, 3)
    np.testing.assert_allclose(up[1::2], 0.5 * (x[:-1] + x[1:]), rtol=0, atol=1e-12)
    # 120 -> 30 fps of a ramp is the ramp at a quarter of the frames
    ramp = np.arange(13, dtype=float)[:, None, None] * np.ones((1, 2, 3))
    np.testing.assert_array_equal(resample_positions(ramp, 120.0, 30.0)[:, 0, 0], [0.0, 4.0, 8.0, 12.0])


@pytest.mark.realdata
@pytest.mark.parametrize("rel, step", [("cmu_asfamc/07_05.amc", 4), ("cmu_style_walks/neutral_1_EDIT_LOOP.bvh", 4),
                                       ("cmu_bfa_m21/content_walk.bvh", 2),
                                       ("hachaj_karate/sr1_age_uke_left_00.bvh", None)])
def test_canonical_positions_of_real_files_at_30_fps_are_the_source_frames(rel, step):
    motion, body_map = _real(rel)
    native = body_map.to_y_up_metres(motion.global_positions()[:, body_map.joint_indices(motion.joint_names)])
    pos = canonical_positions(motion, body_map)
    assert pos.shape[1:] == (len(ROLES), 3) and pos.dtype == np.float32
    duration = (motion.n_frames - 1) / motion.fps
    assert pos.shape[0] == int(np.floor(duration * ANALYSIS_FPS + 1e-9)) + 1
    if step is not None:                               # 120 or 60 fps: every step-th source frame
        np.testing.assert_allclose(pos, native[::step][: pos.shape[0]], rtol=0, atol=1e-5)
    else:                                              # 100 fps: frames 0, 3, 6 .. are 0, 10, 20 ..
        np.testing.assert_allclose(pos[::3], native[::10][: len(pos[::3])], rtol=0, atol=1e-5)
        third = (2 * native[3:-1:10] + native[4::10]) / 3           # frame 1 + 3k at 3 1/3 + 10k
        np.testing.assert_allclose(pos[1::3], third[: len(pos[1::3])], rtol=0, atol=1e-5)
    native_fps = canonical_positions(motion, body_map, fps=None)
    np.testing.assert_allclose(native_fps, native, rtol=0, atol=1e-5)
