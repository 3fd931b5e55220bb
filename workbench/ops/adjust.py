"""Statistical adjustment of the critical joint (thesis section 3.2.2).

Per axis ``x, y, z`` of the critical joint's orientation, with the base (the thesis's query
motion) as ``Q`` and the aligned donor (the retrieved motion) as ``R``::

    S_i = (R_i - M_R) / sigma_R * sigma_Q + M_Q

so the result keeps the donor's local variation with the base's mean and spread. Angles are
unwrapped first (a +-180 deg wrap would otherwise wreck both statistics).
"""
from __future__ import annotations

import numpy as np

from ..core import kinematics
from ..errors import AssemblyError
from .align import unwrap_degrees

SIGMA_EPS_DEG = 1e-9


def adjust_statistics(donor_angles: np.ndarray, base_angles: np.ndarray, eps: float = SIGMA_EPS_DEG,
                      unwrap: bool = True) -> np.ndarray:
    """Adjusted angles ``S`` (same shape as ``donor_angles``), statistics over axis 0 (frames).

    Args:
        donor_angles: ``R``, ``(F, ...)`` degrees (e.g. ``(F, 3)`` one joint, ``(F, J, 3)``).
        base_angles: ``Q``, ``(F', ...)`` degrees, the same trailing shape (``F'`` may differ).
        eps: where ``sigma_R <= eps`` (a constant donor axis) the donor has no variation to
            scale: ``S = M_Q`` plus the (constant) donor, i.e. the base's mean, with no
            division.

        unwrap: unwrap both along frames first (``False``: they already are).

    Standard deviations are population ones (ddof 0).
    """
    r = unwrap_degrees(donor_angles) if unwrap else np.asarray(donor_angles, dtype=np.float64)
    q = unwrap_degrees(base_angles) if unwrap else np.asarray(base_angles, dtype=np.float64)
    if r.shape[1:] != q.shape[1:]:
        raise AssemblyError(f"donor angles {r.shape} and base angles {q.shape} differ beyond the frame axis")
    m_r, s_r = _mean_std(r)
    m_q, s_q = _mean_std(q)
    flat = s_r <= eps
    scale = np.where(flat, 0.0, s_q / np.where(flat, 1.0, s_r))
    return (r - m_r) * scale + m_q


def _mean_std(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and population standard deviation over axis 0 (two passes, fewer calls than
    ``np.mean`` + ``np.std``: this runs once per assembly)."""
    m = np.add.reduce(x, axis=0) / x.shape[0]
    dev = x - m
    return m, np.sqrt(np.add.reduce(dev * dev, axis=0) / x.shape[0])


def rotation_vectors_about_mean(quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's chordal mean rotation ``(K, 4)`` over the frames of ``quats (F, K, 4)``
    and the rotations as rotation vectors about it, ``log(mean^-1 q_i)`` ``(F, K, 3)`` degrees."""
    q = np.asarray(quats, dtype=np.float64)
    mean = kinematics.mean_quaternions(q)
    rel = kinematics.quaternion_multiply(kinematics.quaternion_conjugate(mean), q)
    return mean, np.degrees(kinematics.quaternion_log(rel))


def adjust_rotations(donor_quats: np.ndarray, base_quats: np.ndarray, eps: float = SIGMA_EPS_DEG,
                     base_about_mean: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The adjustment on rotation vectors instead of Euler angles (no gimbal, no wrap).

    Each motion's rotations ``(F, K, 4)`` (x, y, z, w) are expressed as rotation vectors
    (degrees) about its own mean rotation, ``log(mean^-1 q_i)``
    (:func:`rotation_vectors_about_mean`); the formula of the module doc is applied per
    component with the base's statistics, and the result is composed back onto the base's
    mean rotation. ``base_about_mean``: the base's ``(mean, rotation vectors)`` when already
    computed (a batch reuses them for every donor). Returns quaternions ``(F, K, 4)``.
    """
    m_b, v_b = base_about_mean if base_about_mean is not None else rotation_vectors_about_mean(base_quats)
    _, v_r = rotation_vectors_about_mean(donor_quats)
    s = adjust_statistics(v_r, v_b, eps, unwrap=False)
    return kinematics.quaternion_multiply(m_b[None], kinematics.quaternion_exp(np.radians(s)))


#: The six Tait-Bryan orders (three distinct axes) an ``"euler_auto"`` adjustment chooses from.
TAIT_BRYAN_ORDERS: tuple[str, ...] = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def gimbal_margin_deg(quats: np.ndarray, order: str) -> float:
    """How far the middle angle of ``order`` stays from +-90 deg over rotations ``(..., 4)``:
    ``90 - max |middle angle|`` in degrees (0 = gimbal lock somewhere)."""
    middle = kinematics.quaternions_to_euler(quats, order)[..., 1]
    return float(90.0 - np.max(np.abs(middle)))


def far_from_gimbal_order(*quats: np.ndarray, prefer: str | None = None) -> str:
    """The Tait-Bryan order whose middle angle stays farthest from +-90 deg over all of
    ``quats`` (each ``(..., 4)``). Ties (within 1e-9 deg) go to ``prefer`` (the joint's own
    channel order), then to the order listed first in :data:`TAIT_BRYAN_ORDERS`."""
    orders = ([prefer] if prefer in TAIT_BRYAN_ORDERS else []) + [o for o in TAIT_BRYAN_ORDERS if o != prefer]
    margins = [min(gimbal_margin_deg(q, o) for q in quats) for o in orders]
    return orders[int(np.argmax(np.asarray(margins) > max(margins) - 1e-9))]


def adjust_euler_order(donor_quats: np.ndarray, base_quats: np.ndarray, order: str,
                       eps: float = SIGMA_EPS_DEG) -> np.ndarray:
    """The thesis's per-axis adjustment on the Euler angles of ``order`` (any Tait-Bryan
    order, not necessarily the joint's channel order). ``donor_quats (F, 4)``, ``base_quats
    (F', 4)``; returns the adjusted rotations ``(F, 4)``. Both are decomposed in ``order``,
    unwrapped, adjusted by :func:`adjust_statistics` and composed back."""
    r = kinematics.quaternions_to_euler(donor_quats, order)
    q = kinematics.quaternions_to_euler(base_quats, order)
    return kinematics.euler_to_quaternions(adjust_statistics(r, q, eps), order)
