"""Cross-rig splice: the donor's role bone directions on the base's rig (synthetic, exact).

The two rigs are one body of tests/_rig_names.py under two conventions (Bandai and
MotionBuilder names), the donor's re-proportioned bone by bone.
The oracle is plain numpy on the joints' global positions: a bone's direction is the
normalised difference of its two role joints, turned about +Y by the body's own heading
(written out here from the hips and shoulders, not taken from the package).
"""
from __future__ import annotations

import numpy as np
import pytest
from _rig_names import GENERIC, NAMES, expected_roles, skeleton

from workbench.core.body import BodyMap
from workbench.core.motion import Motion
from workbench.errors import AssemblyError
from workbench.ops.assemble import assemble_motions, critical_joints, figure_joints
from workbench.ops.correspond import correspond

ARM_BONES = [("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist")]
LEG_BONES = [("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("l_ankle", "l_toes"),
             ("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("r_ankle", "r_toes")]


def _rig(convention: str, proportions: dict[str, float] | None = None):
    keys = list(GENERIC)
    scale = np.array([(proportions or {}).get(k, 1.0) for k in keys])[:, None]
    sk = skeleton(NAMES[convention], keys, transform=lambda o: o * scale)
    roles = expected_roles(NAMES[convention])
    return sk, BodyMap(roles, "y", 0.01, name=convention)


def _motion(sk, n: int, seed: int, heading_deg: float) -> Motion:
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None, None] / 30.0
    euler = 35 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0, (1, sk.n_joints, 3)) * t
                        + rng.uniform(0, 6, (1, sk.n_joints, 3)))
    euler[:, 0] = 0.0
    # the pelvis (channels Z, X, Y) turns the body about Y: its heading, swaying
    euler[:, 1] = np.c_[np.zeros(n), np.zeros(n), heading_deg + 20 * np.sin(t[:, 0, 0])]
    trans = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    trans[:, 0] = np.c_[np.arange(n) * 0.5, np.zeros(n), np.zeros(n)]
    return Motion.from_euler(sk, euler, trans, 30.0)


def _directions(m: Motion, roles: dict[str, str], bones) -> np.ndarray:
    """Heading-free unit bone directions (F, B, 3), by numpy alone."""
    p = m.global_positions()
    at = {r: p[:, m.skeleton.index(j)] for r, j in roles.items()}
    left = at["l_hip"] - at["r_hip"] + at["l_shoulder"] - at["r_shoulder"]
    yaw = np.arctan2(-left[:, 2], left[:, 0])            # forward = left x up = (-left_z, 0, left_x)
    c, s = np.cos(-yaw), np.sin(-yaw)
    out = []
    for a, b in bones:
        d = at[b] - at[a]
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        out.append(np.c_[c * d[:, 0] + s * d[:, 2], d[:, 1], -s * d[:, 0] + c * d[:, 2]])
    return np.stack(out, axis=1)


BASE_RIG = _rig("bandai")
DONOR_RIG = _rig("motionbuilder", {"l_elbow": 1.3, "r_elbow": 1.3, "l_wrist": 0.8, "r_wrist": 0.8,
                                   "l_knee": 1.2, "r_knee": 1.2, "l_ankle": 0.9, "l_toes": 1.4, "spine": 1.5})


@pytest.mark.parametrize(("figure", "bones"), [("arms", ARM_BONES), ("legs", LEG_BONES)])
def test_transfer_reproduces_the_donors_bone_directions(figure: str, bones) -> None:
    (bsk, bmap), (dsk, dmap) = BASE_RIG, DONOR_RIG
    base, donor = _motion(bsk, 40, seed=1, heading_deg=10.0), _motion(dsk, 40, seed=2, heading_deg=120.0)
    knots = np.array([0, 15, 39])
    c = correspond(knots, knots, 30.0, 30.0)
    out = assemble_motions(base, donor, c, figure_joints(bsk, bmap, figure), critical_joints(bsk, bmap, figure),
                           adjust=False, base_map=bmap, donor_map=dmap)
    assert out.joint_names == base.joint_names
    got = _directions(out, expected_roles(NAMES["bandai"]), bones)
    want = _directions(donor, expected_roles(NAMES["motionbuilder"]), bones)
    assert np.max(np.linalg.norm(got - want, axis=-1)) < 1e-6
    # the base's bone lengths and root path stay, the rest of the body is the base's
    assert np.allclose(out.translations, base.translations)
    pb, po = base.global_positions(), out.global_positions()
    rest = np.setdiff1d(np.arange(bsk.n_joints), figure_joints(bsk, bmap, figure))
    assert np.allclose(po[:, rest], pb[:, rest], atol=1e-9)
    roles = expected_roles(NAMES["bandai"])
    for a, b in bones:
        ia, ib = bsk.index(roles[a]), bsk.index(roles[b])
        assert np.allclose(np.linalg.norm(po[:, ib] - po[:, ia], axis=1), np.linalg.norm(bsk.offsets[ib]))


def test_transfer_with_adjustment_keeps_the_rest_of_the_figure_on_the_donor() -> None:
    (bsk, bmap), (dsk, dmap) = BASE_RIG, DONOR_RIG
    base, donor = _motion(bsk, 40, seed=3, heading_deg=0.0), _motion(dsk, 40, seed=4, heading_deg=-60.0)
    c = correspond(np.array([0, 20, 39]), np.array([0, 20, 39]), 30.0, 30.0)
    out = assemble_motions(base, donor, c, figure_joints(bsk, bmap, "arms"), critical_joints(bsk, bmap, "arms"),
                           base_map=bmap, donor_map=dmap)
    # the shoulders are adjusted; the forearms' directions relative to the upper arms are the donor's
    bones = [("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist")]
    got = _directions(out, expected_roles(NAMES["bandai"]), bones)
    want = _directions(donor, expected_roles(NAMES["motionbuilder"]), bones)
    bend_got = np.sum(got[:, 0] * got[:, 1], axis=-1)
    bend_want = np.sum(want[:, 0] * want[:, 1], axis=-1)
    assert np.allclose(bend_got, bend_want, atol=1e-6)
    assert np.all(np.isfinite(out.rotations))


def test_a_role_the_figure_needs_missing_on_a_rig_is_refused_by_name() -> None:
    (bsk, bmap), (dsk, dmap) = BASE_RIG, DONOR_RIG
    base, donor = _motion(bsk, 20, seed=5, heading_deg=0.0), _motion(dsk, 20, seed=6, heading_deg=0.0)
    no_chest = BodyMap({**dmap.roles, "chest": None}, "y", 0.01, name="no_chest")
    c = correspond(np.array([0, 19]), np.array([0, 19]), 30.0, 30.0)
    # a walk's critical joint is the chest: its bone (chest -> neck) needs the chest on both rigs
    with pytest.raises(AssemblyError, match=r"donor rig \(no_chest\) lacks \['chest'\]"):
        assemble_motions(base, donor, c, figure_joints(bsk, bmap, "legs"), critical_joints(bsk, bmap, "legs"),
                         base_map=bmap, donor_map=no_chest)
    # without the adjustment the legs alone need no chest
    out = assemble_motions(base, donor, c, figure_joints(bsk, bmap, "legs"), critical_joints(bsk, bmap, "legs"),
                           adjust=False, base_map=bmap, donor_map=no_chest)
    assert out.n_frames == 20
