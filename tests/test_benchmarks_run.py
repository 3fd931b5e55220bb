"""The benchmarks still run (tiny sizes): a stale import or name in one fails here, not on the
day someone measures. Their figures are not checked -- timings belong to the benchmarks."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.realdata


def run_benchmark(name: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / name), "--json", *args],
                          capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert len(lines) > 2, proc.stdout                  # a readable table before the JSON line
    return json.loads(lines[-1])


def test_bench_build_runs() -> None:
    figures = run_benchmark("bench_build.py", "--runs", "1", "--cold-runs", "1", "--load-runs", "1")
    assert {"cold_build_s", "incremental_build_s", "load_s", "files_read_cold",
            "files_read_incremental"} <= set(figures)
    stages = ["plan", "read", "cache", "tables", "merge"]
    assert list(figures["cold_stage_s"]) == list(figures["incremental_stage_s"]) == stages
    assert figures["cold_stage_s"]["read"] > 0 and figures["incremental_stage_s"]["read"] == 0


def test_bench_retrieval_runs(corpus_build) -> None:
    figures = run_benchmark("bench_retrieval.py", "--db", str(corpus_build[0]), "--frames", "30000",
                            "--queries", "5", "--dtw-queries", "2", "--dtw-synthetic-queries", "1",
                            "--per-clip-frames", "3000")
    assert {"query_median_ms", "speedup_vs_dtw", "feature_fps_table1"} <= set(figures)


def test_bench_rank_runs(corpus_build) -> None:
    figures = run_benchmark("bench_rank.py", "--db", str(corpus_build[0]), "--runs", "1", "--random", "1")
    assert {"speedup_ranked_vs_dtw", "speedup_ranked_vs_dtw_walk", "walk_ranked_ms", "walk_dtw_ms",
            "walk_ranked_p10", "walk_unranked_p10"} <= set(figures)


def test_bench_quality_runs(corpus_build) -> None:
    figures = run_benchmark("bench_quality.py", "--db", str(corpus_build[0]), "--runs", "1", "--only", "walk")
    assert set(figures) >= {"relational_thesis", "relational_extended", "dtw", "ranked", "speedup_ranked_vs_dtw",
                            "speedup_ranked_vs_dtw_steady"}
    assert {"precision_at_10", "clip_precision", "query_ms", "query_steady_ms"} <= set(figures["ranked"])
    assert 0 < figures["ranked"]["query_steady_ms"] < figures["dtw"]["query_steady_ms"]


def test_bench_assembly_runs(corpus_build) -> None:
    figures = run_benchmark("bench_assembly.py", "--db", str(corpus_build[0]), "--runs", "1")
    assert {"assemblies_per_s", "pairs", "median_ms_per_assembly"} <= set(figures)


def test_bench_editor_runs() -> None:
    figures = run_benchmark("bench_editor.py", "--runs", "3", "--no-browser")
    assert {"keyframes_to_motion_ms", "keyframes_to_motion_spline_ms"} <= set(figures)


@pytest.mark.browser
def test_bench_editor_browser_figures_run() -> None:
    # JupyterLab + Chromium + a notebook run: about 1-2 min, so a browser test
    from _mocap import require

    require(None if Path("/usr/bin/chromium").exists() else "/usr/bin/chromium not found", "browser bench: ")
    figures = run_benchmark("bench_editor.py", "--runs", "3", "--moves", "3", "--play-seconds", "1")
    assert {"slider_redraw_median_ms", "slider_redraw_p95_ms", "play_fps", "keyframes_to_motion_ms"} <= set(figures)
    assert figures["slider_moves"] == 3
    # every timed move was seen as a new render and changed the canvas pixels
    assert figures["slider_moves_without_redraw"] == 0 and figures["slider_moves_pixels_changed"] == 3


def test_bench_scale_runs(tmp_path) -> None:
    figures = run_benchmark("bench_scale.py", "--frames", "3000", "--queries", "5", "--tmp", str(tmp_path))
    assert {"frames", "build_s_inprocess", "build_s_dask", "peak_rss_mb", "query_median_ms"} <= set(figures)
    assert figures["frames"] >= 3000 and figures["same_database"] is True
    assert list(tmp_path.iterdir()) == []          # the corpora and databases are removed
