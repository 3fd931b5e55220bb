"""A new study on the shared corpus: the example punch and walk queries resolve to what the
example-query test searches, assemblies exist with stable seeded ids, as many pairs as the
definition asks, each on its base's rig, and the automatic rater's calibration measures the
sources as the assemblies are measured.

Expected hits come from searching ``wb.query_from_motion(example.to_motion(), fs)`` directly
(as tests/ops/test_example_queries.py does), pair totals from the hits' rigs in the clips
table, rounding half up written out here."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import workbench as wb
from workbench.core.motion import Motion
from workbench.eval.rating import StudyAssemblies, StudyDefinition, resolve_query
from workbench.eval.study import calibrate_thresholds, source_acceptance

pytestmark = pytest.mark.realdata

FIGURE = {"punch": "arms", "walk": "legs"}
EXAMPLES = [{"example": "punch"}, {"example": "walk"}]


def _expected_hits(db, name: str) -> pd.DataFrame:
    q = wb.query_from_motion(wb.example_queries()[name].to_motion(), FIGURE[name])
    return db.search(q).reset_index(drop=True)


def _same_rig_pairs(db, hits: pd.DataFrame) -> int:
    rigs = db.clips.set_index("clip_id")["skeleton"].loc[hits["clip_id"]].value_counts()
    return int(sum(n * (n - 1) for n in rigs))


def test_the_example_queries_resolve_to_their_search(corpus_db):
    assert StudyDefinition(name="rd", queries=EXAMPLES).query_names() == ["punch", "walk"]
    for name in ("punch", "walk"):
        q, figure = resolve_query(corpus_db, {"example": name})
        assert figure == FIGURE[name] and q.feature_set == FIGURE[name]
        got = corpus_db.search(q, exclude_clip=True).reset_index(drop=True)
        pd.testing.assert_frame_equal(got, _expected_hits(corpus_db, name))
    q, figure = resolve_query(corpus_db, {"example": "punch", "figure": "legs"})
    assert figure == "legs" and q.feature_set == "legs"
    with pytest.raises(wb.errors.StudyError, match="example"):
        StudyDefinition(name="rd", queries=[{"example": "kick"}])
    with pytest.raises(wb.errors.StudyError, match="figure"):
        StudyDefinition(name="rd", queries=[{"example": "walk", "figure": "head"}])


def test_study_assemblies_on_the_corpus(corpus_db):
    small = StudyDefinition(name="rd", queries=EXAMPLES, pairs=3, seed=5)
    a1, a2 = StudyAssemblies(small, corpus_db), StudyAssemblies(small, corpus_db)
    other = StudyAssemblies(StudyDefinition(name="rd", queries=EXAMPLES, pairs=3, seed=6), corpus_db)
    assert len(a1) == 6 and a1.table["query"].tolist() == ["punch"] * 3 + ["walk"] * 3
    assert a1.table["assembly_id"].tolist() == a2.table["assembly_id"].tolist()
    assert set(a1.table["assembly_id"]).isdisjoint(other.table["assembly_id"])
    assert all(a.startswith(f"{q}-") for a, q in zip(a1.table["assembly_id"], a1.table["query"]))

    rigs = corpus_db.clips.set_index("clip_id")["skeleton"]
    for aid, base_clip, donor_clip, rig in a1.table[["assembly_id", "base_clip", "donor_clip", "rig"]].itertuples(
            index=False):
        m = a1.motion(aid)
        base = corpus_db.motion(base_clip)
        assert isinstance(m, Motion)
        assert m.skeleton.joint_names == base.skeleton.joint_names and m.fps == base.fps
        assert rigs[base_clip] == rigs[donor_clip] == rig
        b, _ = a1.sources(aid)
        assert m.n_frames == b.n_frames > 3

    fraction = 0.005
    frac = StudyAssemblies(StudyDefinition(name="rd", queries=EXAMPLES, pairs=fraction, seed=5), corpus_db)
    for name in ("punch", "walk"):
        total = _same_rig_pairs(corpus_db, _expected_hits(corpus_db, name))
        want = max(1, math.floor(fraction * total + 0.5))
        assert (frac.table["query"] == name).sum() == want, (name, total)
    assert frac.table["assembly_id"].is_unique


def test_calibration_sources_are_measured_like_the_assemblies(corpus_db):
    a = StudyAssemblies(StudyDefinition(name="rd", queries=EXAMPLES, pairs=3, seed=5), corpus_db)
    cal = a.calibration_metrics()
    for name in ("punch", "walk"):
        hits = _expected_hits(corpus_db, name)
        part = cal[cal["query"] == name]
        assert part["clip_id"].tolist() == hits["clip_id"].tolist()
    res, src = a.metrics()
    base = src[src["role"] == "base"].reset_index(drop=True)
    cols = ["frames", "foot_skate_m_s", "max_penetration_m", "jerk_m_s3", "max_step_deg", "border_jump_deg"]
    for k, (q, i) in enumerate(zip(a.table["query"], a.table["batch"])):
        hit = int(a.batches[q].table["base"].iloc[int(i)])
        row = cal[(cal["query"] == q) & (cal["hit"] == hit)].iloc[0]
        assert row["frames"] == res["frames"].iloc[k]                       # same excerpt length
        np.testing.assert_array_equal(row[cols].to_numpy(float), base.loc[k, cols].to_numpy(float))
    acc = source_acceptance(cal, calibrate_thresholds(cal))
    assert (acc["share_accepted"] >= 0.95).all(), acc                       # 5 metrics x 1 %
