"""The 3D player in a real JupyterLab + headless Chromium: it draws, and the slider moves it."""
from __future__ import annotations

import inspect
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
from _projection import project

from workbench.viz import play

from . import synthetic
from .lab import (
    NotebookError,
    changed_pixels,
    distinct_colors,
    notebook_canvas_screenshots,
    open_notebook,
    press_slider_key,
    run_all,
    slider_max,
    slider_value,
    wait_for_canvas,
    wait_for_canvas_change,
    wait_for_canvas_still,
)

N_FRAMES = 60
FPS = 30.0


TWO_CLIPS = (
    "from workbench.viz import play\n"
    "slow = FakeMotion(walking_figure(60, 30.0), fps=30.0, source='walk_30fps.bvh')\n"
    "fast = FakeMotion(walking_figure(240, 120.0), fps=120.0, source='walk_120fps.bvh')\n"
    "player = play(slow, fast)\n"
    "player"
)


def write_player_notebook(path: Path, frame_count: int = N_FRAMES, fps: float = FPS, code: str | None = None) -> Path:
    """A notebook that builds ``play()`` on the synthetic walker (its source pasted in);
    ``code`` replaces the default player cell."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# Player smoke test: a synthetic walker"),
        nbformat.v4.new_code_cell(inspect.getsource(synthetic)),
        nbformat.v4.new_code_cell(
            code
            or "from workbench.viz import play\n"
            f"walker = FakeMotion(walking_figure({frame_count}, {fps}), fps={fps})\n"
            "player = play(walker)\n"
            "player"
        ),
    ]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, path)
    return path


@pytest.fixture(scope="module")
def player_notebook(jupyter_server) -> str:
    write_player_notebook(jupyter_server.root / "player_smoke.ipynb")
    return "player_smoke.ipynb"


def test_slider_moves_the_skeleton(jupyter_server, lab_page, player_notebook, tmp_path):
    started = time.monotonic()
    first, second = notebook_canvas_screenshots(
        lab_page, jupyter_server, player_notebook, frames=(0, 15), save_dir=tmp_path
    )
    print(f"notebook_canvas_screenshots took {time.monotonic() - started:.1f} s; shots in {tmp_path}")
    assert first.size == second.size and first.width == 640 and abs(first.height - 400) <= 1
    # Not blank: grid lines and both body sides are drawn (left joints blue, right red).
    for shot in (first, second):
        rgb = np.asarray(shot).astype(int)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        assert distinct_colors(shot) > 20
        assert ((b - r > 60) & (b - g > 30)).sum() > 300  # blue: left side
        assert ((r - b > 60) & (r - g > 60)).sum() > 300  # red: right side
        grey = (np.abs(r - g) < 8) & (np.abs(g - b) < 8)
        assert (grey & (r < 225)).sum() > 2000  # grid lines and the grey spine on #f4f4f4
    # Frame 15 is a quarter gait cycle on: legs at full swing and the body 0.6 m further on.
    assert changed_pixels(first, second) > 1500
    assert slider_value(lab_page, 0) == 15
    assert slider_max(lab_page, 0) == N_FRAMES - 1
    assert lab_page.console_errors == []


def test_play_button_and_keys(jupyter_server, lab_page, player_notebook):
    open_notebook(lab_page, jupyter_server, player_notebook)
    run_all(lab_page)
    wait_for_canvas(lab_page)
    assert slider_value(lab_page) == 0
    assert press_slider_key(lab_page, "ArrowRight", times=3) == 3
    assert press_slider_key(lab_page, "End") == N_FRAMES - 1
    assert press_slider_key(lab_page, "Home") == 0
    before = wait_for_canvas_still(lab_page)
    play_button = lab_page.locator(".widget-play button").first  # toggles play / pause
    play_button.click()
    lab_page.wait_for_timeout(1000)
    # 30 fps: about 30 frames in 1 s; less than the 59 frames before repeat wraps to 0.
    playing_at = slider_value(lab_page)
    assert 10 <= playing_at < N_FRAMES - 1
    # The browser's mixers move the figure (on a loaded machine they start late: the kernel
    # starts them, while the Play widget ticks the slider on its own).
    wait_for_canvas_change(lab_page, before, min_changed=1500)
    play_button.click()
    lab_page.wait_for_timeout(300)
    shown = wait_for_canvas_still(lab_page)
    paused_at = slider_value(lab_page)
    lab_page.wait_for_timeout(700)
    assert slider_value(lab_page) == paused_at
    # Paused, the canvas shows the slider's frame: stepping away and back draws the same.
    step = -1 if paused_at == N_FRAMES - 1 else 1
    assert press_slider_key(lab_page, "ArrowRight" if step > 0 else "ArrowLeft") == paused_at + step
    wait_for_canvas_change(lab_page, shown, min_changed=50)
    assert press_slider_key(lab_page, "ArrowLeft" if step > 0 else "ArrowRight") == paused_at
    assert changed_pixels(shown, wait_for_canvas_still(lab_page)) <= 50


def test_two_clips_follow_one_slider(jupyter_server, lab_page, tmp_path):
    write_player_notebook(jupyter_server.root / "player_two_clips.ipynb", code=TWO_CLIPS)
    first, second = notebook_canvas_screenshots(
        lab_page, jupyter_server, "player_two_clips.ipynb", frames=(0, 60), save_dir=tmp_path
    )
    # Timeline at 120 fps: frame 60 is 0.5 s, i.e. frame 15 of the 30 fps clip and 60 of the
    # other; both walkers (left and right halves of the view) move.
    assert slider_max(lab_page) == 239
    width = first.width
    for half in ((0, 0, width // 2, first.height), (width // 2, 0, width, first.height)):
        assert changed_pixels(first.crop(half), second.crop(half)) > 800
    assert lab_page.console_errors == []


def test_run_all_reports_a_failing_cell(jupyter_server, lab_page):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(src) for src in ("x = 1", "1 / 0", "y = 2")]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, jupyter_server.root / "failing.ipynb")
    open_notebook(lab_page, jupyter_server, "failing.ipynb")
    started = time.monotonic()
    with pytest.raises(NotebookError, match="ZeroDivisionError"):
        run_all(lab_page)
    assert time.monotonic() - started < 60  # reported at once, not at the Run All timeout


FACING = (
    "from workbench.viz import play\n"
    "walker = FakeMotion(facing_figure(60, 30.0, speed=0.45), fps=30.0)\n"
    "player = play(walker)\n"
    "player"
)


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


def test_screen_shows_left_blue_where_the_camera_sees_it_and_the_root_moving(jupyter_server, lab_page, tmp_path):
    # A figure walking towards the camera: its left (blue) is on the viewer's right, as a
    # person facing you; expected pixel positions from the same player built here, projected
    # with its camera (tests/_projection.py), compared with the screenshot by meaning only.
    write_player_notebook(jupyter_server.root / "player_facing.ipynb", code=FACING)
    first, second = notebook_canvas_screenshots(
        lab_page, jupyter_server, "player_facing.ipynb", frames=(0, 45), save_dir=tmp_path)
    walk = synthetic.facing_figure(60, 30.0, speed=0.45)     # 0.9 m: the camera stays in front
    player = play(synthetic.FakeMotion(walk, fps=30.0))
    left = [i for i, n in enumerate(synthetic.WALKER_JOINTS) if n.startswith("Left")]
    right = [i for i, n in enumerate(synthetic.WALKER_JOINTS) if n.startswith("Right")]
    shift = np.zeros(2)
    for shot, frame in ((first, 0), (second, 45)):
        size = (shot.width, shot.height)
        rgb = np.asarray(shot).astype(int)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        blue, red = (b - r > 60) & (b - g > 30), (r - b > 60) & (r - g > 60)
        assert blue.sum() > 300 and red.sum() > 300
        want_left = project(player, walk[frame, left], *size).mean(axis=0)
        want_right = project(player, walk[frame, right], *size).mean(axis=0)
        assert want_left[0] > want_right[0]                    # the figure's left on the viewer's right
        got_left, got_right = _centroid(blue), _centroid(red)
        assert got_left[0] > got_right[0], f"frame {frame}: blue at x {got_left[0]:.0f}, red at {got_right[0]:.0f}"
        gap = abs(want_left[0] - want_right[0])
        assert abs(got_left[0] - want_left[0]) < 0.5 * gap and abs(got_right[0] - want_right[0]) < 0.5 * gap
        shift = _centroid(blue | red) - shift
    # the figure moved on screen as its root did (walking 1.5 s towards the camera)
    roots = project(player, walk[[0, 45], synthetic.WALKER_JOINTS.index("Hips")], *first.size)
    want_shift = roots[1] - roots[0]
    assert want_shift[1] > 20
    assert shift[1] > 0.5 * want_shift[1] and abs(shift[1] - want_shift[1]) < 0.5 * abs(want_shift[1]) + 10
    assert lab_page.console_errors == []


LONG_WALK = (
    "from workbench.viz import play\n"
    "walker = FakeMotion(walking_figure(300, 30.0), fps=30.0)\n"
    "player = play(walker)\n"
    "player"
)


def test_play_draws_new_poses_in_the_browser(jupyter_server, lab_page, tmp_path):
    # Play is drawn by three.js keyframe tracks on the browser's clock (the kernel only starts
    # and stops it): the canvas shows one new pose after another. The speed target (>= 25
    # frames/s for a 30 fps clip) is a benchmark figure, `bench_editor.py`'s play_fps, measured
    # by the same function; a timed assertion here would fail with the machine's load.
    write_player_notebook(jupyter_server.root / "player_long.ipynb", code=LONG_WALK)
    from .measure import measure_play_fps

    result = measure_play_fps(lab_page, jupyter_server, "player_long.ipynb", seconds=3.0)
    print(f"play: {result}")
    assert result["frames"] >= 10, f"Play showed only {result['frames']} new poses in 3 s ({result})"
    assert result["repeats"] == 0, result
    assert lab_page.console_errors == []


def test_scrubbing_the_slider_redraws_the_canvas(jupyter_server, lab_page, tmp_path):
    write_player_notebook(jupyter_server.root / "player_scrub.ipynb", code=LONG_WALK)
    shots = notebook_canvas_screenshots(lab_page, jupyter_server, "player_scrub.ipynb", frames=(0, 150),
                                        save_dir=tmp_path)
    assert changed_pixels(*shots) > 300
    for shot, name in zip(shots, ("frame0", "frame150")):
        shot.save(Path("/tmp") / f"player_scrub_{name}.png")
    assert lab_page.console_errors == []
