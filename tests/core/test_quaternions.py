"""The written-out quaternion helpers of core.kinematics against scipy's rotations."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.core import kinematics as k

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _angle(a: Rotation, b: Rotation) -> float:
    return float((a.inv() * b).magnitude().max())


@pytest.mark.filterwarnings("ignore:Gimbal lock")
@pytest.mark.parametrize("order", ORDERS)
def test_euler_round_trip_agrees_with_scipy_also_at_gimbal_lock(order: str) -> None:
    rng = np.random.default_rng(0)
    angles = rng.uniform(-180, 180, (600, 3))
    angles[:200, 1] = rng.choice([90.0, -90.0], 200)           # exactly at gimbal lock
    angles[200:300, 1] = 90 - 1e-6
    ref = Rotation.from_euler(order, angles, degrees=True)
    assert _angle(Rotation.from_quat(k.euler_to_quaternions(angles, order)), ref) < 1e-12
    back = k.quaternions_to_euler(ref.as_quat(), order)
    assert _angle(Rotation.from_euler(order, back, degrees=True), ref) < 1e-7
    assert np.all(np.abs(back[:, 1]) <= 90.0)
    away = np.abs(np.abs(angles[:, 1]) - 90) > 1e-3
    assert np.allclose(back[away], ref.as_euler(order, degrees=True)[away], atol=1e-9)


def test_products_logs_and_means_agree_with_scipy() -> None:
    a, b = Rotation.random(40, random_state=1), Rotation.random(40, random_state=2)
    ab = k.quaternion_multiply(a.as_quat(), b.as_quat())
    assert _angle(Rotation.from_quat(ab), a * b) < 1e-12
    assert _angle(Rotation.from_quat(k.quaternion_conjugate(a.as_quat())), a.inv()) < 1e-12
    assert np.allclose(k.quaternion_log(a.as_quat()), a.as_rotvec(), atol=1e-12)
    assert np.allclose(k.quaternion_log(-a.as_quat()), a.as_rotvec(), atol=1e-12)     # sign-free
    v = np.random.default_rng(3).normal(size=(40, 3))
    assert _angle(Rotation.from_quat(k.quaternion_exp(v)), Rotation.from_rotvec(v)) < 1e-12
    assert np.allclose(k.quaternion_log(k.quaternion_exp(np.zeros((2, 3)))), 0.0)
    q = np.stack([a.as_quat(), b.as_quat()], axis=1)                              # (F, 2, 4)
    mean = k.mean_quaternions(q)
    assert _angle(Rotation.from_quat(mean[0]), a.mean()) < 1e-9
    assert _angle(Rotation.from_quat(mean[1]), b.mean()) < 1e-9


@pytest.mark.parametrize("k_axes", [1, 2, 3])
def test_fixed_axes_quaternions_agree_with_scipy_rotvec_products(k_axes: int) -> None:
    """Rotations about arbitrary per-joint unit axes, first one first, against scipy's
    product of ``from_rotvec`` rotations; the same sign of ``w`` as the Hamilton products
    written in that order (``euler_to_quaternions`` for the basis axes)."""
    rng = np.random.default_rng(k_axes)
    n_frames, n_joints = 30, 5
    angles = rng.uniform(-400, 400, (n_frames, n_joints, k_axes))      # degrees, beyond a turn
    axes = rng.normal(size=(n_joints, k_axes, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    q = k.fixed_axes_to_quaternions(np.deg2rad(angles) / 2, axes)
    assert q.shape == (n_frames, n_joints, 4) and q.flags.c_contiguous
    for j in range(n_joints):
        ref = Rotation.identity(n_frames)
        for i in range(k_axes):
            ref = Rotation.from_rotvec(np.deg2rad(angles[:, j, i, None]) * axes[j, i]) * ref
        assert _angle(Rotation.from_quat(q[:, j]), ref) < 1e-12
    # basis axes: exactly the quaternions of the extrinsic Euler products, sign included
    basis = np.tile(np.eye(3)[:k_axes], (n_joints, 1, 1))
    order = "xyz"[:k_axes]
    np.testing.assert_allclose(k.fixed_axes_to_quaternions(np.deg2rad(angles) / 2, basis),
                               k.euler_to_quaternions(angles, order), atol=1e-15)
    # zero angles are the identity, whatever the axis
    np.testing.assert_array_equal(k.fixed_axes_to_quaternions(np.zeros((2, n_joints, k_axes)), axes),
                                  np.tile([0.0, 0.0, 0.0, 1.0], (2, n_joints, 1)))
    with pytest.raises(k.MotionError, match="axes must be"):
        k.fixed_axes_to_quaternions(np.zeros((2, n_joints, k_axes)), axes[:, :1].repeat(k_axes + 1, axis=1))
