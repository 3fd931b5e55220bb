"""Segment alignment (thesis section 3.2.1): a donor resampled to the base's segment timing.

The donor's joint angles are sampled at the fractional frames of a time map
(:meth:`workbench.ops.correspond.Correspondence.time_map`), so that every donor segment
takes the base segment's number of frames. Two interpolants, on the same time map:

* ``"bezier"`` (thesis-faithful): the unwrapped Euler angles, per joint and axis, as the C1
  piecewise cubic Bezier curve through the frames (Catmull-Rom control points
  ``P_i +- (P_{i+1} - P_{i-1}) / 6``); it passes through every frame, so an identity time
  map reproduces the donor exactly;
* ``"slerp"``: the local quaternions, slerp between neighbouring frames (shortest arc, C0);
* ``"squad"``: the local quaternions on Shoemake's spherical cubic through the frames
  (:func:`workbench.core.kinematics.squad_frames`, C1: no kink in angular velocity at a
  frame, the quaternion counterpart of the Bezier curve).

The thesis then runs "another Bezier interpolation on the whole assembly" to remove
discontinuities at segment borders. Here the donor's segments are consecutive frames of one
clip, so the sampled curve has no jump; what remains at a border is a change of speed of the
piecewise linear time map, which the default smooth (PCHIP, C1) time map removes over the
whole result. ``smooth_sigma`` adds an explicit Gaussian pass over the whole result.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..core import kinematics
from ..core.motion import Motion
from ..errors import AssemblyError

METHODS = ("bezier", "slerp", "squad")


def unwrap_degrees(angles_deg: np.ndarray, axis: int = 0) -> np.ndarray:
    """Angles in degrees with jumps of more than 180 deg along ``axis`` removed (+-360 steps)."""
    return np.unwrap(np.asarray(angles_deg, dtype=np.float64), period=360.0, axis=axis)


def bezier_sample(values: np.ndarray, frame_pos: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
    """Sample ``values (F, ...)`` at fractional frames ``frame_pos (K,)`` on the cubic Bezier
    curve through the frames (Catmull-Rom tangents; the first and last frames are repeated
    beyond the ends). Positions are clipped to ``[0, F - 1]``. Returns ``(K, ...)``; with
    ``joints``, only those entries of axis 1: ``(K, len(joints), ...)`` (gathered frame by
    frame, so a long clip costs nothing more than a short one).
    """
    v = np.asarray(values, dtype=np.float64)
    n = v.shape[0]
    pos = np.clip(np.asarray(frame_pos, dtype=np.float64), 0, n - 1)
    i = np.minimum(np.floor(pos).astype(np.int64), max(n - 2, 0))
    rows = np.stack([np.maximum(i - 1, 0), i, np.minimum(i + 1, n - 1), np.minimum(i + 2, n - 1)])
    if joints is not None:
        v = v[:, np.asarray(joints, dtype=np.int64)]
    p = v.reshape(n, -1).take(rows, axis=0).reshape(rows.shape + v.shape[1:])
    u = pos - i
    w = 1.0 - u
    # Bernstein weights of the control points P1, P1 + (P2 - P0)/6, P2 - (P3 - P1)/6, P2
    b1, b2 = 3.0 * w * w * u, 3.0 * w * u * u
    a1, a2 = w * w * w + b1, u * u * u + b2
    shape = (-1,) + (1,) * (p.ndim - 2)
    b1, b2, a1, a2 = (x.reshape(shape) for x in (b1 / 6.0, b2 / 6.0, a1, a2))
    return a1 * p[1] + a2 * p[2] + b1 * (p[2] - p[0]) - b2 * (p[3] - p[1])


def align_angles(donor_angles: np.ndarray, frame_pos: np.ndarray, smooth_sigma: float = 0.0,
                 joints: np.ndarray | None = None) -> np.ndarray:
    """Unwrapped donor Euler angles ``(F, J, 3)`` (degrees) at donor frames ``frame_pos (K,)``:
    ``(K, J, 3)`` (or ``(K, len(joints), 3)``) on the Bezier curve, then an optional
    Gaussian pass (``smooth_sigma`` frames, 0 = none) over the whole result."""
    out = bezier_sample(donor_angles, frame_pos, joints)
    if smooth_sigma > 0:
        out = gaussian_filter1d(out, smooth_sigma, axis=0, mode="nearest")
    return out


def align_quaternions(donor: Motion, joints: np.ndarray, frame_pos: np.ndarray, method: str = "slerp") -> np.ndarray:
    """The donor's local rotations of ``joints`` at ``frame_pos`` by ``"slerp"`` or
    ``"squad"``, as unwrapped Euler angles ``(K, len(joints), 3)`` in each joint's own order
    (the quaternion alternatives)."""
    joints = np.asarray(joints, dtype=np.int64)
    rot = donor.rotations[:, joints]
    if method == "squad":
        q = kinematics.squad_frames(rot, frame_pos)
    else:
        q, _ = kinematics.interpolate_frames(rot, np.zeros(rot.shape[:2] + (3,)), frame_pos)
    out = np.empty(q.shape[:2] + (3,))
    orders = donor.skeleton.rotation_orders
    for k, j in enumerate(joints):       # one conversion per joint: each has its own order
        out[:, k] = kinematics.quaternions_to_euler(q[:, k], orders[j])
    return unwrap_degrees(out)


def align_motion(donor: Motion, frame_pos: np.ndarray, fps: float, method: str = "bezier",
                 smooth_sigma: float = 0.0) -> Motion:
    """The whole donor aligned by a time map: ``frame_pos (K,)`` fractional donor frames.

    Rotations by ``method`` (see the module doc); translations linearly interpolated.
    Returns a Motion of ``K`` frames at ``fps`` on the donor's skeleton.
    """
    if method not in METHODS:
        raise AssemblyError(f"method must be one of {METHODS}, got {method!r}")
    pos = np.asarray(frame_pos, dtype=np.float64)
    if method == "bezier":
        euler = align_angles(unwrap_degrees(donor.euler_angles()), pos, smooth_sigma)
    else:
        euler = align_quaternions(donor, np.arange(donor.n_joints), pos, method)
        if smooth_sigma > 0:
            euler = gaussian_filter1d(euler, smooth_sigma, axis=0, mode="nearest")
    trans = _linear_sample(donor.translations, pos)
    return Motion.from_euler(donor.skeleton, euler, trans, fps, donor.source)


def _linear_sample(values: np.ndarray, frame_pos: np.ndarray) -> np.ndarray:
    n = values.shape[0]
    pos = np.clip(frame_pos, 0, n - 1)
    i0 = np.minimum(np.floor(pos).astype(np.int64), max(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    a = (pos - i0)[:, None, None]
    return values[i0] * (1 - a) + values[i1] * a
