"""Fig. 20 (``plot_critical_joint``): what the panels draw, read back from the figure.

Oracle: the Euler angles the synthetic motions were made from.
"""
from __future__ import annotations

import numpy as np

from workbench.core.motion import Motion
from workbench.core.skeleton import Skeleton
from workbench.viz.assembly_plots import plot_critical_joint

ROT = ("Zrotation", "Yrotation", "Xrotation")


def _motion(z_deg: np.ndarray) -> Motion:
    """Two joints; joint 1's Z angle is ``z_deg`` (F,), its Y and X angles small and fixed."""
    n = len(z_deg)
    sk = Skeleton(("root", "arm"), np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 10, 0]]),
                  (("Xposition", "Yposition", "Zposition") + ROT, ROT))
    euler = np.zeros((n, 2, 3))
    euler[:, 1] = np.c_[z_deg, np.full(n, 10.0), np.full(n, -5.0)]
    trans = np.broadcast_to(sk.offsets, (n, 2, 3)).copy()
    return Motion.from_euler(sk, euler, trans, 30.0)


def test_curves_are_drawn_at_the_whole_turns_nearest_the_base() -> None:
    t = np.linspace(0, 2 * np.pi, 60)
    base_z = 150 + 40 * np.sin(t)                # 110 .. 190 deg
    result_z = 200 + 20 * np.sin(2 * t)          # near the base, but stored one turn lower
    base, result = _motion(base_z), _motion(result_z - 360.0)
    fig = plot_critical_joint(base, result, result, 1, borders=[20, 40])
    z_panel = fig.axes[0]
    lines = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in z_panel.get_lines()
             if not ln.get_label().startswith("_")}
    drawn_base, drawn_result = lines["base (Q)"], lines["result (S)"]
    np.testing.assert_allclose(drawn_base, base_z, atol=1e-6)            # continuous, on the base's own turns
    np.testing.assert_allclose(drawn_result, result_z, atol=1e-6)        # the same rotations, beside the base
    assert abs(drawn_result.mean() - drawn_base.mean()) <= 180.0
    assert len([ln for ln in z_panel.get_lines() if ln.get_label().startswith("_")]) >= 2   # the borders
