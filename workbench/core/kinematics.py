"""Pure array kinematics: rotations, forward kinematics, frame interpolation.

Shapes use ``F`` frames and ``J`` joints. Quaternions are scalar-last ``(x, y, z, w)``
(scipy's order). Forward kinematics follows the BVH definition
``T_joint = T_parent · Translate(t_joint) · R_joint``: loops run over joints (the chain
demands it) and over blocks of a few thousand frames (so the working set stays in cache);
every operation inside is vectorised over the frames of a block.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import MotionError

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def euler_to_quaternions(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Euler angles in degrees ``(..., k)`` (angle ``i`` about axis ``order[i]``) to
    quaternions ``(..., 4)`` ``(x, y, z, w)``, as ``Rotation.from_euler(order, angles,
    degrees=True).as_quat()``.

    ``order`` is a scipy order of 1 to 3 axes: uppercase is intrinsic (``"ZXY"``: ``R = R_Z ·
    R_X · R_Y``, the BVH rotation channels applied in file order), lowercase extrinsic (the
    same axes composed the other way round). Written out as products of the elementary
    quaternions ``(sin(a/2) e_axis, cos(a/2))``, in scipy's composition order (so the same
    sign of ``w``): ``Rotation.from_euler`` costs about 20x more per rotation in scipy 1.17,
    and this sits on the path of every motion read from AMC.
    """
    angles = np.asarray(angles_deg, dtype=np.float64)
    if not (1 <= len(order) <= 3 and (order.isupper() or order.islower())
            and len(set(order.upper())) == len(order) and set(order.upper()) <= set("XYZ")):
        raise MotionError(f"Euler order must be 1 to 3 distinct axes of one case, got {order!r}")
    if angles.shape[-1:] != (len(order),):
        raise MotionError(f"angles must be (..., {len(order)}) for order {order!r}, got {angles.shape}")
    half = np.deg2rad(angles) * 0.5
    sin, cos = np.sin(half), np.cos(half)
    out = np.zeros(angles.shape[:-1] + (4,))
    out[..., _AXIS_INDEX[order[0].upper()]] = sin[..., 0]
    out[..., 3] = cos[..., 0]
    intrinsic = order.isupper()
    for i in range(1, len(order)):
        e = np.zeros(angles.shape[:-1] + (4,))
        e[..., _AXIS_INDEX[order[i].upper()]] = sin[..., i]
        e[..., 3] = cos[..., i]
        out = quaternion_multiply(out, e) if intrinsic else quaternion_multiply(e, out)
    return out


def fixed_axes_to_quaternions(half_angles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Rotations about fixed axes, one sequence per joint, as quaternions ``(F, J, 4)`` (x, y, z, w).

    Args:
        half_angles: ``(F, J, k)`` half of each rotation angle, radians.
        axes: ``(J, k, 3)`` unit axes; rotation ``i`` of joint ``j`` turns about
            ``axes[j, i]``, the first one first (so ``q = e_{k-1} ··· e_1 e_0`` with
            ``e_i = (sin(a_i/2) axes[j, i], cos(a_i/2))``, later rotations on the left).

    With every ``axes[j, i]`` a basis vector this is ``euler_to_quaternions`` for a
    lowercase (extrinsic) order, and with basis vectors turned by a rotation ``C`` it is
    ``C · (that) · C⁻¹`` (conjugation turns the axis of each factor). The Hamilton product
    is linear in each factor, and each factor is ``cos · (0, 0, 0, 1) + sin · (axis, 0)``,
    so ``q`` is the sum over the ``2^k`` choices of one part per factor of the chosen
    cosines and sines multiplied together (a weight per frame), times the product of the
    chosen parts (a quaternion per joint, computed once). Per joint that is one
    ``(4, 2^k) @ (2^k, F)`` matrix product, frames last; no per-frame quaternion products.
    A zero angle contributes exactly nothing beyond its cosine 1, so joints with fewer
    rotations pad with zeros (and any axis); a joint with all zeros gets ``(0, 0, 0, 1)``.
    """
    half = np.asarray(half_angles, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64)
    n_frames, n_joints, k = half.shape
    if axes.shape != (n_joints, k, 3):
        raise MotionError(f"axes must be ({n_joints}, {k}, 3) for angles {half.shape}, got {axes.shape}")
    frame_last = np.ascontiguousarray(half.transpose(1, 2, 0))      # (J, k, F)
    trig = (np.cos(frame_last), np.sin(frame_last))
    sin_parts = np.zeros((n_joints, k, 1, 4))
    sin_parts[..., 0, :3] = axes
    # Choice m takes the sine of factor i where bit i of m is set. Weights (J, 2^k, F)
    # and parts (J, 2^k, 4) are built factor by factor, doubling the choices each time.
    weights = np.empty((n_joints, 1 << k, n_frames))
    parts = np.zeros((n_joints, 1 << k, 4))
    weights[:, 0] = 1.0
    parts[:, 0, 3] = 1.0
    for i in range(k):
        m = 1 << i
        np.multiply(weights[:, :m], trig[1][:, i, None], out=weights[:, m:2 * m])
        weights[:, :m] *= trig[0][:, i, None]
        parts[:, m:2 * m] = quaternion_multiply(sin_parts[:, i], parts[:, :m])   # later on the left
    out = np.matmul(parts.transpose(0, 2, 1), weights)               # (J, 4, F)
    return np.ascontiguousarray(out.transpose(2, 0, 1))


def quaternions_to_euler(quat: np.ndarray, order: str) -> np.ndarray:
    """Quaternions ``(..., 4)`` to intrinsic Euler angles in degrees ``(..., 3)`` in ``order``.

    The middle angle in ``[-90, 90]``, the others in ``(-180, 180]`` (scipy's ranges). At
    gimbal lock (cosine of the middle angle below 1e-7) the split between first and last
    angle is not unique: the last is set to 0, and the rotation still round-trips exactly.
    """
    m = quaternions_to_matrices(quat)
    i, j, k = (_AXIS_INDEX[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0          # an even (cyclic) order or an odd one
    cb = np.hypot(m[..., i, i], m[..., i, j])            # |cos| of the middle angle
    out = np.empty(m.shape[:-2] + (3,))
    out[..., 1] = np.arctan2(sign * m[..., i, k], cb)     # atan2, not asin: exact near +-90
    locked = cb < 1e-7
    out[..., 0] = np.where(locked, np.arctan2(sign * m[..., k, j], m[..., j, j]),
                           np.arctan2(-sign * m[..., j, k], m[..., k, k]))
    out[..., 2] = np.where(locked, 0.0, np.arctan2(-sign * m[..., i, j], m[..., i, i]))
    return np.rad2deg(out)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a b`` of quaternions ``(..., 4)`` (x, y, z, w), broadcast.

    Written per component: on motion-sized arrays (hundreds of frames x tens of joints) it
    is 1.3-3x faster than an outer product times the Hamilton sign table (measured at
    (376, 20, 4): 0.53 vs 1.54 ms), and it is on the assembly's and the AMC reader's path."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse rotations of unit quaternions ``(..., 4)``."""
    return np.asarray(q, dtype=np.float64) * np.array([-1.0, -1.0, -1.0, 1.0])


def quaternion_log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (radians, angle in ``[0, pi]``) of unit quaternions ``(..., 4)``."""
    q = np.where(q[..., 3:] < 0, -q, q)                 # the shortest arc: w >= 0
    v = q[..., :3]
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(norm, q[..., 3:])
    # angle / norm -> 2 / w as the rotation vanishes
    scale = np.where(norm > 1e-12, angle / np.where(norm > 1e-12, norm, 1.0), 2.0 / np.maximum(q[..., 3:], 1e-300))
    return v * scale


def quaternion_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` of rotation vectors ``(..., 3)`` (radians)."""
    v = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half) / angle -> 1/2 as the angle vanishes
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([v * k, np.cos(half)], axis=-1)


def mean_quaternions(q: np.ndarray) -> np.ndarray:
    """Chordal L2 mean rotation over axis 0 of unit quaternions ``(F, ..., 4)`` -> ``(..., 4)``:
    the unit eigenvector of the largest eigenvalue of ``sum_i q_i q_i^T`` (Markley et al.
    2007, "Averaging quaternions"; sign-free, the same mean as scipy's ``Rotation.mean``)."""
    q = np.asarray(q, dtype=np.float64)
    outer = np.einsum("f...i,f...j->...ij", q, q)
    _, vectors = np.linalg.eigh(outer)
    return vectors[..., :, -1]


def _quaternion_matrix_entries(quat_components: tuple[np.ndarray, ...]) -> list[list[np.ndarray]]:
    """Rotation matrix entries ``R[row][col]`` from unit quaternion components ``(x, y, z, w)``.

    Each component is an array of any one shape; each entry has that shape.
    """
    x, y, z, w = quat_components
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return [[1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
            [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
            [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)]]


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


# ----------------------------------------------------------------------------------------
# Forward kinematics
#
# All three FK entry points share one chain walk over blocks of frames. Inside a block the
# arrays are joint-major and frame-last, with rotation matrices stored column by column:
#   glob_r[k, c, r, f] = R[r, c] of the k-th joint that needs a rotation, at frame f,
#   glob_p[j, a, f]    = component a of joint j's position.
# Then a matrix product, or a right-multiplication by an elementary rotation, is a few
# elementwise operations on contiguous (3, n) column blocks broadcast against (n,) scalars:
# no stacked 3x3 matmuls (numpy runs those one tiny matrix at a time) and no temporaries
# beyond two scratch columns.
# ----------------------------------------------------------------------------------------

# Frames per block. One block's working set (~20 joints x 12 values x 2048 frames x 8 bytes,
# about 4 MB) stays in cache. Measured on a 27,950-frame, 21-joint BVH (2 shared cores):
# 2048 -> 44 ms, 4096 -> 45 ms, 1024 -> 48 ms, 8192 -> 62 ms, the whole file -> 70 ms.
_FK_BLOCK_FRAMES = 2048


def _inner_joints(parents: np.ndarray) -> np.ndarray:
    """Boolean ``(J,)``: joints with at least one child (only their rotations move positions)."""
    has_child = np.zeros(len(parents), dtype=bool)
    has_child[parents[parents >= 0]] = True
    return has_child


def _rotation_slots(needs_rotation: np.ndarray) -> np.ndarray:
    """int64 ``(J,)``: row of each joint in a block's ``glob_r``, ``-1`` where none is kept."""
    slots = np.full(len(needs_rotation), -1, dtype=np.int64)
    slots[needs_rotation] = np.arange(np.count_nonzero(needs_rotation))
    return slots


def _rotate_columns(g: np.ndarray, axis: int, c: np.ndarray, s: np.ndarray,
                    tmp0: np.ndarray, tmp1: np.ndarray) -> None:
    """``g <- g · R_axis(angle)`` in place; ``g`` is ``(3 cols, 3 rows, n)``, ``c, s`` are ``(n,)``.

    The elementary rotation only mixes the two columns other than ``axis``.
    """
    gb, gd = g[(axis + 1) % 3], g[(axis + 2) % 3]
    np.multiply(gb, s, out=tmp0)
    np.multiply(gd, s, out=tmp1)
    gb *= c
    gb += tmp1          # gb·c + gd·s
    gd *= c
    gd -= tmp0          # gd·c - gb·s


def _compose_columns(g_parent: np.ndarray, local_cols: np.ndarray, g: np.ndarray,
                     tmp: np.ndarray) -> None:
    """``g <- g_parent · L``, all three ``(3 cols, 3 rows, n)`` column layout."""
    for c in range(3):
        out, lc = g[c], local_cols[c]
        np.multiply(g_parent[0], lc[0], out=out)
        np.multiply(g_parent[1], lc[1], out=tmp)
        out += tmp
        np.multiply(g_parent[2], lc[2], out=tmp)
        out += tmp


def _walk_chain(parents: list[int], slots: list[int], trans: np.ndarray, glob_r: np.ndarray,
                glob_p: np.ndarray, tmp: np.ndarray, set_rotation) -> None:
    """One block of frames, root to leaves, in the column layout described above.

    ``trans`` is ``(J, 3, n)``; ``set_rotation(j, g, g_parent)`` fills joint ``j``'s global
    rotation ``g`` from its parent's (``None`` for a root); it is only called for joints
    with a slot. ``p_j = p_parent + R_parent · t_j``.
    """
    for j, p in enumerate(parents):
        pos, t = glob_p[j], trans[j]
        if p < 0:
            pos[...] = t
        else:
            g_parent = glob_r[slots[p]]
            np.multiply(g_parent[0], t[0], out=pos)
            np.multiply(g_parent[1], t[1], out=tmp)
            pos += tmp
            np.multiply(g_parent[2], t[2], out=tmp)
            pos += tmp
            pos += glob_p[p]
        k = slots[j]
        if k >= 0:
            set_rotation(j, glob_r[k], None if p < 0 else glob_r[slots[p]])


def _chain_blocks(n_frames: int, parents: np.ndarray, needs_rotation: np.ndarray,
                  translations: np.ndarray, prepare_block, out_pos: np.ndarray,
                  out_rot: np.ndarray | None = None) -> None:
    """Run :func:`_walk_chain` over blocks of frames, writing ``out_pos (F, J, 3)`` and, when
    given, ``out_rot (F, J, 3, 3)`` (then ``needs_rotation`` must be all true).

    ``prepare_block(f0, f1, tmp0, tmp1)`` returns the ``set_rotation`` callback for frames
    ``f0:f1`` (it converts that block's local rotations once, up front).
    """
    n_joints = len(parents)
    slots = _rotation_slots(needs_rotation).tolist()
    parent_list = [int(p) for p in parents]
    n_rot = int(np.count_nonzero(needs_rotation))
    for f0 in range(0, n_frames, _FK_BLOCK_FRAMES):
        f1 = min(n_frames, f0 + _FK_BLOCK_FRAMES)
        n = f1 - f0
        trans = np.empty((n_joints, 3, n))
        np.copyto(trans, translations[f0:f1].transpose(1, 2, 0))
        glob_r = np.empty((n_rot, 3, 3, n))
        glob_p = np.empty((n_joints, 3, n))
        tmp0, tmp1 = np.empty((3, n)), np.empty((3, n))
        set_rotation = prepare_block(f0, f1, tmp0, tmp1)
        _walk_chain(parent_list, slots, trans, glob_r, glob_p, tmp0, set_rotation)
        out_pos[f0:f1] = glob_p.transpose(2, 0, 1)
        if out_rot is not None:
            out_rot[f0:f1] = glob_r.transpose(3, 0, 2, 1)


def _matrix_block_preparer(local_cols_of_block, slots: list[int]):
    """``prepare_block`` for local rotations given as matrices: ``local_cols_of_block(f0, f1)``
    returns ``(K, 3 cols, 3 rows, n)`` for the joints with a slot."""
    def prepare_block(f0, f1, tmp0, tmp1):
        local_cols = local_cols_of_block(f0, f1)

        def set_rotation(j, g, g_parent):
            if g_parent is None:
                np.copyto(g, local_cols[slots[j]])
            else:
                _compose_columns(g_parent, local_cols[slots[j]], g, tmp0)
        return set_rotation
    return prepare_block


def forward_kinematics(
    local_rot: np.ndarray, translations: np.ndarray, parents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions from local ones.

    Args:
        local_rot: float ``(F, J, 3, 3)`` local rotation matrices.
        translations: float ``(F, J, 3)`` local translations (from the parent, parent frame).
        parents: int ``(J,)``, ``-1`` for roots, ``parents[j] < j``.

    Returns:
        ``(global_rot (F, J, 3, 3), global_pos (F, J, 3))`` float64, C-contiguous, in the
        file's axes and units.
    """
    parents = np.asarray(parents)
    n_frames, n_joints = local_rot.shape[:2]
    out_rot = np.empty((n_frames, n_joints, 3, 3))
    out_pos = np.empty((n_frames, n_joints, 3))
    every_joint = np.ones(n_joints, dtype=bool)

    def local_cols_of_block(f0, f1):
        cols = np.empty((n_joints, 3, 3, f1 - f0))
        np.copyto(cols, local_rot[f0:f1].transpose(1, 3, 2, 0))
        return cols

    _chain_blocks(n_frames, parents, every_joint, translations,
                  _matrix_block_preparer(local_cols_of_block, _rotation_slots(every_joint).tolist()),
                  out_pos, out_rot)
    return out_rot, out_pos


def euler_to_matrices(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees ``(..., 3)`` to rotation matrices ``(..., 3, 3)``.

    Same convention as :func:`euler_to_quaternions` (``R = R_order[0] · R_order[1] ·
    R_order[2]``); scipy's ``from_euler`` is the reference the tests compare against. This
    is on FK's path for motions read from BVH, where ``Rotation.from_euler`` runs about
    20x slower per rotation in scipy 1.17: the first elementary rotation is written out and
    the other two are applied as right-multiplications, each of which only mixes two
    columns (no stacked matmuls).
    """
    rad = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    cos, sin = np.cos(rad), np.sin(rad)
    out = np.zeros(rad.shape[:-1] + (3, 3))
    a = _AXIS_INDEX[order[0]]
    b, d = (a + 1) % 3, (a + 2) % 3
    out[..., a, a] = 1.0
    out[..., b, b] = cos[..., 0]
    out[..., d, d] = cos[..., 0]
    out[..., b, d] = -sin[..., 0]
    out[..., d, b] = sin[..., 0]
    for i in (1, 2):
        a = _AXIS_INDEX[order[i]]
        b, d = (a + 1) % 3, (a + 2) % 3
        c, s = cos[..., i, None], sin[..., i, None]
        col_b = out[..., :, b].copy()
        col_d = out[..., :, d]
        out[..., :, b] = col_b * c + col_d * s
        out[..., :, d] = col_d * c - col_b * s
    return out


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


# Clips of at most this many frames take the level-by-level FK below instead of the
# per-joint chain walk, whose cost on a short clip is its ~25 numpy calls per joint.
# Measured (CPU time, min of 7, 2 loaded shared cores) on slices of corpus files, walk vs
# levels: CMU content_box (21 joints) 128 frames 1.60 vs 0.79 ms, 256 2.17 vs 1.31, 384
# 2.53 vs 2.01, 512 2.83 vs 2.40, 768 3.51 vs 5.75, 1024 4.47 vs 6.25; a CMU walk (29
# joints) 128 frames 2.28 vs 1.09, 256 3.06 vs 2.21.
_FK_LEVELWISE_MAX_FRAMES = 512


def _joint_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joint indices grouped by depth in the tree (roots first), each group ascending."""
    parent_list = parents.tolist()
    depth = [0] * len(parent_list)
    for j, p in enumerate(parent_list):
        if p >= 0:
            depth[j] = depth[p] + 1
    depth_arr = np.asarray(depth, dtype=np.int64)
    order = np.argsort(depth_arr, kind="stable")
    bounds = np.flatnonzero(np.diff(depth_arr[order])) + 1
    return np.split(order, bounds)


class _ChainPlan:
    """What FK needs to know about a skeleton besides its frames, computed once per rig.

    The level-by-level FK works in two orders of the joints, each grouping the joints of a
    tree level into one contiguous run (roots first), so a level is a slice, not a gather.

    Attributes:
        inner: bool ``(J,)``, joints with children; ``inner_idx`` their indices.
        inner_order: the inner joints by level, the order of the rotation array;
            ``n_inner_roots`` of them are roots; ``rot_levels`` per further level
            ``(start, stop, parent slots)`` (a slot is a row of the rotation array).
        joint_order: every joint by level, the order of the position array; ``n_roots``
            roots; ``pos_levels`` per further level ``(start, stop, parent rows)``;
            ``parent_slot`` ``(J - n_roots,)``: the rotation slot of each non-root's parent.
        order_groups: rotation order -> the rows of ``inner_order`` with that order.
    """

    __slots__ = ("inner", "inner_idx", "inner_order", "n_inner_roots", "rot_levels", "joint_order",
                 "n_roots", "pos_levels", "parent_slot", "order_groups")

    def __init__(self, parents: np.ndarray, orders: tuple[str, ...] | None):
        self.inner = _inner_joints(parents)
        self.inner_idx = np.flatnonzero(self.inner)
        levels = _joint_levels(parents)
        self.joint_order = np.concatenate(levels)
        self.inner_order = self.joint_order[self.inner[self.joint_order]]
        row = np.empty(len(parents), dtype=np.int64)
        row[self.joint_order] = np.arange(len(parents))
        slot = np.full(len(parents), -1, dtype=np.int64)
        slot[self.inner_order] = np.arange(len(self.inner_order))
        self.n_roots = len(levels[0])
        self.n_inner_roots = int(np.count_nonzero(self.inner[levels[0]]))
        self.pos_levels, self.rot_levels = [], []
        pos_start, rot_start = self.n_roots, self.n_inner_roots
        for level in levels[1:]:
            self.pos_levels.append((pos_start, pos_start + len(level), row[parents[level]]))
            pos_start += len(level)
            keep = level[self.inner[level]]
            if len(keep):
                self.rot_levels.append((rot_start, rot_start + len(keep), slot[parents[keep]]))
                rot_start += len(keep)
        self.parent_slot = slot[parents[self.joint_order[self.n_roots:]]]
        self.order_groups = {} if orders is None else {
            o: np.flatnonzero(np.array([orders[j] == o for j in self.inner_order.tolist()], dtype=bool))
            for o in dict.fromkeys(orders[j] for j in self.inner_order.tolist())}


@lru_cache(maxsize=64)
def _cached_plan(parents_key: bytes, orders: tuple[str, ...] | None) -> _ChainPlan:
    return _ChainPlan(np.frombuffer(parents_key, dtype=np.int64), orders)


def _chain_plan(parents: np.ndarray, orders: tuple[str, ...] | None = None) -> _ChainPlan:
    """The :class:`_ChainPlan` of ``parents`` (and Euler ``orders``), keyed by their values:
    files of one rig pay the set-up once."""
    return _cached_plan(np.asarray(parents, dtype=np.int64).tobytes(), None if orders is None else tuple(orders))


def _positions_by_level(local_rot: np.ndarray, translations: np.ndarray, plan: _ChainPlan) -> np.ndarray:
    """FK positions ``(F, J, 3)`` computed one tree level at a time, all its joints together.

    Args:
        local_rot: ``(I, 3 rows, 3 cols, F)`` local rotation matrices, frame-last, of the
            inner joints in ``plan.inner_order`` (a leaf's rotation moves no position).
        translations: ``(F, J, 3)`` local translations.
        plan: the skeleton's :class:`_ChainPlan`.

    A short clip's cost is its numpy calls, not its frames: here 2 per level for the
    rotations (the parents' gathered, ``R_j = R_parent · L_j`` by one einsum into the
    level's slice), one einsum for every ``R_parent · t_j`` at once, and 2 per level to add
    the parents' positions. Frames are the last, contiguous axis, so every operation runs
    one long inner loop. (The einsums may round differently from the per-joint walk in
    the last bits.)
    """
    n_frames, n_joints = translations.shape[:2]
    glob_r = np.empty_like(local_rot)
    n = plan.n_inner_roots
    glob_r[:n] = local_rot[:n]
    for start, stop, par in plan.rot_levels:
        # R_j = R_parent · L_j for the level's joints, written into their slice
        np.einsum("kijf,kjlf->kilf", glob_r[par], local_rot[start:stop], out=glob_r[start:stop])
    # Translations in joint_order, frame-last (one gather of the transposed view).
    trans = translations.transpose(1, 2, 0)[plan.joint_order]          # (J, 3, F)
    glob_p = np.empty_like(trans)
    r = plan.n_roots
    glob_p[:r] = trans[:r]
    if n_joints > r:
        # R_parent · t_j of every non-root at once, then the parents' positions level by level
        np.einsum("kijf,kjf->kif", glob_r[plan.parent_slot], trans[r:], out=glob_p[r:])
        for start, stop, par in plan.pos_levels:
            glob_p[start:stop] += glob_p[par]
    out = np.empty((n_frames, n_joints, 3))
    out.transpose(1, 2, 0)[plan.joint_order] = glob_p
    return out


def _euler_matrices_frame_last(euler_deg: np.ndarray, plan: _ChainPlan) -> np.ndarray:
    """Local rotation matrices ``(I, 3 rows, 3 cols, F)`` of the inner joints in
    ``plan.inner_order`` from Euler angles in degrees ``(F, J, 3)``.

    Written out per rotation order: with ``P`` the permutation matrix that takes axis ``i``
    to ``order[i]`` (``P e_i = e_order[i]``), ``R_order[0](a) R_order[1](b) R_order[2](c)
    = P Rx(a) Ry(b) Rz(c) P^T`` for an even (cyclic) order, and the same with every angle
    negated for an odd one (``P`` is then a reflection, which reverses the sense of each
    rotation). So entry ``[order[r], order[c]]`` is entry ``[r, c]`` of the XYZ matrix,
    with the sines negated for odd orders: nine products of cosines and sines of the
    frame-last angles, no stacked matmuls.
    """
    n_frames = euler_deg.shape[0]
    out = np.empty((len(plan.inner_order), 3, 3, n_frames))
    for order, rows in plan.order_groups.items():
        js = plan.inner_order[rows]
        rad = euler_deg[:, js].transpose(1, 2, 0) * (np.pi / 180.0)    # (k, 3, F)
        c, s = np.cos(rad), np.sin(rad)
        i, j, k = (_AXIS_INDEX[a] for a in order)
        if (j - i) % 3 != 1:
            np.negative(s, out=s)                          # an odd order: angles negated
        cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]
        sx, sy, sz = s[:, 0], s[:, 1], s[:, 2]
        m = np.empty((len(js), 3, 3, n_frames))
        sxsy, cxsy = sx * sy, cx * sy
        np.multiply(cy, cz, out=m[:, i, i])
        np.multiply(cy, sz, out=m[:, i, j])
        np.negative(m[:, i, j], out=m[:, i, j])
        m[:, i, k] = sy
        np.multiply(sxsy, cz, out=m[:, j, i])
        m[:, j, i] += cx * sz
        np.multiply(cx, cz, out=m[:, j, j])
        m[:, j, j] -= sxsy * sz
        np.multiply(sx, cy, out=m[:, j, k])
        np.negative(m[:, j, k], out=m[:, j, k])
        np.multiply(sx, sz, out=m[:, k, i])
        m[:, k, i] -= cxsy * cz
        np.multiply(sx, cz, out=m[:, k, j])
        m[:, k, j] += cxsy * sz
        np.multiply(cx, cy, out=m[:, k, k])
        if len(plan.order_groups) == 1:
            return m
        out[rows] = m
    return out


def forward_kinematics_positions(
    rotations: np.ndarray, translations: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Global joint positions ``(F, J, 3)`` float64 (C-contiguous, file units) from local
    quaternions ``(F, J, 4)`` ``(x, y, z, w)`` and local translations ``(F, J, 3)``.

    Leaf joints' rotations move no position, so their matrices are never built.
    """
    parents = np.asarray(parents)
    n_frames, n_joints = rotations.shape[:2]
    plan = _chain_plan(parents)
    inner, inner_idx = plan.inner, plan.inner_idx
    if n_frames <= _FK_LEVELWISE_MAX_FRAMES:
        local = np.ascontiguousarray(
            quaternions_to_matrices(rotations[:, plan.inner_order]).transpose(1, 2, 3, 0))
        return _positions_by_level(local, translations, plan)
    out_pos = np.empty((n_frames, n_joints, 3))

    def local_cols_of_block(f0, f1):
        q = np.empty((len(inner_idx), 4, f1 - f0))
        np.copyto(q, rotations[f0:f1, inner_idx].transpose(1, 2, 0))
        q /= np.sqrt(np.einsum("kif,kif->kf", q, q))[:, None]
        entries = _quaternion_matrix_entries((q[:, 0], q[:, 1], q[:, 2], q[:, 3]))
        cols = np.empty((len(inner_idx), 3, 3, f1 - f0))
        for row in range(3):
            for col in range(3):
                cols[:, col, row] = entries[row][col]
        return cols

    _chain_blocks(n_frames, parents, inner, translations,
                  _matrix_block_preparer(local_cols_of_block, _rotation_slots(inner).tolist()), out_pos)
    return out_pos


def forward_kinematics_positions_euler(
    euler_deg: np.ndarray, orders: tuple[str, ...], translations: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Global joint positions ``(F, J, 3)`` float64 (C-contiguous, file units) from local
    Euler angles in degrees ``(F, J, 3)`` (joint ``j`` in intrinsic order ``orders[j]``)
    and local translations ``(F, J, 3)``.

    No local matrix is ever built: each joint's global rotation is its parent's, right-
    multiplied by the three elementary rotations in turn (two columns change per axis).
    Leaf joints' rotations move no position, so they are skipped.
    """
    parents = np.asarray(parents)
    n_frames, n_joints = euler_deg.shape[:2]
    plan = _chain_plan(parents, orders)
    inner, inner_idx = plan.inner, plan.inner_idx
    if n_frames <= _FK_LEVELWISE_MAX_FRAMES:
        return _positions_by_level(_euler_matrices_frame_last(euler_deg, plan), translations, plan)
    slots = _rotation_slots(inner).tolist()
    axes = [tuple(_AXIS_INDEX[a] for a in order) for order in orders]
    out_pos = np.empty((n_frames, n_joints, 3))

    def prepare_block(f0, f1, tmp0, tmp1):
        rad = np.empty((len(inner_idx), 3, f1 - f0))
        np.multiply(euler_deg[f0:f1, inner_idx].transpose(1, 2, 0), np.pi / 180.0, out=rad)
        cos, sin = np.cos(rad), np.sin(rad)

        def set_rotation(j, g, g_parent):
            if g_parent is None:
                g[...] = 0.0
                g[0, 0] = g[1, 1] = g[2, 2] = 1.0
            else:
                np.copyto(g, g_parent)
            k = slots[j]
            for i, axis in enumerate(axes[j]):
                _rotate_columns(g, axis, cos[k, i], sin[k, i], tmp0, tmp1)
        return set_rotation

    _chain_blocks(n_frames, parents, inner, translations, prepare_block, out_pos)
    return out_pos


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


def squad_frames(rotations: np.ndarray, frame_pos: np.ndarray) -> np.ndarray:
    """Sample rotations at fractional frames with squad (spherical cubic, C1; Shoemake 1987).

    Args:
        rotations: ``(F, J, 4)`` quaternions ``(x, y, z, w)``, the knots (one per frame).
        frame_pos: ``(K,)`` fractional frame indices, clipped to ``[0, F-1]``.

    Returns:
        ``(K, J, 4)``: between knots ``q_i`` and ``q_{i+1}`` at ``h`` in ``[0, 1]``,
        ``slerp(slerp(q_i, q_{i+1}, h), slerp(s_i, s_{i+1}, h), 2h(1 - h))`` with the
        intermediate control points ``s_i = q_i exp(-(log(q_i^-1 q_{i+1}) + log(q_i^-1
        q_{i-1})) / 4)`` (the end knots repeated beyond the ends, so ``s_0 = q_0``). It
        passes through every knot and its angular velocity is continuous there. Logs and
        slerps take the shortest arc (rotations, not signed quaternions).
    """
    n_frames, n_joints = rotations.shape[:2]
    pos = np.clip(np.asarray(frame_pos, dtype=np.float64), 0, max(n_frames - 1, 0))
    i0 = np.minimum(np.floor(pos).astype(np.int64), max(n_frames - 2, 0))
    i1 = np.minimum(i0 + 1, n_frames - 1)
    h = (pos - i0)[:, None]
    r = Rotation.from_quat(rotations.reshape(-1, 4))
    prev = Rotation.from_quat(rotations[np.r_[0, np.arange(n_frames - 1)]].reshape(-1, 4))
    nxt = Rotation.from_quat(rotations[np.r_[np.arange(1, n_frames), n_frames - 1]].reshape(-1, 4))
    inv = r.inv()
    s = r * Rotation.from_rotvec(-((inv * nxt).as_rotvec() + (inv * prev).as_rotvec()) / 4.0)
    s_q = s.as_quat().reshape(n_frames, n_joints, 4)

    def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> Rotation:
        ra, rb = Rotation.from_quat(a.reshape(-1, 4)), Rotation.from_quat(b.reshape(-1, 4))
        return ra * Rotation.from_rotvec((ra.inv() * rb).as_rotvec() * t.reshape(-1, 1))

    t = np.broadcast_to(h, (len(pos), n_joints))
    outer = slerp(rotations[i0], rotations[i1], t).as_quat()
    inner = slerp(s_q[i0], s_q[i1], t).as_quat()
    return slerp(outer, inner, 2.0 * t * (1.0 - t)).as_quat().reshape(len(pos), n_joints, 4)
