"""Cross-rig transfer of a partial figure through the canonical roles (bone directions).

Two rigs share no joint names, rest poses or proportions, only the canonical roles of
:mod:`workbench.core.roles` (through each rig's :class:`~workbench.core.body.BodyMap`). What
transfers is therefore the direction of each *role bone* -- the segment from one role's joint
to the next role's down the chain (:data:`ROLE_BONES`: upper arm, forearm, thigh, shank,
foot, and the spine's links) -- not the local rotations:

1. the donor's role bone directions, per frame, in the donor root's heading-free frame (its
   facing direction, :func:`workbench.core.geometry.facing_direction`, turned to +Z), are
   turned to the base's facing in the same frame;
2. down the base's chain, parents first, the joint at the parent end of each role bone gets
   the minimal rotation (a swing, no twist) taking its rest bone direction -- the base's own
   offsets, so its bone lengths stay -- to that target under its parent's global rotation;
   base joints strictly between two roles (a clavicle split, a twist joint) get the identity,
   the minimal rotation; joints below the last role of a chain (hands, fingers) and every
   joint outside the transferred set keep the base's local rotations.

Twist about a bone does not transfer (a direction has none). The result is the donor's figure
on the base's rig, ready for the same-rig splice and adjustment of
:func:`workbench.ops.assemble.assemble_motions`.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..core.body import BodyMap
from ..core.geometry import facing_direction
from ..core.motion import Motion
from ..core.roles import ROLE_FALLBACK, ROLES
from ..errors import AssemblyError

#: Role bones (parent role, child role), parents before children.
ROLE_BONES: tuple[tuple[str, str], ...] = (
    ("root", "spine"), ("spine", "chest"), ("chest", "neck"), ("neck", "head"),
    ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
    ("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("l_ankle", "l_toes"),
    ("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("r_ankle", "r_toes"),
)
#: Role bones transferred only when both rigs have the child role (else the base keeps its own).
OPTIONAL_BONES: frozenset[tuple[str, str]] = frozenset({("l_ankle", "l_toes"), ("r_ankle", "r_toes")})


def _has_role(body_map: BodyMap, role: str) -> bool:
    return role not in ROLE_FALLBACK or bool(body_map.roles.get(role))


def figure_bones(base_map: BodyMap, donor_map: BodyMap, base_names: Sequence[str], joints: np.ndarray
                 ) -> list[tuple[str, str]]:
    """The role bones to transfer for base joints ``joints``: those whose parent role's joint
    is among them.

    Raises:
        AssemblyError: a role such a bone needs is missing (falls back along
            :data:`~workbench.core.roles.ROLE_FALLBACK`) on either rig, naming the roles
            and rigs; the optional toe bones are skipped instead.
    """
    idx = base_map.joint_indices(list(base_names))
    role_joint = dict(zip(ROLES, idx.tolist()))
    chosen = set(int(j) for j in joints)
    bones: list[tuple[str, str]] = []
    missing: dict[str, set[str]] = {}
    for parent, child in ROLE_BONES:
        if not _has_role(base_map, parent) or role_joint[parent] not in chosen:
            continue
        lack = {name: [r for r in (parent, child) if not _has_role(m, r)]
                for name, m in (("base", base_map), ("donor", donor_map))}
        if any(lack.values()):
            if (parent, child) in OPTIONAL_BONES:
                continue
            for name, roles in lack.items():
                if roles:
                    missing.setdefault(name, set()).update(roles)
            continue
        bones.append((parent, child))
    if missing:
        said = "; ".join(f"{name} rig ({(base_map if name == 'base' else donor_map).name or 'unnamed'}) lacks "
                         f"{sorted(roles)}" for name, roles in missing.items())
        raise AssemblyError(f"cannot transfer the figure across rigs: {said} -- roles the figure needs "
                            "(map them in the body map, or choose a figure without them)")
    if not bones:
        raise AssemblyError("cannot transfer the figure across rigs: it contains no role bone "
                            f"(parent role joint among the figure's joints); role bones are {list(ROLE_BONES)}")
    return bones


def _file_axes(body_map: BodyMap) -> np.ndarray:
    """``(3, 3)`` A with ``canonical direction = file direction @ A`` (the up-axis turn)."""
    return body_map.to_y_up_metres(np.eye(3)) / body_map.unit_to_metres


def heading_free(directions: np.ndarray, canonical: np.ndarray) -> np.ndarray:
    """Canonical directions ``(F, K, 3)`` turned about +Y so the body of ``canonical``
    positions ``(F, len(ROLES), 3)`` faces +Z on every frame (its facing direction,
    :func:`~workbench.core.geometry.facing_direction`; a frame without one stays as it is)."""
    turn = Rotation.from_euler("y", -_yaw(canonical)[:, None])
    n, k = directions.shape[:2]
    return turn[np.repeat(np.arange(n), k)].apply(directions.reshape(-1, 3)).reshape(n, k, 3)


def _yaw(canonical: np.ndarray) -> np.ndarray:
    """Per-frame heading ``(F,)`` radians about +Y of the facing direction (0 = facing +Z)."""
    f = facing_direction(canonical)
    return np.where(np.hypot(f[:, 0], f[:, 1]) > 0, np.arctan2(f[:, 0], f[:, 1]), 0.0)


def swing_quaternions(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Minimal rotations ``(..., 4)`` (x, y, z, w) taking unit vectors ``u`` to ``w`` (``(..., 3)``):
    about ``u x w`` by their angle; opposite vectors turn half a turn about an axis normal to ``u``."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    w = w / np.linalg.norm(w, axis=-1, keepdims=True)
    q = np.concatenate([np.cross(u, w), 1.0 + np.sum(u * w, axis=-1, keepdims=True)], axis=-1)
    opposite = q[..., 3] < 1e-12
    if np.any(opposite):
        uo = u[opposite]
        other = np.where(np.abs(uo[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        axis = np.cross(uo, other)
        q[opposite] = np.concatenate([axis / np.linalg.norm(axis, axis=-1, keepdims=True),
                                      np.zeros((len(uo), 1))], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def role_bone_directions(motion: Motion, body_map: BodyMap, bones: Sequence[tuple[str, str]]) -> np.ndarray:
    """Unit directions ``(F, len(bones), 3)`` of role bones, canonical axes (Y-up), in the
    motion's heading-free frame (see :func:`heading_free`)."""
    from ..core.roles import ROLE_INDEX

    idx = body_map.joint_indices(motion.joint_names)
    canonical = body_map.to_y_up_metres(motion.global_positions()[:, idx])
    parent = np.array([ROLE_INDEX[p] for p, _ in bones])
    child = np.array([ROLE_INDEX[c] for _, c in bones])
    d = canonical[:, child] - canonical[:, parent]
    return heading_free(d / np.linalg.norm(d, axis=-1, keepdims=True), canonical)


def transfer_figure(base: Motion, donor: Motion, base_map: BodyMap, donor_map: BodyMap,
                    joints: np.ndarray) -> Motion:
    """The donor's role bone directions on the base's rig (module doc), frame by frame.

    Args:
        base: the base over the result frames (its rig, root path, facing and untransferred
            joints are kept).
        donor: the donor at the same frames (already aligned to the base's timing), any rig.
        base_map, donor_map: the two rigs' body maps.
        joints: base joint indices whose role bones transfer (the figure's, and the critical
            joints', e.g. the chest of a walk).

    Returns:
        a Motion on the base's skeleton, ``base.n_frames`` frames, base translations.

    Raises:
        AssemblyError: frame counts differ, or a needed role is missing (:func:`figure_bones`).
    """
    if base.n_frames != donor.n_frames:
        raise AssemblyError(f"transfer_figure: base has {base.n_frames} frames, donor {donor.n_frames}")
    from ..core.roles import ROLE_INDEX

    skel = base.skeleton
    bones = figure_bones(base_map, donor_map, skel.joint_names, joints)
    idx = base_map.joint_indices(skel.joint_names)
    canonical = base_map.to_y_up_metres(base.global_positions()[:, idx])
    # the donor's heading-free directions, turned to the base's facing, in the base's file axes
    turn = Rotation.from_euler("y", _yaw(canonical)[:, None])
    free = role_bone_directions(donor, donor_map, bones)
    n, k = free.shape[:2]
    target = turn[np.repeat(np.arange(n), k)].apply(free.reshape(-1, 3)).reshape(n, k, 3) @ _file_axes(base_map).T

    parents = skel.parents
    bone_of: dict[int, int] = {}          # parent-end joint -> bone number
    rest: dict[int, np.ndarray] = {}      # parent-end joint -> (F, 3) rest bone vector, its own frame
    between: set[int] = set()
    for b, (p, c) in enumerate(bones):
        a, z = int(idx[ROLE_INDEX[p]]), int(idx[ROLE_INDEX[c]])
        path = [z]
        while parents[path[-1]] != a:
            if parents[path[-1]] < 0:
                raise AssemblyError(f"role {c!r} ({skel.joint_names[z]}) is not below role {p!r} "
                                    f"({skel.joint_names[a]}) on the base's rig")
            path.append(int(parents[path[-1]]))
        between.update(path[1:])
        bone_of[a] = b
        # joints in between get the identity, so the bone is the sum of the path's offsets
        rest[a] = base.translations[:, path].sum(axis=1)

    local = base.rotations.copy()
    glob: list[Rotation | None] = [None] * skel.n_joints
    for j in range(skel.n_joints):                       # parents first: the chain demands it
        g_parent = glob[parents[j]] if parents[j] >= 0 else None
        if j in bone_of:
            b = bone_of[j]
            want = target[:, b] if g_parent is None else g_parent.inv().apply(target[:, b])
            local[:, j] = swing_quaternions(rest[j], want)
        elif j in between:
            local[:, j] = [0.0, 0.0, 0.0, 1.0]
        r = Rotation.from_quat(local[:, j])
        glob[j] = r if g_parent is None else g_parent * r
    return Motion(skel, local, base.translations.copy(), base.fps, base.source)

