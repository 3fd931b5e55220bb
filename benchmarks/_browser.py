"""Measuring widgets in headless Chromium: slider input -> changed canvas, frames shown during Play.

Both measurements run inside the page, so Playwright's round trips do not count: a
``requestAnimationFrame`` loop copies the WebGL canvas into a 2D canvas each frame and
compares its pixels (a pixel counts as changed when its R+G+B differ by more than
:data:`PIXEL_DELTA`; a frame counts as changed with more than :data:`MIN_CHANGED` such
pixels; the compositor keeps the last presented WebGL frame, so ``drawImage`` reads what
is on screen).

- :func:`slider_redraw_ms`: time from the ``keydown`` of Enter in a slider's editable readout
  (the slider input event; the value goes to the kernel) to the first animation frame
  whose canvas differs from the one before the input.
- :func:`frames_shown_per_s`: canvas changes per second over a window after pressing Play.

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
PIXEL_DELTA = 60
MIN_CHANGED = 20

_WATCH_JS = """
([canvas, pixelDelta, minChanged]) => {
  const copy = document.createElement('canvas');
  copy.width = canvas.width; copy.height = canvas.height;
  const ctx = copy.getContext('2d', {willReadFrequently: true});
  const grab = () => { ctx.clearRect(0, 0, copy.width, copy.height); ctx.drawImage(canvas, 0, 0);
                       return ctx.getImageData(0, 0, copy.width, copy.height).data; };
  const differs = (a, b) => { let n = 0;
    for (let i = 0; i < a.length; i += 4) {
      if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > pixelDelta) n++;
    }
    return n > minChanged; };
  window.__wbWatch = {grab, differs};
}
"""

_ARM_REDRAW_JS = """
() => {
  const w = window.__wbWatch; const base = w.grab();
  w.latency = null; w.t0 = null;
  const onKey = (e) => { if (e.key === 'Enter' && w.t0 === null) w.t0 = performance.now(); };
  document.addEventListener('keydown', onKey, true);
  const tick = () => {
    if (w.t0 !== null && w.differs(w.grab(), base)) {
      w.latency = performance.now() - w.t0; document.removeEventListener('keydown', onKey, true); return;
    }
    if (performance.now() - (w.t0 ?? performance.now()) < 10000) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}
"""

_COUNT_FRAMES_JS = """
(seconds) => new Promise((resolve) => {
  const w = window.__wbWatch; let last = w.grab(); let shown = 0; let ticks = 0;
  const start = performance.now();
  const tick = () => {
    const now = w.grab(); ticks++;
    if (w.differs(now, last)) { shown++; last = now; }
    const elapsed = (performance.now() - start) / 1000;
    if (elapsed < seconds) requestAnimationFrame(tick); else resolve({shown, ticks, elapsed});
  };
  requestAnimationFrame(tick);
})
"""


def watch_canvas(canvas: Any) -> None:
    """Install the pixel watcher on a canvas (a Playwright Locator)."""
    canvas.evaluate(f"(c) => ({_WATCH_JS})([c, {PIXEL_DELTA}, {MIN_CHANGED}])")


def slider_redraw_ms(page: Any, canvas: Any, slider: Any, value: float, timeout_s: float = 10.0) -> float:
    """Milliseconds from Enter in ``slider``'s readout (set to ``value``) to a changed ``canvas``.

    ``slider`` is the Locator of an ipywidgets slider (``.widget-slider``); the watcher
    must be installed (:func:`watch_canvas`). NaN when the canvas never changed in time.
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
