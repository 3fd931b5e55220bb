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
from .adjust import adjust_rotations, adjust_statistics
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
    _columns: dict = field(default_factory=dict, repr=False, compare=False)

    def columns(self, joints: np.ndarray) -> np.ndarray:
        """Contiguous ``angles[:, joints]`` ``(F, len(joints), 3)``, kept for the next call."""
        key = tuple(int(j) for j in joints)
        out = self._columns.get(key)
        if out is None:
            out = self._columns[key] = np.ascontiguousarray(self.angles[:, list(key)])
        return out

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
    adjust_space: str = "euler",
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
        method: ``"bezier"`` (Euler angles) or ``"slerp"`` (quaternions), see
            :mod:`workbench.ops.align`.
        smooth_sigma: optional Gaussian pass (frames) over the aligned angles.
        adjust_space: ``"euler"`` (the thesis: per Euler axis, unwrapped) or ``"rotvec"``
            (per rotation-vector component about each motion's mean rotation, see
            :func:`workbench.ops.adjust.adjust_rotations`).

    Returns:
        a Motion of ``correspondence.n_frames`` frames at the base's rate on the base's
        skeleton; root translation and bone lengths are the base's.

    Raises:
        AssemblyError: the donor is on another rig (joint names, hierarchy or rotation
            orders differ); cross-rig transfer is not implemented yet.
    """
    if method not in METHODS:
        raise AssemblyError(f"method must be one of {METHODS}, got {method!r}")
    bp = base if isinstance(base, AssemblyParts) else AssemblyParts.of(base)
    dp = donor if isinstance(donor, AssemblyParts) else AssemblyParts.of(donor)
    if not same_rig(bp.motion.skeleton, dp.motion.skeleton):
        raise AssemblyError(
            f"donor ({dp.motion.source}) and base ({bp.motion.source}) are on different rigs (joint names, "
            "hierarchy or rotation orders differ); cross-rig transfer of bone directions is not implemented yet: "
            "pick a donor of the base's source")
    b0, b1 = int(correspondence.base_knots[0]), int(correspondence.base_knots[-1])
    if not 0 <= b0 <= b1 < bp.motion.n_frames:
        raise AssemblyError(f"base frames {b0}..{b1} outside the base's 0..{bp.motion.n_frames - 1}")
    pos = correspondence.time_map()
    take = np.union1d(joints, critical) if adjust else np.asarray(joints, dtype=np.int64)
    if method == "bezier":
        aligned = align_angles(dp.columns(take), pos, smooth_sigma)
    else:
        aligned = align_quaternions(dp.motion, take, pos)
    euler = bp.angles[b0:b1 + 1].copy()
    in_take = np.searchsorted(take, joints)
    euler[:, joints] = aligned[:, in_take]
    if adjust and len(critical):
        k = np.searchsorted(take, critical)
        if adjust_space == "euler":
            euler[:, critical] = adjust_statistics(aligned[:, k], bp.angles[b0:b1 + 1, critical], unwrap=False)
        elif adjust_space == "rotvec":
            orders = bp.motion.skeleton.rotation_orders
            donor_q = np.stack([kinematics.euler_to_quaternions(aligned[:, kk], orders[j])
                                for kk, j in zip(k, critical)], axis=1)
            adj = adjust_rotations(donor_q, bp.motion.rotations[b0:b1 + 1, critical])
            for n, j in enumerate(critical):
                e = kinematics.quaternions_to_euler(adj[:, n], orders[j])
                # continue from the base's angles (whole turns), so the curve has no wrap
                e = unwrap_degrees(e)
                euler[:, j] = e + 360.0 * np.round((bp.angles[b0, j] - e[0]) / 360.0)
        else:
            raise AssemblyError(f"adjust_space must be 'euler' or 'rotvec', got {adjust_space!r}")
    return Motion.from_euler(bp.motion.skeleton, euler, bp.motion.translations[b0:b1 + 1].copy(),
                             bp.motion.fps, bp.motion.source)
