"""Partial-figure assembly (thesis section 3.2): the base with the figure of an aligned donor.

A pure function of two motions and their segment correspondence
(:mod:`workbench.ops.correspond`): the donor is aligned to the base's segment timing
(:mod:`workbench.ops.align`), the joints of the partial figure replace the base's, the
critical joint is adjusted to the base's statistics (:mod:`workbench.ops.adjust`), and root
translation and every bone length stay the base's. :func:`workbench.ops.batch.assemble`
does the same from rows of a hits table.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core import kinematics
from ..core.body import BodyMap
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import AssemblyError
from .adjust import (
    adjust_euler_order,
    adjust_rotations,
    adjust_statistics,
    far_from_gimbal_order,
    rotation_vectors_about_mean,
)
from .align import METHODS, align_angles, align_quaternions, unwrap_degrees
from .correspond import Correspondence

# partial figures by name: the roles whose joint subtrees make up the figure
FIGURES: dict[str, tuple[str, ...]] = {
    "arms": ("l_shoulder", "r_shoulder"),
    "legs": ("l_hip", "r_hip"),
    "left_arm": ("l_shoulder",), "right_arm": ("r_shoulder",),
    "left_leg": ("l_hip",), "right_leg": ("r_hip",),
}
# the thesis's critical joints: the shoulder for punches (arms), the chest for walks (legs)
CRITICAL_ROLES: dict[str, tuple[str, ...]] = {
    "arms": ("l_shoulder", "r_shoulder"), "left_arm": ("l_shoulder",), "right_arm": ("r_shoulder",),
    "legs": ("chest",), "left_leg": ("chest",), "right_leg": ("chest",),
}


def _role_or_joint(skeleton: Skeleton, body_map: BodyMap, name: str) -> int:
    from ..core.roles import ROLE_INDEX

    if name in ROLE_INDEX:
        return int(body_map.joint_indices(skeleton.joint_names)[ROLE_INDEX[name]])
    if name in skeleton.joint_names:
        return skeleton.index(name)
    raise AssemblyError(f"{name!r} is neither a canonical role nor a joint of the skeleton")


def subtree_mask(parents: np.ndarray, roots: Sequence[int]) -> np.ndarray:
    """Boolean ``(J,)``: the joints at or below any of ``roots`` (parents come first)."""
    mask = np.zeros(len(parents), dtype=bool)
    mask[list(roots)] = True
    for j in range(len(parents)):          # parents[j] < j: one pass down the chain
        if parents[j] >= 0 and mask[parents[j]]:
            mask[j] = True
    return mask


def figure_joints(skeleton: Skeleton, body_map: BodyMap, figure: str | Sequence[str]) -> np.ndarray:
    """Joint indices (ascending) of a partial figure: a name of :data:`FIGURES`, or role /
    joint names whose subtrees make up a user-defined figure."""
    names = FIGURES[figure] if isinstance(figure, str) and figure in FIGURES else (
        [figure] if isinstance(figure, str) else list(figure))
    roots = [_role_or_joint(skeleton, body_map, n) for n in names]
    return np.flatnonzero(subtree_mask(skeleton.parents, roots))


def critical_joints(skeleton: Skeleton, body_map: BodyMap, figure: str | Sequence[str],
                    critical_joint: str | Sequence[str] | None = None) -> np.ndarray:
    """Joint indices of the critical joint(s): ``critical_joint`` (role or joint names), else
    the figure's default (:data:`CRITICAL_ROLES`; a user-defined figure: its root joints)."""
    if critical_joint is None:
        if isinstance(figure, str) and figure in CRITICAL_ROLES:
            names: Sequence[str] = CRITICAL_ROLES[figure]
        else:
            names = [figure] if isinstance(figure, str) else list(figure)
    else:
        names = [critical_joint] if isinstance(critical_joint, str) else list(critical_joint)
    return np.unique([_role_or_joint(skeleton, body_map, n) for n in names])


ADJUST_SPACES = ("euler", "euler_auto", "rotvec")


def adjust_critical(donor_angles: np.ndarray, base_angles: np.ndarray, orders: Sequence[str],
                    joints: np.ndarray, adjust_space: str = "rotvec", *,
                    base_quats: np.ndarray | None = None,
                    base_about_mean: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The statistical adjustment of critical joints, in one of :data:`ADJUST_SPACES`.

    Args:
        donor_angles: the aligned donor's unwrapped Euler angles ``(F, K, 3)`` degrees, each
            joint in its own channel order ``orders[joints[k]]`` (``R``).
        base_angles: the base's ``(F, K, 3)`` over the same frames (``Q``).
        orders: the rig's rotation orders; ``joints``: the ``K`` joints' indices.
        adjust_space: ``"rotvec"`` (default) -- per rotation-vector component about each
            motion's mean rotation (:func:`~workbench.ops.adjust.adjust_rotations`): no
            gimbal lock, no wrap; ``"euler"`` -- the thesis: per axis of the joint's channel
            order; ``"euler_auto"`` -- per axis of the Tait-Bryan order whose middle angle
            stays farthest from +-90 deg over base and donor
            (:func:`~workbench.ops.adjust.far_from_gimbal_order`; the channel order on a
            tie), so first and third angles near gimbal lock are not scaled apart.
        base_quats: the base's rotations ``(F, K, 4)`` of these frames, if at hand;
            ``base_about_mean``: their :func:`~workbench.ops.adjust.rotation_vectors_about_mean`
            (a batch computes both once per base).

    Returns:
        ``(F, K, 3)`` adjusted angles in the channel orders, unwrapped and continuing from
        the base's first frame (whole turns), so the curve has no wrap.
    """
    if adjust_space not in ADJUST_SPACES:
        raise AssemblyError(f"adjust_space must be one of {ADJUST_SPACES}, got {adjust_space!r}")
    if adjust_space == "euler":
        return adjust_statistics(donor_angles, base_angles, unwrap=False)
    own = [orders[j] for j in joints]
    groups = {o: [n for n, x in enumerate(own) if x == o] for o in dict.fromkeys(own)}   # usually one order
    dq = np.empty(donor_angles.shape[:2] + (4,))
    bq = np.empty(base_angles.shape[:2] + (4,)) if base_quats is None else base_quats
    for order, cols in groups.items():
        dq[:, cols] = kinematics.euler_to_quaternions(donor_angles[:, cols], order)
        if base_quats is None:
            bq[:, cols] = kinematics.euler_to_quaternions(base_angles[:, cols], order)
    if adjust_space == "rotvec":
        adj = adjust_rotations(dq, bq, base_about_mean=base_about_mean)
    else:
        adj = np.stack([adjust_euler_order(dq[:, n], bq[:, n], far_from_gimbal_order(bq[:, n], dq[:, n], prefer=o))
                        for n, o in enumerate(own)], axis=1)
    out = np.empty_like(donor_angles)
    for order, cols in groups.items():
        out[:, cols] = unwrap_degrees(kinematics.quaternions_to_euler(adj[:, cols], order))
    return out + 360.0 * np.round((base_angles[:1] - out[:1]) / 360.0)


def _assemble_across_rigs(base: Motion, donor: Motion, correspondence: Correspondence, joints: np.ndarray,
                          critical: np.ndarray, method: str, adjust: bool, smooth_sigma: float, adjust_space: str,
                          base_map: BodyMap | None, donor_map: BodyMap | None) -> Motion:
    """:func:`assemble_motions` for a donor on another rig: align on the donor's rig, transfer
    the role bone directions onto the base's, then splice and adjust on one rig."""
    from ..retrieval.query import infer_body_map
    from .align import align_motion
    from .correspond import correspond
    from .transfer import transfer_figure

    base_map = base_map or infer_body_map(base)
    donor_map = donor_map or infer_body_map(donor)
    b0, b1 = int(correspondence.base_knots[0]), int(correspondence.base_knots[-1])
    part = base.slice(b0, b1 + 1)
    aligned = align_motion(donor, correspondence.time_map(), base.fps, method)
    taken = np.union1d(joints, critical) if adjust else np.asarray(joints, dtype=np.int64)
    moved = transfer_figure(part, aligned, base_map, donor_map, taken)
    same_frames = correspond(np.array([0, part.n_frames - 1]), np.array([0, part.n_frames - 1]),
                             base.fps, base.fps, trim=False)
    return assemble_motions(part, moved, same_frames, joints, critical, method, adjust, smooth_sigma, adjust_space)


def same_rig(a: Skeleton, b: Skeleton) -> bool:
    """Whether two skeletons share joint names and hierarchy (rotations transfer as they are)."""
    return a is b or (a.joint_names == b.joint_names and np.array_equal(a.parents, b.parents)
                      and a.rotation_orders == b.rotation_orders)


@dataclass(frozen=True)
class AssemblyParts:
    """What :func:`assemble_motions` needs of a motion besides its skeleton, computed once
    per clip in a batch: unwrapped Euler angles ``(F, J, 3)`` degrees, translations."""

    motion: Motion
    angles: np.ndarray
    _columns: dict = field(default_factory=dict, repr=False, compare=False)     # derived arrays, by key

    def columns(self, joints: np.ndarray) -> np.ndarray:
        """Contiguous ``angles[:, joints]`` ``(F, len(joints), 3)``, kept for the next call."""
        key = tuple(int(j) for j in joints)
        out = self._columns.get(key)
        if out is None:
            out = self._columns[key] = np.ascontiguousarray(self.angles[:, list(key)])
        return out

    def base_rotations(self, b0: int, b1: int, joints: np.ndarray
                       ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Rotations ``(F, K, 4)`` of ``joints`` over frames ``b0..b1`` and their
        :func:`~workbench.ops.adjust.rotation_vectors_about_mean`, kept for the next call."""
        key = ("rotvec", b0, b1) + tuple(int(j) for j in joints)
        got = self._columns.get(key)
        if got is None:
            q = self.motion.rotations[b0:b1 + 1, np.asarray(joints, dtype=np.int64)]
            got = self._columns[key] = (q, rotation_vectors_about_mean(q))
        return got

    @classmethod
    def of(cls, motion: Motion) -> AssemblyParts:
        return cls(motion, unwrap_degrees(motion.euler_angles()))


def assemble_motions(
    base: Motion | AssemblyParts,
    donor: Motion | AssemblyParts,
    correspondence: Correspondence,
    joints: np.ndarray,
    critical: np.ndarray,
    method: str = "bezier",
    adjust: bool = True,
    smooth_sigma: float = 0.0,
    adjust_space: str = "rotvec",
    *,
    base_map: BodyMap | None = None,
    donor_map: BodyMap | None = None,
) -> Motion:
    """The base's frames ``correspondence.base_knots[0] .. [-1]`` with ``joints`` from the
    donor aligned to the base's segment timing.

    Args:
        base, donor: motions on one rig (or their :class:`AssemblyParts`).
        correspondence: knots of both (:func:`workbench.ops.correspond.correspond`).
        joints: joint indices of the partial figure.
        critical: joint indices of the critical joint(s). With ``adjust``, each gets the
            aligned donor's angles adjusted per axis to the base's mean and standard
            deviation over the result frames (it need not be in the figure: the chest of a
            walk). Without ``adjust`` the critical joint is treated like any other.
        method: ``"bezier"`` (Euler angles), ``"slerp"`` or ``"squad"`` (quaternions), see
            :mod:`workbench.ops.align`.
        smooth_sigma: optional Gaussian pass (frames) over the aligned angles.
        adjust_space: where the formula is applied, see :func:`adjust_critical`:
            ``"rotvec"`` (default: rotation-vector components about each motion's mean
            rotation -- no gimbal lock, no wrap), ``"euler"`` (the thesis: per axis of the
            joint's channel order, unwrapped) or ``"euler_auto"`` (per axis of the order
            farthest from gimbal lock). The default is ``"rotvec"`` because on the CMU
            boxing takes the shoulders' channel order (ZYX) comes within 2 deg of gimbal
            lock, where the thesis's per-axis scaling pulls first and third angle apart
            and makes border steps up to 45 deg above the sources' (5 of 20 punch
            assemblies); ``"euler_auto"`` removes most of that, but its first axis can
            still be scaled 4x (a base spread far wider than the donor's).

    Returns:
        a Motion of ``correspondence.n_frames`` frames at the base's rate on the base's
        skeleton; root translation and bone lengths are the base's.

        base_map, donor_map: the rigs' body maps, needed only when the donor is on another
            rig (default: :func:`workbench.retrieval.query.infer_body_map`).

    A donor on another rig (joint names, hierarchy or rotation orders differ) is first
    aligned on its own rig, then its role bone directions are transferred onto the base's
    rig (:func:`workbench.ops.transfer.transfer_figure`, for the figure's and the critical
    joints); splice and adjustment then run as within one rig.

    Raises:
        AssemblyError: base frames outside the base; across rigs, a role the figure needs
            is missing on either rig (naming it).
    """
    if method not in METHODS:
        raise AssemblyError(f"method must be one of {METHODS}, got {method!r}")
    bp = base if isinstance(base, AssemblyParts) else AssemblyParts.of(base)
    dp = donor if isinstance(donor, AssemblyParts) else AssemblyParts.of(donor)
    b0, b1 = int(correspondence.base_knots[0]), int(correspondence.base_knots[-1])
    if not 0 <= b0 <= b1 < bp.motion.n_frames:
        raise AssemblyError(f"base frames {b0}..{b1} outside the base's 0..{bp.motion.n_frames - 1}")
    if not same_rig(bp.motion.skeleton, dp.motion.skeleton):
        return _assemble_across_rigs(bp.motion, dp.motion, correspondence, joints, critical, method, adjust,
                                     smooth_sigma, adjust_space, base_map, donor_map)
    pos = correspondence.time_map()
    take = np.union1d(joints, critical) if adjust else np.asarray(joints, dtype=np.int64)
    if method == "bezier":
        aligned = align_angles(dp.columns(take), pos, smooth_sigma)
    else:
        aligned = align_quaternions(dp.motion, take, pos, method)
    euler = bp.angles[b0:b1 + 1].copy()
    in_take = np.searchsorted(take, joints)
    euler[:, joints] = aligned[:, in_take]
    if adjust and len(critical):
        k = np.searchsorted(take, critical)
        base_q, about = bp.base_rotations(b0, b1, critical) if adjust_space == "rotvec" else (None, None)
        euler[:, critical] = adjust_critical(aligned[:, k], bp.angles[b0:b1 + 1, critical],
                                             bp.motion.skeleton.rotation_orders, critical, adjust_space,
                                             base_quats=base_q, base_about_mean=about)
    return Motion.from_euler(bp.motion.skeleton, euler, bp.motion.translations[b0:b1 + 1].copy(),
                             bp.motion.fps, bp.motion.source)
