"""Database build and load speed on the whole shared corpus (``../shared/mocap``).

Three figures, each measured in this process with :func:`workbench.build_database` /
:func:`workbench.open_database` (no interpreter start-up, no progress bar):

* cold build: a fresh database folder, every file parsed, canonical positions and the
  retrieval tables computed (median of ``--cold-runs``, default 1: it takes seconds);
* incremental build: the same folder again with nothing changed, so every file is only
  hashed and taken from the cache (median of ``--runs``);
* load: ``open_database`` of the built folder, i.e. reading the clips table and mapping the
  canonical positions (median of ``--load-runs``, default 5).

The database folders live in a temporary directory that is deleted afterwards.

A second table splits the cold and the incremental build by stage (the builds' own
:attr:`workbench.database.build.BuildReport.stage_seconds`, medians over the runs): ``read`` is the
parsing and canonical positions the small-files reader speeds up, the other stages what a
build does besides (hashing and cache entries, features and indexes, the merge), so a
change to the reader shows in the build as much as its share allows.

Usage: ``python benchmarks/bench_build.py [--runs 3] [--cold-runs 1] [--load-runs 5] [--json]``.
With ``--json`` the output ends with one line: ``cold_build_s``, ``incremental_build_s``,
``load_s``, ``clips``, ``analysis_frames`` (and ``files_read_cold``, ``files_read_incremental``,
and ``cold_stage_s`` / ``incremental_stage_s``: seconds by stage, median over the runs).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402
from workbench.database.build import BUILD_STAGES, BuildReport  # noqa: E402


def stage_medians(reports: list[BuildReport]) -> dict[str, float]:
    """Median seconds of each build stage over ``reports``."""
    return {name: round(common.median([r.stage_seconds[name] for r in reports]), 3) for name in BUILD_STAGES}


def main(argv: list[str] | None = None) -> int:
    parser = common.base_parser(__doc__.splitlines()[0], runs=3)
    parser.add_argument("--cold-runs", type=int, default=1, help="cold builds, each into a fresh folder (default 1)")
    parser.add_argument("--load-runs", type=int, default=5, help="open_database calls (default 5)")
    parser.add_argument("--data", type=Path, default=common.mocap_root(),
                        help="data folder (default ../shared/mocap beside the repo)")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        parser.error(f"data folder not found: {args.data}")

    with tempfile.TemporaryDirectory(prefix="bench_build_") as tmp:
        cold, reports = [], []
        for i in range(max(args.cold_runs, 1)):
            db_dir = Path(tmp) / f"db{i}"
            report, seconds = common.timed(lambda: wb.build_database(args.data, db_dir, progress=False))  # noqa: B023 - called within this iteration
            cold.append(seconds)
            reports.append(report)
        cold_report = reports[-1]
        incremental, inc_reports = [], []
        for _ in range(max(args.runs, 1)):
            report, seconds = common.timed(lambda: wb.build_database(args.data, db_dir, progress=False))
            incremental.append(seconds)
            inc_reports.append(report)
        load = []
        for _ in range(max(args.load_runs, 1)):
            db, seconds = common.timed(lambda: wb.open_database(db_dir))
            load.append(seconds)

    figures = {
        "cold_build_s": round(common.median(cold), 3),
        "incremental_build_s": round(common.median(incremental), 3),
        "load_s": round(common.median(load), 4),
        "clips": cold_report.clips,
        "analysis_frames": cold_report.analysis_frames,
        "files_read_cold": len(cold_report.built),
        "files_read_incremental": max(len(r.built) for r in inc_reports),
        "cold_stage_s": stage_medians(reports),
        "incremental_stage_s": stage_medians(inc_reports),
    }
    skipped = len(cold_report.skipped)
    rows = [
        [
            "cold build (fresh folder)",
            len(cold),
            figures["cold_build_s"],
            min(cold),
            figures["files_read_cold"],
            common.rate(cold_report.clips, figures["cold_build_s"]),
        ],
        [
            "incremental build (no change)",
            len(incremental),
            figures["incremental_build_s"],
            min(incremental),
            figures["files_read_incremental"],
            common.rate(cold_report.clips, figures["incremental_build_s"]),
        ],
        [
            "open_database",
            len(load),
            figures["load_s"],
            min(load),
            0,
            common.rate(db.clips.shape[0], figures["load_s"]),
        ],
    ]
    common.print_table(["step", "runs", "median s", "min s", "files parsed", "clips/s"], rows,
                       title=f"database build on {args.data}: {cold_report.clips} clips, "
                             f"{cold_report.analysis_frames:,} analysis frames, {skipped} skipped")
    stage_rows = []
    for label, key, build_s in (("cold build", "cold_stage_s", figures["cold_build_s"]),
                                ("incremental build", "incremental_stage_s", figures["incremental_build_s"])):
        stages = figures[key]
        stage_rows.append([label, *(stages[name] for name in BUILD_STAGES), round(sum(stages.values()), 3),
                           build_s, f"{100 * stages['read'] / max(build_s, 1e-9):.0f} %"])
    common.print_table(["build", *(f"{name} s" for name in BUILD_STAGES), "sum s", "build s", "read share"],
                       stage_rows, title="where a build's time goes (median seconds by stage)")
    if args.json:
        common.emit_json(figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
