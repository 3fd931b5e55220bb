"""Naturalness metrics of a motion (for assemblies, against their sources' levels).

All positions are Y-up metres (through the motion's :class:`~workbench.core.body.BodyMap`),
at the motion's native frame rate:

* ``foot_skate_m_s``: mean horizontal speed of the ankles and toes on frames where they are
  in contact (within ``contact_m`` of the ground);
* ``penetration_m``: mean over frames of how far the lowest joint is below the ground
  (0 when above); ``max_penetration_m`` its maximum;
* ``jerk_m_s3``: mean norm of the third time derivative of the positions of ``joints``
  (default: all), finite differences;
* ``border_jump_deg``: largest rotation between consecutive frames of ``joints`` at the
  given segment ``borders`` (frame ``b - 1`` to ``b``); ``max_step_deg``: the same over all
  frames (the level a border jump is judged against);
* ``limit_violation``: fraction of (frame, joint, axis) Euler angles of ``joints`` outside
  ``limits`` (e.g. :func:`joint_ranges` of the database's clips on this rig).

:func:`assembly_naturalness` measures an assembly with its two sources and judges its
border jump against their largest step, the donor counted both at its own rate and as it
plays in the result: a donor segment the base plays faster moves faster inside the segment,
which is the thesis's time alignment, not a jump. Across a border the time map plays the
donor at its own speed (:meth:`~workbench.ops.correspond.Correspondence.time_map`), so on
the shared corpus (20 punch + 20 walk assemblies, tests/ops/test_assembly_realdata.py) no
border jump exceeds even the native-rate level of base and donor.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..core.body import BodyMap
from ..core.motion import Motion
from ..errors import MotionError

CONTACT_M = 0.05


def frame_steps_deg(motion: Motion, joints: np.ndarray | None = None) -> np.ndarray:
    """Rotation angle (degrees) between consecutive frames' local rotations ``(F - 1, J')``."""
    q = motion.rotations if joints is None else motion.rotations[:, np.asarray(joints, dtype=np.int64)]
    dot = np.abs(np.sum(q[1:] * q[:-1], axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def wrapped_degrees(angles: np.ndarray) -> np.ndarray:
    """Angles in degrees wrapped to ``[-180, 180)``."""
    return (np.asarray(angles) + 180.0) % 360.0 - 180.0


def joint_ranges(motions: Iterable[Motion]) -> np.ndarray:
    """Per joint and axis the range of the (wrapped) Euler angles seen ``(J, 3, 2)`` (min, max)
    over motions of one rig (e.g. every database clip of the rig)."""
    lows, highs = [], []
    for m in motions:
        e = wrapped_degrees(m.euler_angles())
        lows.append(e.min(axis=0))
        highs.append(e.max(axis=0))
    if not lows:
        raise MotionError("joint_ranges: no motions")
    return np.stack([np.min(lows, axis=0), np.max(highs, axis=0)], axis=-1)


def naturalness(motion: Motion, body_map: BodyMap | None = None, *,
                joints: Sequence[int] | np.ndarray | None = None,
                borders: Sequence[int] | np.ndarray | None = None, limits: np.ndarray | None = None,
                ground: float | None = None, contact_m: float = CONTACT_M) -> pd.Series:
    """The naturalness metrics of the module doc as a Series.

    Args:
        motion: any motion.
        body_map: its body map (default: :func:`workbench.retrieval.query.infer_body_map`).
        joints: joint indices whose jerk, steps and limits are measured (default: all).
        borders: frames where segments meet (``border_jump_deg`` is NaN without them).
        limits: ``(J, 3, 2)`` angle ranges of the rig (``limit_violation`` NaN without).
        ground: ground height in metres (default: the lowest foot height of the motion,
            its 2nd percentile over frames, so one bad frame does not set the floor).
        contact_m: a foot closer to the ground than this is in contact.
    """
    from ..core.roles import ROLE_INDEX

    if body_map is None:
        from ..retrieval.query import infer_body_map

        body_map = infer_body_map(motion)
    pos = body_map.to_y_up_metres(motion.global_positions())
    roles = body_map.joint_indices(motion.joint_names)
    feet = np.unique(roles[[ROLE_INDEX[r] for r in ("l_ankle", "r_ankle", "l_toes", "r_toes")]])
    foot = pos[:, feet]
    if ground is None:
        ground = float(np.percentile(foot[..., 1].min(axis=1), 2))
    fps = motion.fps
    speed = np.linalg.norm(np.diff(foot[..., [0, 2]], axis=0), axis=-1) * fps
    contact = (foot[1:, :, 1] - ground) < contact_m
    depth = np.maximum(ground - pos[..., 1].min(axis=1), 0.0)
    sel = np.arange(motion.n_joints) if joints is None else np.asarray(joints, dtype=np.int64)
    jerk = np.zeros(1)
    if motion.n_frames > 3:
        jerk = np.linalg.norm(np.diff(pos[:, sel], n=3, axis=0), axis=-1) * fps ** 3
    steps = frame_steps_deg(motion, sel) if motion.n_frames > 1 else np.zeros((1, sel.size))
    out: dict[str, Any] = {
        "frames": motion.n_frames,
        "foot_skate_m_s": float(speed[contact].mean()) if contact.any() else 0.0,
        "penetration_m": float(depth.mean()),
        "max_penetration_m": float(depth.max()),
        "jerk_m_s3": float(jerk.mean()),
        "max_step_deg": float(steps.max()),
        "border_jump_deg": np.nan,
        "limit_violation": np.nan,
    }
    if borders is not None and len(borders):
        b = np.asarray(borders, dtype=np.int64)
        b = b[(b >= 1) & (b < motion.n_frames)]
        out["border_jump_deg"] = float(steps[b - 1].max()) if b.size else 0.0
    if limits is not None:
        e = wrapped_degrees(motion.euler_angles()[:, sel])
        lim = np.asarray(limits)[sel]
        outside = (e < lim[None, :, :, 0] - 1e-9) | (e > lim[None, :, :, 1] + 1e-9)
        out["limit_violation"] = float(outside.mean())
    return pd.Series(out, name="naturalness")


def assembly_naturalness(result: Motion, base: Motion, donor: Motion, correspondence: Any,
                         joints: Sequence[int], *, body_map: BodyMap | None = None,
                         limits: np.ndarray | None = None, method: str = "bezier") -> pd.DataFrame:
    """The metrics of an assembly and of its two sources, one row each (``motion``: result,
    base, donor), with the border-jump verdict.

    Args:
        result: the assembly (on the base's rig, ``correspondence.n_frames`` frames).
        base, donor: the whole source clips; the rows measure the frames they contribute
            (base knots ``[0] .. [-1]``, donor frames ``floor(donor_knots[0]) ..
            ceil(donor_knots[-1])`` after trimming), borders at their own segment borders.
        correspondence: the :class:`~workbench.ops.correspond.Correspondence` used.
        joints: joints measured (the figure's and the critical ones), on the base's rig;
            for the donor row the same roles on the donor's rig are not known here, so a
            donor on another rig is measured over all its joints.
        method: the alignment method, for the donor as it plays in the result.

    The result row has two more columns: ``source_step_deg``, the largest frame-to-frame
    rotation of ``joints`` in its sources -- the base over its frames, the donor over its
    frames at its own rate and as it plays in the result (aligned by the same time map, so
    a segment the base plays faster counts at that speed) -- and
    ``border_jump_excess_deg = border_jump_deg - source_step_deg`` (> 0: a jump the sources
    do not have). Steps are rotation angles between unit quaternions, so wrapped angles
    make none.
    """
    from ..ops.align import align_motion
    from ..ops.assemble import same_rig

    sel = np.asarray(joints, dtype=np.int64)
    kb = np.asarray(correspondence.base_knots, dtype=np.int64)
    kd = np.asarray(correspondence.donor_knots, dtype=np.float64)
    d0, d1 = int(np.floor(kd[0])), min(int(np.ceil(kd[-1])), donor.n_frames - 1)
    base_part = base.slice(int(kb[0]), int(kb[-1]) + 1)
    donor_part = donor.slice(d0, d1 + 1)
    on_rig = same_rig(base.skeleton, donor.skeleton)
    dsel = sel if on_rig else None
    rows = []
    for role, m, borders, js, bm in (
            ("result", result, correspondence.borders, sel, body_map),
            ("base", base_part, kb[1:-1] - kb[0], sel, body_map),
            ("donor", donor_part, np.round(kd[1:-1]).astype(np.int64) - d0, dsel, body_map if on_rig else None)):
        rows.append({"motion": role, **naturalness(m, bm, joints=js, borders=borders,
                                                   limits=limits if role != "donor" or on_rig else None).to_dict()})
    table = pd.DataFrame(rows).set_index("motion")
    aligned = align_motion(donor, correspondence.time_map(), base.fps, method)
    timed = frame_steps_deg(aligned, dsel).max() if aligned.n_frames > 1 else 0.0
    level = max(float(table.loc["base", "max_step_deg"]), float(table.loc["donor", "max_step_deg"]), float(timed))
    table["source_step_deg"] = np.nan
    table["border_jump_excess_deg"] = np.nan
    table.loc["result", "source_step_deg"] = level
    table.loc["result", "border_jump_excess_deg"] = float(table.loc["result", "border_jump_deg"]) - level
    return table.reset_index()
