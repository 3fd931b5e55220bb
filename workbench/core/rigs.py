"""Body maps for rigs no manifest describes: roles from joint names, else from bone geometry.

:func:`infer_rig_body_map` is what :func:`workbench.retrieval.query.infer_body_map` falls
back to when no manifest source's joint names fit a skeleton. Two ways, in order:

Names (:data:`CONVENTIONS`)
    A declarative table per naming convention: role -> joint name templates, ``{s}`` being
    the side token (``Left``/``Right``, ``L``/``R``, ``l``/``r`` ...). A joint name is
    normalised -- the namespace before the last ``:`` or ``|`` dropped (``mixamorig:Hips``
    -> ``Hips``), lower case -- and compared with the templates as a *whole* name; role words
    are never searched inside names. The convention that maps the most required roles
    (then the most roles) wins; it must map every one of :data:`REQUIRED_ROLES`.

Geometry (:func:`roles_from_geometry`)
    For rigs with unhelpful names (``j0 .. jN``): on the first frame (a skeleton: its rest
    pose), the limbs are the two pairs of sibling chains of identical shape (same subtree
    topology, >= 3 joints deep) that reach farthest; the pair branching nearer the top of
    the hierarchy is the legs, the other the arms. In each limb the hip/shoulder, knee/elbow
    and ankle/wrist are the ends of the two consecutive bones longest together (thigh +
    shin, upper arm + forearm); the toes follow the ankle. The chest is where the arms
    branch, the root the lowest common ancestor of the legs and the chest, the spine the
    first joint from root to chest, the neck and head the first two joints of the chest's
    longest other branch. Left and right come from the facing direction: forward = left x
    up must point where the toes point (:func:`workbench.core.body.side_agreement`).

    Limits: it needs mirror-symmetric limb subtrees (a prop bone on one hand breaks the
    pair), single-bone thighs and upper arms (a thigh split into two bones shifts the knee),
    toes (without them left and right cannot be told), and a first pose that roughly stands
    (the up axis is the one head-to-feet spans most along). Head and neck follow the
    chest's longest other branch, so a rig with two neck bones gets the second as head.

Up axis and unit for both ways: :func:`workbench.core.body.infer_up_axis` (head above
feet) and :func:`workbench.core.body.infer_unit` (femur nearest 0.42 m among m, cm, mm,
inch). Every inferred map is checked (:func:`workbench.core.body.check_body_map`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import BodyMapError
from .body import BodyMap, check_body_map, first_pose, infer_unit, infer_up_axis, side_agreement
from .geometry import femur_length
from .motion import Motion
from .roles import REQUIRED_ROLES, ROLES
from .skeleton import Skeleton

__all__ = ["CONVENTIONS", "NameConvention", "RigMatch", "infer_rig_body_map", "normalise_joint_name",
           "roles_from_geometry", "roles_from_names"]

_SIDED = ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "toes")


@dataclass(frozen=True)
class NameConvention:
    """One joint naming convention.

    Attributes:
        name: what the convention is called in messages and body map names.
        centre: trunk role -> joint name templates, first present wins.
        sided: limb role without side (``"hip"``) -> templates containing ``{s}``.
        sides: ``(left token, right token)`` pairs tried in order, e.g. ``("L", "R")``.
    """

    name: str
    centre: Mapping[str, tuple[str, ...]]
    sided: Mapping[str, tuple[str, ...]]
    sides: tuple[tuple[str, str], ...]

    def candidates(self) -> dict[str, tuple[str, ...]]:
        """Role -> normalised whole names that may play it (first present wins)."""
        out = {r: tuple(normalise_joint_name(t) for t in ts) for r, ts in self.centre.items()}
        for part, templates in self.sided.items():
            for k, prefix in enumerate(("l_", "r_")):
                out[prefix + part] = tuple(normalise_joint_name(t.format(s=pair[k]))
                                           for pair in self.sides for t in templates)
        return out


#: The naming conventions recognised, most specific names first within each role.
CONVENTIONS: tuple[NameConvention, ...] = (
    NameConvention(  # CMU BVH (cgspeed), MotionBuilder, Mixamo (after its mixamorig: namespace)
        "motionbuilder",
        {"root": ("Hips",), "spine": ("Spine",), "chest": ("Spine2", "Spine1"), "neck": ("Neck",),
         "head": ("Head",)},
        {"shoulder": ("{s}Arm",), "elbow": ("{s}ForeArm",), "wrist": ("{s}Hand",), "hip": ("{s}UpLeg",),
         "knee": ("{s}Leg",), "ankle": ("{s}Foot",), "toes": ("{s}ToeBase", "{s}Toe")},
        (("Left", "Right"),)),
    NameConvention(  # Reallusion Character Creator / iClone
        "reallusion",
        {"root": ("CC_Base_Hip",), "spine": ("CC_Base_Waist",), "chest": ("CC_Base_Spine02",),
         "neck": ("CC_Base_NeckTwist01",), "head": ("CC_Base_Head",)},
        {"shoulder": ("CC_Base_{s}_Upperarm",), "elbow": ("CC_Base_{s}_Forearm",), "wrist": ("CC_Base_{s}_Hand",),
         "hip": ("CC_Base_{s}_Thigh",), "knee": ("CC_Base_{s}_Calf",), "ankle": ("CC_Base_{s}_Foot",),
         "toes": ("CC_Base_{s}_ToeBase",)},
        (("L", "R"),)),
    NameConvention(  # SMPL / SMPL-H / SMPL-X joint names (L_Hip; smplx writes left_hip)
        "smpl",
        {"root": ("Pelvis",), "spine": ("Spine1",), "chest": ("Spine3",), "neck": ("Neck",), "head": ("Head",)},
        {"shoulder": ("{s}_Shoulder",), "elbow": ("{s}_Elbow",), "wrist": ("{s}_Wrist",), "hip": ("{s}_Hip",),
         "knee": ("{s}_Knee",), "ankle": ("{s}_Ankle",), "toes": ("{s}_Foot",)},
        (("L", "R"), ("left", "right"))),
    NameConvention(  # Unreal Engine mannequin (UE4; UE5 puts the arms on spine_05)
        "unreal",
        {"root": ("pelvis",), "spine": ("spine_01",), "chest": ("spine_05", "spine_03"), "neck": ("neck_01",),
         "head": ("head",)},
        {"shoulder": ("upperarm_{s}",), "elbow": ("lowerarm_{s}",), "wrist": ("hand_{s}",), "hip": ("thigh_{s}",),
         "knee": ("calf_{s}",), "ankle": ("foot_{s}",), "toes": ("ball_{s}",)},
        (("l", "r"),)),
    NameConvention(  # Bandai Namco Research motion datasets
        "bandai",
        {"root": ("Hips",), "spine": ("Spine",), "chest": ("Chest",), "neck": ("Neck",), "head": ("Head",)},
        {"shoulder": ("UpperArm_{s}",), "elbow": ("LowerArm_{s}",), "wrist": ("Hand_{s}",),
         "hip": ("UpperLeg_{s}",), "knee": ("LowerLeg_{s}",), "ankle": ("Foot_{s}",), "toes": ("Toes_{s}",)},
        (("L", "R"),)),
)


def normalise_joint_name(name: str) -> str:
    """``name`` without its namespace (the part up to the last ``:`` or ``|``), lower case."""
    return name.rsplit(":", 1)[-1].rsplit("|", 1)[-1].strip().lower()


@dataclass(frozen=True)
class RigMatch:
    """The roles one naming convention finds in a skeleton.

    Attributes:
        convention: the convention's name.
        roles: role -> exact joint name, for the roles found.
        missing: the :data:`REQUIRED_ROLES` it did not find.
    """

    convention: str
    roles: dict[str, str]
    missing: tuple[str, ...]


def roles_from_names(joint_names: Sequence[str]) -> list[RigMatch]:
    """What each convention of :data:`CONVENTIONS` finds in ``joint_names``, best first.

    Best: fewest required roles missing, then most roles found. Names that normalise alike
    (``a:Hips`` and ``b:Hips``) are ambiguous and match nothing.
    """
    by_norm: dict[str, str | None] = {}
    for name in joint_names:
        key = normalise_joint_name(name)
        by_norm[key] = None if key in by_norm else name
    matches = []
    for conv in CONVENTIONS:
        roles = {}
        for role, names in conv.candidates().items():
            found = next((by_norm[n] for n in names if by_norm.get(n)), None)
            if found is not None:
                roles[role] = found
        missing = tuple(r for r in REQUIRED_ROLES if r not in roles)
        matches.append(RigMatch(conv.name, {r: roles[r] for r in ROLES if r in roles}, missing))
    order = sorted(range(len(matches)), key=lambda i: (len(matches[i].missing), -len(matches[i].roles), i))
    return [matches[i] for i in order]


# ----------------------------------------------------------------------------------------
# geometry
# ----------------------------------------------------------------------------------------
def _children(parents: np.ndarray) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    return kids


def _main_chain(j: int, kids: list[list[int]], reach: np.ndarray, bone: np.ndarray) -> list[int]:
    """``j`` and, repeatedly, its child reaching farthest (bone in + reach below)."""
    chain = [j]
    while kids[chain[-1]]:
        chain.append(max(kids[chain[-1]], key=lambda c: bone[c] + reach[c]))
    return chain


def _limb(chain: list[int], bone: np.ndarray) -> tuple[int, int, int, int | None]:
    """Upper, middle, lower joint of a limb chain (the two consecutive bones longest
    together end at middle and lower) and the joint after lower (or None)."""
    if len(chain) < 3:
        raise BodyMapError("a limb chain has fewer than three joints")
    i = max(range(1, len(chain) - 1), key=lambda k: bone[chain[k]] + bone[chain[k + 1]])
    after = chain[i + 2] if i + 2 < len(chain) else None
    return chain[i - 1], chain[i], chain[i + 1], after


def _ancestors(j: int, parents: np.ndarray) -> list[int]:
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(int(parents[out[-1]]))
    return out


def roles_from_geometry(skeleton_or_motion: Skeleton | Motion) -> dict[str, str]:
    """Role -> joint name by bone geometry alone (module doc: how, and its limits).

    Left and right are assigned by :func:`workbench.core.body.side_agreement`. Raises
    BodyMapError saying what is missing (two limb pairs, toes, a chest) when it cannot.
    """
    pose, names = first_pose(skeleton_or_motion)
    parents = np.asarray(skeleton_or_motion.parents)
    n = len(names)
    kids = _children(parents)
    bone = np.zeros(n)
    has_parent = parents >= 0
    bone[has_parent] = np.linalg.norm(pose[has_parent] - pose[parents[has_parent]], axis=-1)
    shape: list[int] = [0] * n          # subtree topology, interned
    depth = np.ones(n, dtype=np.int64)  # joints on the longest chain down from j
    reach = np.zeros(n)                 # longest bone path down from j
    interned: dict[tuple[int, ...], int] = {}
    for j in range(n - 1, -1, -1):      # children come after their parent
        key = tuple(sorted(shape[c] for c in kids[j]))
        shape[j] = interned.setdefault(key, len(interned))
        if kids[j]:
            depth[j] = 1 + max(depth[c] for c in kids[j])
            reach[j] = max(bone[c] + reach[c] for c in kids[j])
    pairs = []
    for p in range(n):
        groups: dict[int, list[int]] = {}
        for c in kids[p]:
            groups.setdefault(shape[c], []).append(c)
        pairs += [(p, g) for g in groups.values() if len(g) == 2 and depth[g[0]] >= 3]
    if len(pairs) < 2:
        raise BodyMapError(f"its geometry shows {len(pairs)} pair(s) of mirrored limb chains, not the two "
                           f"(legs, arms) a body needs")
    pairs = sorted(pairs, key=lambda pg: -(bone[pg[1][0]] + reach[pg[1][0]]))[:2]
    (leg_parent, legs), (arm_parent, arms) = sorted(pairs, key=lambda pg: len(_ancestors(pg[0], parents)))
    if leg_parent == arm_parent:
        raise BodyMapError("its legs and arms branch from the same joint: no trunk to tell them apart by")
    up_path = _ancestors(arm_parent, parents)
    leg_path = set(_ancestors(leg_parent, parents))
    root = next(a for a in up_path if a in leg_path)
    trunk = up_path[: up_path.index(root)][::-1]      # root's child .. chest
    chest = arm_parent
    roles = {"root": root, "chest": chest}
    if len(trunk) > 1:
        roles["spine"] = trunk[0]
    others = [c for c in kids[chest] if c not in arms]
    if others:
        neck = _main_chain(max(others, key=lambda c: bone[c] + reach[c]), kids, reach, bone)
        roles["neck"] = neck[0]
        if len(neck) > 1:
            roles["head"] = neck[1]
    for side_roles, (a, b) in ((("hip", "knee", "ankle", "toes"), legs), (("shoulder", "elbow", "wrist", None), arms)):
        for prefix, start in (("l_", a), ("r_", b)):
            joints = _limb(_main_chain(start, kids, reach, bone), bone)
            for role, joint in zip(side_roles, joints):
                if role is not None and joint is not None:
                    roles[prefix + role] = joint
    if "l_toes" not in roles or "r_toes" not in roles:
        raise BodyMapError("its geometry cannot tell left from right: the legs end at the ankles (no toes)")
    # left/right: the first assignment, then swap what the pose refutes -- the arms to agree
    # with the legs first, since the facing direction averages hips and shoulders
    named = {r: names[j] for r, j in roles.items()}
    arms_agree, _ = _sides(named, pose, names)
    if not arms_agree:
        _swap(named, ("shoulder", "elbow", "wrist"))
    _, toes_forward = _sides(named, pose, names)
    if toes_forward is None:
        raise BodyMapError("its geometry cannot tell left from right: the toes do not point away from the ankles")
    if not toes_forward:
        _swap(named, _SIDED)
    return {r: named[r] for r in ROLES if r in named}


def _sides(roles: Mapping[str, str], pose: np.ndarray, names: list[str]) -> tuple[bool, bool | None]:
    role_pose = pose[_pose_indices(roles, names)]
    return side_agreement(BodyMap(roles, infer_up_axis(role_pose), 1.0).to_y_up_metres(role_pose))


def _swap(roles: dict[str, str], parts: Sequence[str]) -> None:
    for part in parts:
        roles["l_" + part], roles["r_" + part] = roles["r_" + part], roles["l_" + part]


def _pose_indices(roles: Mapping[str, str], names: list[str]) -> np.ndarray:
    return BodyMap(roles, "y", 1.0).joint_indices(names)


def _body_map(roles: Mapping[str, str], pose: np.ndarray, names: list[str], name: str) -> BodyMap:
    role_pose = pose[_pose_indices(roles, names)]
    up = infer_up_axis(role_pose)
    return BodyMap(dict(roles), up, infer_unit(float(femur_length(role_pose[None]))), name=name)


def infer_rig_body_map(skeleton_or_motion: Skeleton | Motion) -> BodyMap:
    """The body map of a rig from its joint names (:data:`CONVENTIONS`), else its geometry.

    The map's name says how it was found (``"names: unreal"``, ``"geometry"``); up axis and
    unit are inferred from the first pose and the map is checked
    (:func:`workbench.core.body.check_body_map`).

    Raises
    ------
    BodyMapError
        When neither way gives a map that passes its check: a short message naming the roles
        the closest convention lacks and the one call that fixes it.
    """
    pose, names = first_pose(skeleton_or_motion)
    best = roles_from_names(names)[0]
    if not best.missing:
        body_map = _body_map(best.roles, pose, names, f"names: {best.convention}")
        check_body_map(skeleton_or_motion, body_map)
        return body_map
    try:
        body_map = _body_map(roles_from_geometry(skeleton_or_motion), pose, names, "geometry")
        check_body_map(skeleton_or_motion, body_map)
        return body_map
    except BodyMapError as e:
        why = str(e)
    mapping = {r: best.roles.get(r, "...") for r in REQUIRED_ROLES}
    mapping.update({r: j for r, j in best.roles.items() if r not in mapping})
    literal = "{" + ", ".join(f"{r!r}: {j!r}" for r, j in mapping.items()) + "}"
    shown = ", ".join(names[:6]) + (" ..." if len(names) > 6 else "")
    raise BodyMapError(
        f"no body map fits this skeleton ({len(names)} joints: {shown}).\n"
        f"  Names: missing roles {', '.join(best.missing)} (closest convention: {best.convention}).\n"
        f"  Geometry: {why}.\n"
        f"  Fix: name the joints yourself ('...' = missing; up and unit are inferred from m):\n"
        f"    bm = wb.BodyMap.from_mapping({literal}, skeleton_or_motion=m)\n"
        f"    wb.query_from_motion(m, \"legs\", body_map=bm)")
