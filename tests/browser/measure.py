"""Measure playback in a real browser: frames shown per second while a player plays.

Reusable by tests and benchmarks (``benchmarks/bench_editor.py`` reports ``play_fps`` with
it)::

    from tests.browser.measure import measure_play_fps     # or: from browser.measure import ...
    result = measure_play_fps(page, server, "repo/notebooks/02_keyframe_editor.ipynb")
    result["fps"]     # distinct canvas frames per second during Play

How it counts: a script in the page wraps WebGL ``clear()`` -- three.js clears the canvas
at the start of every render -- and, at each render of the player's canvas, reads the
player's slider readout (the timeline frame the pose is drawn at); ``frames`` counts the
renders whose frame differs from the previous render's. No pixels are read back: a readback
per frame (``drawImage``/``readPixels``) waits for the software GL and itself caps what it
measures (~8 frames/s here). The first ``warmup_s`` after the press are skipped (the kernel
starts the render loop then).
"""
from __future__ import annotations

import time
from typing import Any

from .lab import CANVAS, open_notebook, run_all, wait_for_canvas

_COUNT_JS = """
async ([canvasSelector, canvasIndex, sliderIndex, seconds, warmup]) => {
  const cv = document.querySelectorAll(canvasSelector)[canvasIndex];
  const readout = document.querySelectorAll('.widget-slider')[sliderIndex].querySelector('.widget-readout');
  const frame = () => (readout.value !== undefined && readout.value !== '' ? readout.value : readout.textContent);
  let counting = false, renders = 0, changes = 0, last = null;
  const wrapped = [];
  for (const P of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
    const orig = P.clear;
    wrapped.push([P, orig]);
    P.clear = function (...args) {
      if (counting && this.canvas === cv) {
        renders += 1;
        const f = frame();
        if (f !== last) { changes += 1; last = f; }
      }
      return orig.apply(this, args);
    };
  }
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  await sleep(warmup * 1000);
  last = frame(); counting = true;
  const t0 = performance.now();
  await sleep(seconds * 1000);
  counting = false;
  const elapsed = (performance.now() - t0) / 1000;
  for (const [P, orig] of wrapped) P.clear = orig;
  return {changes, renders, elapsed_s: elapsed};
}
"""


def measure_play_fps(
    page: Any,
    server: Any = None,
    relpath: str | None = None,
    *,
    canvas_index: int = 0,
    play_index: int = 0,
    slider_index: int = 0,
    seconds: float = 3.0,
    warmup_s: float = 0.3,
    stop: bool = True,
) -> dict[str, float]:
    """Press Play on a player in JupyterLab and count the distinct frames its canvas shows.

    Parameters
    ----------
    page : a Playwright page (the ``lab_page`` fixture of ``tests/browser/conftest.py``).
    server, relpath : when given, the notebook ``relpath`` (relative to the server root;
        the repository is ``repo/``) is opened on ``server`` (the ``jupyter_server``
        fixture) and run (Run All) first; otherwise the page already shows a run notebook.
    canvas_index : which output canvas (``.jp-OutputArea-output canvas``) to watch.
    play_index : which Play control (``.widget-play``) to press; its first button toggles
        play / pause. slider_index : which slider (``.widget-slider``) the Play drives.
    seconds : how long to count, after ``warmup_s`` seconds of playing.
    stop : press Play again afterwards (pause).

    Returns
    -------
    dict with ``fps`` (renders showing a new frame, per second), ``frames`` (how many),
    ``seconds`` (measured time), ``renders`` (all renders of the canvas in that time).
    """
    if relpath is not None:
        if server is None:
            raise ValueError("measure_play_fps: relpath needs server")
        open_notebook(page, server, relpath)
        run_all(page)
    wait_for_canvas(page, canvas_index)
    page.locator(CANVAS).nth(canvas_index).scroll_into_view_if_needed()
    button = page.locator(".widget-play").nth(play_index).locator("button").first
    button.click()
    started = time.monotonic()
    result = page.evaluate(_COUNT_JS, [CANVAS, canvas_index, slider_index, seconds, warmup_s])
    if stop:
        button.click()
    elapsed = float(result["elapsed_s"]) or (time.monotonic() - started)
    return {
        "fps": result["changes"] / elapsed,
        "frames": float(result["changes"]),
        "seconds": elapsed,
        "renders": float(result["renders"]),
    }
