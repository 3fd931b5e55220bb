"""Notebook 02's key-frame editor in real JupyterLab + headless Chromium.

Opened and run once per module; then, on the editor of the last cell (DOM class
``wb-editor``): a joint slider moves the figure, the kernel's motion and the live readout;
Play advances frames; Search lists hits and a chosen row plays. The kernel's state is read
from the editor's hidden state Text (``.wb-editor-state input``, JSON; see
``workbench.viz.editor``). Screenshots go to ``$WORKBENCH_SHOTS`` (default: the test's
tmp folder) as PNG.
"""
from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from .lab import changed_pixels, distinct_colors, open_notebook, run_all

NOTEBOOK = "repo/notebooks/02_keyframe_editor.ipynb"
EDITOR = ".wb-editor"


@pytest.fixture(scope="module")
def editor_page(jupyter_server, chromium_context) -> Iterator[Any]:
    page = chromium_context.new_page()
    page.set_default_timeout(60_000)
    page.console_errors = []
    page.on("console", lambda msg: page.console_errors.append(msg.text) if msg.type == "error" else None)
    open_notebook(page, jupyter_server, NOTEBOOK)
    run_all(page, timeout_s=300)
    page.locator(f"{EDITOR} canvas").first.wait_for(state="visible")
    try:
        yield page
    finally:
        page.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    folder = Path(os.environ.get("WORKBENCH_SHOTS") or tmp_path_factory.mktemp("editor_shots"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def state(page) -> dict:
    return json.loads(page.locator(f"{EDITOR} .wb-editor-state input").input_value())


def shot(locator) -> Image.Image:
    locator.scroll_into_view_if_needed()
    return Image.open(io.BytesIO(locator.screenshot(animations="disabled"))).convert("RGB")


def wait_until(check: Callable[[], Any], what: str, timeout_s: float = 30.0, page=None) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.1)


def first_that(make: Callable[[], Any], ok: Callable[[Any], bool]) -> Callable[[], Any]:
    """A check for :func:`wait_until`: ``make()`` when ``ok`` of it, else None."""
    def check() -> Any:
        value = make()
        return value if ok(value) else None
    return check


def drawn(locator, min_colors: int = 20) -> Image.Image:
    return wait_until(first_that(lambda: shot(locator), lambda img: distinct_colors(img) >= min_colors),
                      "a drawn canvas")


def test_joint_slider_moves_the_figure_the_motion_and_the_readout(editor_page, shots):
    page = editor_page
    canvas = page.locator(f"{EDITOR} canvas").first
    before = drawn(canvas)
    s0 = state(page)
    assert s0["joint"] == "LowerArm_R" and s0["key"] == 14
    readout_before = page.locator(f"{EDITOR} .wb-editor-features").inner_text()
    assert "F3" in readout_before and "on below 110°" in readout_before
    slider = page.locator(f"{EDITOR} .wb-editor-angle-2")
    value = float(slider.locator(".widget-readout").inner_text().replace("\u2212", "-"))  # a typographic minus
    slider.locator(".widget-readout").click()
    page.keyboard.press("Control+A")
    page.keyboard.type(f"{value + 60:g}")
    page.keyboard.press("Enter")
    s1 = wait_until(first_that(lambda: state(page), lambda s: s["motion_digest"] != s0["motion_digest"]),
                    "the kernel's motion to change")
    assert abs(s1["angles"][2] - (value + 60)) < 0.6 and s1["angles"][:2] == pytest.approx(s0["angles"][:2], abs=0.01)
    after = wait_until(first_that(lambda: shot(canvas), lambda img: changed_pixels(before, img) > 200),
                       "the canvas to change")
    readout_after = wait_until(
        first_that(lambda: page.locator(f"{EDITOR} .wb-editor-features").inner_text(), lambda t: t != readout_before),
        "the feature readout to change")
    before.save(shots / "editor_before_slider.png")
    after.save(shots / "editor_after_slider.png")
    page.locator(EDITOR).screenshot(path=str(shots / "editor_whole.png"))
    print(f"\nreadout before: {readout_before!r}\nreadout after:  {readout_after!r}\n"
          f"changed pixels {changed_pixels(before, after)}; shots in {shots}")
    assert "°" in readout_after


def test_play_advances_frames(editor_page, shots):
    page = editor_page
    canvas = page.locator(f"{EDITOR} canvas").first
    before, f0 = shot(canvas), state(page)["frame"]
    play = page.locator(f"{EDITOR} .widget-play button").first
    play.click()
    seen = {f0}
    deadline = time.monotonic() + 15.0    # 3 s when the machine is quiet; a loaded kernel lags
    while time.monotonic() < deadline and len(seen - {f0}) < 3:
        seen.add(state(page)["frame"])
        page.wait_for_timeout(100)
    during = shot(canvas)
    play.click()
    during.save(shots / "editor_playing.png")
    # frames advance: the browser draws every frame on its own clock; the kernel's frame (read
    # here) follows Play's slider ticks, 5 a second (6 frames each at 30 fps): 3 other frames
    # within a second when the kernel keeps up. How many frames a second the canvas shows is
    # bench_editor's play_fps.
    assert len(seen - {f0}) >= 3, seen
    assert changed_pixels(before, during) > 200


def test_search_lists_hits_and_a_clicked_row_plays(editor_page, shots):
    page = editor_page
    page.locator(f"{EDITOR} .wb-editor-search").click()
    options = page.locator(f"{EDITOR} .wb-editor-hits option")
    wait_until(lambda: options.count() >= 1, "the hit list", timeout_s=120)
    n = options.count()
    assert wait_until(lambda: state(page)["hits"] == n, "the kernel's hit count")
    assert "hits" in page.locator(EDITOR).inner_text()
    first_row = options.first.inner_text()
    options.first.click()
    hit_canvas = page.locator(f"{EDITOR} .wb-editor-hit-view canvas").first
    hit_canvas.wait_for(state="visible", timeout=60_000)
    playing = wait_until(lambda: state(page)["hit_playing"], "the hit to be played")
    assert playing.split()[0] in first_row
    start = drawn(hit_canvas)
    page.locator(f"{EDITOR} .wb-editor-hit-view .widget-play button").first.click()
    moved = wait_until(first_that(lambda: shot(hit_canvas), lambda img: changed_pixels(start, img) > 200),
                       "the hit to play")
    start.save(shots / "editor_hit_start.png")
    moved.save(shots / "editor_hit_playing.png")
    page.locator(EDITOR).screenshot(path=str(shots / "editor_with_hits.png"))
    print(f"\n{n} hits; first row {first_row!r}; playing {playing}")
