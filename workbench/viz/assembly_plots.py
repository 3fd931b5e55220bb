"""Plots of partial-figure assembly: the critical joint over time (thesis Fig. 20) and
"assembled directly" vs "with statistical adjustment" as frame strips (Fig. 24)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from ..core.body import BodyMap
from ..core.motion import Motion
from .plots import plot_frame_strips


def plot_critical_joint(base: Motion, donor_aligned: Motion, result: Motion, joint: int | str,
                        borders: Sequence[int] = ()) -> Figure:
    """Fig. 20: the critical joint's Euler angles (unwrapped, degrees; one panel per axis, in
    the joint's own order) over the result's frames for the base, the aligned donor and the
    result. ``base`` and ``donor_aligned`` have the result's frames.

    An angle is only defined up to whole turns, and each motion's unwrapped curve starts
    wherever its first frame's Euler split puts it, so the donor's and the result's curves
    are shifted per axis by the whole turns that bring their mean nearest the base's: the
    same rotations, drawn where they can be compared with the base.
    """
    j = result.skeleton.index(joint) if isinstance(joint, str) else int(joint)
    order = result.skeleton.rotation_order(j)
    fig = Figure(figsize=(10, 7))
    axes = fig.subplots(3, 1, sharex=True)
    t = np.arange(result.n_frames) / result.fps
    base_mean = np.unwrap(base.euler_angles(j), period=360, axis=0).mean(axis=0)
    for m, label, style in ((base, "base (Q)", "-"), (donor_aligned, "aligned donor (R)", "--"),
                            (result, "result (S)", "-")):
        e = np.unwrap(m.euler_angles(j), period=360, axis=0)
        e = e + 360.0 * np.round((base_mean - e.mean(axis=0)) / 360.0)
        for k, ax in enumerate(axes):
            ax.plot(t, e[:, k], style, label=label, lw=1.5 if label.startswith("result") else 1.0)
    for k, ax in enumerate(axes):
        for b in borders:
            ax.axvline(b / result.fps, color="0.8", lw=0.8, zorder=0)
        ax.set_ylabel(f"{order[k]} rotation (deg)")
    axes[0].set_title(f"critical joint {result.joint_names[j]}: "
                      "the result keeps the donor's shape with the base's mean and spread")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def plot_direct_vs_adjusted(direct: Motion, adjusted: Motion, body_map: BodyMap, n_strip: int = 6) -> Figure:
    """Fig. 24: frame strips (front view, Y-up metres) of the same assembly made directly and
    with statistical adjustment, ``n_strip`` evenly spaced frames each, one row per motion
    (:func:`workbench.viz.plots.plot_frame_strips`)."""
    frames = np.linspace(0, direct.n_frames - 1, n_strip).round().astype(int).tolist()
    return plot_frame_strips([direct, adjusted], frames, body_maps=[body_map, body_map],
                             labels=["assembled directly", "with statistical adjustment"], colors=["C0", "C3"])
