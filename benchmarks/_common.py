"""Shared helpers for the benchmarks: paths, timing, interleaved runs, tables, the --json line.

Every benchmark prints a readable table and, with ``--json``, ends with exactly one line
holding a JSON object of its figures (so CI can ``tail -n 1``). Timings are wall-clock
seconds from :func:`time.perf_counter`; the machine is shared, so benchmarks report
medians of several runs, and runs of competing implementations are interleaved so that a
burst of load from elsewhere hits all of them alike.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

REPO_ROOT = Path(__file__).resolve().parents[1]


def mocap_root() -> Path:
    """``../shared/mocap`` beside the repository (the real data; never copied into the repo)."""
    return REPO_ROOT.parent / "shared" / "mocap"


def ensure_repo_on_path() -> None:
    """Make ``import workbench`` pick up this checkout even when the package is not installed."""
    root = str(REPO_ROOT)
    if root not in sys.path:
        sys.path.insert(0, root)


def base_parser(description: str, runs: int = 5) -> argparse.ArgumentParser:
    """An argument parser with the options every benchmark shares: ``--runs`` and ``--json``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--runs", type=int, default=runs,
                        help=f"timed runs per measurement; medians are reported (default {runs})")
    parser.add_argument("--json", action="store_true",
                        help="end the output with one JSON line of the figures")
    return parser


def timed(fn: Callable[[], T], collect: bool = True) -> tuple[T, float]:
    """Call ``fn()`` once; return ``(its result, wall seconds)``.

    A garbage collection runs first (untimed; skip it with ``collect=False`` when timing
    many small calls, where it would dominate the run time) and the collector is paused
    during the call, so one implementation does not pay for another's garbage.
    """
    if collect:
        gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        result = fn()
        seconds = time.perf_counter() - start
    finally:
        if enabled:
            gc.enable()
    return result, seconds


def median(values: Iterable[float]) -> float:
    """Median of the values (``nan`` for none)."""
    values = list(values)
    return statistics.median(values) if values else math.nan


def interleaved(cases: Mapping[str, Callable[[], Mapping[str, float]]], runs: int,
                progress: bool = False) -> dict[str, dict[str, list[float]]]:
    """Run every case once per round, ``runs`` rounds, in the given order each round.

    Each case measures its own phases and returns ``{phase: seconds}`` (e.g. ``{"parse":
    0.08, "fk": 0.04}``). Returns ``{case: {phase: [seconds per round]}}``.
    """
    out: dict[str, dict[str, list[float]]] = {name: {} for name in cases}
    for round_ in range(runs):
        for name, case in cases.items():
            for phase, seconds in case().items():
                out[name].setdefault(phase, []).append(seconds)
        if progress:
            print(f"  run {round_ + 1}/{runs} done", file=sys.stderr, flush=True)
    return out


def rate(count: float, seconds: float) -> float:
    """``count / seconds`` (``nan`` when no time was measured)."""
    return count / seconds if seconds > 0 else math.nan


def ratio(a: float, b: float) -> float:
    """``a / b`` (``nan`` when ``b`` is 0 or nan)."""
    return a / b if b and not math.isnan(b) else math.nan


def fmt_num(x: Any, digits: int = 3) -> str:
    """Human formatting: thousands separators for big numbers, ``digits`` significant otherwise."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return f"{x:,}"
    if math.isnan(x):
        return "n/a"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e15):
        return f"{x:.{digits - 1}e}"
    if abs(x) >= 10 ** digits:
        return f"{x:,.0f}"
    return f"{x:#.{digits}g}".rstrip(".")


def print_table(headers: Sequence[str], rows: Sequence[Sequence[Any]], title: str | None = None,
                file=None) -> None:
    """Print a plain-text table: first column left-aligned, the others right-aligned."""
    file = file or sys.stdout
    cells = [[fmt_num(c) for c in row] for row in rows]
    widths = [max(len(str(h)), *(len(r[i]) for r in cells)) if cells else len(str(h))
              for i, h in enumerate(headers)]

    def line(values: Sequence[str]) -> str:
        return "  ".join(v.ljust(w) if i == 0 else v.rjust(w)
                         for i, (v, w) in enumerate(zip(values, widths)))

    if title:
        print(title, file=file)
    print(line([str(h) for h in headers]), file=file)
    print("  ".join("-" * w for w in widths), file=file)
    for row in cells:
        print(line(row), file=file)
    file.flush()


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if hasattr(x, "item"):          # numpy scalars
        return _json_safe(x.item())
    return x


def emit_json(figures: Mapping[str, Any]) -> None:
    """Print ``figures`` as one JSON line (non-finite numbers become ``null``); call it last."""
    sys.stdout.flush()
    print(json.dumps(_json_safe(dict(figures)), sort_keys=False), flush=True)


def random_excerpt(db: Any, name: str, rng: Any) -> tuple[str, int, int]:
    """A random query excerpt for feature set ``name``: 3-8 consecutive fuzzy (transition-
    smoothed) segments of a random clip that has that many; ``(clip id, first, last native
    frame)``. Draws, in this order: the segment count, the clip, the first segment."""
    from workbench.features.registry import feature_set
    from workbench.retrieval.query import FUZZY_MIN_FRAMES, smooth_segments

    fs = feature_set(name)
    table = smooth_segments(db.segments(name), fs.features, fs.cardinalities, FUZZY_MIN_FRAMES)
    per_clip = table.groupby("clip_id", sort=False).size()
    n = int(rng.integers(3, 9))
    clip = str(rng.choice(per_clip.index[per_clip.to_numpy() >= n]))
    rows = table[table["clip_id"] == clip]
    k = int(rng.integers(0, len(rows) - n + 1))
    return clip, int(rows["start_frame_native"].iloc[k]), int(rows["end_frame_native"].iloc[k + n - 1])


def corpus_database(db_dir: str | None, tmp: Path) -> Any:
    """The database in ``db_dir`` (``--db``), or the shared corpus built into ``tmp`` now
    (its build time and report printed to stderr)."""
    import workbench as wb

    if db_dir:
        return wb.open_database(db_dir)
    root = tmp / "corpus_db"
    report, seconds = timed(lambda: wb.build_database(mocap_root(), root, progress=False))
    print(f"corpus database built in {seconds:.1f} s: {report.summary()}", file=sys.stderr)
    return wb.open_database(root)
