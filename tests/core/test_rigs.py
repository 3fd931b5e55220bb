"""Body maps for any rig: joint-name conventions, bone geometry, up/unit inference, sense checks.

Synthetic skeletons only (tests/_rig_names.py: one standing body named in six conventions);
expected roles are the hand-written name tables, never the code's own tables.
"""
from __future__ import annotations

import numpy as np
import pytest
from _rig_names import GENERIC, NAMES, expected_roles, skeleton
from scipy.spatial.transform import Rotation

import workbench as wb
from workbench.core.body import BodyMap, check_body_map, infer_unit
from workbench.core.motion import Motion
from workbench.core.rigs import infer_rig_body_map, normalise_joint_name, roles_from_geometry, roles_from_names
from workbench.errors import BodyMapError

# Y-up offsets -> Z-up (x, y, z) -> (x, -z, y) and X-up (x, y, z) -> (y, -x, z): the inverses
# of the rotations a body map's up axis undoes
Z_UP = lambda o: np.stack([o[:, 0], -o[:, 2], o[:, 1]], axis=1)  # noqa: E731
X_UP = lambda o: np.stack([o[:, 1], -o[:, 0], o[:, 2]], axis=1)  # noqa: E731


def _one_frame(skel, root_rotation=None) -> Motion:
    """A one-frame motion of the skeleton's rest pose, optionally turned at its root."""
    rot = np.zeros((1, skel.n_joints, 4))
    rot[..., 3] = 1.0
    if root_rotation is not None:
        rot[0, 0] = root_rotation.as_quat()
    return Motion(skel, rot, skel.offsets[None].copy(), 30.0)


@pytest.mark.parametrize("convention", list(NAMES))
def test_each_convention_names_every_role(convention) -> None:
    skel = skeleton(NAMES[convention])
    bm = infer_rig_body_map(skel)
    assert dict(bm.roles) == expected_roles(NAMES[convention])
    assert (bm.up, bm.unit_to_metres) == ("y", 0.01)
    best = roles_from_names(skel.joint_names)[0]
    assert best.missing == () and best.roles == expected_roles(NAMES[convention])


@pytest.mark.parametrize(("transform", "scale", "up", "unit"), [
    (Z_UP, 10.0, "z", 0.001),        # Z-up, mm
    (X_UP, 0.01, "x", 1.0),          # X-up, m
    (None, 1 / 2.54, "y", 0.0254),   # Y-up, inch
])
def test_up_axis_and_unit_are_inferred(transform, scale, up, unit) -> None:
    bm = infer_rig_body_map(skeleton(NAMES["unreal"], transform=transform, scale=scale))
    assert (bm.up, bm.unit_to_metres) == (up, unit)
    # and the canonical pose is the generic body again, Y-up metres
    pose = wb.canonical_positions(_one_frame(skeleton(NAMES["unreal"], transform=transform, scale=scale)), bm,
                                  fps=None)[0]
    ref_bm = infer_rig_body_map(skeleton(NAMES["unreal"]))
    ref = wb.canonical_positions(_one_frame(skeleton(NAMES["unreal"])), ref_bm, fps=None)[0]
    np.testing.assert_allclose(pose, ref, atol=1e-5)


def test_infer_unit_picks_the_plausible_femur() -> None:
    assert infer_unit(39.08) == 0.01      # Bandai, cm
    assert infer_unit(420.0) == 0.001
    assert infer_unit(16.5) == 0.0254
    assert infer_unit(0.45) == 1.0


def test_names_are_matched_whole_after_the_namespace() -> None:
    assert normalise_joint_name("mixamorig:LeftUpLeg") == "leftupleg"
    assert normalise_joint_name("Armature|CC_Base_L_Thigh") == "cc_base_l_thigh"
    names = dict(NAMES["motionbuilder"], l_hip="LeftUpLegRoll")   # contains 'LeftUpLeg', is not it
    best = roles_from_names(list(names.values()))[0]
    assert best.convention == "motionbuilder" and best.missing == ("l_hip",)


_ARM_PARTS = ("clav", "shoulder", "elbow", "wrist")


@pytest.mark.parametrize("turn_deg", [0.0, 120.0, -90.0])
@pytest.mark.parametrize("arms_first", ["l_", "r_"])
def test_nameless_rig_gets_roles_by_geometry(turn_deg, arms_first) -> None:
    # joints j0..jN, the right leg listed before the left, the arms either way, the body
    # turned about up: file order says nothing about sides
    arms = [k for k in GENERIC if k[2:] in _ARM_PARTS]
    arms = sorted(arms, key=lambda k: not k.startswith(arms_first))
    keys = ["anchor", "pelvis", *[k for k in GENERIC if k.startswith("r_") and k not in arms], "spine", "chest",
            "neck", "head", *arms, *[k for k in GENERIC if k.startswith("l_") and k not in arms]]
    keys = sorted(keys, key=lambda k: _depth(k))            # parents before children
    names = {k: f"j{i}" for i, k in enumerate(keys)}
    skel = skeleton(names, keys)
    motion = _one_frame(skel, Rotation.from_euler("Y", turn_deg, degrees=True))
    assert roles_from_geometry(motion) == expected_roles(names)
    bm = infer_rig_body_map(motion)
    assert bm.name == "geometry" and dict(bm.roles) == expected_roles(names)
    assert (bm.up, bm.unit_to_metres) == ("y", 0.01)


def _depth(key: str) -> int:
    d = 0
    while GENERIC[key][0] is not None:
        key, d = GENERIC[key][0], d + 1
    return d


def test_geometry_needs_toes_to_tell_left_from_right() -> None:
    keys = [k for k in GENERIC if not k.endswith("_toes")]
    skel = skeleton({k: f"j{i}" for i, k in enumerate(keys)}, keys)
    with pytest.raises(BodyMapError, match="left from right"):
        roles_from_geometry(skel)


def _swapped(roles: dict[str, str], parts) -> dict[str, str]:
    out = dict(roles)
    for p in parts:
        out["l_" + p], out["r_" + p] = roles["r_" + p], roles["l_" + p]
    return out


def test_from_mapping_infers_up_and_unit_and_checks() -> None:
    names = NAMES["smpl"]
    skel = skeleton(names, transform=Z_UP)
    bm = wb.BodyMap.from_mapping(expected_roles(names), skeleton_or_motion=skel)
    assert (bm.up, bm.unit_to_metres) == ("z", 0.01)
    assert wb.BodyMap.from_mapping(expected_roles(names), up="z", unit="inch").unit_to_metres == 0.0254
    bm.check(skel)
    check_body_map(_one_frame(skel), bm)


@pytest.mark.parametrize(("parts", "message"), [
    (("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "toes"), "swapped: the body faces away"),
    (("hip", "knee", "ankle", "toes"), "left shoulder is on the side of the right hip"),
    (("shoulder", "elbow", "wrist"), "left shoulder is on the side of the right hip"),
])
def test_swapped_left_and_right_are_refused(parts, message) -> None:
    names = NAMES["bandai"]
    skel = skeleton(names)
    with pytest.raises(BodyMapError, match=message):
        wb.BodyMap.from_mapping(_swapped(expected_roles(names), parts), up="y", unit=0.01, skeleton_or_motion=skel)


@pytest.mark.parametrize("up", ["x", "z"])
def test_a_wrong_up_axis_is_refused(up) -> None:
    names = NAMES["bandai"]
    with pytest.raises(BodyMapError, match=f"with up='{up}' the head is not above the feet.*suggests up='y'"):
        wb.BodyMap.from_mapping(expected_roles(names), up=up, unit=0.01, skeleton_or_motion=skeleton(names))


def test_an_upside_down_rig_is_refused() -> None:
    flip = lambda o: o * np.array([1.0, -1.0, -1.0])  # noqa: E731  (180 deg about X)
    with pytest.raises(BodyMapError, match="head is below the feet along y"):
        infer_rig_body_map(skeleton(NAMES["unreal"], transform=flip))


def test_missing_joints_unknown_roles_and_shared_joints_are_refused() -> None:
    names = NAMES["bandai"]
    skel = skeleton(names)
    with pytest.raises(BodyMapError, match="'l_knee' is mapped to joint 'Knee_L'"):
        wb.BodyMap.from_mapping(dict(expected_roles(names), l_knee="Knee_L"), skeleton_or_motion=skel)
    with pytest.raises(BodyMapError, match="unknown roles"):
        wb.BodyMap.from_mapping(dict(expected_roles(names), tail="Hips"))
    with pytest.raises(BodyMapError, match="'Foot_L' plays"):
        wb.BodyMap.from_mapping(dict(expected_roles(names), l_toes="Foot_L"), skeleton_or_motion=skel)
    with pytest.raises(BodyMapError, match="required roles not mapped"):
        BodyMap({"root": "Hips"})


def test_when_nothing_fits_the_error_names_missing_roles_and_the_fix() -> None:
    # Unreal names but the shins called 'shin_*' (no convention's), and no toes (no geometry)
    keys = [k for k in GENERIC if not k.endswith("_toes")]
    names = dict(NAMES["unreal"], l_knee="shin_l", r_knee="shin_r")
    with pytest.raises(BodyMapError) as err:
        infer_rig_body_map(skeleton(names, keys))
    text = str(err.value)
    assert "missing roles l_knee, r_knee (closest convention: unreal)" in text
    assert "'l_knee': '...'" in text and "'l_hip': 'thigh_l'" in text
    assert "wb.BodyMap.from_mapping(" in text and 'wb.query_from_motion(m, "legs", body_map=bm)' in text
    assert len(text.splitlines()) <= 6
    # and the call shown, filled in, works
    fixed = {r: j for r, j in expected_roles(names).items() if not r.endswith("_toes")}
    bm = wb.BodyMap.from_mapping(fixed, skeleton_or_motion=skeleton(names, keys))
    assert (bm.up, bm.unit_to_metres) == ("y", 0.01)
