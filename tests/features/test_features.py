"""Relational features on synthetic poses with hand-computed expected values.

The reference pose is a standing T-pose facing +Z (Y up, left = +X), metres:
humerus 0.30, forearm 0.25, shoulder width 0.40, hip width 0.20, femur 0.45.
"""
from __future__ import annotations

import _feature_oracle as feature_oracle
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import workbench.features as wf
from workbench.core.body import ROLE_INDEX, ROLES
from workbench.features import registry as registry_module
from workbench.features.context import centred_velocity
from workbench.features.synthetic import T_POSE, synthetic_walk

FPS = 30.0
HL = 0.30  # humerus length of T_POSE
HW = 0.20  # hip width


def t_pose(n_frames: int = 1) -> np.ndarray:
    """(n_frames, len(ROLES), 3) float64 T-pose facing +Z, built from ROLES."""
    one = np.array([T_POSE[r] for r in ROLES], dtype=np.float64)
    return np.repeat(one[None], n_frames, axis=0)


def set_role(pos: np.ndarray, role: str, xyz) -> np.ndarray:
    """Set one role in every frame (xyz (3,) or (F, 3)); returns pos."""
    pos[:, ROLE_INDEX[role], :] = xyz
    return pos


def rotate_y(pos: np.ndarray, degrees: float, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotate every frame about the world vertical (through the origin), then translate."""
    rot = Rotation.from_euler("y", degrees, degrees=True)
    flat = rot.apply(pos.reshape(-1, 3)) + np.asarray(translation)
    return flat.reshape(pos.shape)


def moving(pos: np.ndarray, role: str, velocity) -> np.ndarray:
    """Move one role at a constant velocity (m/s) from its position in frame 0."""
    t = np.arange(pos.shape[0])[:, None] / FPS
    pos[:, ROLE_INDEX[role], :] = pos[0, ROLE_INDEX[role], :] + t * np.asarray(velocity)
    return pos


def arm_at_angle(pos: np.ndarray, side: str, angles_deg) -> np.ndarray:
    """Set the elbow's interior angle per frame: upper arm horizontal outward (T-pose),
    forearm turned forward in the horizontal plane; 180 = straight."""
    theta = np.radians(np.asarray(angles_deg, dtype=np.float64))
    out = 1.0 if side == "l" else -1.0
    elbow = np.array(T_POSE[f"{side}_elbow"])
    # elbow -> shoulder points inward (-out * X); the forearm makes angle theta with it.
    fore = np.stack([-out * np.cos(theta), np.zeros_like(theta), np.sin(theta)], axis=1)
    pos[:, ROLE_INDEX[f"{side}_wrist"], :] = elbow + 0.25 * fore
    return pos


def arms_down(pos: np.ndarray) -> np.ndarray:
    for side, x in (("l", 0.2), ("r", -0.2)):
        set_role(pos, f"{side}_elbow", (x, 1.15, 0.0))
        set_role(pos, f"{side}_wrist", (x, 0.90, 0.0))
    return pos


def values(name: str, pos: np.ndarray, **kw) -> list[int]:
    return getattr(wf, name)(pos, FPS, **kw).tolist()


# --------------------------------------------------------------------------------------
# hysteresis and helpers
# --------------------------------------------------------------------------------------
def test_hysteresis_holds_between_thresholds():
    x = np.array([0.0, 5.0, 3.0, 1.0, 3.0, 5.0, 3.0, 0.5])
    assert wf.hysteresis(x, 4.0, 2.0).tolist() == [0, 1, 1, 0, 0, 1, 1, 0]


def test_hysteresis_low_values_switch_on():
    angles = np.array([100.0, 115.0, 130.0, 115.0, 100.0, 120.0, 121.0])
    assert wf.hysteresis(angles, 110.0, 120.0).tolist() == [1, 1, 0, 0, 1, 1, 0]


def test_hysteresis_initial_state():
    band = np.full(4, 3.0)
    assert wf.hysteresis(band, 4.0, 2.0).tolist() == [1, 1, 1, 1]       # 3 >= midpoint 3
    assert wf.hysteresis(band - 0.5, 4.0, 2.0).tolist() == [0, 0, 0, 0]  # below midpoint
    assert wf.hysteresis(band - 0.5, 4.0, 2.0, initial=1).tolist() == [1, 1, 1, 1]
    assert wf.hysteresis(band, 4.0, 2.0, initial=0).tolist() == [0, 0, 0, 0]
    assert wf.hysteresis(np.zeros(0), 4.0, 2.0).tolist() == []


def test_hysteresis_nan_holds_previous_state():
    x = np.array([5.0, np.nan, np.nan, 0.0, np.nan])
    assert wf.hysteresis(x, 4.0, 2.0).tolist() == [1, 1, 1, 0, 0]


def test_ternary_hysteresis_forward_backward_still():
    x = np.array([0.0, 2.0, 1.5, 0.5, -2.0, -1.5, -0.5, 1.5])
    assert wf.ternary_hysteresis(x, 1.8, 1.3).tolist() == [2, 1, 1, 2, 0, 0, 2, 2]
    with pytest.raises(ValueError, match="on >= off > 0"):
        wf.ternary_hysteresis(x, 1.0, 0.0)


def test_centred_velocity_exact_for_linear_and_quadratic_motion():
    t = np.arange(12, dtype=np.float64)
    assert np.allclose(centred_velocity(2.0 * t, FPS, 5), 2.0 * FPS)  # edges one-sided, still exact
    quad = centred_velocity(t ** 2, FPS, 5)
    assert np.allclose(quad[2:-2], 2.0 * t[2:-2] * FPS)
    assert centred_velocity(np.array([3.0]), FPS).tolist() == [0.0]
    with pytest.raises(ValueError, match="odd"):
        centred_velocity(t, FPS, 4)


def test_body_units_of_t_pose():
    pos = t_pose(3)
    assert wf.humerus_length(pos) == pytest.approx(0.30)
    assert wf.shoulder_width(pos) == pytest.approx(0.40)
    assert wf.hip_width(pos) == pytest.approx(0.20)
    assert wf.femur_length(pos) == pytest.approx(0.45)


def test_body_unit_is_median_over_frames():
    pos = t_pose(5)
    pos[0, ROLE_INDEX["l_elbow"]] = (1.0, 1.45, 0.0)  # one bad frame: upper arm 0.8 m
    assert wf.humerus_length(pos) == pytest.approx(0.30)


# --------------------------------------------------------------------------------------
# Table 1
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("angle, translation", [(0.0, (0, 0, 0)), (90.0, (0, 0, 0)), (90.0, (3.0, 0.2, -7.0)),
                                                (-135.0, (1.0, 0.0, 2.0))])
def test_F1_F2_foot_in_front_independent_of_facing(angle, translation):
    ahead = set_role(t_pose(), "r_ankle", (-0.1, 0.08, 0.3))
    behind = set_role(t_pose(), "r_ankle", (-0.1, 0.08, -0.3))
    ahead, behind = rotate_y(ahead, angle, translation), rotate_y(behind, angle, translation)
    assert values("F1", ahead) == [1] and values("F2", ahead) == [0]
    assert values("F1", behind) == [0] and values("F2", behind) == [1]
    side_by_side = rotate_y(t_pose(), angle, translation)
    assert values("F1", side_by_side) == [0] and values("F2", side_by_side) == [0]


def test_F1_hysteresis_band():
    # Plane through l_ankle, l_hip, root is z = 0; on at 0.1 hl = 0.03 m, off below 0.
    z = np.array([0.3, 0.015, -0.03, 0.015, 0.04])
    pos = t_pose(len(z))
    pos[:, ROLE_INDEX["r_ankle"], 2] = z
    assert values("F1", pos) == [1, 1, 0, 0, 1]


@pytest.mark.parametrize("name, side", [("F3", "r"), ("F4", "l")])
def test_elbow_bent_with_hysteresis(name, side):
    assert values(name, arm_at_angle(t_pose(1), side, [100.0])) == [1]
    assert values(name, arm_at_angle(t_pose(1), side, [130.0])) == [0]
    assert values(name, arm_at_angle(t_pose(2), side, [100.0, 115.0])) == [1, 1]  # stays bent
    assert values(name, arm_at_angle(t_pose(2), side, [130.0, 115.0])) == [0, 0]  # stays stretched
    assert values(name, arm_at_angle(t_pose(4), side, [180.0, 105.0, 119.0, 125.0])) == [0, 1, 1, 0]
    # a clip starting inside the band: the midpoint 115 degrees decides
    assert values(name, arm_at_angle(t_pose(1), side, [114.0])) == [1]
    assert values(name, arm_at_angle(t_pose(1), side, [116.0])) == [0]
    # the other arm is untouched (straight T-pose arm)
    other = "F4" if name == "F3" else "F3"
    assert values(other, arm_at_angle(t_pose(1), side, [100.0])) == [0]


def test_elbow_thresholds_are_keyword_arguments():
    pos = arm_at_angle(t_pose(1), "r", [125.0])
    assert values("F3", pos) == [0]
    assert values("F3", pos, on=130.0, off=140.0) == [1]
    with pytest.raises(ValueError, match="on <= off"):
        wf.F3(pos, FPS, on=130.0, off=120.0)


# --------------------------------------------------------------------------------------
# ternary forward motion
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, role", [("right_hand_forward_motion", "r_wrist"),
                                        ("left_hand_forward_motion", "l_wrist"),
                                        ("right_foot_forward_motion", "r_ankle"),
                                        ("left_foot_forward_motion", "l_ankle")])
def test_forward_motion_ternary(name, role):
    n = 10
    # 1 m/s = 3.3 hl/s for hands (on 1.8) and 5 hw/s for feet (on 3)
    assert values(name, moving(t_pose(n), role, (0, 0, 1.0))) == [1] * n
    assert values(name, moving(t_pose(n), role, (0, 0, -1.0))) == [0] * n
    assert values(name, t_pose(n)) == [2] * n
    # slow (0.2 m/s = 0.67 hl/s, 1 hw/s) stays still; sideways motion is not forward
    assert values(name, moving(t_pose(n), role, (0, 0, 0.2))) == [2] * n
    assert values(name, moving(t_pose(n), role, (1.0, 0, 0))) == [2] * n


def test_forward_motion_is_relative_to_root_and_facing():
    n = 10
    whole_body = t_pose(n) + (np.arange(n)[:, None, None] / FPS) * np.array([0.0, 0.0, 1.0])
    assert values("right_hand_forward_motion", whole_body) == [2] * n  # moves with the body
    # body rotated to face +X: the hand moving along +X moves forward
    turned = rotate_y(t_pose(n), 90.0)
    assert values("right_hand_forward_motion", moving(turned, "r_wrist", (1.0, 0, 0))) == [1] * n
    assert values("right_hand_forward_motion", moving(rotate_y(t_pose(n), 90.0), "r_wrist", (0, 0, 1.0))) == [2] * n


# --------------------------------------------------------------------------------------
# Müller families: hands
# --------------------------------------------------------------------------------------
def test_hand_in_front():
    pos = t_pose(1)
    assert values("right_hand_in_front", pos) == [0]
    assert values("right_hand_in_front", set_role(t_pose(1), "r_wrist", (-0.3, 1.2, 0.2))) == [1]
    assert values("right_hand_in_front", set_role(t_pose(1), "r_wrist", (-0.3, 1.2, -0.2))) == [0]
    assert values("left_hand_in_front", set_role(t_pose(1), "l_wrist", (0.3, 1.2, 0.2))) == [1]
    assert values("left_hand_in_front", rotate_y(set_role(t_pose(1), "l_wrist", (0.3, 1.2, 0.2)), 90)) == [1]


def test_hand_above_neck_and_raised():
    above_neck = set_role(t_pose(1), "r_wrist", (-0.3, 1.6, 0.0))    # 0.10 m above neck = 0.33 hl
    above_head = set_role(t_pose(1), "l_wrist", (0.3, 1.8, 0.0))     # 0.15 m above head = 0.5 hl
    assert values("right_hand_above_neck", t_pose(1)) == [0]          # T-pose wrist 0.05 m below
    assert values("right_hand_above_neck", above_neck) == [1]
    assert values("right_hand_raised", above_neck) == [0]             # below the head
    assert values("left_hand_above_neck", above_head) == [1]
    assert values("left_hand_raised", above_head) == [1]
    assert values("left_hand_raised", t_pose(1)) == [0]


def test_hand_above_neck_follows_the_spine():
    # Body lying on its back (rotated -90 deg about X: up -> +Z): a hand stretched beyond the
    # head along the spine is "above the neck" although it is level with the neck in world Y.
    lying = Rotation.from_euler("x", -90, degrees=True).apply(
        set_role(t_pose(1), "r_wrist", (-0.2, 1.9, 0.0))[0]).reshape(1, len(ROLES), 3)
    assert values("right_hand_above_neck", lying) == [1]
    assert values("right_hand_raised", lying) == [0]


def test_hand_low():
    low = set_role(t_pose(1), "r_wrist", (-0.3, 0.2, 0.1))  # 0.2 m above the toes = 0.67 hl
    assert values("right_hand_low", low) == [1]
    assert values("left_hand_low", low) == [0]
    assert values("right_hand_low", t_pose(1)) == [0]


def test_hands_sideways_and_apart():
    down = arms_down(t_pose(1))
    assert values("right_hand_sideways", t_pose(1)) == [1]  # 0.55 m out = 1.83 hl
    assert values("left_hand_sideways", t_pose(1)) == [1]
    assert values("right_hand_sideways", down) == [0]
    assert values("hands_apart", t_pose(1)) == [1]           # 1.5 m = 3.75 sw
    assert values("hands_apart", down) == [0]                # 0.4 m = 1 sw
    crossed = set_role(arms_down(t_pose(1)), "r_wrist", (0.5, 1.2, 0.3))  # right hand out to the LEFT
    assert values("right_hand_sideways", crossed) == [0]


def test_hands_approaching_and_moving_apart():
    n = 10
    toward = moving(moving(t_pose(n), "l_wrist", (-0.5, 0, 0)), "r_wrist", (0.5, 0, 0))  # 1 m/s = 3.3 hl/s
    apart = moving(moving(t_pose(n), "l_wrist", (0.5, 0, 0)), "r_wrist", (-0.5, 0, 0))
    assert values("hands_approaching", toward) == [1] * n
    assert values("hands_moving_apart", toward) == [0] * n
    assert values("hands_approaching", apart) == [0] * n
    assert values("hands_moving_apart", apart) == [1] * n
    assert values("hands_approaching", t_pose(n)) == [0] * n


@pytest.mark.parametrize("name, role", [("right_hand_fast", "r_wrist"), ("left_hand_fast", "l_wrist"),
                                        ("right_foot_fast", "r_ankle"), ("left_foot_fast", "l_ankle")])
def test_fast(name, role):
    n = 8
    assert values(name, moving(t_pose(n), role, (0.0, 0.6, 0.8))) == [1] * n   # 1 m/s = 3.3 hl/s
    assert values(name, moving(t_pose(n), role, (0.3, 0.0, 0.0))) == [0] * n   # 1 hl/s
    assert values(name, t_pose(n)) == [0] * n


def test_humerus_abducted():
    assert values("right_humerus_abducted", t_pose(1)) == [1]          # 90 degrees
    assert values("left_humerus_abducted", arms_down(t_pose(1))) == [0]
    # lifted 27 degrees: inside the band, the midpoint 27.5 degrees decides -> off; after 90 -> on
    lift = np.radians(27.0)
    pos = arms_down(t_pose(2))
    elbow = np.array(T_POSE["r_shoulder"]) + 0.3 * np.array([-np.sin(lift), -np.cos(lift), 0.0])
    pos[1, ROLE_INDEX["r_elbow"]] = elbow
    pos[0, ROLE_INDEX["r_elbow"]] = T_POSE["r_elbow"]
    assert values("right_humerus_abducted", pos) == [1, 1]
    assert values("right_humerus_abducted", pos[1:]) == [0]


# --------------------------------------------------------------------------------------
# Müller families: legs and whole body
# --------------------------------------------------------------------------------------
def test_knee_bent():
    bent = set_role(t_pose(1), "r_ankle", (-0.1, 0.5, -0.42))  # shank backward: 90 degrees
    assert values("right_knee_bent", bent) == [1]
    assert values("left_knee_bent", bent) == [0]
    assert values("right_knee_bent", t_pose(1)) == [0]


def test_femur_abducted():
    high_knee = set_role(t_pose(1), "l_knee", (0.1, 0.95, 0.45))  # thigh forward, 90 degrees
    assert values("left_femur_abducted", high_knee) == [1]
    assert values("right_femur_abducted", high_knee) == [0]
    assert values("left_femur_abducted", t_pose(1)) == [0]


def test_foot_raised():
    raised = set_role(t_pose(1), "r_ankle", (-0.1, 0.6, 0.2))  # 0.6 m above the left toes = 2 hl
    assert values("right_foot_raised", raised) == [1]
    assert values("left_foot_raised", raised) == [0]
    assert values("right_foot_raised", t_pose(1)) == [0]
    # the same pose lifted 1 m into the air (a jump): relative to the body's lowest point
    assert values("right_foot_raised", raised + np.array([0.0, 1.0, 0.0])) == [1]


def test_foot_sideways_feet_apart_crossed():
    side_step = set_role(t_pose(1), "r_ankle", (-0.4, 0.08, 0.0))  # 0.3 m out of the hip = 1.5 hw
    assert values("right_foot_sideways", side_step) == [1]
    assert values("left_foot_sideways", side_step) == [0]
    assert values("right_foot_sideways", t_pose(1)) == [0]
    straddle = set_role(set_role(t_pose(1), "r_ankle", (-0.3, 0.08, 0.0)), "l_ankle", (0.3, 0.08, 0.0))
    assert values("feet_apart", straddle) == [1]                     # 0.6 m = 3 hw
    assert values("feet_apart", t_pose(1)) == [0]                    # 0.2 m = 1 hw
    stride = set_role(set_role(t_pose(1), "r_ankle", (-0.1, 0.08, 0.4)), "l_ankle", (0.1, 0.08, -0.4))
    assert values("feet_apart", stride) == [0]
    crossed = set_role(t_pose(1), "r_ankle", (0.15, 0.08, 0.05))     # 0.05 m left of the left ankle
    assert values("feet_crossed", crossed) == [1]
    assert values("feet_crossed", t_pose(1)) == [0]


def test_root_fast_and_slow():
    n = 8
    walk = t_pose(n) + (np.arange(n)[:, None, None] / FPS) * np.array([0.0, 0.0, 1.0])  # 3.3 hl/s
    assert values("root_fast", walk) == [1] * n
    assert values("root_slow", walk) == [0] * n
    assert values("root_fast", t_pose(n)) == [0] * n
    assert values("root_slow", t_pose(n)) == [1] * n


def test_spine_horizontal():
    lying = Rotation.from_euler("x", 90, degrees=True).apply(t_pose(1)[0]).reshape(1, len(ROLES), 3)
    bowed = Rotation.from_euler("x", 50, degrees=True).apply(t_pose(1)[0]).reshape(1, len(ROLES), 3)
    assert values("spine_horizontal", lying) == [1]
    assert values("spine_horizontal", bowed) == [0]
    assert values("spine_horizontal", t_pose(1)) == [0]


# --------------------------------------------------------------------------------------
# registry and feature sets
# --------------------------------------------------------------------------------------
@pytest.fixture
def registry(monkeypatch):
    """A private copy of the default registry, so registrations do not leak between tests."""
    reg = registry_module.DEFAULT_REGISTRY.copy()
    monkeypatch.setattr(registry_module, "DEFAULT_REGISTRY", reg)
    return reg


def test_builtin_feature_sets():
    assert {"legs", "arms", "legs_motion", "arms_motion", "upper", "lower", "table1", "catalogue"} <= set(
        wf.feature_sets())
    legs = wf.feature_set("legs")
    assert legs.features == ("F1", "F2")
    assert legs.joints == ("l_hip", "l_knee", "l_ankle", "l_toes", "r_hip", "r_knee", "r_ankle", "r_toes")
    assert legs.cardinalities == (2, 2)
    arms = wf.feature_set("arms")
    assert arms.features == ("F3", "F4")
    assert arms.joints == ("l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
    assert wf.feature_set("table1").features == ("F1", "F2", "F3", "F4")
    assert wf.feature_set("legs_motion").cardinalities == (3, 3)
    assert wf.feature_set("arms_motion").features == ("right_hand_forward_motion", "left_hand_forward_motion")
    catalogue = wf.feature_set("catalogue")
    assert set(catalogue.features) == set(wf.feature_names())
    assert len(catalogue.features) >= 28
    assert set(wf.feature_set("upper").features).isdisjoint(wf.feature_set("lower").features)


def test_compute_features_matches_individual_functions():
    pos = synthetic_walk(60, FPS, noise_m=0.003, dtype=np.float64)
    out = wf.compute_features(pos, FPS, "catalogue")
    assert out.dtype == np.int8 and out.shape == (60, len(wf.feature_set("catalogue").features))
    for j, name in enumerate(wf.feature_set("catalogue").features):
        assert out[:, j].tolist() == getattr(wf, name)(pos, FPS).tolist(), name
    fs = wf.feature_set("table1")
    assert wf.compute_features(pos, FPS, fs).tolist() == out[:, :4].tolist()


def test_walk_alternates_feet():
    pos = synthetic_walk(90, FPS)
    f1, f2 = wf.compute_features(pos, FPS, "legs").T
    assert not np.any((f1 == 1) & (f2 == 1))      # never both feet in front
    assert (f1 == 1).sum() > 20 and (f2 == 1).sum() > 20
    assert np.count_nonzero(np.diff(f1)) >= 4       # 90 frames at 0.9 Hz: 2.7 cycles


def test_user_feature_registration(registry):
    @wf.register_feature("right_wrist_below_hip", joints=("r_wrist", "r_hip"),
                         description="right wrist lower than the right hip joint")
    def right_wrist_below_hip(pos, fps):
        return (pos[:, ROLE_INDEX["r_wrist"], 1] < pos[:, ROLE_INDEX["r_hip"], 1]).astype(np.int8)

    assert right_wrist_below_hip.__name__ == "right_wrist_below_hip"  # decorator returns the function
    fs = wf.register_feature_set("my_arms", ["F3", "right_wrist_below_hip"])
    assert "my_arms" in wf.feature_sets()
    assert fs.joints == ("r_shoulder", "r_elbow", "r_wrist", "r_hip")  # union, ROLES order
    pos = np.concatenate([t_pose(1), set_role(arm_at_angle(t_pose(1), "r", [100.0]), "r_wrist", (-0.5, 0.9, 0.1))])
    assert wf.compute_features(pos, FPS, "my_arms").tolist() == [[0, 0], [1, 1]]
    assert wf.compute_features(pos, FPS, fs).tolist() == [[0, 0], [1, 1]]


def test_user_ternary_feature_with_context(registry):
    def wrist_height_class(pos, fps, *, ctx=None):
        ctx = wf.PoseContext(pos, fps) if ctx is None else ctx
        h = ctx.p("r_wrist")[1] / ctx.humerus_length
        return np.digitize(h, [3.0, 4.5]).astype(np.int8)  # 0 low, 1 middle, 2 high

    wf.register_feature("wrist_height_class", wrist_height_class, joints=("r_wrist",), values=(0, 1, 2))
    assert wf.feature("wrist_height_class").uses_context
    fs = wf.register_feature_set("heights", ["wrist_height_class", "F1"], joints=("r_wrist", "r_ankle"))
    assert fs.cardinalities == (3, 2)
    pos = np.concatenate([set_role(t_pose(1), "r_wrist", (-0.3, y, 0.0)) for y in (0.6, 1.2, 1.5)])
    assert wf.compute_features(pos, FPS, "heights")[:, 0].tolist() == [0, 1, 2]


def test_registry_rejects_bad_input(registry):
    with pytest.raises(ValueError, match="already registered"):
        wf.register_feature("F1", wf.F1, joints=("root",))
    with pytest.raises(ValueError, match="unknown role"):
        wf.register_feature("bad_joint", wf.F1, joints=("r_hand",))
    with pytest.raises(ValueError, match="values must be"):
        wf.register_feature("bad_values", wf.F1, joints=("root",), values=(1, 2))
    with pytest.raises(KeyError, match="unknown feature"):
        wf.register_feature_set("bad_set", ["F1", "no_such_feature"])
    with pytest.raises(ValueError, match="duplicate"):
        wf.register_feature_set("dup_set", ["F1", "F1"])
    with pytest.raises(KeyError, match="unknown feature set"):
        wf.compute_features(t_pose(2), FPS, "no_such_set")

    wf.register_feature("out_of_range", lambda pos, fps: np.full(len(pos), 2, np.int8), joints=("root",))
    wf.register_feature("wrong_shape", lambda pos, fps: np.zeros((len(pos), 2), np.int8), joints=("root",))
    wf.register_feature_set("broken1", ["out_of_range"])
    wf.register_feature_set("broken2", ["wrong_shape"])
    with pytest.raises(ValueError, match="outside its declared values"):
        wf.compute_features(t_pose(2), FPS, "broken1")
    with pytest.raises(ValueError, match="returned shape"):
        wf.compute_features(t_pose(2), FPS, "broken2")
    wf.register_feature("F1", wf.F2, joints=("root",), replace=True)  # explicit replacement works
    assert wf.feature("F1").fn is wf.F2


def test_compute_features_rejects_bad_positions():
    with pytest.raises(ValueError, match=r"shape \(frames, 19, 3\)"):
        wf.compute_features(np.zeros((5, 18, 3)), FPS, "table1")
    with pytest.raises(ValueError, match="fps"):
        wf.compute_features(t_pose(2), 0.0, "table1")
    assert wf.compute_features(np.zeros((0, len(ROLES), 3)), FPS, "catalogue").shape == (0, 43)


def test_float32_and_float64_agree():
    pos = synthetic_walk(120, FPS, noise_m=0.002, dtype=np.float64)
    a = wf.compute_features(pos, FPS, "catalogue")
    b = wf.compute_features(pos.astype(np.float32), FPS, "catalogue")
    # rounding may flip a frame that sits right at a threshold; nearly all must agree
    assert (a == b).mean() > 0.995


# --------------------------------------------------------------------------------------
# invariance
# --------------------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(
    n_frames=st.integers(min_value=6, max_value=60),
    speed=st.floats(min_value=0.0, max_value=2.5),
    heading=st.floats(min_value=-180.0, max_value=180.0),
    turn=st.floats(min_value=-60.0, max_value=60.0),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    angle=st.floats(min_value=-360.0, max_value=360.0),
    shift=st.tuples(*[st.floats(min_value=-50.0, max_value=50.0)] * 3),
)
def test_features_invariant_to_vertical_rotation_and_translation(n_frames, speed, heading, turn, seed, angle, shift):
    # noise keeps values off the exact thresholds, where rounding could legitimately flip a bit
    pos = synthetic_walk(n_frames, FPS, speed=speed, heading_deg=heading, turn_deg_per_s=turn,
                         noise_m=0.01, seed=seed, dtype=np.float64)
    moved = rotate_y(pos, angle, shift)
    # Expected values from the independent per-frame oracle, so a feature that is constant
    # (trivially invariant) or wrong fails too; the moved body must give the same values.
    expected = feature_oracle.reference_table(pos, FPS, wf.feature_set("catalogue").features)
    assert wf.compute_features(pos, FPS, "catalogue").tolist() == expected.tolist()
    assert wf.compute_features(moved, FPS, "catalogue").tolist() == expected.tolist()
