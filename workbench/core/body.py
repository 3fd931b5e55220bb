"""Canonical body model: the same body points on every skeleton.

Features need the same body points on every source. ``ROLES`` fixes their order in every
canonical position array ``(frames, len(ROLES), 3)``, which is always Y-up, in metres, at the
analysis frame rate (30 fps by default). A :class:`BodyMap` says, for one source, which joint
plays each role, which axis is up, and the length unit; ``data_manifest.yaml`` holds one per
source.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from .motion import Motion, resample_times
from .roles import REQUIRED_ROLES, ROLE_FALLBACK, ROLE_INDEX, ROLES

ANALYSIS_FPS: float = 30.0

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
            raise ValueError(f"body map {self.name!r}: unknown roles {sorted(unknown)}; roles are {list(ROLES)}")
        missing = [r for r in REQUIRED_ROLES if not self.roles.get(r)]
        if missing:
            raise ValueError(f"body map {self.name!r}: required roles not mapped: {missing}")
        if self.up not in _UP_TO_Y:
            raise ValueError(f"body map {self.name!r}: up must be 'x', 'y' or 'z', got {self.up!r}")
        if not self.unit_to_metres > 0:
            raise ValueError(f"body map {self.name!r}: unit_to_metres must be positive")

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
            joint = self.roles[r]
            try:
                out[i] = names.index(joint)
            except ValueError:
                raise KeyError(f"body map {self.name!r}: role {r!r} is mapped to joint {joint!r}, "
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
    for name, (a, b) in _UNIT_BONES.items():
        length = float(np.median(np.linalg.norm(canonical[:, ROLE_INDEX[a]] - canonical[:, ROLE_INDEX[b]], axis=-1)))
        if length < MIN_BODY_LENGTH_M:
            return f"{name} is {length * 100:.2g} cm: mapped joints coincide or the unit is wrong"
    return None


class SourceLike(Protocol):
    """What :func:`body_map_for` reads of a manifest source (``workbench.io.manifest.SourceSpec``)."""

    name: str
    roles: Mapping[str, str | None]
    up_axis: str
    unit: float
    rest_fix: Any


def body_map_for(spec: SourceLike, unit: float | None = None) -> BodyMap:
    """The :class:`BodyMap` of a manifest source (``unit`` overrides the source's)."""
    rest = None
    if spec.rest_fix is not None:
        rest = (spec.rest_fix.euler_order, tuple(spec.rest_fix.angles_deg))
    return BodyMap(roles=dict(spec.roles), up=spec.up_axis,
                   unit_to_metres=float(unit if unit is not None else spec.unit),
                   rest_fix_euler_deg=rest, name=spec.name)
