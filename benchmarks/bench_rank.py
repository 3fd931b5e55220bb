"""Ranked search speed and effect: ``db.search(q, rank="dtw")`` against subsequence DTW.

On the corpus database, for the two README queries -- the Bandai walk (``legs``, native
frames 3-51) and the Bandai punch (``arms``, 40-120), own clip excluded -- and
``--random`` random clip excerpts (3-8 fuzzy segments, legs and arms alternately, with at
least one hit), each round times, interleaved:

* ``db.search(q)`` (the relational hits table, unranked);
* ``db.search(q, rank="dtw")`` (the same hits plus their scores, sorted; default step 4);
* the same at the full analysis rate (``rank_step=1``), for reference;
* :func:`workbench.eval.dtw.dtw_search_database` on the same excerpt (every clip, full rate).

Trajectories and indexes are built before timing (both sides cache them). Reported: medians
(ms), ``speedup_ranked_vs_dtw`` (median DTW time / median ranked time, per query, then the
median over the queries), and the ranking's effect on the walk query: the share of walks
(``action_class == "walk"``) among the first 10 / 20 hits, ranked and unranked.

Usage: ``python benchmarks/bench_rank.py [--runs 15] [--random 6] [--db DB] [--json]``.
Without ``--db`` the corpus database is built in a temporary folder from ``../shared/mocap``.
Target: ranked search >= 100x faster than DTW on the walk query.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402
from workbench.eval.dtw import dtw_search_database  # noqa: E402

TARGET_SPEEDUP = 100.0
FIXED = {"walk": ("bandai_ds1/dataset-1_walk_normal_001", "legs", 3, 51),
         "punch": ("bandai_ds1/dataset-1_punch_normal_002", "arms", 40, 120)}


def random_excerpts(db: wb.MotionDatabase, count: int, rng: np.random.Generator) -> dict[str, tuple]:
    """Excerpts of 3-8 fuzzy segments from random clips (legs and arms alternately) that have
    at least one hit outside their own clip (a query without hits has nothing to rank)."""
    out: dict[str, tuple] = {}
    tries = 0
    while len(out) < count and tries < 20 * max(count, 1):     # loop over queries: a few
        tries += 1
        name = ("legs", "arms")[len(out) % 2]
        clip, a, b = common.random_excerpt(db, name, rng)
        if len(db.search(db.query_from_clip(clip, name, a, b), exclude_clip=True)):
            out[f"random{len(out)}"] = (clip, name, a, b)
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = common.base_parser(__doc__.splitlines()[0], runs=15)
    parser.add_argument("--random", type=int, default=6, help="random clip excerpts besides walk and punch")
    parser.add_argument("--db", default=None, help="an existing database of the shared corpus (default: build one)")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        db = common.corpus_database(args.db, Path(tmp))
        excerpts = {**FIXED, **random_excerpts(db, args.random, rng)}
        queries = {k: db.query_from_clip(clip, name, a, b) for k, (clip, name, a, b) in excerpts.items()}
        for key, (clip, name, a, b) in excerpts.items():   # warm: indexes, trajectories, hit mappers
            db.search(queries[key], rank="dtw", exclude_clip=True)
            dtw_search_database(db, clip, name, a, b)

        def case(key: str):
            clip, name, a, b = excerpts[key]
            q = queries[key]

            def run() -> dict[str, float]:
                out = {}
                _, out["plain"] = common.timed(lambda: db.search(q, exclude_clip=True), collect=False)
                _, out["ranked"] = common.timed(lambda: db.search(q, rank="dtw", exclude_clip=True), collect=False)
                _, out["ranked_full_rate"] = common.timed(
                    lambda: db.search(q, rank="dtw", exclude_clip=True, rank_step=1), collect=False)
                _, out["dtw"] = common.timed(lambda: dtw_search_database(db, clip, name, a, b))
                return out
            return run

        times = common.interleaved({k: case(k) for k in excerpts}, args.runs)
        med = {k: {phase: common.median(v) * 1e3 for phase, v in t.items()} for k, t in times.items()}
        hits = {k: len(db.search(queries[k], exclude_clip=True)) for k in excerpts}
        walk_q = queries["walk"]
        plain = db.search(walk_q, exclude_clip=True)
        ranked = db.search(walk_q, rank="dtw", exclude_clip=True)
        precision = {f"walk_{kind}_p{n}": float((table.head(n)["action_class"] == "walk").mean())
                     for kind, table in (("unranked", plain), ("ranked", ranked)) for n in (10, 20)}

    speedups = {k: common.ratio(m["dtw"], m["ranked"]) for k, m in med.items()}
    rows = [[k, hits[k], m["plain"], m["ranked"], m["ranked_full_rate"], m["dtw"], speedups[k]]
            for k, m in med.items()]
    common.print_table(["query", "hits", "unranked ms", "ranked ms", "ranked step 1 ms", "DTW ms", "DTW / ranked"],
                       rows, title=f"ranked search vs subsequence DTW, medians of {args.runs} interleaved runs")
    common.print_table(["walk query: walks among the first n hits", "unranked", "ranked"],
                       [[f"n = {n}", precision[f"walk_unranked_p{n}"], precision[f"walk_ranked_p{n}"]]
                        for n in (10, 20)])
    figures = {
        "walk_ranked_ms": med["walk"]["ranked"], "walk_unranked_ms": med["walk"]["plain"],
        "walk_ranked_full_rate_ms": med["walk"]["ranked_full_rate"], "walk_dtw_ms": med["walk"]["dtw"],
        "punch_ranked_ms": med["punch"]["ranked"], "punch_dtw_ms": med["punch"]["dtw"],
        "speedup_ranked_vs_dtw_walk": speedups["walk"], "speedup_ranked_vs_dtw_punch": speedups["punch"],
        "speedup_ranked_vs_dtw": float(np.median(list(speedups.values()))),
        "target_speedup": TARGET_SPEEDUP, **precision, "runs": args.runs, "queries": len(excerpts),
    }
    print(f"speed-up ranked vs DTW: walk {speedups['walk']:.0f}x, punch {speedups['punch']:.0f}x, "
          f"median over {len(excerpts)} queries {figures['speedup_ranked_vs_dtw']:.0f}x "
          f"(target {TARGET_SPEEDUP:.0f}x: {'met' if speedups['walk'] >= TARGET_SPEEDUP else 'NOT met'})")
    if args.json:
        common.emit_json(figures)
    return figures


if __name__ == "__main__":
    main()
