"""Canonical body model: the same body points on every skeleton.

Features need the same body points on every source. ``ROLES`` fixes their order in every
canonical position array ``(frames, len(ROLES), 3)``, which is always Y-up, in metres, at the
analysis frame rate (30 fps by default). A :class:`BodyMap` says, for one source, which joint
plays each role, which axis is up, and the length unit; ``data_manifest.yaml`` holds one per
source.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import BodyMapError, UnknownNameError
from .geometry import facing_direction, femur_length
from .motion import Motion, resample_times
from .roles import ANALYSIS_FPS, REQUIRED_ROLES, ROLE_FALLBACK, ROLE_INDEX, ROLES
from .skeleton import Skeleton

#: Length units a body map may be given in (metres per file unit); :func:`infer_unit` picks
#: among them.
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}

#: Typical adult femur (hip joint to knee), metres: the length :func:`infer_unit` aims at.
TYPICAL_FEMUR_M = 0.42

# Rotations taking a source's up axis to +Y (right-handed, so the figure is not mirrored).
_UP_TO_Y = {
    "y": None,
    "z": Rotation.from_euler("X", -90, degrees=True),   # (x, y, z) -> (x, z, -y)
    "x": Rotation.from_euler("Z", 90, degrees=True),    # (x, y, z) -> (-y, x, z)
}


@dataclass(frozen=True)
class BodyMap:
    """How one source's skeleton maps onto the canonical body.

    Attributes:
        roles: canonical role -> joint name (exact name; ``None`` where the skeleton lacks
            the role, which then falls back along :data:`ROLE_FALLBACK`).
        up: the file's up axis after forward kinematics, ``"y"``, ``"z"`` or ``"x"``.
        unit_to_metres: length of one file unit in metres (cm: 0.01, inch: 0.0254).
        rest_fix_euler_deg: optional change of rest frame ``(order, (a, b, c))`` for sources
            whose rest skeleton lies in other axes than its animation (the karate files: Z-up
            rest, Y-up animation). It matters only where native rotations are compared or
            transferred (assembly, angle plots); global positions do not change under it, so
            canonical positions ignore it.
    """

    roles: Mapping[str, str | None]
    up: str = "y"
    unit_to_metres: float = 0.01
    rest_fix_euler_deg: tuple[str, tuple[float, float, float]] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        unknown = set(self.roles) - set(ROLES)
        if unknown:
            raise BodyMapError(f"body map {self.name!r}: unknown roles {sorted(unknown)}; roles are {list(ROLES)}")
        missing = [r for r in REQUIRED_ROLES if not self.roles.get(r)]
        if missing:
            raise BodyMapError(f"body map {self.name!r}: required roles not mapped: {missing}")
        if self.up not in _UP_TO_Y:
            raise BodyMapError(f"body map {self.name!r}: up must be 'x', 'y' or 'z', got {self.up!r}")
        if not self.unit_to_metres > 0:
            raise BodyMapError(f"body map {self.name!r}: unit_to_metres must be positive")

    @classmethod
    def from_mapping(
        cls,
        mapping: Mapping[str, str | None],
        up: str | None = None,
        unit: float | str | None = None,
        skeleton_or_motion: Skeleton | Motion | None = None,
        name: str = "from_mapping",
    ) -> BodyMap:
        """A body map for any rig, from ``{role: joint name}``.

        Parameters
        ----------
        mapping : canonical role -> exact joint name (``None`` or absent for the optional
            roles of :data:`ROLE_FALLBACK`); every role of :data:`REQUIRED_ROLES` is needed.
        up : the file's up axis, ``"x"``, ``"y"`` or ``"z"``; default: inferred from
            ``skeleton_or_motion`` (:func:`infer_up_axis`), else ``"y"``.
        unit : metres per file unit, or a name in :data:`UNITS` (``"cm"``, ``"inch"``);
            default: inferred from ``skeleton_or_motion`` (:func:`infer_unit`), else cm.
        skeleton_or_motion : when given, the map is checked against it
            (:func:`check_body_map`: joints exist, head above feet, left and right not
            swapped) and raises :class:`~workbench.errors.BodyMapError` if it makes no sense.
        """
        roles = {str(r): (None if j is None else str(j)) for r, j in mapping.items()}
        unit_m = None if unit is None else unit_in_metres(unit)
        if skeleton_or_motion is not None and (up is None or unit_m is None):
            pose, names = first_pose(skeleton_or_motion)
            probe = cls(roles, up or "y", 1.0, name=name)
            idx = _role_indices(probe, names)
            if up is None:
                up = infer_up_axis(pose[idx])
            if unit_m is None:
                unit_m = infer_unit(float(femur_length(pose[idx][None])))
        body_map = cls(roles, up or "y", UNITS["cm"] if unit_m is None else unit_m, name=name)
        if skeleton_or_motion is not None:
            check_body_map(skeleton_or_motion, body_map)
        return body_map

    def check(self, skeleton_or_motion: Skeleton | Motion) -> None:
        """Raise :class:`~workbench.errors.BodyMapError` if this map makes no sense for the
        skeleton (see :func:`check_body_map`)."""
        check_body_map(skeleton_or_motion, self)

    def joint_indices(self, joint_names: list[str] | tuple[str, ...]) -> np.ndarray:
        """Index into ``joint_names`` of each role in :data:`ROLES` order ``(len(ROLES),)``.

        Raises KeyError naming the role and joint when a mapped joint is absent.
        """
        names = list(joint_names)
        out = np.empty(len(ROLES), dtype=np.int64)
        for i, role in enumerate(ROLES):
            r = role
            while not self.roles.get(r):
                r = ROLE_FALLBACK[r]
            joint = cast(str, self.roles[r])          # the loop stops at a role with a joint
            try:
                out[i] = names.index(joint)
            except ValueError:
                raise UnknownNameError(f"body map {self.name!r}: role {r!r} is mapped to joint {joint!r}, "
                               f"which the skeleton does not have") from None
        return out

    def to_y_up_metres(self, positions: np.ndarray) -> np.ndarray:
        """File-unit positions ``(..., 3)`` to Y-up metres ``(..., 3)`` (float64)."""
        p = np.asarray(positions, dtype=np.float64) * self.unit_to_metres
        up = _UP_TO_Y[self.up]
        if up is not None:
            p = p @ up.as_matrix().T
        return p


def canonical_positions(motion: Motion, body_map: BodyMap, fps: float | None = ANALYSIS_FPS) -> np.ndarray:
    """Canonical joint positions of ``motion``: float32 ``(F', len(ROLES), 3)``, Y-up, metres.

    Positions are resampled (linear interpolation of global positions) to ``fps`` frames per
    second; ``fps=None`` keeps the native rate. Frame ``i`` is at time ``i / fps`` s.
    """
    idx = body_map.joint_indices(motion.joint_names)
    pos = motion.global_positions()[:, idx]
    pos = body_map.to_y_up_metres(pos)
    if fps is not None and abs(fps - motion.fps) > 1e-9:
        pos = resample_positions(pos, motion.fps, fps)
    return pos.astype(np.float32)


def resample_positions(positions: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Linear resampling of ``(F, ...)`` samples from ``fps_in`` to ``fps_out`` (first frame kept)."""
    n = positions.shape[0]
    times = resample_times(n, fps_in, fps_out)
    if n <= 1:
        return positions[: len(times)].copy()
    pos = times * fps_in
    i0 = np.minimum(np.floor(pos).astype(np.int64), n - 2)
    alpha = (pos - i0).reshape((-1,) + (1,) * (positions.ndim - 1))
    return positions[i0] * (1 - alpha) + positions[i0 + 1] * alpha


# Body lengths every feature's units depend on, and the least a real body has (metres).
_UNIT_BONES = {"humerus": ("l_shoulder", "l_elbow"), "femur": ("l_hip", "l_knee"),
               "hip width": ("l_hip", "r_hip"), "shoulder width": ("l_shoulder", "r_shoulder")}
MIN_BODY_LENGTH_M = 0.02


def body_problem(canonical: np.ndarray) -> str | None:
    """Why canonical positions ``(F, R, 3)`` cannot carry features, or None if they can.

    Features measure thresholds in body units (humerus length, hip width, ...); a skeleton
    whose mapped joints coincide (zero offsets, a wrong role mapping, a unit off by 100x)
    would divide by zero there, so the database build skips such a file with this reason.
    """
    if canonical.shape[0] == 0:
        return "no frames at the analysis rate"
    if not np.isfinite(canonical).all():
        return "non-finite joint positions"
    # every bone's median length in one call (a build checks ~600 clips)
    ends = np.array([[ROLE_INDEX[a], ROLE_INDEX[b]] for a, b in _UNIT_BONES.values()])
    lengths = np.median(np.linalg.norm(canonical[:, ends[:, 0]] - canonical[:, ends[:, 1]], axis=-1), axis=0)
    for name, length in zip(_UNIT_BONES, lengths.tolist()):
        if length < MIN_BODY_LENGTH_M:
            return f"{name} is {length * 100:.2g} cm: mapped joints coincide or the unit is wrong"
    return None


class SourceLike(Protocol):
    """What :func:`body_map_for` reads of a manifest source (``workbench.io.manifest.SourceSpec``)."""

    # read-only members: a frozen dataclass such as SourceSpec satisfies them
    @property
    def name(self) -> str: ...
    @property
    def roles(self) -> Mapping[str, str | None]: ...
    @property
    def up_axis(self) -> str: ...
    @property
    def unit(self) -> float: ...
    @property
    def rest_fix(self) -> Any: ...


def body_map_for(spec: SourceLike, unit: float | None = None) -> BodyMap:
    """The :class:`BodyMap` of a manifest source (``unit`` overrides the source's)."""
    rest = None
    if spec.rest_fix is not None:
        rest = (spec.rest_fix.euler_order, tuple(spec.rest_fix.angles_deg))
    return BodyMap(roles=dict(spec.roles), up=spec.up_axis,
                   unit_to_metres=float(unit if unit is not None else spec.unit),
                   rest_fix_euler_deg=rest, name=spec.name)


# ----------------------------------------------------------------------------------------
# sense checks and unit/up inference for any rig
# ----------------------------------------------------------------------------------------
def unit_in_metres(unit: float | str) -> float:
    """Metres per file unit of ``unit``: a positive number or a name in :data:`UNITS`."""
    if isinstance(unit, str):
        if unit not in UNITS:
            raise BodyMapError(f"unit {unit!r}: give metres per file unit or one of {list(UNITS)}")
        return UNITS[unit]
    value = float(unit)
    if not value > 0:
        raise BodyMapError(f"unit {unit!r}: metres per file unit must be positive")
    return value


def first_pose(skeleton_or_motion: Skeleton | Motion) -> tuple[np.ndarray, list[str]]:
    """The pose a rig is judged by: joint positions ``(J, 3)`` float64 in file units and
    axes, and the joint names.

    A :class:`Motion` gives its first frame (many rest poses are not standing poses: the
    Bandai rest skeleton lies along X); a :class:`Skeleton` its rest pose (offsets, no
    rotation).
    """
    if isinstance(skeleton_or_motion, Motion):
        if skeleton_or_motion.n_frames == 0:
            raise BodyMapError("the motion has no frames to judge its skeleton by")
        return skeleton_or_motion.slice(0, 1).global_positions()[0], skeleton_or_motion.joint_names
    skel = skeleton_or_motion
    pos = np.zeros((skel.n_joints, 3))
    for j, p in enumerate(skel.parents):      # parents[j] < j: one pass down the tree
        pos[j] = skel.offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos, list(skel.joint_names)


def _role_indices(body_map: BodyMap, joint_names: list[str]) -> np.ndarray:
    try:
        return body_map.joint_indices(joint_names)
    except KeyError as e:
        raise BodyMapError(e.args[0]) from None


def _head_to_feet(role_pose: np.ndarray) -> np.ndarray:
    """Head (or the role it falls back to) minus the mean of the ankles, ``(3,)``."""
    feet = 0.5 * (role_pose[ROLE_INDEX["l_ankle"]] + role_pose[ROLE_INDEX["r_ankle"]])
    return role_pose[ROLE_INDEX["head"]] - feet


def infer_up_axis(role_pose: np.ndarray) -> str:
    """The up axis of a pose ``(len(ROLES), 3)`` (file axes, :data:`ROLES` order).

    The axis along which head-to-feet spans most, which must put the head above the feet
    (a body map's up is ``+x``, ``+y`` or ``+z``). Raises BodyMapError otherwise.
    """
    d = _head_to_feet(np.asarray(role_pose, dtype=np.float64))
    axis = int(np.argmax(np.abs(d)))
    if not d[axis] > 0:
        raise BodyMapError(f"the head is below the feet along {'xyz'[axis]} (head - feet = {np.round(d, 3).tolist()} "
                           f"file units): a body map's up axis is +x, +y or +z; rotate the motion first")
    return "xyz"[axis]


def infer_unit(femur_file_units: float) -> float:
    """The unit of :data:`UNITS` that makes a femur of this many file units closest to
    :data:`TYPICAL_FEMUR_M` in log ratio (metres per file unit).

    Neighbouring units differ by a factor of >= 2.54, so any femur within a factor of 1.6
    of 0.42 m (0.26 - 0.67 m) comes out right.
    """
    if not femur_file_units > 0:
        raise BodyMapError("hip and knee coincide: the femur has no length to infer a unit from")
    return min(UNITS.values(), key=lambda u: abs(np.log(femur_file_units * u / TYPICAL_FEMUR_M)))


def side_agreement(canonical_pose: np.ndarray) -> tuple[bool, bool | None]:
    """Whether a canonical pose ``(len(ROLES), 3)`` (Y-up) has its left and right right.

    Returns
    -------
    arms_agree : the shoulders' left (``l_shoulder - r_shoulder``) and the hips' left point
        the same way on the floor.
    toes_forward : the toes (``toes - ankle``, both feet) point where the body faces
        (:func:`workbench.core.geometry.facing_direction`: forward = left x up), so the
        ``l_*`` joints are on the subject's left; ``None`` when the feet give no direction
        (no toes mapped, or toes straight below the ankles).
    """
    p = np.asarray(canonical_pose, dtype=np.float64)
    hips = (p[ROLE_INDEX["l_hip"]] - p[ROLE_INDEX["r_hip"]])[[0, 2]]
    shoulders = (p[ROLE_INDEX["l_shoulder"]] - p[ROLE_INDEX["r_shoulder"]])[[0, 2]]
    arms_agree = bool(hips @ shoulders > 0)
    toes = (p[ROLE_INDEX["l_toes"]] - p[ROLE_INDEX["l_ankle"]] + p[ROLE_INDEX["r_toes"]] - p[ROLE_INDEX["r_ankle"]])
    toes_xz = toes[[0, 2]]
    if float(np.linalg.norm(toes_xz)) <= 1e-3 * max(float(np.linalg.norm(hips)), 1e-12):
        return arms_agree, None
    return arms_agree, bool(facing_direction(p[None])[0] @ toes_xz > 0)


def check_body_map(skeleton_or_motion: Skeleton | Motion, body_map: BodyMap) -> None:
    """Raise :class:`~workbench.errors.BodyMapError` unless ``body_map`` makes sense for the rig.

    Judged on :func:`first_pose` (a motion's first frame, a skeleton's rest pose): every
    mapped joint exists; no two roles share a joint; with the map's up axis the head is above
    the feet and up is the axis head-to-feet spans most along; the shoulders' left agrees
    with the hips' left; and the toes point where the body faces (forward = left x up), i.e.
    the ``l_*`` joints are on the subject's left. The last check needs toes that point away
    from the ankles on the floor; without them left/right of the legs is not checked.
    """
    pose, names = first_pose(skeleton_or_motion)
    idx = _role_indices(body_map, names)
    mapped = {r: j for r, j in body_map.roles.items() if j}
    shared = [j for j in set(mapped.values()) if list(mapped.values()).count(j) > 1]
    if shared:
        roles = {j: sorted(r for r, jj in mapped.items() if jj == j) for j in shared}
        raise BodyMapError(f"body map {body_map.name!r}: roles share a joint: "
                           + "; ".join(f"{j!r} plays {r}" for j, r in roles.items()))
    c = body_map.to_y_up_metres(pose[idx])
    d = _head_to_feet(c)
    if not (d[1] > 0 and d[1] >= np.abs(d).max()):
        try:
            hint = f"; the first pose suggests up={infer_up_axis(pose[idx])!r}"
        except BodyMapError as e:
            hint = f"; {e}"
        raise BodyMapError(f"body map {body_map.name!r}: with up={body_map.up!r} the head is not above the feet "
                           f"(head - feet = {np.round(d, 2).tolist()} m, Y up){hint}")
    arms_agree, toes_forward = side_agreement(c)
    if not arms_agree:
        raise BodyMapError(f"body map {body_map.name!r}: the left shoulder is on the side of the right hip: "
                           f"l_/r_ arm roles (or leg roles) are swapped")
    if toes_forward is False:
        raise BodyMapError(f"body map {body_map.name!r}: left and right are swapped: the body faces away from "
                           f"where its toes point (forward = left x up); exchange the l_* and r_* joints")
