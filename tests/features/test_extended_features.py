"""Issue 12's features beyond the thesis (flight phase, arm stretched forward), the span that
holds them across a motion, and the sets ``legs_extended`` / ``arms_extended``.

Expected values are derived by hand from the documented definitions (the pose and the
thresholds are simple enough to solve on paper, the derivation is in the comments) or come
from the slow oracle ``tests/_feature_oracle.py``; never from the code under test.
"""
from __future__ import annotations

import functools
import math

import _feature_oracle as oracle
import numpy as np
import pytest

import workbench.features as wf
from workbench.core.body import ROLE_INDEX, ROLES
from workbench.errors import FeatureError
from workbench.features import catalogue
from workbench.features.synthetic import T_POSE, synthetic_punches, synthetic_walk

FPS = 30.0
NAN = math.nan


def t_pose(n_frames: int) -> np.ndarray:
    return np.repeat(np.array([T_POSE[r] for r in ROLES], dtype=np.float64)[None], n_frames, axis=0)


def frames_on(values: np.ndarray) -> list[int]:
    return np.flatnonzero(values == 1).tolist()


# ----------------------------------------------------------------------------------------
# centred_extreme
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("largest, expected", [
    # clip 0 = [0, 5, 1, nan, 2], clip 1 = [7, 0, 0]; windows of 3 clipped to each clip,
    # NaN skipped, never reaching into the other clip
    (True, [5, 5, 5, 2, 2, 7, 7, 0]),
    (False, [0, 0, 1, 1, 2, 0, 0, 0]),
])
def test_centred_extreme_stays_inside_each_clip(largest, expected) -> None:
    x = np.array([0, 5, 1, NAN, 2, 7, 0, 0], dtype=np.float64)
    got = wf.centred_extreme(x, 3, np.array([0, 5]), largest=largest)
    assert got.tolist() == expected
    # each clip alone gives its rows of the stacked result
    alone = np.concatenate([wf.centred_extreme(x[:5], 3, largest=largest),
                            wf.centred_extreme(x[5:], 3, largest=largest)])
    assert alone.tolist() == expected


def test_centred_extreme_of_nan_only_windows_and_small_windows() -> None:
    x = np.array([NAN, NAN, NAN, 1.0, 4.0], dtype=np.float32)
    got = wf.centred_extreme(x, 3)
    assert got.dtype == np.float32
    assert np.isnan(got[:2]).all() and got[2:].tolist() == [1.0, 4.0, 4.0]
    assert wf.centred_extreme(x, 9).tolist()[1:] == [4.0] * 4         # a window longer than the clip
    np.testing.assert_array_equal(wf.centred_extreme(x, 1), x)
    assert wf.centred_extreme(np.zeros(0), 5).shape == (0,)
    # one-frame clips: their own value
    assert wf.centred_extreme(np.array([3.0, 1.0, 2.0]), 5, np.array([0, 1, 2])).tolist() == [3.0, 1.0, 2.0]
    for bad in (0, 2, -3):
        with pytest.raises(FeatureError, match="odd number"):
            wf.centred_extreme(x, bad)


# ----------------------------------------------------------------------------------------
# flight_phase
# ----------------------------------------------------------------------------------------
def test_flight_phase_of_a_short_hop_holds_for_the_span() -> None:
    # A T-pose (toes at 0 m, humerus 0.30 m) lifted by 0.10 m = 0.33 hl in frames 40-42:
    # the floor level is the median lowest foot point, 0 m; 0.33 hl >= on = 0.15, so every
    # frame within 10 frames of the hop (30 .. 52) reads ON, every other frame 0 < off.
    pos = t_pose(100)
    pos[40:43, :, 1] += 0.10
    assert frames_on(wf.flight_phase(pos, FPS)) == list(range(30, 53))
    assert frames_on(wf.flight_phase(pos, FPS, span=1)) == [40, 41, 42]          # per frame
    assert frames_on(wf.flight_phase(pos, FPS, span=5)) == list(range(38, 45))
    # 0.04 m = 0.133 hl is inside the band (0.08 .. 0.15): never switches on from OFF
    low = t_pose(100)
    low[40:43, :, 1] += 0.04
    assert frames_on(wf.flight_phase(low, FPS)) == []


def test_flight_phase_needs_both_feet_off_the_floor() -> None:
    pos = t_pose(60)
    for role in ("l_ankle", "l_toes"):                  # one foot lifted 0.3 m, the other down
        pos[20:30, ROLE_INDEX[role], 1] += 0.3
    assert frames_on(wf.flight_phase(pos, FPS)) == []
    for role in ("r_ankle", "r_toes"):                  # both: the lowest foot point rises by 0.3 m
        pos[25:28, ROLE_INDEX[role], 1] += 0.3
    assert frames_on(wf.flight_phase(pos, FPS)) == list(range(15, 38))


def test_flight_phase_is_on_across_a_hopping_run_and_off_across_a_walk() -> None:
    walk = synthetic_walk(120, FPS, dtype=np.float64)
    run = synthetic_walk(120, FPS, speed=3.0, stride_hz=1.4, hop_m=0.06, dtype=np.float64)
    assert frames_on(wf.flight_phase(walk, FPS)) == []
    assert frames_on(wf.flight_phase(run, FPS)) == list(range(120))
    for pos in (walk, run):
        assert wf.flight_phase(pos, FPS).tolist() == oracle.reference("flight_phase", pos, FPS).tolist()
    # per frame, the run's flight phases are separate short segments, one per step: 2 steps
    # per stride, 1.4 strides/s, 4 s -> 11 hops that start inside the 120 frames
    per_frame = wf.flight_phase(run, FPS, span=1)
    assert int(np.sum(np.diff(per_frame) == 1)) == 11
    assert per_frame.tolist() == oracle.reference("flight_phase", run, FPS, span=1).tolist()


def test_flight_phase_stacked_clips_have_their_own_floor_level() -> None:
    """Each clip's floor level is its own median: a clip standing 0.5 m higher (a stage) is
    no flight, and the hop of the first clip does not reach into the second."""
    hop = t_pose(50)
    hop[45:48, :, 1] += 0.10
    stage = t_pose(50)
    stage[:, :, 1] += 0.5
    pos = np.concatenate([hop, stage])
    got = wf.flight_phase(pos, FPS, clip_starts=np.array([0, 50]))
    assert frames_on(got) == list(range(35, 50))
    assert got.tolist() == oracle.reference("flight_phase", pos, FPS, clip_starts=[0, 50]).tolist()


# ----------------------------------------------------------------------------------------
# arm stretched forward
# ----------------------------------------------------------------------------------------
def test_arms_stretched_forward_in_synthetic_punches() -> None:
    # synthetic_punches: humerus 0.30 m; the wrist is 0.15 + 0.35 sin^2(2 pi u) m in front of
    # its shoulder during the first half of a punch (u = phase), 0.15 m otherwise; in hl
    # 0.5 + 1.167 sin^2. >= on 1.3 hl <=> sin^2 >= 0.686 <=> u in [0.155, 0.345] <=> frames
    # 5 .. 10 of the right punch (frames 0 .. 29); < off 1.1 hl <=> sin^2 < 0.514 <=> u
    # outside [0.127, 0.373], i.e. from frame 12 on. With the span of 11 frames (+-5): ON
    # from frame 0 (its window reaches frame 5) to 16 (its window reaches frame 11, in the
    # band, the state holds), OFF from 17. The left punch is the same 30 frames later.
    pos = synthetic_punches(60, FPS, dtype=np.float64)
    assert frames_on(wf.right_arm_stretched_forward(pos, FPS)) == list(range(0, 17))
    assert frames_on(wf.left_arm_stretched_forward(pos, FPS)) == list(range(30, 47))
    assert frames_on(wf.right_arm_stretched_forward(pos, FPS, span=1)) == list(range(5, 12))
    # heading does not matter (facing from hips and shoulders)
    turned = synthetic_punches(60, FPS, heading_deg=135.0, dtype=np.float64)
    assert frames_on(wf.right_arm_stretched_forward(turned, FPS)) == list(range(0, 17))
    # a T-pose arm points sideways: 0 hl forward
    assert frames_on(wf.right_arm_stretched_forward(t_pose(20), FPS)) == []


def test_a_short_reach_stays_off() -> None:
    # reach 0.35 m = 1.17 hl: inside the band from below, never ON
    pos = synthetic_punches(60, FPS, reach_m=0.35, dtype=np.float64)
    assert frames_on(wf.right_arm_stretched_forward(pos, FPS)) == []


# ----------------------------------------------------------------------------------------
# definitions, quantities, sets
# ----------------------------------------------------------------------------------------
def test_definitions_of_the_new_rows() -> None:
    flight = catalogue.feature_definition("flight_phase")
    assert (flight.relation, flight.roles, flight.unit, flight.on, flight.off, flight.span) == (
        "floor_clearance", ("l_ankle", "l_toes", "r_ankle", "r_toes"), "hl", 0.15, 0.08, 21)
    assert flight.joints == ("l_shoulder", "l_elbow", "r_shoulder", "r_elbow", "l_ankle", "l_toes", "r_ankle",
                             "r_toes")             # its roles and the humerus of its unit, ROLES order
    left = catalogue.feature_definition("left_arm_stretched_forward")
    assert (left.relation, left.roles, left.on, left.off, left.span) == (
        "forward_offset", ("l_wrist", "l_shoulder"), 1.3, 1.1, 11)
    assert "left shoulder" in left.description and "span" in wf.flight_phase.__doc__
    with pytest.raises(FeatureError, match="span"):
        catalogue.FeatureDef("x", "speed", ("root",), "hl/s", 2.0, 1.0, window=5, span=5)    # a rate
    with pytest.raises(FeatureError, match="span"):
        catalogue.FeatureDef("x", "forward_offset", ("r_wrist", "r_shoulder"), "hl", 1.3, 1.1, span=4)


def test_quantities_of_spanned_features_are_what_they_threshold() -> None:
    pos = t_pose(100)
    pos[40:43, :, 1] += 0.10
    q = wf.feature_quantities(pos, FPS, "legs_extended")
    assert int(q.thresholds.loc["flight_phase", "span"]) == 21 and q.thresholds["span"].isna().sum() == 3
    clearance = q.values["flight_phase"].to_numpy()
    np.testing.assert_allclose(clearance[30:53], 0.10 / 0.30, rtol=1e-12)
    np.testing.assert_allclose(np.delete(clearance, np.s_[30:53]), 0.0, atol=1e-12)
    reg = wf.DEFAULT_REGISTRY.copy()
    reg.register_feature("flight_frame", functools.partial(wf.flight_phase, span=1), joints=("l_ankle",))
    reg.register_feature_set("per_frame", ["flight_frame"])
    per_frame = wf.feature_quantities(pos, FPS, "per_frame", registry=reg)
    assert int(per_frame.thresholds.loc["flight_frame", "span"]) == 1
    assert np.flatnonzero(per_frame.values["flight_frame"].to_numpy() > 0.1).tolist() == [40, 41, 42]


def test_the_thesis_sets_are_unchanged_and_the_extended_sets_sit_beside_them() -> None:
    legs, arms, table1 = (wf.feature_set(n) for n in ("legs", "arms", "table1"))
    assert (legs.features, arms.features, table1.features) == (("F1", "F2"), ("F3", "F4"), ("F1", "F2", "F3", "F4"))
    legs_x, arms_x = wf.feature_set("legs_extended"), wf.feature_set("arms_extended")
    assert legs_x.features == ("F1", "F2", "flight_phase", "root_slow") and legs_x.joints == legs.joints
    assert arms_x.features == ("right_arm_stretched_forward", "left_arm_stretched_forward")
    assert arms_x.joints == arms.joints and legs_x.cardinalities == (2, 2, 2, 2)
    assert set(legs_x.features + arms_x.features) <= set(wf.feature_set("catalogue").features)


def test_a_walk_and_a_run_differ_in_legs_extended_but_not_in_legs() -> None:
    walk = synthetic_walk(90, FPS, dtype=np.float64)
    run = synthetic_walk(90, FPS, speed=3.0, stride_hz=0.9, hop_m=0.06, dtype=np.float64)
    # the same gait phase (F1, F2) ...
    assert wf.compute_features(walk, FPS, "legs").tolist() == wf.compute_features(run, FPS, "legs").tolist()
    # ... but the run is airborne in every window, the walk never; both travel (root not at rest)
    x_walk, x_run = wf.compute_features(walk, FPS, "legs_extended"), wf.compute_features(run, FPS, "legs_extended")
    assert x_walk[:, 2:].tolist() == [[0, 0]] * 90 and x_run[:, 2:].tolist() == [[1, 0]] * 90
