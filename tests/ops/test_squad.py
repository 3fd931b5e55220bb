"""Squad (spherical cubic) alignment against an independent written-out Shoemake squad
(tests/_reference.py), through its knots, C1 at them; and as an assembly method."""
from __future__ import annotations

import numpy as np
import pytest
from _reference import squad as reference_squad
from scipy.spatial.transform import Rotation

from workbench.core.kinematics import squad_frames


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle between unit quaternions (sign-free), accurate near 0 (no arccos)."""
    chord = np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return 4 * np.arcsin(np.clip(chord / 2, 0, 1))


def _knots(n: int = 12, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    rv = 0.9 * np.sin(0.5 * t + rng.uniform(0, 6, (1, 3))) + 0.2 * rng.normal(size=(n, 3))
    q = Rotation.from_rotvec(rv).as_quat()
    q[1::3] *= -1          # signs as files give them: not hemisphere-consistent
    return q


def test_squad_matches_shoemakes_formula() -> None:
    q = _knots()
    at = np.linspace(0, 11, 97)
    got = squad_frames(q[:, None], at)[:, 0]
    assert np.max(_angle(got, reference_squad(q, at))) < 1e-9


def test_squad_passes_through_the_knots_and_differs_from_slerp_between() -> None:
    q = _knots(seed=1)
    got = squad_frames(q[:, None], np.arange(12.0))[:, 0]
    assert np.max(_angle(got, q)) < 1e-12
    from workbench.core.kinematics import interpolate_frames

    mid = np.arange(11) + 0.5
    lin, _ = interpolate_frames(q[:, None], np.zeros((12, 1, 3)), mid)
    assert np.max(_angle(squad_frames(q[:, None], mid)[:, 0], lin[:, 0])) > 1e-3


def test_squad_is_c1_at_the_knots() -> None:
    """The angular velocity just before and just after an inner knot agree (slerp's does not)."""
    q = _knots(seed=2)
    eps = 1e-5

    def velocity(f, a, b):
        ra, rb = Rotation.from_quat(f(a)), Rotation.from_quat(f(b))
        return (rb * ra.inv()).as_rotvec() / (b - a)

    from workbench.core.kinematics import interpolate_frames

    def sq(x):
        return squad_frames(q[:, None], np.array([x]))[0, 0]

    def sl(x):
        return interpolate_frames(q[:, None], np.zeros((12, 1, 3)), np.array([x]))[0][0, 0]

    for k in range(1, 11):
        left, right = velocity(sq, k - eps, k), velocity(sq, k, k + eps)
        assert np.linalg.norm(left - right) < 1e-3 * max(1.0, np.linalg.norm(left))
    kinks = [np.linalg.norm(velocity(sl, k - eps, k) - velocity(sl, k, k + eps)) for k in range(1, 11)]
    assert max(kinks) > 0.05


@pytest.mark.parametrize("adjust", [False, True])
def test_squad_assembly_of_a_motion_with_itself_reproduces_it(adjust: bool) -> None:
    from ops.test_assembly import _motion, _same_rotations

    from workbench.ops.assemble import assemble_motions, subtree_mask
    from workbench.ops.correspond import correspond

    m = _motion(60, seed=3)
    knots = np.array([2, 20, 41, 55])
    out = assemble_motions(m, m, correspond(knots, knots, 30.0, 30.0),
                           np.flatnonzero(subtree_mask(m.parents, [2])), np.array([2]), "squad", adjust)
    assert _same_rotations(out.rotations, m.rotations[2:56]) < 1e-6
