"""Partial-figure assembly on the shared corpus (issue 10 acceptance, real-data part).

20 punch assemblies (arms, the CMU boxing takes' hits of the thesis punch query) and 20
walk assemblies (legs, Bandai hits of the walk query), end to end from hits tables; their
naturalness metrics against their sources' (run with ``-s`` to see the tables); the border
jump of every result against the largest frame-to-frame change of its sources; BVH export
read back with our reader.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import workbench as wb
from workbench.eval.naturalness import assembly_naturalness, frame_steps_deg, joint_ranges
from workbench.io.bvh import read_bvh
from workbench.ops.align import align_motion
from workbench.ops.batch import AssemblyBatch
from workbench.retrieval.query import infer_body_map

pytestmark = pytest.mark.realdata

WALK, WALK_FRAMES = "bandai_ds1/dataset-1_walk_normal_001", (3, 51)
PUNCH, PUNCH_FRAMES = "bandai_ds1/dataset-1_punch_normal_002", (40, 120)


def _batch(db, clip, frames, feature_set, source, figure, space="euler"):
    q = db.query_from_clip(clip, feature_set, *frames)
    hits = db.search(q, exclude_clip=True)
    hits = hits[hits["source"] == source].head(25)
    return AssemblyBatch(db, hits, figure, pairs=20, seed=1, query=q, adjust_space=space)


def _metrics(db, batch) -> pd.DataFrame:
    """One row per (assembly, motion in result/base/donor), by :func:`assembly_naturalness`
    over the figure's and the critical joints."""
    rig_clips = db.clips[db.clips["skeleton"] == db.clip(batch.table["base_clip"].iloc[0])["skeleton"]]
    limits = joint_ranges(db.motion(c) for c in rig_clips["clip_id"].head(40))
    tables = []
    for i in range(len(batch)):
        bp, dp = batch.parts(batch.table["base_clip"].iloc[i]), batch.parts(batch.table["donor_clip"].iloc[i])
        joints, critical = batch.joints(bp)
        t = assembly_naturalness(batch[i], bp.motion, dp.motion, batch.correspondence(i), np.union1d(joints, critical),
                                 body_map=infer_body_map(bp.motion), limits=limits, method=batch.method)
        tables.append(t.assign(assembly=i))
    return pd.concat(tables, ignore_index=True)


THESIS_EULER = ("the thesis's per-axis adjustment in the shoulders' channel order (ZYX) on the CMU boxing takes: "
                "the base comes within 2 deg of gimbal lock there, and scaling first and third angle apart makes "
                "border steps up to 35 deg above the sources' (3 of 20, measured); the default adjust_space="
                "'rotvec' has none")


def _cases():
    return [pytest.param("punch", "rotvec"), pytest.param("walk", "rotvec"), pytest.param("walk", "euler"),
            pytest.param("punch", "euler", marks=pytest.mark.xfail(reason=THESIS_EULER, strict=True))]


def _run(db, case, space):
    if case == "punch":
        batch = _batch(db, PUNCH, PUNCH_FRAMES, "arms", "cmu_bfa_m21", "arms", space)
    else:
        batch = _batch(db, WALK, WALK_FRAMES, "legs", "bandai_ds1", "legs", space)
    assert len(batch) == 20
    table = _metrics(db, batch)
    summary = table.groupby("motion").median(numeric_only=True).drop(columns="assembly")
    print(f"\n{case} ({space}): median metrics of 20 assemblies and their sources\n{summary.to_string()}")
    wide = table.pivot(index="assembly", columns="motion")
    for col in ("foot_skate_m_s", "penetration_m", "jerk_m_s3", "border_jump_deg", "max_step_deg", "limit_violation"):
        assert np.all(np.isfinite(wide[col].to_numpy())), col
    assert np.all(wide[("frames", "result")] == wide[("frames", "base")])
    return batch, wide


@pytest.mark.parametrize(("case", "space"), _cases())
def test_twenty_assemblies_border_jump_within_sources_steps(corpus_db, case, space) -> None:
    """The border jump of every result against its sources' largest step (base; donor at its
    own rate and as it plays in the result), and that level checked from the sources' rows."""
    _, wide = _run(corpus_db, case, space)
    level = wide[("source_step_deg", "result")]
    assert np.all(level >= np.maximum(wide[("max_step_deg", "base")], wide[("max_step_deg", "donor")]) - 1e-9)
    assert np.all(wide[("border_jump_deg", "result")] <= level + 1e-6)


@pytest.mark.parametrize("case", ["punch", "walk"])
def test_twenty_assemblies_border_jump_within_sources_native_steps(corpus_db, case) -> None:
    """The acceptance read strictly: every result's border jump at most the largest
    frame-to-frame step of its two sources, each at its own rate (no time warp). Before the
    time map played the donor at its own speed across compressed borders, 1 of 20 punch
    results (a boxing hand, 59.6 against 48.4 deg) and 3 of 20 walk results failed this."""
    _, wide = _run(corpus_db, case, "rotvec")
    native = np.maximum(wide[("max_step_deg", "base")], wide[("max_step_deg", "donor")])
    over = wide[("border_jump_deg", "result")] > native + 1e-6
    print(f"{case}: {int(over.sum())} of {len(over)} over the sources' native-rate step")
    assert not over.any()


@pytest.mark.parametrize(("case", "space"), [("punch", "euler"), ("punch", "rotvec"), ("walk", "euler"),
                                             ("walk", "rotvec")])
def test_alignment_and_splice_make_no_jump_at_borders(corpus_db, case, space) -> None:
    """The figure's joints other than the critical ones (which the adjustment rescales) step no
    more at a border than anywhere in the base or in the donor at the base's timing (the donor
    aligned by the same time map: its own steps grow by the alignment's speed-up)."""
    batch, _ = _run(corpus_db, case, space)
    for i in range(len(batch)):
        corr = batch.correspondence(i)
        dp = batch.parts(batch.table["donor_clip"].iloc[i])
        bp = batch.parts(batch.table["base_clip"].iloc[i])
        joints, critical = batch.joints(bp)
        plain = np.setdiff1d(joints, critical)
        kb = corr.base_knots
        base = bp.motion.slice(int(kb[0]), int(kb[-1]) + 1)
        aligned = align_motion(dp.motion, corr.time_map(), bp.motion.fps)
        level = max(frame_steps_deg(base, plain).max(), frame_steps_deg(aligned, plain).max())
        jump = frame_steps_deg(batch[i], plain)[corr.borders - 1].max()
        assert jump <= level + 1e-6


def test_wb_assemble_from_hits_rows_and_bvh_round_trip(corpus_db, tmp_path) -> None:
    q = corpus_db.query_from_clip(WALK, "legs", *WALK_FRAMES)
    hits = corpus_db.search(q, exclude_clip=True)
    bandai = hits[hits["source"] == "bandai_ds1"]
    base, donor = bandai.iloc[0], bandai.iloc[5]
    out = wb.assemble(corpus_db, base, donor, figure="legs")
    assert out.skeleton is corpus_db.motion(base["clip_id"]).skeleton or \
        out.joint_names == corpus_db.motion(base["clip_id"]).joint_names
    assert out.n_frames == int(base["end_frame"]) - int(base["start_frame"]) + 1
    path = tmp_path / "assembly.bvh"
    wb.save_bvh(out, path)
    text = path.read_text()
    assert text.startswith("HIERARCHY") and "\nMOTION\n" in text and "End Site" in text
    back = read_bvh(path)
    assert back.n_frames == out.n_frames
    assert np.max(np.abs(back.global_positions() - out.global_positions())) < 1e-4
    series = wb.naturalness(out)
    assert {"foot_skate_m_s", "penetration_m", "jerk_m_s3", "border_jump_deg", "limit_violation"} <= set(series.index)


ARM_BONES = [("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist")]


def _heading_free_directions(positions: np.ndarray, bm, names, bones) -> np.ndarray:
    """Unit bone directions ``(F, B, 3)`` (Y-up), turned so the body faces +Z: numpy on the
    role joints' positions (the body map only says which joint plays which role)."""
    from workbench.core.roles import ROLES

    idx = dict(zip(ROLES, bm.joint_indices(names)))
    p = bm.to_y_up_metres(positions)
    left = p[:, idx["l_hip"]] - p[:, idx["r_hip"]] + p[:, idx["l_shoulder"]] - p[:, idx["r_shoulder"]]
    yaw = np.arctan2(-left[:, 2], left[:, 0])
    c, s = np.cos(-yaw), np.sin(-yaw)
    out = []
    for a, b in bones:
        d = p[:, idx[b]] - p[:, idx[a]]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        out.append(np.c_[c * d[:, 0] + s * d[:, 2], d[:, 1], -s * d[:, 0] + c * d[:, 2]])
    return np.stack(out, axis=1)


def test_cmu_boxing_arms_onto_a_bandai_walk(corpus_db) -> None:
    """Across rigs end to end: the arms of a CMU boxing take (a hit of the walk query) on a
    Bandai walk. At the base's segment borders the time map lands on the donor's own (whole)
    knot frames, so there the spliced arm's heading-free bone directions must be the
    donor's recorded ones; 1e-6 (unit vectors) allows for the float64 round trips through
    Euler angles in degrees, the transfer itself is exact. With the adjustment the
    shoulders move to the base's statistics; the elbow bend stays the donor's."""
    from workbench.ops.batch import SegmentLookup
    from workbench.ops.correspond import correspond

    q = corpus_db.query_from_clip(WALK, "legs", *WALK_FRAMES)
    hits = corpus_db.search(q, exclude_clip=True)
    base = hits[hits["source"] == "bandai_ds1"].iloc[0]
    donor = hits[hits["source"] == "cmu_bfa_m21"].iloc[0]
    bm_, dm_ = (corpus_db.motion(str(h["clip_id"])) for h in (base, donor))
    assert bm_.joint_names != dm_.joint_names
    lookup = SegmentLookup(corpus_db, "legs")
    corr = correspond(lookup.knots(base), lookup.knots(donor), bm_.fps, dm_.fps)
    inner = corr.borders
    donor_frames = corr.donor_knots[1:-1]
    assert np.array_equal(donor_frames, np.round(donor_frames))
    bmap, dmap = infer_body_map(bm_), infer_body_map(dm_)
    want = _heading_free_directions(dm_.global_positions()[donor_frames.astype(int)], dmap, dm_.joint_names,
                                    ARM_BONES)
    direct = wb.assemble(corpus_db, base, donor, figure="arms", query=q, adjust=False)
    assert direct.joint_names == bm_.joint_names and direct.n_frames == corr.n_frames
    got = _heading_free_directions(direct.global_positions()[inner], bmap, direct.joint_names, ARM_BONES)
    assert np.max(np.linalg.norm(got - want, axis=-1)) < 1e-6
    adjusted = wb.assemble(corpus_db, base, donor, figure="arms", query=q)
    got = _heading_free_directions(adjusted.global_positions()[inner], bmap, adjusted.joint_names, ARM_BONES)
    bend = lambda d: np.sum(d[:, 0] * d[:, 1], axis=-1)          # noqa: E731  upper arm . forearm
    assert np.allclose(bend(got[:, :2]), bend(want[:, :2]), atol=1e-6)
    assert np.allclose(bend(got[:, 2:]), bend(want[:, 2:]), atol=1e-6)
    table = assembly_naturalness(adjusted, bm_, dm_, corr, np.arange(bm_.n_joints), body_map=bmap)
    print("\nCMU boxing arms on a Bandai walk\n" + table.set_index("motion").round(4).to_string())
    assert np.all(np.isfinite(table.set_index("motion").loc["result", ["foot_skate_m_s", "jerk_m_s3",
                                                                       "border_jump_deg"]].to_numpy(float)))
