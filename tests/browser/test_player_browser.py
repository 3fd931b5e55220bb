"""The 3D player in a real JupyterLab + headless Chromium: it draws, and the slider moves it."""
from __future__ import annotations

import inspect
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest

from . import synthetic
from .lab import (
    changed_pixels,
    distinct_colors,
    notebook_canvas_screenshots,
    open_notebook,
    press_slider_key,
    run_all,
    screenshot_canvas,
    slider_max,
    slider_value,
    wait_for_canvas,
    wait_for_canvas_change,
)

N_FRAMES = 60
FPS = 30.0


def write_player_notebook(path: Path, frame_count: int = N_FRAMES, fps: float = FPS) -> Path:
    """A notebook that builds ``play()`` on the synthetic walker (its source pasted in)."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# Player smoke test: a synthetic walker"),
        nbformat.v4.new_code_cell(inspect.getsource(synthetic)),
        nbformat.v4.new_code_cell(
            "from workbench.viz import play\n"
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
    print("console errors:", lab_page.console_errors)
    # Not blank: a grid, two sides' colours, shading -> many colours and the figure's pixels.
    for shot in (first, second):
        assert distinct_colors(shot) > 50
        background = np.asarray(shot)[0, 0]
        assert (np.abs(np.asarray(shot).astype(int) - background).max(axis=-1) > 40).sum() > 2000
    # Frame 15 is a quarter gait cycle on: legs at full swing and the body 0.6 m further on.
    assert changed_pixels(first, second) > 1500
    assert slider_value(lab_page, 0) == 15
    assert slider_max(lab_page, 0) == N_FRAMES - 1


def test_play_button_and_keys(jupyter_server, lab_page, player_notebook):
    open_notebook(lab_page, jupyter_server, player_notebook)
    run_all(lab_page)
    wait_for_canvas(lab_page)
    assert slider_value(lab_page) == 0
    assert press_slider_key(lab_page, "ArrowRight", times=3) == 3
    assert press_slider_key(lab_page, "End") == N_FRAMES - 1
    assert press_slider_key(lab_page, "Home") == 0
    lab_page.wait_for_timeout(300)
    before = screenshot_canvas(lab_page)
    play_button = lab_page.locator(".widget-play button").first  # toggles play / pause
    play_button.click()
    lab_page.wait_for_timeout(1000)
    # 30 fps: about 30 frames in 1 s; less than the 59 frames before repeat wraps to 0.
    playing_at = slider_value(lab_page)
    assert 10 <= playing_at < N_FRAMES - 1
    play_button.click()
    lab_page.wait_for_timeout(300)
    paused_at = slider_value(lab_page)
    lab_page.wait_for_timeout(700)
    assert slider_value(lab_page) == paused_at
    assert changed_pixels(before, screenshot_canvas(lab_page)) > 1500
