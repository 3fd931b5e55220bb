"""Every built-in feature against the slow per-frame oracle (``tests/_feature_oracle.py``).

The oracle is written from the documented definitions with explicit loops; here it is
compared with the vectorised catalogue on random poses (smooth random limb motion, noisy
walks, several clips stacked with ``clip_starts``), on whole real clips, and on a few real
frames labelled by hand. A constant, mirrored or shifted feature fails here even where
invariance or batched-versus-single checks would pass.
"""
from __future__ import annotations

import _feature_oracle as oracle
import numpy as np
import pytest
from _mocap import MOCAP, manifest

import workbench as wb
import workbench.features as wf
from workbench.core.body import ROLE_INDEX, ROLES, body_map_for, canonical_positions
from workbench.features.synthetic import T_POSE, synthetic_punches, synthetic_walk

FPS = 30.0
NAMES = wf.feature_set("catalogue").features


def test_the_oracle_covers_every_catalogue_feature():
    assert set(oracle.FEATURES) == set(NAMES) and len(NAMES) == 43


def random_motion(n_frames: int, seed: int, heading_deg: float = 0.0) -> np.ndarray:
    """(F, len(ROLES), 3) float64: a T-pose whose limbs wander smoothly (random walks of
    up to ~0.5 m, so elbows and knees bend, hands cross and rise, feet lift) while the body
    drifts and turns; every feature crosses its thresholds somewhere."""
    rng = np.random.default_rng(seed)
    base = np.array([T_POSE[r] for r in ROLES])
    drift = np.cumsum(rng.normal(scale=0.03, size=(n_frames, len(ROLES), 3)), axis=0)
    limbs = [ROLE_INDEX[r] for r in ROLES if r.split("_")[-1] in ("elbow", "wrist", "knee", "ankle", "toes")]
    pos = np.repeat(base[None], n_frames, axis=0)
    pos[:, limbs] += 0.6 * np.tanh(drift[:, limbs])
    pos += rng.normal(scale=0.004, size=pos.shape)                 # small jitter on every joint
    t = np.arange(n_frames) / FPS
    heading = np.radians(heading_deg + 40.0 * np.sin(0.7 * t))
    c, s = np.cos(heading), np.sin(heading)
    x, z = pos[..., 0].copy(), pos[..., 2].copy()
    pos[..., 0] = c[:, None] * x + s[:, None] * z
    pos[..., 2] = -s[:, None] * x + c[:, None] * z
    pos[..., 0] += np.cumsum(rng.normal(scale=0.02, size=n_frames))[:, None]
    pos[..., 2] += np.cumsum(rng.normal(scale=0.02, size=n_frames))[:, None]
    return pos


def bending_motion(n_frames: int) -> np.ndarray:
    """(F, len(ROLES), 3) float64: the T-pose bowing forward about the root to 100 degrees and
    back up while both hands sink to the floor (trunk horizontal, hands low)."""
    base = np.array([T_POSE[r] for r in ROLES])
    pos = np.repeat(base[None], n_frames, axis=0)
    pitch = np.radians(100.0 * np.sin(np.pi * np.arange(n_frames) / (n_frames - 1)))
    upper = [ROLE_INDEX[r] for r in ("spine", "chest", "neck", "head", "l_shoulder", "l_elbow", "l_wrist",
                                     "r_shoulder", "r_elbow", "r_wrist")]
    rel = pos[:, upper] - pos[:, [ROLE_INDEX["root"]]]
    c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    y, z = rel[..., 1].copy(), rel[..., 2].copy()
    rel[..., 1], rel[..., 2] = c * y - s * z, s * y + c * z           # about +X: the head goes to +Z
    pos[:, upper] = pos[:, [ROLE_INDEX["root"]]] + rel
    sink = np.sin(np.pi * np.arange(n_frames) / (n_frames - 1))
    for wrist in ("l_wrist", "r_wrist"):
        pos[:, ROLE_INDEX[wrist], 1] = (1 - sink) * pos[:, ROLE_INDEX[wrist], 1] + sink * 0.1
    return pos


def assert_matches_oracle(pos: np.ndarray, fps: float, clip_starts=None, what: str = "") -> np.ndarray:
    got = wf.compute_features(pos, fps, "catalogue", clip_starts=clip_starts) if clip_starts is not None else (
        wf.compute_features(pos, fps, "catalogue"))
    want = oracle.reference_table(pos, fps, NAMES, clip_starts)
    bad = {n: int((got[:, j] != want[:, j]).sum()) for j, n in enumerate(NAMES) if (got[:, j] != want[:, j]).any()}
    assert not bad, f"{what}: frames differing from the oracle per feature: {bad}"
    return want


@pytest.mark.parametrize("seed", range(4))
def test_random_poses_match_the_oracle(seed):
    pos = random_motion(150, seed, heading_deg=60.0 * seed)
    want = assert_matches_oracle(pos, FPS, what=f"seed {seed}")
    # the random poses exercise both states of most features (not a vacuous comparison)
    assert sum(len(np.unique(want[:, j])) > 1 for j in range(len(NAMES))) >= 20


def test_every_feature_takes_every_value_somewhere_in_the_random_poses():
    pos = np.concatenate([random_motion(150, seed, 60.0 * seed)[25:125] for seed in range(6)]
                         + [synthetic_walk(100, FPS, speed=s, noise_m=0.01, seed=s, dtype=np.float64)
                            for s in range(2)] + [bending_motion(100)]
                         # issue 12's rows: a hopping run (flight phases) and straight punches
                         + [synthetic_walk(100, FPS, speed=3.0, stride_hz=1.4, hop_m=0.06, dtype=np.float64),
                            synthetic_punches(100, FPS, heading_deg=30.0, dtype=np.float64)])
    starts = np.arange(0, len(pos), 100)
    want = assert_matches_oracle(pos, FPS, clip_starts=starts, what="stacked clips")
    constant = [n for j, n in enumerate(NAMES) if len(np.unique(want[:, j])) == 1]
    assert constant == [], f"never switches in the test poses: {constant}"


@pytest.mark.parametrize("fps, seed", [(30.0, 10), (60.0, 11), (120.0, 12)])
def test_walks_at_other_rates_and_stacked_clips_of_different_lengths_match_the_oracle(fps, seed):
    parts = [synthetic_walk(n, fps, speed=v, heading_deg=h, turn_deg_per_s=t, noise_m=0.01, seed=seed + k,
                            dtype=np.float64)
             for k, (n, v, h, t) in enumerate([(90, 1.3, 0.0, 0.0), (1, 1.0, 10.0, 0.0), (47, 2.5, -120.0, 30.0),
                                                (3, 0.0, 45.0, 0.0), (64, 0.6, 200.0, -40.0)])]
    starts = np.cumsum([0] + [len(p) for p in parts[:-1]])
    assert_matches_oracle(np.concatenate(parts), fps, clip_starts=starts, what=f"{fps} fps")


def test_thresholds_given_as_arguments_match_the_oracle():
    pos = random_motion(120, 99)
    for name, kw in [("F1", dict(on=0.3, off=0.1)), ("F3", dict(on=90.0, off=140.0)),
                     ("right_hand_forward_motion", dict(on=1.0, off=0.5)), ("root_slow", dict(on=1.0, off=2.0))]:
        assert getattr(wf, name)(pos, FPS, **kw).tolist() == oracle.reference(name, pos, FPS, **kw).tolist(), name


# ------------------------------------------------------------------------------ real data
REAL = ["bandai_ds1/dataset-1_walk_normal_001.bvh", "bandai_ds1/dataset-1_punch_normal_001.bvh",
        "cmu_asfamc/09_06.amc", "hachaj_karate/sr1_mae_geri_left_00.bvh", "cmu_bfa_m21/style_HAPPY.bvh"]


def _canonical(rel: str) -> np.ndarray:
    entry = manifest().entry(rel)
    spec = manifest().sources[entry.source]
    motion = wb.load_motion(MOCAP / rel, fps=spec.fps_override)
    return canonical_positions(motion, body_map_for(spec, manifest().unit_for(entry))).astype(np.float64)


@pytest.mark.realdata
@pytest.mark.parametrize("rel", REAL)
def test_real_clips_match_the_oracle(rel):
    assert_matches_oracle(_canonical(rel), FPS, what=rel)


# Real frames labelled by hand: the pose read off the joint positions in the body's frame
# (numbers in the comments, measured on the canonical positions at 30 fps).
LABELLED = [
    # walk, frame 20: right ankle 0.27 m ahead of the left along the facing direction; arms
    # hanging nearly straight (elbows 173 and 162 deg); walking, so the root is not at rest
    ("bandai_ds1/dataset-1_walk_normal_001.bvh", 20, {"F1": 1, "F2": 0, "F3": 0, "F4": 0, "root_slow": 0}),
    # punch, frame 0: guard, both elbows bent (44 and 43 deg), both wrists 0.14-0.15 m in
    # front of the torso plane, trunk upright
    ("bandai_ds1/dataset-1_punch_normal_001.bvh", 0, {"F3": 1, "F4": 1, "right_hand_in_front": 1,
                                                       "left_hand_in_front": 1, "spine_horizontal": 0}),
    # left front kick (mae geri) at the frame where the left ankle is highest: left thigh
    # 113 deg from the trunk line, left ankle 1.13 m above the floor, right foot on it (0 m),
    # right thigh along the trunk (2 deg)
    ("hachaj_karate/sr1_mae_geri_left_00.bvh", "peak", {"left_femur_abducted": 1, "left_foot_raised": 1,
                                                         "right_foot_raised": 0, "right_femur_abducted": 0}),
]


@pytest.mark.realdata
@pytest.mark.parametrize("rel, frame, labels", LABELLED, ids=[f"{r.split('/')[1]}-{f}" for r, f, _ in LABELLED])
def test_hand_labelled_real_frames(rel, frame, labels):
    pos = _canonical(rel)
    if frame == "peak":                       # the frame where the left ankle is highest
        frame = int(np.argmax(pos[:, ROLE_INDEX["l_ankle"], 1]))
    got = wf.compute_features(pos, FPS, "catalogue")[frame]
    want = oracle.reference_table(pos, FPS, NAMES)[frame]
    for name, label in labels.items():
        j = NAMES.index(name)
        assert (int(got[j]), int(want[j])) == (label, label), f"{rel} frame {frame} {name}"
