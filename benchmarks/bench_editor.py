"""Key-frame editor figures: interpolating the thesis's punch query to a motion.

``keyframes_to_motion_ms``: the shipped Fig. 21 punch (``wb.example_queries()["punch"]``: five
key poses, 120 frames, 22 joints, slerp) through :meth:`KeyframeSequence.to_motion`, median
over ``--runs`` calls (each call is what the editor does on every slider move before drawing);
``keyframes_to_motion_spline_ms`` the same keys with the C1 spline.

Figures are collected in one dict and printed as one table; with ``--json`` the output ends
with one JSON line of them. (The browser figures of the editor widget join this dict.)

Usage: ``python benchmarks/bench_editor.py [--runs 200] [--json]``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402


def to_motion_ms(seq: wb.KeyframeSequence, runs: int) -> float:
    seq.to_motion()                                   # warm-up (imports, scipy's first call)
    return 1000.0 * common.median(common.timed(seq.to_motion, collect=False)[1] for _ in range(runs))


def main() -> None:
    parser = common.base_parser(__doc__.splitlines()[0], runs=200)
    args = parser.parse_args()
    punch = wb.example_queries()["punch"]
    figures: dict[str, float | int] = {
        "keyframes_to_motion_ms": to_motion_ms(punch, args.runs),
        "keyframes_to_motion_spline_ms": to_motion_ms(punch.with_interpolation("spline"), args.runs),
        "keys": punch.n_keys,
        "frames": punch.n_frames,
        "runs": args.runs,
    }
    common.print_table(["figure", "value"], [[k, v] for k, v in figures.items()],
                       title=f"key-frame editor: the Fig. 21 punch ({punch.n_keys} keys, {punch.n_frames} frames, "
                             f"{punch.skeleton.n_joints} joints), median of {args.runs} runs")
    if args.json:
        common.emit_json(figures)


if __name__ == "__main__":
    main()
