"""The shipped example queries (thesis Figs. 21 and 22) and the standard skeleton they use.

The JSON files must be what tools/make_example_queries.py makes from its authored poses, and
searched on the shared corpus they must return mostly what they show: the punch (``arms``)
boxing and punches, the walk (``legs``) walks. Class counts are computed here from the hits'
clip ids and the clips table's labels.
"""
from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from _mocap import REPO

import workbench as wb
from workbench.ops.keyframes import STANDARD_HEIGHT_M, standard_skeleton

PUNCH_LIKE = {"punch", "shadowbox"}     # Bandai punches and the CMU boxing takes


def generator():
    spec = importlib.util.spec_from_file_location("make_example_queries", REPO / "tools" / "make_example_queries.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_example_queries"] = module
    spec.loader.exec_module(module)
    return module


def test_the_shipped_json_is_the_generators_output() -> None:
    shipped = wb.example_queries()
    made = generator().build()
    assert set(shipped) == set(made) == {"punch", "walk"}
    for name, seq in made.items():
        text = (REPO / "workbench" / "data" / "queries" / f"{name}.json").read_text()
        assert text == seq.to_json(), f"{name}.json is stale: rerun tools/make_example_queries.py"
        got = shipped[name]
        for field in ("key_frames", "rotations", "root_positions", "joint_translations"):
            assert np.array_equal(getattr(got, field), getattr(seq, field)), field
    assert shipped["punch"].n_keys == 5 and shipped["walk"].n_keys == 4      # Fig. 21, Fig. 22
    assert isinstance(shipped["punch"], wb.KeyframeSequence)


def test_the_standard_skeleton_has_winters_proportions() -> None:
    """Rest-pose lengths against Winter's fractions of body height (typed in here)."""
    sk = standard_skeleton()
    seq = wb.KeyframeSequence(sk, [0], np.tile([0, 0, 0, 1.0], (1, sk.n_joints, 1)), sk.offsets[:1], 1)
    pos = seq.to_motion().global_positions()[0]
    h = STANDARD_HEIGHT_M
    at = {n: pos[sk.index(n)] for n in sk.joint_names}
    top = at["Head"] + sk.end_sites[sk.index("Head")]
    assert top[1] == pytest.approx(1.75)
    assert np.linalg.norm(at["R_Shoulder"] - at["R_Elbow"]) == pytest.approx(0.186 * h)
    assert np.linalg.norm(at["R_Elbow"] - at["R_Wrist"]) == pytest.approx(0.146 * h)
    assert np.linalg.norm(at["L_Hip"] - at["L_Knee"]) == pytest.approx(0.245 * h)
    assert np.linalg.norm(at["L_Knee"] - at["L_Ankle"]) == pytest.approx(0.246 * h)
    assert at["L_Shoulder"][1] == pytest.approx(0.818 * h)
    assert at["L_Shoulder"][0] - at["R_Shoulder"][0] == pytest.approx(0.259 * h)
    assert at["L_Ankle"][1] == pytest.approx(0.039 * h)
    bm = seq.body_map
    assert bm is not None and bm.up == "y" and bm.unit_to_metres == 1.0
    assert bm.roles["r_elbow"] == "R_Elbow" and bm.roles["l_toes"] == "L_Foot"


def class_counts(db, hits) -> dict[str, int]:
    """Hits per action class, from the clips table's labels of the hits' clips."""
    labels = db.clips.set_index("clip_id")["action_class"]
    return labels.loc[hits["clip_id"]].value_counts().to_dict()


@pytest.mark.realdata
@pytest.mark.parametrize("name, feature_set, target", [("punch", "arms", PUNCH_LIKE), ("walk", "legs", {"walk"})])
def test_the_example_queries_retrieve_what_they_show(corpus_db, name, feature_set, target) -> None:
    seq = wb.example_queries()[name]
    hits = corpus_db.search(wb.query_from_motion(seq.to_motion(), feature_set))
    counts = class_counts(corpus_db, hits)
    print(f"\n{name} ({feature_set}): {len(hits)} hits in {hits['clip_id'].nunique()} clips: {counts}")
    assert len(hits) >= 10
    largest = max(counts, key=counts.get)
    assert largest in target, counts
    assert sum(counts.get(c, 0) for c in target) > 0.5 * len(hits), counts
