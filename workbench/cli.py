"""The ``workbench`` command: fetch data, build the database, look at it, search it, export clips,
rater-study tables.

Every command has ``--help``; an error prints one line ``workbench: error: ...`` and exits 1
(2 for a usage error).
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import FetchError


def _cmd_build(args: argparse.Namespace) -> int:
    from .database.build import build_database

    report = build_database(args.data, args.db, manifest=args.manifest, progress=not args.quiet,
                            scheduler=args.scheduler)
    where = "" if report.scheduler == "in-process" else f" on {report.scheduler}"
    print(f"built {report.summary()}, {report.partitions} partitions{where}")
    for s in report.skipped[:20]:
        print(f"  skipped {s['file']}: {s['reason']}")
    if len(report.skipped) > 20:
        print(f"  ... and {len(report.skipped) - 20} more (see the report)")
    if report.missing:
        shown = ", ".join(report.missing[:3]) + (" ..." if len(report.missing) > 3 else "")
        print(f"  {len(report.missing)} files of the manifest are not in {args.data} (partial fetch?): {shown}")
    print(f"  time by stage: {report.stages()}")
    if args.report:
        from .durable import atomic_write_text

        out = Path(args.report)
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, json.dumps(report.to_json(), indent=1))
        print(f"report: {out}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    import pandas as pd

    from .database import open_database

    db = open_database(args.db)
    print(db)
    c = db.clips
    print(f"{len(c)} clips, {c['frames'].sum()} frames, {c['duration_s'].sum() / 60:.1f} min, "
          f"{c['source'].nunique()} sources")
    with pd.option_context("display.width", 120, "display.max_rows", 100):
        print("\nclips per source:")
        print(
            c.groupby("source")
            .agg(
                clips=("clip_id", "size"),
                minutes=("duration_s", lambda s: round(s.sum() / 60, 1)),
                fps=("fps", lambda s: "/".join(f"{v:g}" for v in sorted(s.unique()))),
            )
            .to_string()
        )
        print("\nclasses: this database beside the thesis's Table 2 (motions per class)")
        print(db.class_table().to_string())
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from .database import open_database

    db = open_database(args.db)
    row = db.clip(args.clip)
    m = db.motion(args.clip)
    sk = m.skeleton
    for key in ("clip_id", "source", "path", "action_class", "content", "style", "side", "subject", "licence"):
        value = row[key]
        print(f"{key:13s} {'-' if value is None or value != value else value}")   # NaN: no label
    print(f"{'frames':13s} {m.n_frames} at {m.fps:g} fps ({m.duration_s:.2f} s)")
    print(f"{'joints':13s} {m.n_joints}, {sk.n_channels} channels")
    for j, name in enumerate(sk.joint_names):
        parent = sk.joint_names[sk.parents[j]] if sk.parents[j] >= 0 else "-"
        print(f"  {j:3d} {name:22s} parent {parent:22s} {' '.join(sk.channels[j])}")
    return 0


def _cmd_fetch(args: argparse.Namespace) -> int:
    # workbench.fetch.main_fetch reports its own errors as "error: ..."; here they go through
    # main() so every subcommand fails the same way ("workbench: error: ..." and exit 1).
    from .database.fetch import default_data_dir, fetch
    from .io.manifest import default_manifest_path, load_manifest

    manifest = load_manifest(args.manifest or default_manifest_path())
    report = fetch(manifest, args.dest or default_data_dir(), from_dir=args.from_dir,
                   source=args.source, progress=not args.quiet)
    if args.quiet:
        print(report.summary_line())
    if not report.ok:
        bad = report.failures
        raise FetchError(f"{len(bad)} file(s) not fetched, first {bad[0].path}: {bad[0].status.value}"
                         + (f" ({bad[0].detail})" if bad[0].detail else ""))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .database import open_database
    from .io import save_bvh

    db = open_database(args.db)
    m = db.motion(args.clip)
    save_bvh(m, args.out)
    print(f"wrote {args.out}: {m.n_frames} frames, {m.n_joints} joints at {m.fps:g} fps")
    return 0


def _frame_range(text: str) -> tuple[int | None, int | None]:
    """``A:B`` (native frames, inclusive; either side may be empty: the first / last frame)."""
    first, sep, last = (part.strip() for part in text.partition(":"))
    if sep and all(not part or part.lstrip("-").isdigit() for part in (first, last)):
        return (int(first) if first else None, int(last) if last else None)
    raise argparse.ArgumentTypeError(f"invalid frames {text!r}: expected A:B, native frames, inclusive "
                                     "(e.g. 3:51; 40: means frame 40 to the end)")


#: Columns of the printed hit table (the CSV and JSON outputs keep every column).
_SHOWN_COLUMNS = ["clip_id", "action_class", "style", "start_frame", "end_frame", "duration_s", "score", "n_merged",
                  "group"]


def _search_query(args: argparse.Namespace, db):
    """The query of ``workbench search``: an excerpt of a database clip, or of a motion file."""
    from .core.geometry import excerpt_bounds
    from .errors import MissingPathError
    from .retrieval.query import query_from_motion

    start, end = args.frames if args.frames else (None, None)
    source = args.query
    if Path(source).suffix.lower() in (".bvh", ".amc"):
        from .io import load_motion

        path = Path(source)
        if not path.is_file():
            raise MissingPathError(f"query file {source} does not exist")
        motion = load_motion(path)
        first, last = excerpt_bounds(start, end, motion.n_frames, what=f"query file {source}")
        query = query_from_motion(motion, args.features, start_frame=first, end_frame=last,
                                  analysis_fps=db.analysis_fps)
        if start is None and end is None:
            return query, f"{source} ({motion.n_frames} frames)"
        return query, f"{source} frames {first}..{last} (of {motion.n_frames})"
    q = db.query_from_clip(source, args.features, start, end)
    return q, q.description


def _cmd_search(args: argparse.Namespace) -> int:
    import math

    import pandas as pd

    from .database import open_database
    from .database.export import export_hits

    db = open_database(args.db)
    query, what = _search_query(args, db)
    exclude = None if args.keep_own else True
    hits = db.search(query, rank="dtw" if args.rank else None, one_per_clip=args.one_per_clip,
                     overlaps=args.overlaps, max_hits=args.top, exclude_clip=exclude)
    total = "" if args.top is None else f" (first {args.top})"
    print(f"{len(hits)} hits{total} in {hits['clip_id'].nunique()} clips: {what}, set {args.features!r}"
          + (", ranked by DTW score (femur units per query frame; lower is closer)" if args.rank else ""))
    if len(hits):
        shown = hits[[c for c in _SHOWN_COLUMNS if c in hits.columns]]
        with pd.option_context("display.width", 160, "display.max_rows", None, "display.max_colwidth", 60):
            print(shown.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.csv:
        print(f"csv: {export_hits(hits, args.csv)}")
    if args.bvh:
        paths = db.export_hits_bvh(hits, args.bvh)
        print(f"bvh: {len(paths)} excerpts in {args.bvh}")
    if args.json:
        records = hits.astype(object).where(hits.notna(), None).to_dict(orient="records")
        for r in records:   # JSON has no inf
            for k, v in r.items():
                if isinstance(v, float) and not math.isfinite(v):
                    r[k] = None
        print(json.dumps({"query": what, "feature_set": args.features, "ranked": bool(args.rank),
                          "n_hits": len(hits), "hits": records}, default=str))
    return 0


def _cmd_study_replay(args: argparse.Namespace) -> int:
    from .eval.study import replay, replay_summary, sample_size_text

    tables = replay()
    for t in tables:
        print(t.to_text())
        print()
    print(sample_size_text(tables))
    if args.json:
        summary = replay_summary(tables)
        print(json.dumps({k: summary[k] for k in ("flagged", "availability", "availability_printed",
                                                  "availability_flagged", "tables")}))
    return 0


def _cmd_study_tables(args: argparse.Namespace) -> int:
    from .errors import MissingPathError
    from .eval.rating import final_marks
    from .eval.study import kappa_table, study_tables

    if not Path(args.ratings).is_file():
        raise MissingPathError(f"ratings file {args.ratings} does not exist")
    marks = final_marks(args.ratings, args.study)
    if marks.empty:
        print(f"{args.ratings}: no marks yet")
    out = []
    for study, part in marks.groupby("study", sort=False):
        print(f"study {study}: {len(part)} marks by {part['rater'].nunique()} rater(s)")
        for t in study_tables(part):
            print(t.to_text())
            print()
            out.append({"study": study, **t.to_json()})
        kappa = kappa_table(part, args.auto) if (part["rater"] == args.auto).any() else None
        if kappa is not None and len(kappa):
            print(f"Cohen's kappa of rater {args.auto!r} against each rater:")
            print(kappa.to_string(index=False))
    if args.json:
        print(json.dumps({"tables": out, "availability": {f"{o['study']}/{o['table']}": o["availability"]
                                                            for o in out}}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="workbench", description="Motion Workbench: partial-figure motion retrieval and assembly."
    )
    from . import __version__

    p.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    data = sub.add_parser("data", help="fetch the motion data named in data_manifest.yaml")
    data_sub = data.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")
    from .database.fetch import add_fetch_arguments

    f = data_sub.add_parser("fetch", help="copy from a local mirror (--from) or download, verifying sha256",
                            description="Fetch every file of data_manifest.yaml into --dest, verifying sha256. "
                                        "With --from DIR, copy from a local mirror laid out like shared/mocap; "
                                        "a second run does nothing.")
    add_fetch_arguments(f)
    f.set_defaults(func=_cmd_fetch)

    b = sub.add_parser("build", help="build or update the motion database from a data folder",
                       description="Read every motion file in --data into the database folder --db. "
                                   "Unchanged files are not re-read; unreadable ones are skipped and reported.")
    b.add_argument("--data", required=True, metavar="DIR", help="data folder (from `workbench data fetch`)")
    b.add_argument("--db", required=True, metavar="DIR", help="database folder")
    b.add_argument("--report", metavar="FILE.json", help="also write the build report here")
    b.add_argument("--manifest", metavar="FILE", help="manifest (default: DATA/data_manifest.yaml or the project's)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.add_argument("--scheduler", metavar="ADDRESS|local[:N]", default=None,
                   help="run the build's partition tasks on Dask: a scheduler's address (tcp://HOST:8786; its "
                        "workers must see --data and --db at the same paths) or local[:N] for a local cluster "
                        "of N worker processes; default: in this process")
    b.set_defaults(func=_cmd_build)

    i = sub.add_parser("info", help="summary and class table beside the thesis's Table 2")
    i.add_argument("--db", required=True, metavar="DIR")
    i.set_defaults(func=_cmd_info)

    s = sub.add_parser("show", help="header facts of one clip")
    s.add_argument("--db", required=True, metavar="DIR")
    s.add_argument("clip", metavar="CLIP_ID")
    s.set_defaults(func=_cmd_show)

    q = sub.add_parser("search", help="search the database with an excerpt of a clip or a BVH file",
                       description="Relational search (the hits table of db.search) with a query cut from a "
                                   "database clip (CLIP_ID --frames A:B) or read from a motion file (FILE.bvh / "
                                   "FILE.amc). The query's own clip is left out unless --keep-own.")
    q.add_argument("--db", required=True, metavar="DIR", help="database folder")
    q.add_argument("query", metavar="CLIP_ID|FILE.bvh", help="a clip id of the database, or a motion file")
    q.add_argument("--frames", type=_frame_range, metavar="A:B",
                   help="native frames A..B of the clip or file, inclusive (default: all)")
    q.add_argument("--features", default="legs", metavar="SET", help="feature set (default: legs)")
    q.add_argument("--rank", action="store_true", help="rank the hits by DTW score, best first (column score)")
    q.add_argument("--top", type=int, metavar="N", help="only the first N hits (with --rank: the best N)")
    q.add_argument("--one-per-clip", action="store_true", help="one hit per clip (the best-scored with --rank)")
    q.add_argument("--overlaps", choices=["keep", "merge", "group"], default="keep",
                   help="overlapping hits of one clip: kept (default), merged into one row, or numbered by group")
    q.add_argument("--keep-own", action="store_true", help="keep hits in the query's own clip")
    q.add_argument("--csv", metavar="FILE.csv", help="also write the hits table (every column) as CSV")
    q.add_argument("--bvh", metavar="DIR", help="also write each hit as a BVH excerpt into DIR")
    q.add_argument("--json", action="store_true", help="end with one JSON line (query, n_hits, hits)")
    q.set_defaults(func=_cmd_search)

    e = sub.add_parser("export", help="write one clip as BVH")
    e.add_argument("--db", required=True, metavar="DIR")
    e.add_argument("clip", metavar="CLIP_ID")
    e.add_argument("out", metavar="OUT.bvh")
    e.set_defaults(func=_cmd_export)

    st = sub.add_parser("study", help="rater studies: the thesis's Tables 3 and 4, a new study's tables")
    st_sub = st.add_subparsers(dest="study_command", required=True, metavar="SUBCOMMAND")
    r = st_sub.add_parser("replay", help="recompute the thesis's Tables 3 and 4 from their counts",
                          description="Print Tables 3 and 4 (section 4.2) recomputed from the thesis's counts "
                                      "beside the printed values, with Wilson intervals; flag printed averages "
                                      "that are not the recomputed ones rounded half up.")
    r.add_argument("--json", action="store_true", help="end with one JSON line (flagged, availability, tables)")
    r.set_defaults(func=_cmd_study_replay)
    t = st_sub.add_parser("tables", help="a new study's tables from its ratings file",
                          description="Print the tables of the marks in RATINGS (a ratings log written by "
                                      "rater sessions) in the replay's layout, and Cohen's kappa of the automatic "
                                      "rater against each rater when it rated too.")
    t.add_argument("ratings", metavar="RATINGS", help="the ratings file (JSON lines)")
    t.add_argument("--study", help="only this study (default: every study in the file)")
    t.add_argument("--auto", default="auto", help="name of the automatic rater (default: auto)")
    t.add_argument("--json", action="store_true", help="end with one JSON line (tables, availability)")
    t.set_defaults(func=_cmd_study_tables)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = None
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        # a build writes its generation atomically: nothing half-done is live
        intact = " (the previous database is intact)" if getattr(args, "command", None) == "build" else ""
        print(f"workbench: interrupted{intact}", file=sys.stderr)
        return 130
    except Exception as exc:   # one clear line, not a traceback
        text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        msg = str(text).strip().splitlines()[0] if str(text).strip() else type(exc).__name__
        print(f"workbench: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
