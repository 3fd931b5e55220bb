"""Playback on the browser's clock (kernel side) and ``play_hit`` alignment, without a browser.

The browser is stood in for by what it sends: ``set_state`` on an action is how the
frontend reports the time it paused at.
"""
from __future__ import annotations

import numpy as np
import pytest
from browser.synthetic import WALKER_JOINTS, WALKER_PARENTS, FakeMotion, walking_figure

from workbench.core.motion import Motion
from workbench.core.skeleton import Skeleton
from workbench.viz.player import play, play_hit


def joint_world(p, c: int, i: int) -> np.ndarray:
    """``(J, 3)`` where clip ``c``'s position tracks put its joints at timeline frame ``i``,
    less the clip's layout offset."""
    values = p.track_values(c, i)
    return np.array([values[f"c{c}j{j}.position"] for j in p.drawn_joints[c]]) - p.offsets[c]


def sent(action, *names: str) -> list[dict]:
    """Messages a widget sent (recorded by ``record``) that carry any of ``names``."""
    return [m for m in action._sent if any(k in m for k in names)]


def record(widget) -> None:
    """Keep every state message and custom message ``widget`` sends (kernel -> browser)."""
    widget._sent = []
    original_state, original_send = widget.send_state, widget.send

    def send_state(key=None):
        keys = [key] if isinstance(key, str) else list(key or widget.keys)
        widget._sent.append({k: getattr(widget, k) for k in keys})
        return original_state(key)

    def send(content, buffers=None):
        widget._sent.append({"custom": content})
        return original_send(content, buffers)

    widget.send_state, widget.send = send_state, send


@pytest.fixture
def walk() -> np.ndarray:
    return walking_figure(60, 30.0)


def test_play_runs_each_action_on_its_own_clock_and_pause_shows_the_drawn_frame(walk):
    fast = walking_figure(120, 60.0)
    p = play(FakeMotion(walk), FakeMotion(fast, fps=60.0))
    assert p.mixers[0] is not p.mixers[1] and p.actions[1].mixer is p.mixers[1]
    assert p.mixer is p.mixers[0]
    # each clip lasts the whole timeline (the last frame shows for one frame time)
    assert [a.clip.duration for a in p.actions] == [float(len(p.frame_map))] * 2 == [120.0, 120.0]
    p.renderer._view_count = 1                    # a browser shows it
    p.set_frame(10)
    for a in p.actions:
        record(a)
    p.play.playing = True
    for a in p.actions:
        assert a.timeScale == 60.0 and a.time == 10.0 and a.loop == "LoopRepeat"
        assert sent(a, "timeScale")[-1]["timeScale"] == 60.0
        assert a._sent[-1] == {"custom": {"type": "play"}}
    # Play ticks the slider: only the readout follows, the browser's clock draws the pose
    p.slider.value = 16
    assert p.time_label.value.startswith("t 0.27 s")
    assert sent(p.actions[0], "time")[-1]["time"] == 10.0
    p.play.playing = False
    assert p.actions[0]._sent[-1] == {"custom": {"type": "pause"}}
    assert p.slider.value == 16                   # waits for the browser's time
    # a late report of Play's start (the kernel lagging the browser) is not the paused time
    p.actions[0].set_state({"time": 10.0, "paused": False})
    assert p.slider.value == 16
    p.actions[0].set_state({"time": 47.6, "timeScale": 60.0, "paused": True})  # the pause's report
    assert p.slider.value == 47 and p.shown_frames == [23, 47]
    for a in p.actions:                            # drawn stopped in time at the frame shown
        assert sent(a, "timeScale")[-1] == {"timeScale": 0.0, "time": 47.0}
    # a later echo (of the draw) does not move the slider again
    p.actions[0].set_state({"time": 12.0, "paused": True})
    assert p.slider.value == 47


def test_without_repeat_the_last_frame_holds_and_play_starts_over_from_the_end(walk):
    p = play(FakeMotion(walk))
    p.play.repeat = False
    p.set_frame(59)
    p.play.playing = True
    assert p.actions[0].loop == "LoopOnce" and p.actions[0].clampWhenFinished
    assert p.actions[0].time == 0.0
    p.play.repeat = True
    assert p.actions[0].loop == "LoopRepeat"
    p.renderer._view_count = 1
    p.play.playing = False
    p.actions[0].set_state({"time": 60.0, "paused": True})  # a finished LoopOnce action clamps at the duration
    assert p.slider.value == 59


def test_pause_without_a_browser_draws_the_slider_frame(walk):
    p = play(FakeMotion(walk))
    p.play.playing = True
    p.slider.value = 30
    p.play.playing = False
    assert p.actions[0].time == 30.0 and p.actions[0].timeScale == 0.0 and p.shown_frames == [30]


def _motion(positions: np.ndarray, source: str) -> Motion:
    """A Motion whose global positions are ``positions`` (F, J, 3): identity rotations and
    every joint's per-frame offset from its parent as its translation."""
    parents = WALKER_PARENTS
    local = positions - np.where(parents[None, :, None] >= 0, positions[:, np.maximum(parents, 0)], 0.0)
    skeleton = Skeleton(WALKER_JOINTS, parents, local[0], tuple(() for _ in WALKER_JOINTS))
    rotations = np.zeros((*positions.shape[:2], 4))
    rotations[..., 3] = 1.0
    return Motion(skeleton, rotations, local, 30.0, source=source)


class FakeDatabase:
    """The part of MotionDatabase ``play_hit`` reads: ``clip(id)["frames"]``, ``motion(id)``."""

    def __init__(self, clips: dict[str, np.ndarray]) -> None:
        self.clips = clips

    def clip(self, clip_id: str) -> dict:
        return {"frames": len(self.clips[clip_id])}

    def motion(self, clip_id: str) -> Motion:
        return _motion(self.clips[clip_id], source=f"{clip_id}.bvh")


def test_play_hit_starts_the_hit_at_timeline_zero_beside_query_frame_zero():
    walk_a = walking_figure(90, 30.0)
    walk_b = walking_figure(150, 30.0, stride_hz=1.3)
    walk_b[..., 2] += 0.4
    db = FakeDatabase({"set/walk_a": walk_a, "set/walk_b": walk_b})
    hit = {"clip_id": "set/walk_b", "start_frame": 37, "end_frame": 80}
    query = _motion(walk_a[5:45], source="query.bvh")
    p = play_hit(db, hit, query=query, unit_scale=1.0, up="y")
    assert p.labels == ["query", "hit walk_b 37..80"]
    assert p.slider.max == 43                    # the hit's 44 frames outlast the 40-frame query
    for i in (0, 10, 39):
        assert p.frame_map[i].tolist() == [i, i]
        np.testing.assert_allclose(joint_world(p, 0, i), walk_a[5 + i], atol=1e-5)
        np.testing.assert_allclose(joint_world(p, 1, i), walk_b[37 + i], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 1, 43), walk_b[80], atol=1e-5)


def test_play_hit_cuts_a_database_query_to_the_frames_it_was_made_from():
    walk_a = walking_figure(90, 30.0)
    walk_b = walking_figure(150, 30.0, stride_hz=1.3)
    db = FakeDatabase({"set/walk_a": walk_a, "set/walk_b": walk_b})

    class Query:
        clip_id = "set/walk_a"
        description = "set/walk_a frames 3..51"

    p = play_hit(db, {"clip_id": "set/walk_b", "start_frame": 100, "end_frame": 149}, query=Query(),
                 unit_scale=1.0, up="y")
    assert p.labels == ["query walk_a 3..51", "hit walk_b 100..149"]
    np.testing.assert_allclose(joint_world(p, 0, 0), walk_a[3], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 1, 0), walk_b[100], atol=1e-5)
    np.testing.assert_allclose(joint_world(p, 0, 48), walk_a[51], atol=1e-5)
    # an explicit query_frames wins over the description; a clip id needs them
    p = play_hit(db, {"clip_id": "set/walk_b", "start_frame": 100, "end_frame": 149}, query="set/walk_a",
                 query_frames=(20, 30), unit_scale=1.0, up="y")
    np.testing.assert_allclose(joint_world(p, 0, 0), walk_a[20], atol=1e-5)
    assert p.frame_map[10].tolist() == [10, 10] and p.frame_map[11].tolist() == [10, 11]
