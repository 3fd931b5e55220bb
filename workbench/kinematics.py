"""Pure array kinematics: rotations, forward kinematics, frame interpolation.

Shapes use ``F`` frames and ``J`` joints. Quaternions are scalar-last ``(x, y, z, w)``
(scipy's order). Forward kinematics follows the BVH definition
``T_joint = T_parent · Translate(t_joint) · R_joint``: loops run over joints (the chain
demands it), every operation inside is vectorised over frames.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def euler_to_quaternions(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees ``(..., 3)`` (axis ``k`` = ``order[k]``) to quaternions ``(..., 4)``.

    ``order`` is an uppercase scipy order such as ``"ZXY"``: ``R = R_Z · R_X · R_Y``, i.e.
    the rotation channels applied in file order.
    """
    angles = np.asarray(angles_deg, dtype=np.float64)
    shape = angles.shape[:-1]
    quat = Rotation.from_euler(order, angles.reshape(-1, 3), degrees=True).as_quat()
    return quat.reshape(shape + (4,))


def quaternions_to_euler(quat: np.ndarray, order: str) -> np.ndarray:
    """Quaternions ``(..., 4)`` to intrinsic Euler angles in degrees ``(..., 3)`` in ``order``."""
    quat = np.asarray(quat, dtype=np.float64)
    shape = quat.shape[:-1]
    import warnings

    with warnings.catch_warnings():
        # Gimbal lock only means the split between first and last angle is not unique;
        # the rotation itself round-trips exactly.
        warnings.simplefilter("ignore", UserWarning)
        angles = Rotation.from_quat(quat.reshape(-1, 4)).as_euler(order, degrees=True)
    return angles.reshape(shape + (3,))


def quaternions_to_matrices(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` ``(x, y, z, w)`` to rotation matrices ``(..., 3, 3)``.

    Written out rather than through scipy because this is FK's hot path: one fused array
    expression per matrix entry over all frames and joints, with no per-object overhead.
    The quaternions are normalised first, so slightly off-unit input is tolerated.
    """
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (yy + zz)
    out[..., 0, 1] = 2 * (xy - wz)
    out[..., 0, 2] = 2 * (xz + wy)
    out[..., 1, 0] = 2 * (xy + wz)
    out[..., 1, 1] = 1 - 2 * (xx + zz)
    out[..., 1, 2] = 2 * (yz - wx)
    out[..., 2, 0] = 2 * (xz - wy)
    out[..., 2, 1] = 2 * (yz + wx)
    out[..., 2, 2] = 1 - 2 * (xx + yy)
    return out


def forward_kinematics(
    local_rot: np.ndarray, translations: np.ndarray, parents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions from local ones.

    Args:
        local_rot: float ``(F, J, 3, 3)`` local rotation matrices.
        translations: float ``(F, J, 3)`` local translations (from the parent, parent frame).
        parents: int ``(J,)``, ``-1`` for roots, ``parents[j] < j``.

    Returns:
        ``(global_rot (F, J, 3, 3), global_pos (F, J, 3))`` in the file's axes and units.
    """
    n_frames, n_joints = local_rot.shape[:2]
    # Joint-major working copies: each joint's block is contiguous, so the per-joint
    # matmuls below stream through memory.
    loc = np.ascontiguousarray(local_rot.transpose(1, 0, 2, 3))
    trans = np.ascontiguousarray(translations.transpose(1, 0, 2))
    glob_r = np.empty_like(loc)
    glob_p = np.empty((n_joints, n_frames, 3))
    for j in range(n_joints):
        p = parents[j]
        if p < 0:
            glob_r[j] = loc[j]
            glob_p[j] = trans[j]
        else:
            np.matmul(glob_r[p], loc[j], out=glob_r[j])
            glob_p[j] = glob_p[p] + np.einsum("fij,fj->fi", glob_r[p], trans[j])
    return glob_r.transpose(1, 0, 2, 3), glob_p.transpose(1, 0, 2)


def _elementary_matrices(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about one coordinate axis by ``angle_rad`` ``(...)``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros(angle_rad.shape + (3, 3))
    a = "XYZ".index(axis)
    b, d = (a + 1) % 3, (a + 2) % 3
    out[..., a, a] = 1.0
    out[..., b, b] = c
    out[..., d, d] = c
    out[..., b, d] = -s
    out[..., d, b] = s
    return out


def euler_to_matrices(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees ``(..., 3)`` to rotation matrices ``(..., 3, 3)``.

    Same convention as :func:`euler_to_quaternions` (``R = R_order[0] · R_order[1] ·
    R_order[2]``); scipy's ``from_euler`` is the reference the tests compare against. This
    is FK's hot path for motions read from BVH: the product of three elementary rotations
    costs two stacked matmuls, where ``Rotation.from_euler`` runs about 20x slower per
    rotation in scipy 1.17.
    """
    rad = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    out = _elementary_matrices(order[0], rad[..., 0])
    out = np.matmul(out, _elementary_matrices(order[1], rad[..., 1]))
    return np.matmul(out, _elementary_matrices(order[2], rad[..., 2]))


def _group_by_order(orders: tuple[str, ...], joints: np.ndarray) -> dict[str, np.ndarray]:
    groups: dict[str, list[int]] = {}
    for j in joints:
        groups.setdefault(orders[j], []).append(int(j))
    return {o: np.array(js) for o, js in groups.items()}


def euler_to_quaternions_by_joint(euler_deg: np.ndarray, orders: tuple[str, ...]) -> np.ndarray:
    """Euler angles ``(F, J, 3)`` with one order per joint to quaternions ``(F, J, 4)`` (x, y, z, w)."""
    out = np.empty(euler_deg.shape[:2] + (4,))
    for order, js in _group_by_order(orders, np.arange(len(orders))).items():
        out[:, js] = euler_to_quaternions(euler_deg[:, js], order)
    return out


def euler_to_matrices_by_joint(euler_deg: np.ndarray, orders: tuple[str, ...]) -> np.ndarray:
    """Euler angles ``(F, J, 3)`` with one order per joint to rotation matrices ``(F, J, 3, 3)``."""
    out = np.empty(euler_deg.shape[:2] + (3, 3))
    for order, js in _group_by_order(orders, np.arange(len(orders))).items():
        out[:, js] = euler_to_matrices(euler_deg[:, js], order)
    return out


def _inner_joints(parents: np.ndarray) -> np.ndarray:
    """Boolean ``(J,)``: joints with at least one child (only their rotations move positions)."""
    has_child = np.zeros(len(parents), dtype=bool)
    has_child[parents[parents >= 0]] = True
    return has_child


def _chain_positions(loc: np.ndarray, has_child: np.ndarray, translations: np.ndarray,
                     parents: np.ndarray) -> np.ndarray:
    """Walk the chain. ``loc`` is joint-major ``(J, F, 3, 3)``, filled for inner joints only."""
    n_joints, n_frames = loc.shape[:2]
    trans = np.ascontiguousarray(translations.transpose(1, 0, 2))
    glob_r = np.empty_like(loc)
    glob_p = np.empty((n_joints, n_frames, 3))
    for j in range(n_joints):
        p = parents[j]
        if p < 0:
            glob_r[j] = loc[j]
            glob_p[j] = trans[j]
            continue
        if has_child[j]:
            np.matmul(glob_r[p], loc[j], out=glob_r[j])
        rp, t = glob_r[p], trans[j]
        # R_p @ t written per component: three fused multiply-adds beat a small-matrix einsum.
        gp = glob_p[j]
        gp[:, 0] = rp[:, 0, 0] * t[:, 0] + rp[:, 0, 1] * t[:, 1] + rp[:, 0, 2] * t[:, 2]
        gp[:, 1] = rp[:, 1, 0] * t[:, 0] + rp[:, 1, 1] * t[:, 1] + rp[:, 1, 2] * t[:, 2]
        gp[:, 2] = rp[:, 2, 0] * t[:, 0] + rp[:, 2, 1] * t[:, 1] + rp[:, 2, 2] * t[:, 2]
        gp += glob_p[p]
    return glob_p.transpose(1, 0, 2)


def forward_kinematics_positions(
    rotations: np.ndarray, translations: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Global joint positions ``(F, J, 3)`` from local quaternions ``(F, J, 4)`` ``(x, y, z, w)``
    and local translations ``(F, J, 3)`` (file units).

    Leaf joints' rotations move no position, so their matrices are never built.
    """
    parents = np.asarray(parents)
    n_frames, n_joints = rotations.shape[:2]
    has_child = _inner_joints(parents)
    inner = np.flatnonzero(has_child)
    loc = np.empty((n_joints, n_frames, 3, 3))
    loc[inner] = quaternions_to_matrices(rotations[:, inner].transpose(1, 0, 2))
    return _chain_positions(loc, has_child, translations, parents)


def forward_kinematics_positions_euler(
    euler_deg: np.ndarray, orders: tuple[str, ...], translations: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Global joint positions ``(F, J, 3)`` from local Euler angles in degrees ``(F, J, 3)``
    (joint ``j`` in intrinsic order ``orders[j]``) and local translations ``(F, J, 3)``."""
    parents = np.asarray(parents)
    n_frames, n_joints = euler_deg.shape[:2]
    has_child = _inner_joints(parents)
    loc = np.empty((n_joints, n_frames, 3, 3))
    for order, js in _group_by_order(orders, np.flatnonzero(has_child)).items():
        loc[js] = euler_to_matrices(euler_deg[:, js].transpose(1, 0, 2), order)
    return _chain_positions(loc, has_child, translations, parents)


def interpolate_frames(
    rotations: np.ndarray, translations: np.ndarray, frame_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sample a motion at fractional frame positions.

    Args:
        rotations: ``(F, J, 4)`` quaternions ``(x, y, z, w)``.
        translations: ``(F, J, 3)``.
        frame_pos: ``(K,)`` fractional frame indices in ``[0, F-1]``.

    Returns:
        ``(rotations (K, J, 4), translations (K, J, 3))``: slerp between the neighbouring
        frames' rotations (shortest arc), linear interpolation of translations. Vectorised
        over all frames and joints at once.
    """
    n_frames, n_joints = rotations.shape[:2]
    pos = np.clip(np.asarray(frame_pos, dtype=np.float64), 0, max(n_frames - 1, 0))
    i0 = np.minimum(np.floor(pos).astype(np.int64), max(n_frames - 2, 0))
    i1 = np.minimum(i0 + 1, n_frames - 1)
    alpha = (pos - i0)[:, None]
    r0 = Rotation.from_quat(rotations[i0].reshape(-1, 4))
    r1 = Rotation.from_quat(rotations[i1].reshape(-1, 4))
    delta = (r0.inv() * r1).as_rotvec().reshape(len(pos), n_joints, 3)
    step = Rotation.from_rotvec((delta * alpha[:, :, None]).reshape(-1, 3))
    rot = (r0 * step).as_quat().reshape(len(pos), n_joints, 4)
    trans = translations[i0] * (1 - alpha[:, :, None]) + translations[i1] * alpha[:, :, None]
    return rot, trans
