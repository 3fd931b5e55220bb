"""Measuring widgets in headless Chromium: slider input -> changed canvas, frames shown during Play.

Both measurements run inside the page, so Playwright's round trips do not count, and neither
reads pixels back: a readback per animation frame (``drawImage``/``getImageData`` of the
WebGL canvas) waits for the software GL each time, so it delays the very renders it
times and adds its own period to every figure (Play counted that way capped at ~8 frames/s).
Instead :func:`watch_canvas` wraps WebGL
``clear()`` (three.js starts every render with it) and ``uniformMatrix4fv`` (every drawn
object's model-view matrix) for the canvas: the hash of one render's matrices is the pose
it draws, and at each ``requestAnimationFrame`` the last render since the previous one is
what the compositor shows (as ``tests/browser/measure.py`` counts Play).

- :func:`slider_redraw_ms`: time from the ``keydown`` of Enter in a slider's editable readout
  (the slider input event; the value goes to the kernel) to the first animation frame
  showing a render whose pose differs from the one shown at the keydown. That the canvas's
  pixels change too is checked by the benchmark with screenshots after each move, outside
  the timing.
- :func:`frames_shown_per_s`: animation frames per second showing a pose other than the
  frame before, over a window after pressing Play.

The JupyterLab server and page helpers are the browser tests' (``tests/browser/lab.py``).
"""
from __future__ import annotations

import contextlib
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(REPO_ROOT / "tests"))

from browser.lab import JupyterServer, lab_server  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]

_WATCH_JS = """
([canvas]) => {
  // Each render of ``canvas`` starts with clear() (three.js) and uploads every object's
  // model-view matrix with uniformMatrix4fv: the hash of those matrices is the render's pose.
  // At each animation frame the last render since the one before is what the compositor shows.
  const w = {pose: null, shown: null, shownAt: null, latency: null, t0: null, base: null, pending: false};
  let hash = 17;
  for (const P of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
    const clear = P.clear, matrix = P.uniformMatrix4fv;
    P.clear = function (...args) {
      if (this.canvas === canvas) { hash = 17; w.pending = true; }
      return clear.apply(this, args);
    };
    P.uniformMatrix4fv = function (location, transpose, data, ...rest) {
      if (this.canvas === canvas && w.pending) {
        for (let k = 0; k < data.length; k++) hash = (Math.imul(hash, 1000003) + Math.round(data[k] * 1e4)) | 0;
        w.pose = hash;
      }
      return matrix.call(this, location, transpose, data, ...rest);
    };
  }
  const onFrame = (now) => {
    if (w.pending && w.pose !== null) {
      w.shown = w.pose; w.shownAt = now; w.pending = false;
      if (w.t0 !== null && w.latency === null && w.shown !== w.base) w.latency = now - w.t0;
    }
    requestAnimationFrame(onFrame);
  };
  requestAnimationFrame(onFrame);
  document.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' && w.armed) { w.armed = false; w.base = w.shown; w.t0 = performance.now(); }
  }, true);
  window.__wbWatch = w;
}
"""

_ARM_REDRAW_JS = """
() => { const w = window.__wbWatch; w.latency = null; w.t0 = null; w.armed = true; }
"""

_COUNT_FRAMES_JS = """
(seconds) => new Promise((resolve) => {
  const w = window.__wbWatch; let last = w.shown; let shown = 0; let ticks = 0;
  const start = performance.now();
  const tick = () => {
    ticks++;
    if (w.shown !== last) { shown++; last = w.shown; }
    const elapsed = (performance.now() - start) / 1000;
    if (elapsed < seconds) requestAnimationFrame(tick); else resolve({shown, ticks, elapsed});
  };
  requestAnimationFrame(tick);
})
"""


def watch_canvas(canvas: Any) -> None:
    """Install the render watcher on a canvas (a Playwright Locator); the canvas must then
    render once (e.g. a first slider move) before :func:`slider_redraw_ms` has a pose to
    compare with."""
    canvas.evaluate(f"(c) => ({_WATCH_JS})([c])")


def slider_redraw_ms(page: Any, canvas: Any, slider: Any, value: float, timeout_s: float = 10.0) -> float:
    """Milliseconds from Enter in ``slider``'s readout (set to ``value``) to the first
    animation frame showing a render of ``canvas`` whose pose differs from the one shown at
    the Enter (module doc).

    ``slider`` is the Locator of an ipywidgets slider (``.widget-slider``); the watcher
    must be installed (:func:`watch_canvas`). NaN when no new pose was shown in time.
    """
    page.evaluate(_ARM_REDRAW_JS)
    readout = slider.locator(".widget-readout")
    readout.click()
    page.keyboard.press("Control+A")
    page.keyboard.type(f"{value:g}")
    page.keyboard.press("Enter")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        latency = page.evaluate("window.__wbWatch.latency")
        if latency is not None:
            return float(latency)
        page.wait_for_timeout(20)
    return float("nan")


def frames_shown_per_s(page: Any, play_button: Any, seconds: float = 3.0) -> dict:
    """Press ``play_button``, count canvas changes over ``seconds`` (after 0.3 s of start-up),
    press it again; returns ``{"fps", "shown", "ticks", "elapsed"}`` (ticks: animation frames
    looked at)."""
    play_button.click()
    page.wait_for_timeout(300)
    result = page.evaluate(_COUNT_FRAMES_JS, seconds)
    play_button.click()
    result["fps"] = result["shown"] / result["elapsed"] if result["elapsed"] else float("nan")
    return result


@contextlib.contextmanager
def lab_and_chromium() -> Iterator[tuple[JupyterServer, Any]]:
    """A private JupyterLab server (temporary HOME) and a fresh headless Chromium context."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "lab").mkdir()
        with lab_server(Path(tmp) / "lab", REPO_ROOT) as server, sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                str(Path(tmp) / "profile"), executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS,
                viewport={"width": 1280, "height": 1000})
            try:
                yield server, context
            finally:
                context.close()
