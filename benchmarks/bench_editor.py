"""Key-frame editor figures: interpolation speed, and the editor widget in headless Chromium.

``keyframes_to_motion_ms``: the shipped Fig. 21 punch (``wb.example_queries()["punch"]``: five
key poses, 120 frames, 22 joints, slerp) through :meth:`KeyframeSequence.to_motion`, median
over ``--runs`` calls (each call is what the editor does on every slider move before drawing);
``keyframes_to_motion_spline_ms`` the same keys with the C1 spline.

Browser figures (``--no-browser`` skips them): a private JupyterLab (temporary HOME) runs a
scratch notebook that shows ``wb.editor`` on a 30 fps Bandai standing pose with five keys
(120 frames), in headless Chromium (``/usr/bin/chromium``, SwiftShader WebGL);
``benchmarks/_browser.py`` measures in the page:

- ``slider_redraw_median_ms``, ``slider_redraw_p95_ms``: from the Enter ``keydown`` in the
  right elbow's orientation slider readout (the slider input event) to the first animation
  frame showing a render of a different pose (the render's model-view matrices, no pixel
  readback: see ``benchmarks/_browser.py``), over ``--moves`` moves (default 30) of 10-20
  degrees after one warm-up move; ``slider_moves_pixels_changed`` counts the moves whose
  canvas screenshot (taken after the move settled, outside the timing) differs from the
  one before it;
- ``play_fps``: distinct poses shown per second during Play of a real 30 fps clip (the
  Bandai normal walk) in ``wb.play``, over ``--play-seconds`` (default 4), counted by
  ``tests/browser/measure.py::measure_play_fps`` (a hash of the matrices each render sends
  to the GPU: re-rendering a pose adds nothing); ``editor_play_fps``: canvas changes per
  second during the editor's Play right after the edits (its first ~0.3 s send the edited
  tracks).

Targets (issue 9): median <= 100 ms, p95 <= 200 ms, play >= 25 fps. The machine is shared:
quote medians.

Usage: ``python benchmarks/bench_editor.py [--runs 200] [--moves 30] [--no-browser] [--json]``.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402

TARGETS = {"slider_redraw_median_ms": 100.0, "slider_redraw_p95_ms": 200.0, "play_fps": 25.0}

EDITOR_NOTEBOOK_CELLS = [
    "import workbench as wb\nfrom workbench.notebook import notebook_database\n"
    "from workbench.ops.keyframes import KeyframeSequence\ndb = notebook_database()",
    "PUNCH = 'bandai_ds1/dataset-1_punch_normal_002'\nclip = db.motion(PUNCH)\n"
    "ed = wb.editor(db, KeyframeSequence.standing(db, PUNCH, n_frames=120), 'arms')\n"
    "for key, clip_frame in [(0, 40), (14, 54), (30, 70), (66, 106), (85, 125)]:\n"
    "    if key:\n        ed.add_key(key)\n    ed.set_pose_from(clip, clip_frame)\n"
    "ed.select_key(14)\ned.select_joint('right elbow')\ned",
]


def to_motion_ms(seq: wb.KeyframeSequence, runs: int) -> float:
    seq.to_motion()                                   # warm-up (imports, scipy's first call)
    return 1000.0 * common.median(common.timed(seq.to_motion, collect=False)[1] for _ in range(runs))


def keyframe_figures(runs: int) -> dict[str, float | int]:
    """The key-frame model's figures (``keyframes_to_motion_ms`` and its spline twin)."""
    punch = wb.example_queries()["punch"]
    return {
        "keyframes_to_motion_ms": to_motion_ms(punch, runs),
        "keyframes_to_motion_spline_ms": to_motion_ms(punch.with_interpolation("spline"), runs),
        "keys": punch.n_keys,
        "frames": punch.n_frames,
        "runs": runs,
    }


PLAY_NOTEBOOK_CELL = ("import workbench as wb\nfrom workbench.notebook import notebook_database\n"
                      "walk = notebook_database().motion('bandai_ds1/dataset-1_walk_normal_001')   # 30 fps\n"
                      "assert walk.fps == 30.0\nwb.play(walk)")


def browser_figures(moves: int, play_seconds: float) -> dict[str, float | int]:
    """Slider -> redraw latency and Play frame rate of the editor in headless Chromium."""
    import nbformat
    from _browser import frames_shown_per_s, lab_and_chromium, slider_redraw_ms, watch_canvas
    from browser.lab import changed_pixels, distinct_colors, open_notebook, run_all
    from browser.measure import measure_play_fps

    with lab_and_chromium() as (server, context):
        nb = nbformat.v4.new_notebook()
        nb.cells = [nbformat.v4.new_code_cell(src) for src in EDITOR_NOTEBOOK_CELLS]
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nbformat.write(nb, server.root / "bench_editor.ipynb")
        page = context.new_page()
        page.set_default_timeout(60_000)
        open_notebook(page, server, "bench_editor.ipynb")
        run_all(page, timeout_s=300)
        canvas = page.locator(".wb-editor canvas").first
        canvas.wait_for(state="visible")
        canvas.scroll_into_view_if_needed()
        import io

        from PIL import Image

        deadline = time.monotonic() + 60
        while distinct_colors(Image.open(io.BytesIO(canvas.screenshot()))) < 20 and time.monotonic() < deadline:
            page.wait_for_timeout(200)
        watch_canvas(canvas)
        state = page.locator(".wb-editor .wb-editor-state input")
        slider = page.locator(".wb-editor .wb-editor-angle-2")
        base = json.loads(state.input_value())["angles"][2]

        def shot() -> Image.Image:
            return Image.open(io.BytesIO(canvas.screenshot())).convert("RGB")

        def move(value: float) -> float:
            latency = slider_redraw_ms(page, canvas, slider, value)
            settle = time.monotonic() + 10          # the kernel has the value before the next move
            while abs(json.loads(state.input_value())["angles"][2] - value) > 0.6 and time.monotonic() < settle:
                page.wait_for_timeout(20)
            page.wait_for_timeout(150)
            return latency

        move(base + 5.0)                           # warm-up: the watcher sees a first render
        latencies, pixels_changed = [], 0
        for k in range(moves):
            value = round(base + (10.0 if k % 2 == 0 else -10.0) * (1 + (k % 3) / 2))
            before = shot()
            latencies.append(move(value))
            pixels_changed += changed_pixels(before, shot()) > 20
        page.wait_for_timeout(1000)
        # the editor's Play right after the edits (its first ~0.3 s send the edited tracks)
        editor_play = frames_shown_per_s(page, page.locator(".wb-editor .widget-play button").first, play_seconds)
        page.close()
        # play_fps: a real 30 fps clip in wb.play, distinct poses shown (measure_play_fps)
        nb = nbformat.v4.new_notebook()
        nb.cells = [nbformat.v4.new_code_cell(PLAY_NOTEBOOK_CELL)]
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nbformat.write(nb, server.root / "bench_play.ipynb")
        page = context.new_page()
        page.set_default_timeout(60_000)
        play = measure_play_fps(page, server, "bench_play.ipynb", seconds=play_seconds)
        page.close()
    ms = np.array([x for x in latencies if np.isfinite(x)])
    return {
        "slider_redraw_median_ms": float(np.median(ms)) if ms.size else float("nan"),
        "slider_redraw_p95_ms": float(np.percentile(ms, 95)) if ms.size else float("nan"),
        "slider_moves": len(latencies),
        "slider_moves_without_redraw": int(len(latencies) - ms.size),
        "slider_moves_pixels_changed": int(pixels_changed),
        "play_fps": float(play["fps"]),
        "play_frames_shown": int(play["frames"]),
        "play_seconds": float(play["seconds"]),
        "play_renders_per_s": float(play["renders_per_s"]),
        "editor_play_fps": float(editor_play["fps"]),
        "clip_fps": 30.0,
    }


def main() -> None:
    parser = common.base_parser(__doc__.splitlines()[0], runs=200)
    parser.add_argument("--moves", type=int, default=30, help="slider moves timed in Chromium (default 30)")
    parser.add_argument("--play-seconds", type=float, default=4.0, help="seconds of Play counted (default 4)")
    parser.add_argument("--no-browser", action="store_true", help="only the key-frame model's figures")
    args = parser.parse_args()
    figures: dict[str, float | int] = keyframe_figures(args.runs)
    if not args.no_browser:
        figures.update(browser_figures(args.moves, args.play_seconds))
        figures.update({f"target_{k}": v for k, v in TARGETS.items()})
    common.print_table(["figure", "value"], [[k, v] for k, v in figures.items()],
                       title="key-frame editor: Fig. 21 punch interpolation"
                             + ("" if args.no_browser else "; the editor widget in headless Chromium"))
    if args.json:
        common.emit_json(figures)


if __name__ == "__main__":
    main()
