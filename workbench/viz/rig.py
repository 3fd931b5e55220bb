"""Preview a body map: the rig's first pose drawn from the front and the side, roles labelled.

Use it before trusting a map on a new rig: each canonical role is written next to the joint
that plays it (left roles blue, right red, trunk black), every other joint is a grey dot on
the grey bones. Seen from the front the body's left is on the right of the picture (as when
facing someone); in the side view the body faces right.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..core.body import BodyMap, first_pose
from ..core.geometry import mean_facing_direction
from ..core.motion import Motion
from ..core.roles import ROLES
from ..core.skeleton import Skeleton

__all__ = ["preview_body_map"]

_SIDE_COLOURS = {"l_": "tab:blue", "r_": "tab:red"}


def preview_body_map(
    skeleton_or_motion: Skeleton | Motion,
    body_map: BodyMap | None = None,
    *,
    figsize: tuple[float, float] = (10.0, 6.0),
) -> Figure:
    """Draw the rig's first pose (a motion's first frame, a skeleton's rest pose) with each
    mapped role labelled at its joint.

    Parameters
    ----------
    skeleton_or_motion : the rig.
    body_map : the map to preview; default: the one
        :func:`workbench.retrieval.query.infer_body_map` finds (a Skeleton:
        :func:`workbench.core.rigs.infer_rig_body_map`).
    figsize : inches.

    Returns
    -------
    A Figure with two axes, front and side view, heights in metres above the lowest mapped
    joint;
    one text label per role the map names (roles that fall back are not drawn twice).
    """
    if body_map is None:
        if isinstance(skeleton_or_motion, Motion):
            from ..retrieval.query import infer_body_map

            body_map = infer_body_map(skeleton_or_motion)
        else:
            from ..core.rigs import infer_rig_body_map

            body_map = infer_rig_body_map(skeleton_or_motion)
    pose, names = first_pose(skeleton_or_motion)
    parents = np.asarray(skeleton_or_motion.parents)
    points = body_map.to_y_up_metres(pose)                       # (J, 3) Y-up metres
    canonical = points[body_map.joint_indices(names)]
    fx, fz = mean_facing_direction(canonical[None])
    forward = np.array([fx, 0.0, fz])
    left = np.array([fz, 0.0, -fx])                              # up x forward
    role_joint = {r: names.index(joint) for r in ROLES if (joint := body_map.roles.get(r))}
    role_joints = np.array(list(role_joint.values()))
    height = points[:, 1] - points[role_joints, 1].min()
    centre = canonical[ROLES.index("root")]
    views = (("front", (points - centre) @ left), ("side, forward to the right", (points - centre) @ forward))
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (title, across) in zip(axes, views):
        for j, p in enumerate(parents):
            if p >= 0:
                ax.plot([across[p], across[j]], [height[p], height[j]], color="0.7", lw=1.5, zorder=1)
        ax.scatter(across, height, s=8, color="0.5", zorder=2)
        for role, j in role_joint.items():
            colour = _SIDE_COLOURS.get(role[:2], "black")
            ax.scatter([across[j]], [height[j]], s=30, color=colour, zorder=3)
            ax.annotate(role, (across[j], height[j]), xytext=(4, 2), textcoords="offset points",
                        fontsize=8, color=colour, gid=f"role:{role}")
        # frame the body (a floor anchor far from it, like Bandai's joint_Root, stays out)
        ax.set_xlim(across[role_joints].min() - 0.3, across[role_joints].max() + 0.3)
        ax.set_ylim(-0.1, height[role_joints].max() + 0.15)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(title)
        ax.set_xlabel("m")
    axes[0].set_ylabel("height, m")
    fig.suptitle(f"body map {body_map.name!r}: up={body_map.up!r}, unit={body_map.unit_to_metres:g} m")
    return fig
