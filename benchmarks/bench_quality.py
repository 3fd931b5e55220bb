"""Retrieval quality by class: relational (thesis sets, extended sets), DTW, filter + rank.

A fixed list of example queries cut from the shared corpus (:data:`QUERIES`), each scored
against the action classes of the clips it should find, for four methods:

``relational_thesis``
    ``db.search`` of the query on the thesis's sets (``legs`` = F1, F2; ``arms`` = F3, F4),
    fuzzy (``"transitions"``), hits in table order (clip id, start frame): unranked.
``relational_extended``
    the same on ``legs_extended`` / ``arms_extended`` (:mod:`workbench.features.catalogue`).
``dtw``
    :func:`workbench.eval.dtw.dtw_search_database` on the same excerpt and joints (the
    partial figure of the set): subsequence DTW against every clip, the best match per
    clip, cheapest first.
``ranked``
    ``db.search(query, rank="dtw")`` on the extended set: the hits of
    ``relational_extended``, ordered by their DTW score.

The query's own clip is excluded everywhere. Measures per query and method:

* ``p@5``, ``p@10``, ``p@20``: relevant hits among the first k rows of the method's list,
  divided by k (a list shorter than k counts its missing rows as misses);
* ``clip_prec``: relevant clips among the clips the method retrieved (a relational method:
  every clip with a hit; DTW, which matches every clip: the first R clips of its list, R the
  number of relevant clips -- its R-precision); no hits counts as 0;
* ``recall``: relevant clips retrieved (DTW: within its first R) / R;
* ``ms``: wall time of one query, the median of ``--runs`` runs (the database's indexes and
  trajectories are built before timing, as a session that has searched once has them), the
  methods' runs interleaved, each run one call right after a full garbage collection (so
  it starts on cold caches: the latency of a query in a fresh cell); ``cpu_ms`` the
  process CPU time of the same runs, which a machine shared with other work disturbs less.
  BLAS is pinned to one thread (unless the ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` /
  ``MKL_NUM_THREADS`` variables say otherwise), so every method runs on one core.
* ``steady_ms``: wall time per query when the method runs back to back, as
  :mod:`timeit` measures a call: each run times ``loops`` calls in a row (enough for
  ~25 ms; one for DTW), the collector paused, and divides; the median of ``--runs`` runs,
  interleaved as above. For a call of a fraction of a millisecond the two differ by the
  cache refill after a collection (measured on the ``jump`` query, no hits: 0.04 ms back
  to back, 0.23 ms right after ``gc.collect()``, 0.32 ms after the core slept 20 ms);
  for DTW's tens of milliseconds they agree.

The summary gives, per method, the mean of ``p@10`` and ``clip_prec`` over the queries and
the median of ``ms`` and ``steady_ms``; ``speedup_ranked_vs_dtw`` is DTW's median ``ms``
over ranked's, the figure the target is checked on (``speedup_ranked_vs_dtw_cpu`` the
same in CPU time, ``speedup_ranked_vs_dtw_steady`` of ``steady_ms``).

The queries and why their relevant classes are what they are (a clip is relevant when its
``action_class`` is in the set; side, style and source do not matter):

==============  =========================================  =======================  ==================================
query           excerpt (native frames, inclusive)         relevant classes         why
==============  =========================================  =======================  ==================================
walk            Bandai walk_normal_001 3-51, legs          walk                     the thesis's excerpt, one gait cycle
run             Bandai dash_active_001 1-44, legs          run                      one stride of a dash; the corpus
                                                                                    labels Bandai run, dash and CMU
                                                                                    09_06 alike as run
jog             Bandai run_active_001 1-42, legs           run                      one stride of the slower Bandai
                                                                                    "run" content (no class jog exists)
front kick      hachaj sr1_mae_geri_right_00, legs         kick                     the karate clips are cut to one
                                                                                    technique, so the whole clip; front
                                                                                    and side kicks, knee strikes and
                                                                                    the Bandai/CMU kicks are all kicks
jump            CMU bfa content_jump 60-140, legs          jump                     the first jump (crouch, flight,
                                                                                    landing); only two other jump
                                                                                    clips exist (jump-across, jumping
                                                                                    jacks)
punch           Bandai punch_normal_002 40-120, arms       punch, shadowbox,        the thesis's two right jabs; the
                                                           combination              CMU boxing takes are punches and
                                                                                    the CMU kata 135_06 is labelled
                                                                                    "oi-zuki punches, gedan-barai
                                                                                    blocks, stepping"
elbow strike    hachaj sr1_empi_right_00, arms             strike                   whole clip (one technique)
rising block    hachaj sr1_age_uke_right_00, arms          defense                  whole clip; rising and downward
                                                                                    blocks are the class defense
downward block  hachaj sr1_gedan_barai_right_00, arms      defense, combination     whole clip; the kata holds
                                                                                    gedan-barai (downward) blocks
==============  =========================================  =======================  ==================================

Left and right versions of a karate technique are one class, but every feature and the
DTW trajectory are side-specific, so a right-hand query seldom finds the left-hand clips:
recall of the karate queries stays near or below one half for every method.

Usage: ``python benchmarks/bench_quality.py [--db DB] [--runs 3] [--only walk punch ...]
[--json]``. Without ``--db`` the corpus database is built in a temporary folder from
``../shared/mocap``. Targets (issue 12): ranked ``p@10`` >= DTW's and >= 0.8 on average,
ranked >= 100x faster than DTW, walk clip precision with ``legs_extended`` >= 0.8.
"""
from __future__ import annotations

import functools
import gc
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

# OpenBLAS reads these once, when numpy first loads it: so before pandas (which imports numpy)
# is imported here, or every product of the DTW baseline runs on two threads while the module
# that splits products (workbench.retrieval.dtw) believes it runs on one.
for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")         # one core per method

import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402
from workbench.eval.quality import METHODS, QUERIES, ExampleQuery, method_calls, quality_table  # noqa: E402

TARGETS = {"ranked_precision_at_10": 0.8, "speedup_ranked_vs_dtw": 100.0, "walk_clip_precision_extended": 0.8}


def wall_and_cpu(call: Callable[[], object]) -> dict[str, float]:
    """``{"wall": s, "cpu": s}`` of one call: a collection first (untimed), the collector
    paused during the call (as :func:`_common.timed`)."""
    gc.collect()
    gc.disable()
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        call()
        return {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu}
    finally:
        gc.enable()


#: A ``steady_ms`` run lasts about this long (seconds): ``loops`` calls, at most STEADY_LOOPS.
STEADY_SECONDS, STEADY_LOOPS = 0.025, 500


def repeated_wall(call: Callable[[], object], loops: int) -> dict[str, float]:
    """``{"steady": s}``: wall seconds per call of ``loops`` calls in a row, after one
    (untimed) collection, the collector paused (as :func:`timeit.Timer.timeit`)."""
    gc.collect()
    gc.disable()
    try:
        wall = time.perf_counter()
        for _ in range(loops):                          # loop over repeats of one call
            call()
        return {"steady": (time.perf_counter() - wall) / loops}
    finally:
        gc.enable()


def evaluate(db: wb.MotionDatabase, queries: tuple[ExampleQuery, ...], runs: int) -> pd.DataFrame:
    """One row per (query, method): the measures of :func:`workbench.eval.quality.list_scores`,
    the median wall (``ms``) and CPU (``cpu_ms``) time of one call after a collection, and
    the median wall time per call back to back (``steady_ms``)."""
    rows = []
    for q in queries:                                   # loop over queries: a handful
        calls = method_calls(db, q)
        results, loops = {}, {}
        for name, call in calls.items():                # warm-up: indexes, trajectories
            results[name] = call()
            once = wall_and_cpu(call)["wall"]
            loops[name] = int(min(max(math.ceil(STEADY_SECONDS / max(once, 1e-6)), 1), STEADY_LOOPS))
        times = common.interleaved({name: functools.partial(wall_and_cpu, call) for name, call in calls.items()},
                                   max(runs, 1))
        steady = common.interleaved({name: functools.partial(repeated_wall, call, loops[name])
                                     for name, call in calls.items()}, max(runs, 1))
        scored = quality_table(db, [q], {q.name: results})
        for row in scored.to_dict("records"):
            name = row["method"]
            rows.append({**row, "ms": 1e3 * common.median(times[name]["wall"]),
                         "cpu_ms": 1e3 * common.median(times[name]["cpu"]),
                         "steady_ms": 1e3 * common.median(steady[name]["steady"])})
        print(f"  {q.name}: done", file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


def summary(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per method: mean p@k and clip precision over the queries, median query time."""
    out = {}
    for name in METHODS:
        part = table[table["method"] == name]
        out[name] = {"precision_at_5": float(part["p@5"].mean()), "precision_at_10": float(part["p@10"].mean()),
                     "precision_at_20": float(part["p@20"].mean()), "clip_precision": float(part["clip_prec"].mean()),
                     "recall": float(part["recall"].mean()), "query_ms": float(part["ms"].median()),
                     "query_cpu_ms": float(part["cpu_ms"].median()),
                     "query_steady_ms": float(part["steady_ms"].median())}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = common.base_parser(__doc__.splitlines()[0], runs=3)
    parser.add_argument("--db", default=None, help="an existing database of the shared corpus (default: build one)")
    parser.add_argument("--only", nargs="+", default=None, metavar="QUERY",
                        help=f"run only these queries (names: {', '.join(q.name for q in QUERIES)})")
    args = parser.parse_args(argv)
    queries = QUERIES if not args.only else tuple(q for q in QUERIES if q.name in set(args.only))
    if args.only and len(queries) != len(set(args.only)):
        parser.error(f"--only: unknown query names in {args.only}")

    with tempfile.TemporaryDirectory() as tmp:
        db = common.corpus_database(args.db, Path(tmp))
        table = evaluate(db, queries, args.runs)

    per_method = summary(table)
    walk = table[(table["query"] == "walk") & (table["method"] == "relational_extended")]
    figures: dict = {name: {k: per_method[name][k]
                            for k in ("precision_at_10", "clip_precision", "query_ms", "precision_at_5",
                                      "precision_at_20", "recall", "query_cpu_ms", "query_steady_ms")}
                     for name in METHODS}
    figures.update({
        "speedup_ranked_vs_dtw": common.ratio(per_method["dtw"]["query_ms"], per_method["ranked"]["query_ms"]),
        "speedup_ranked_vs_dtw_cpu": common.ratio(per_method["dtw"]["query_cpu_ms"],
                                                  per_method["ranked"]["query_cpu_ms"]),
        "speedup_ranked_vs_dtw_steady": common.ratio(per_method["dtw"]["query_steady_ms"],
                                                     per_method["ranked"]["query_steady_ms"]),
        "walk_clip_precision_extended": float(walk["clip_prec"].iloc[0]) if len(walk) else math.nan,
        "queries": [q.name for q in queries],
        "precision_at_10_by_query": {m: table.loc[table["method"] == m, "p@10"].round(3).tolist() for m in METHODS},
    })

    common.print_table(
        ["query", "method", "p@5", "p@10", "p@20", "clip_prec", "recall", "hits", "clips", "ms", "cpu_ms",
         "steady_ms"],
        [[r["query"], r["method"], r["p@5"], r["p@10"], r["p@20"], r["clip_prec"], r["recall"], int(r["hits"]),
          int(r["clips"]), r["ms"], r["cpu_ms"], r["steady_ms"]] for r in table.to_dict("records")],
        title=f"retrieval quality by class, {len(queries)} example queries (own clip excluded; DTW clips: first R)")
    print()
    common.print_table(
        ["method", "p@5", "p@10", "p@20", "clip_prec", "recall", "median ms", "median cpu_ms", "median steady_ms"],
        [[m, s["precision_at_5"], s["precision_at_10"], s["precision_at_20"], s["clip_precision"], s["recall"],
          s["query_ms"], s["query_cpu_ms"], s["query_steady_ms"]] for m, s in per_method.items()],
        title="means over the queries (time: median)")
    print()
    ranked_p10, dtw_p10 = per_method["ranked"]["precision_at_10"], per_method["dtw"]["precision_at_10"]

    def met(ok: bool, value: float) -> str:
        return "-" if math.isnan(value) else ("yes" if ok else "NO")

    checks = [
        ["ranked p@10 >= DTW's", f"{ranked_p10:.3f} vs {dtw_p10:.3f}", "yes" if ranked_p10 >= dtw_p10 else "NO"],
        ["ranked p@10 >= 0.8", ranked_p10, "yes" if ranked_p10 >= TARGETS["ranked_precision_at_10"] else "NO"],
        ["ranked speed-up vs DTW >= 100x (wall)", figures["speedup_ranked_vs_dtw"],
         met(figures["speedup_ranked_vs_dtw"] >= TARGETS["speedup_ranked_vs_dtw"], figures["speedup_ranked_vs_dtw"])],
        ["  the same in CPU time", figures["speedup_ranked_vs_dtw_cpu"], "-"],
        ["  the same back to back (steady_ms)", figures["speedup_ranked_vs_dtw_steady"], "-"],
        ["walk clip precision, legs_extended >= 0.8", figures["walk_clip_precision_extended"],
         met(figures["walk_clip_precision_extended"] >= TARGETS["walk_clip_precision_extended"],
             figures["walk_clip_precision_extended"])],
    ]
    common.print_table(["target (issue 12)", "value", "met"], checks)
    if args.json:
        common.emit_json(figures)
    return figures


if __name__ == "__main__":
    main()
