"""Joint names of one body in six rig conventions, written out by hand (the tests' oracle).

``GENERIC`` is a standing body (Y-up, cm, facing +Z, its left at +X) as generic joint keys;
``NAMES[convention][key]`` is that joint's name in the convention. A key that is a role name
is the joint playing that role (``pelvis`` plays ``root``); ``anchor`` (a floor joint above
the pelvis) and ``*_clav`` (clavicles) play none. ``BANDAI_KEYS`` maps the real Bandai
skeleton's joints onto the keys.
"""
from __future__ import annotations

import numpy as np

from workbench.core.skeleton import Skeleton

# key -> (parent key, offset from the parent in cm); right side mirrors x
_LEFT = {
    "clav": ("chest", (4.0, 17.0, 0.0)), "shoulder": ("clav", (14.0, 0.0, -1.0)),
    "elbow": ("shoulder", (3.0, -28.0, 0.0)), "wrist": ("elbow", (1.0, -25.0, 2.0)),
    "hip": ("pelvis", (9.0, -4.0, 0.0)), "knee": ("hip", (0.5, -43.0, 1.0)),
    "ankle": ("knee", (0.0, -42.0, -3.0)), "toes": ("ankle", (0.0, -7.0, 14.0)),
}
GENERIC: dict[str, tuple[str | None, tuple[float, float, float]]] = {
    "anchor": (None, (0.0, 0.0, 0.0)), "pelvis": ("anchor", (0.0, 96.0, 0.0)),
    "spine": ("pelvis", (0.0, 10.0, -1.0)), "chest": ("spine", (0.0, 24.0, 0.0)),
    "neck": ("chest", (0.0, 21.0, 1.0)), "head": ("neck", (0.0, 10.0, 1.0)),
}
for _side, _sign in (("l", 1.0), ("r", -1.0)):
    for _part, (_parent, (_x, _y, _z)) in _LEFT.items():
        _p = _parent if _parent in ("chest", "pelvis") else f"{_side}_{_parent}"
        GENERIC[f"{_side}_{_part}"] = (_p, (_sign * _x, _y, _z))


def _sided(left: dict[str, str], right: dict[str, str]) -> dict[str, str]:
    return {**{f"l_{k}": v for k, v in left.items()}, **{f"r_{k}": v for k, v in right.items()}}


def _lr(template: str, l_tok: str, r_tok: str, parts: dict[str, str]) -> dict[str, str]:
    return _sided({k: template.format(s=l_tok, n=n) for k, n in parts.items()},
                  {k: template.format(s=r_tok, n=n) for k, n in parts.items()})


_MB = {"clav": "Shoulder", "shoulder": "Arm", "elbow": "ForeArm", "wrist": "Hand", "hip": "UpLeg", "knee": "Leg",
       "ankle": "Foot", "toes": "ToeBase"}
NAMES: dict[str, dict[str, str]] = {
    "motionbuilder": {"anchor": "Reference", "pelvis": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck",
                      "head": "Head", **_lr("{s}{n}", "Left", "Right", _MB)},
    "mixamo": {"anchor": "mixamorig:Reference", "pelvis": "mixamorig:Hips", "spine": "mixamorig:Spine",
               "chest": "mixamorig:Spine2", "neck": "mixamorig:Neck", "head": "mixamorig:Head",
               **_lr("mixamorig:{s}{n}", "Left", "Right", _MB)},
    "reallusion": {"anchor": "CC_Base_BoneRoot", "pelvis": "CC_Base_Hip", "spine": "CC_Base_Waist",
                   "chest": "CC_Base_Spine02", "neck": "CC_Base_NeckTwist01", "head": "CC_Base_Head",
                   **_lr("CC_Base_{s}_{n}", "L", "R", {"clav": "Clavicle", "shoulder": "Upperarm", "elbow": "Forearm",
                                                      "wrist": "Hand", "hip": "Thigh", "knee": "Calf", "ankle": "Foot",
                                                      "toes": "ToeBase"})},
    "smpl": {"anchor": "transl", "pelvis": "Pelvis", "spine": "Spine1", "chest": "Spine3", "neck": "Neck",
             "head": "Head", **_lr("{s}_{n}", "L", "R", {"clav": "Collar", "shoulder": "Shoulder", "elbow": "Elbow",
                                                          "wrist": "Wrist", "hip": "Hip", "knee": "Knee",
                                                          "ankle": "Ankle", "toes": "Foot"})},
    "unreal": {"anchor": "root", "pelvis": "pelvis", "spine": "spine_01", "chest": "spine_03", "neck": "neck_01",
               "head": "head", **_lr("{n}_{s}", "l", "r", {"clav": "clavicle", "shoulder": "upperarm",
                                                            "elbow": "lowerarm", "wrist": "hand", "hip": "thigh",
                                                            "knee": "calf", "ankle": "foot", "toes": "ball"})},
    "bandai": {"anchor": "joint_Root", "pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck",
               "head": "Head", **_lr("{n}_{s}", "L", "R", {"clav": "Shoulder", "shoulder": "UpperArm",
                                                            "elbow": "LowerArm", "wrist": "Hand", "hip": "UpperLeg",
                                                            "knee": "LowerLeg", "ankle": "Foot", "toes": "Toes"})},
}
CONVENTION_OF = {"motionbuilder": "motionbuilder", "mixamo": "motionbuilder", "reallusion": "reallusion",
                 "smpl": "smpl", "unreal": "unreal", "bandai": "bandai"}

# the real Bandai skeleton's joints as generic keys
BANDAI_KEYS = {bandai: key for key, bandai in NAMES["bandai"].items()}


def key_of_role(role: str) -> str:
    return "pelvis" if role == "root" else role


def expected_roles(names: dict[str, str]) -> dict[str, str]:
    """role -> joint name, every role of ``workbench.core.roles.ROLES`` (all exist here)."""
    from workbench.core.roles import ROLES

    return {r: names[key_of_role(r)] for r in ROLES}


def skeleton(names: dict[str, str], keys: list[str] | None = None, transform=None, scale: float = 1.0) -> Skeleton:
    """The generic body as a Skeleton named by ``names``; ``keys`` picks and orders the joints
    (parents first), ``transform`` maps offsets ``(J, 3)`` (e.g. a rotation), ``scale`` the unit."""
    keys = list(GENERIC) if keys is None else keys
    parents = [keys.index(GENERIC[k][0]) if GENERIC[k][0] is not None else -1 for k in keys]
    offsets = np.array([GENERIC[k][1] for k in keys]) * scale
    if transform is not None:
        offsets = transform(offsets)
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation") if p < 0
                else ("Zrotation", "Xrotation", "Yrotation") for p in parents]
    return Skeleton(tuple(names[k] for k in keys), np.array(parents), offsets, tuple(channels))
