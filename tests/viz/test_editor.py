"""The key-frame editor's state transitions, without a browser (real Bandai clips).

Expected values come from independent routes: the elbow angle of the readout from the
motion's own FK positions with numpy, the segments from ``query_from_motion`` on the
edited Motion, the 3D view from ``Motion.global_positions()``.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from _mocap import MOCAP, missing_data, require

from workbench.errors import OutOfRangeError, WorkbenchError
from workbench.retrieval.query import infer_body_map, query_from_motion

pytestmark = pytest.mark.realdata

WALK = "bandai_ds1/dataset-1_walk_normal_001"
PUNCH = "bandai_ds1/dataset-1_punch_normal_002"


class FakeDatabase:
    """What the editor asks of a database: analysis rate, clip motions, search."""

    analysis_fps = 30.0

    def __init__(self, motions: dict):
        self.motions = motions
        self.queries: list = []

    def motion(self, clip_id: str):
        return self.motions[clip_id]

    def clip(self, clip_id: str) -> dict:
        return {"frames": self.motions[clip_id].n_frames}

    def search(self, query, exclude_clip=None, max_hits=None):
        self.queries.append(query)
        return pd.DataFrame({"clip_id": [PUNCH, WALK], "action_class": ["punch", "walk"],
                             "start_frame": [40, 3], "end_frame": [120, 51]})


@pytest.fixture(scope="module")
def clips():
    require(missing_data())
    from workbench.io import load_motion

    return {WALK: load_motion(MOCAP / f"{WALK}.bvh"), PUNCH: load_motion(MOCAP / f"{PUNCH}.bvh")}


@pytest.fixture
def ed(clips):
    from workbench.ops.keyframes import KeyframeSequence
    from workbench.viz.editor import KeyframeEditor

    seq = KeyframeSequence.from_pose(clips[PUNCH], 40, n_frames=90, key_frames=(0, 45), name="test")
    return KeyframeEditor(FakeDatabase(clips), seq, "arms")


def state(ed) -> dict:
    return json.loads(ed.state.value)


def elbow_angle_deg(motion, frame: int, side: str = "r") -> float:
    """The elbow angle from FK positions (shoulder - elbow - wrist), by the rig's joint names."""
    bm = infer_body_map(motion)
    p = motion.global_positions()[frame]
    s, e, w = (p[motion.joint_names.index(bm.roles[f"{side}_{part}"])] for part in ("shoulder", "elbow", "wrist"))
    u, v = s - e, w - e
    return float(np.degrees(np.arccos(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v))))


def test_joint_selector_by_role_and_by_rig_name(ed):
    ed.select_joint("right elbow")
    assert ed.joint_name == "LowerArm_R" and ed.joint_select.value == "LowerArm_R" and ed.role_select.value == "r_elbow"
    ed.select_joint("UpperLeg_L")
    assert ed.role_select.value == "l_hip" and ed.player.highlighted == (0, ed.motion.joint_names.index("UpperLeg_L"))
    ed.role_select.value = "l_shoulder"                     # through the widget
    assert ed.joint_name == "UpperArm_L" and ed.joint_select.value == "UpperArm_L"
    ed.joint_select.value = "Hand_R"
    assert ed.role_select.value == "r_wrist"
    # the sliders show the joint's angles at the key, in its own order
    np.testing.assert_allclose([s.value for s in ed.angle_sliders], ed.sequence.joint_euler(ed.key, "Hand_R"))
    order = ed.sequence.skeleton.rotation_order(ed.joint)
    assert [s.description for s in ed.angle_sliders] == [f"{a} rot" for a in order]


def test_slider_move_changes_the_motion_the_view_and_the_readout(ed):
    ed.select_key(45)
    ed.select_joint("right elbow")
    before_text, before_state = ed.features_html.value, state(ed)
    before_angle = elbow_angle_deg(ed.motion, 45)
    slider = ed.angle_sliders[2]
    slider.value = slider.value + 40.0                      # as the browser would set it
    angles = [s.value for s in ed.angle_sliders]
    np.testing.assert_allclose(ed.sequence.joint_euler(45, "LowerArm_R"), angles, atol=1e-6)
    # the 3D view shows the new motion's FK positions at the frame shown
    assert ed.player.ups[0] == "y"                          # Bandai is Y-up; shown in metres
    np.testing.assert_allclose(ed.player.positions[0], ed.motion.global_positions() * ed.player.unit_scales[0]
                               + ed.player.offsets[0], atol=1e-3 * np.abs(ed.player.positions[0]).max())
    # the readout shows the elbow angle of the new motion (independent: FK positions)
    now = elbow_angle_deg(ed.motion, 45)
    assert abs(now - before_angle) > 5
    table = ed.feature_table()
    assert table.loc["F3", "quantity"] == pytest.approx(now, abs=0.5)
    assert f"{now:.0f}°" in ed.features_html.value and ed.features_html.value != before_text
    assert "on below 110°" in ed.features_html.value and "(off above 120°)" in ed.features_html.value
    after = state(ed)
    assert after["motion_digest"] != before_state["motion_digest"] and after["angles"] != before_state["angles"]


def test_readout_value_follows_the_threshold_rule(ed):
    ed.select_key(45)
    ed.select_joint("right elbow")
    for delta in (-60.0, 60.0):
        ed.set_angle(2, ed.joint_angles()[2] + delta)
        a = ed.analysis_frame(45)
        q = ed.feature_table(45).loc["F3"]
        if q["quantity"] <= 110.0:
            assert q["value"] == 1
        elif q["quantity"] > 120.0:
            assert q["value"] == 0
        assert int(ed.values[a, 0]) == q["value"]


def test_segments_are_the_query_of_the_whole_edited_motion(ed):
    ed.select_key(45)
    ed.select_joint("right elbow")
    ed.set_angle(2, ed.joint_angles()[2] + 90.0)
    want = query_from_motion(ed.motion, "arms", body_map=ed.body_map)
    pd.testing.assert_frame_equal(ed.query.segments, want.segments)
    assert ed.query.sets == want.sets
    html = ed.segments_html.value
    assert f"{len(want.segments)} segments" in html
    for r in want.segments.itertuples():
        assert f"{r.start_frame}–{r.end_frame}" in html and f"({r.F3}, {r.F4})" in html


def test_a_drag_is_one_undo_step_and_undo_restores_the_sequence(ed):
    ed.select_key(45)
    ed.select_joint("right elbow")
    original = ed.sequence
    for value in (10.0, 20.0, 30.0):                         # one drag of one slider
        ed.angle_sliders[0].value = value
    assert len(ed.history) == 1
    dragged = ed.sequence
    ed.root_sliders[1].value = ed.root_sliders[1].value + 5.0   # another control: a new step
    assert len(ed.history) == 2
    assert ed.undo() and ed.sequence is dragged
    assert ed.undo() and ed.sequence is original
    assert not ed.undo()
    np.testing.assert_allclose([s.value for s in ed.angle_sliders], original.joint_euler(45, "LowerArm_R"))
    shown = original.to_motion().global_positions() * ed.player.unit_scales[0] + ed.player.offsets[0]
    np.testing.assert_allclose(ed.player.positions[0], shown, atol=1e-3)


def test_key_frame_selector_add_duplicate_move_delete(ed):
    assert [v for _, v in ed.key_select.options] == [0, 45]
    ed.add_key(20)
    assert [v for _, v in ed.key_select.options] == [0, 20, 45] and ed.key == 20 and ed.key_select.value == 20
    ed.select_key(45)
    ed.duplicate_key(80)
    np.testing.assert_allclose(ed.sequence.rotations[ed.sequence.key_index(80)],
                               ed.sequence.rotations[ed.sequence.key_index(45)])
    ed.move_key(70)
    assert list(ed.sequence.key_frames) == [0, 20, 45, 70] and ed.key == 70
    ed.delete_key()
    assert list(ed.sequence.key_frames) == [0, 20, 45] and ed.key == 45
    ed.key_target.value = 30                                  # through the buttons
    ed.add_button.click()
    assert list(ed.sequence.key_frames) == [0, 20, 30, 45]
    with pytest.raises(WorkbenchError):
        ed.select_key(31)


def test_length_and_interpolation(ed):
    ed.length_input.value = 60
    assert ed.sequence.n_frames == 60 and ed.motion.n_frames == 60 and ed.player.slider.max == 59
    ed.interpolation.value = "spline"
    assert ed.sequence.interpolation == "spline"
    assert state(ed)["n_frames"] == 60


def test_errors_from_widgets_go_to_the_status_line(ed):
    ed.select_key(45)
    ed.delete_button.click()                                # fine
    assert ed.status.value == "" and list(ed.sequence.key_frames) == [0] and ed.key == 0
    ed.delete_button.click()                                # the last key cannot go
    assert "color:#b00020" in ed.status.value and list(ed.sequence.key_frames) == [0]
    assert len(ed.history) == 1                             # the refused edit left no undo step


def test_search_lists_hits_and_a_chosen_row_plays_beside_the_query(ed, clips):
    hits = ed.search()
    assert ed.db.queries[-1] is ed.query and len(hits) == 2
    labels = [label for label, _ in ed.hits_select.options]
    assert "punch" in labels[0] and PUNCH in labels[0] and "frames 40–120" in labels[0]
    assert "2 hits" in ed.hits_summary.value and "punch 1" in ed.hits_summary.value
    ed.hits_select.value = 1                                 # a click on the second row
    assert ed.hit_player is not None and ed.hit_player in ed.hit_view.children
    assert state(ed)["hit_playing"] == f"{WALK} 3-51"
    assert hasattr(ed.hit_player, "renderer") and hasattr(ed.hit_player, "slider")
    with pytest.raises(OutOfRangeError):
        ed.play_hit(5)


def test_editor_on_the_corpus_finds_the_shipped_punch(corpus_db):
    import workbench as wb

    ed = wb.editor(corpus_db, "punch", "arms")
    hits = ed.search()
    assert len(hits) > 0 and len(ed.hits_select.options) == len(hits)
    assert state(ed)["hits"] == len(hits)


def _run_in_own_loop(coro_fn):
    """``asyncio.run(coro_fn())`` in a thread of its own: an event loop of its own, as a
    kernel has, even when this thread already runs one (the browser tests' Playwright does)."""
    import concurrent.futures

    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        import asyncio

        return pool.submit(lambda: asyncio.run(coro_fn())).result()


def test_slider_drag_in_a_running_event_loop_debounces_the_readout_not_the_view(ed):
    import asyncio

    from workbench.viz.editor import LIVE_DEBOUNCE_S

    ed.select_key(45)
    ed.select_joint("right elbow")
    readout = ed.features_html.value

    async def drag() -> tuple[str, str, bool]:
        for step in (20.0, 40.0, 60.0):                   # three slider events, as a kernel gets them
            ed.angle_sliders[2].value = ed.angle_sliders[2].value + step
        shown = ed._positions * ed.player.unit_scales[0] + ed.player.offsets[0]
        view_now = np.allclose(ed.player.positions[0], shown, atol=1e-3)
        during = ed.features_html.value
        await asyncio.sleep(3 * LIVE_DEBOUNCE_S)
        return during, ed.features_html.value, view_now

    during, after, view_now = _run_in_own_loop(drag)
    assert view_now                                       # the figure follows every step
    assert during == readout                              # the readout waits for the drag to rest
    assert after != readout and f"{elbow_angle_deg(ed.motion, 45):.0f}°" in after
    # readers never see a stale readout
    async def read() -> float:
        ed.angle_sliders[2].value = ed.angle_sliders[2].value - 30.0
        return float(ed.feature_table(45).loc["F3", "quantity"])

    assert _run_in_own_loop(read) == pytest.approx(elbow_angle_deg(ed.motion, 45), abs=0.5)
