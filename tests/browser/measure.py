"""Measure playback in a real browser: frames shown per second while a player plays.

Reusable by tests and benchmarks (``benchmarks/bench_editor.py`` reports ``play_fps`` with
it)::

    from tests.browser.measure import measure_play_fps     # or: from browser.measure import ...
    result = measure_play_fps(page, server, "repo/notebooks/02_keyframe_editor.ipynb")
    result["fps"]     # distinct canvas frames per second during Play

How it counts: a script in the page wraps WebGL ``clear()`` -- three.js clears the canvas
at the start of every render -- and ``uniformMatrix4fv``: the matrices a render of the
player's canvas uploads (every object's model-view matrix) are hashed into that render's
*pose*. At each animation frame (``requestAnimationFrame``: the compositor presents at most
one render of the canvas per frame) the last render since the previous frame is what is
shown. ``frames`` counts shown frames whose pose was not shown before in the window, so a
render that does not change the pose, or one going back to an earlier pose, adds nothing;
the clip must be longer than the window (a loop would repeat poses). No pixels are read
back: a readback per frame (``drawImage``/``readPixels``) waits for the software GL and
itself caps what it measures (~8 frames/s here). The first ``warmup_s`` after the press
are skipped (the kernel starts the actions then). ``readout_changes`` counts shown frames
whose slider readout changed (Play ticks it a few times a second; it is not the pose).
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
  // The pose a render draws: a hash of every 4x4 matrix uniform (modelViewMatrix of each
  // object) it uploads, from one clear() (three.js starts a render with it) to the next.
  let counting = false, renders = 0, poseHash = 0, rendered = null, pendingRender = false;
  const wrapped = [];
  for (const P of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
    const clear = P.clear, matrix = P.uniformMatrix4fv;
    wrapped.push([P, 'clear', clear], [P, 'uniformMatrix4fv', matrix]);
    P.clear = function (...args) {
      if (this.canvas === cv) {
        if (counting) renders += 1;
        poseHash = 17;
        pendingRender = true;
      }
      return clear.apply(this, args);
    };
    P.uniformMatrix4fv = function (location, transpose, data, ...rest) {
      if (this.canvas === cv && pendingRender) {
        for (let k = 0; k < data.length; k++) poseHash = (Math.imul(poseHash, 1000003) + Math.round(data[k] * 1e4)) | 0;
        rendered = poseHash;
      }
      return matrix.call(this, location, transpose, data, ...rest);
    };
  }
  // What is shown: the last render before each animation frame (the compositor presents at
  // most one render of the canvas per frame).
  let shownFrames = 0, newPoses = 0, repeats = 0, lastShown = null, readoutChanges = 0, lastReadout = null;
  const seen = new Set();
  let looping = true;
  const onFrame = () => {
    if (counting && rendered !== null) {
      shownFrames += 1;
      if (rendered !== lastShown) {
        if (seen.has(rendered)) repeats += 1; else { seen.add(rendered); newPoses += 1; }
        lastShown = rendered;
      }
      const f = frame();
      if (f !== lastReadout) { readoutChanges += 1; lastReadout = f; }
    }
    rendered = null;
    if (looping) requestAnimationFrame(onFrame);
  };
  requestAnimationFrame(onFrame);
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  await sleep(warmup * 1000);
  lastReadout = frame(); counting = true;
  const t0 = performance.now();
  await sleep(seconds * 1000);
  counting = false; looping = false;
  const elapsed = (performance.now() - t0) / 1000;
  for (const [P, name, orig] of wrapped) P[name] = orig;
  return {new_poses: newPoses, repeats, renders, shown_frames: shownFrames, readout_changes: readoutChanges,
          elapsed_s: elapsed};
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
    dict with ``fps`` (shown frames with a new pose, per second), ``frames`` (how many),
    ``seconds`` (measured time), ``renders`` / ``renders_per_s`` (all renders of the canvas),
    ``shown_frames`` (animation frames that presented a render), ``repeats`` (shown frames
    going back to a pose shown before: 0 unless something flickers or loops) and
    ``readout_changes``.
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
        "fps": result["new_poses"] / elapsed,
        "frames": float(result["new_poses"]),
        "seconds": elapsed,
        "renders": float(result["renders"]),
        "renders_per_s": result["renders"] / elapsed,
        "shown_frames": float(result["shown_frames"]),
        "repeats": float(result["repeats"]),
        "readout_changes": float(result["readout_changes"]),
    }
