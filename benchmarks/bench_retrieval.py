"""Relational retrieval speed: features, segments, index build, fuzzy queries, and DTW.

A synthetic database of at least ``--frames`` analysis frames (1,000,000 by default) is made
in memory from the shared corpus: every clip with a body is repeated ``ceil(frames / N)``
times, each copy a clip of its own with independent Gaussian noise (sigma 2 mm) on every
coordinate. On it:

* feature extraction + segmentation, frames/s on one core, the way a database build does it:
  :func:`workbench.retrieval.tables.compute_clip_features` (clips batched, ~65k frames per
  ``compute_features(..., clip_starts=...)`` call, each clip's values equal to computing it
  alone), then one :func:`workbench.retrieval.segments.segments_from_clips` pass; for the thesis's
  Table 1 features (``table1``), for ``legs`` and for the whole catalogue (40 features).
  References: the same frames cut into one-minute takes (1800 frames), and one call per
  clip (as builds did before batching; on the first ``--per-clip-frames`` frames);
* index build: the inverted lists of the exact segments and of the fuzzy (smoothed) ones;
* query latency: ``--queries`` random fuzzy queries of 3-8 segments cut from random clips,
  :func:`workbench.retrieval.index.search` on the fuzzy index (median, p99), and with the hits table.

On the real corpus, ``--dtw-queries`` random excerpts (legs and arms alternately, 3-8 fuzzy
segments each): ``db.search`` (query to hits table) against
:func:`workbench.eval.dtw.dtw_search_database` on the same excerpt (trajectories
precomputed for both, as the index is); ``speedup_vs_dtw`` is the ratio of the medians.

Usage: ``python benchmarks/bench_retrieval.py [--frames 1000000] [--runs 3] [--queries 200]
[--dtw-queries 200] [--per-clip-frames 100000] [--db DB] [--json]``. Without ``--db`` the
corpus database is built in a temporary folder from ``../shared/mocap``.
Targets: table1 >= 1,000,000 frames/s, catalogue >= 200,000 frames/s; median query < 1 ms,
p99 < 10 ms; >= 1000x faster than subsequence DTW.
"""
from __future__ import annotations

import functools
import gc
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402
from workbench.core.roles import ROLE_INDEX  # noqa: E402
from workbench.database.search import database_index  # noqa: E402
from workbench.eval.dtw import dtw_search, dtw_search_database, facing_trajectory  # noqa: E402
from workbench.features.registry import feature_set  # noqa: E402
from workbench.retrieval.hits import HitMapper  # noqa: E402
from workbench.retrieval.index import InvertedIndex, search  # noqa: E402
from workbench.retrieval.query import FUZZY_MIN_FRAMES, RetrievalQuery, smooth_segments  # noqa: E402
from workbench.retrieval.segments import segments_from_clips  # noqa: E402
from workbench.retrieval.tables import BATCH_FRAMES, ClipFeatures, compute_clip_features  # noqa: E402

TARGETS = {"feature_fps_table1": 1_000_000, "feature_fps_catalogue": 200_000, "query_median_ms": 1.0,
           "query_p99_ms": 10.0, "speedup_vs_dtw": 1000.0}
NOISE_M = 0.002
TAKE_FRAMES = 1800


def back_to_back(calls) -> list[float]:
    """Seconds of each call, run one after the other with the collector paused.

    Sub-millisecond queries are timed this way rather than with :func:`_common.timed`,
    whose collection before every call leaves the caches cold and adds ~0.2 ms to each."""
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    out = []
    try:
        for call in calls:
            start = time.perf_counter()
            call()
            out.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return out


def synthetic_database(db: wb.MotionDatabase, frames: int, seed: int) -> tuple[np.ndarray, pd.DataFrame]:
    """(canonical (N', R, 3) float32, clips table) of the corpus repeated with noise."""
    body = db.clips[db.clips["has_body"] & (db.clips["analysis_frames"] > 0)].reset_index(drop=True)
    base = np.asarray(db.canonical_all)
    order = np.concatenate([np.arange(a, a + n) for a, n in zip(body["analysis_start"], body["analysis_frames"])])
    base = base[order]
    reps = max(1, math.ceil(frames / base.shape[0]))
    rng = np.random.default_rng(seed)
    canonical = np.tile(base, (reps, 1, 1))
    canonical += rng.normal(0.0, NOISE_M, canonical.shape).astype(np.float32)
    clips = pd.concat([body.assign(clip_id=body["clip_id"] + f"#{r}") for r in range(reps)], ignore_index=True)
    lengths = clips["analysis_frames"].to_numpy(np.int64)
    clips["analysis_start"] = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return canonical, clips


def synthetic_ids(n: int) -> np.ndarray:
    """Clip ids of the synthetic database: zero-padded, so their sorted order is the clips'
    order, as a database build lays out its index (hits then need no sort)."""
    return np.array([f"{i:06d}" for i in range(n)])


def features_and_segments(canonical: np.ndarray, clips: pd.DataFrame, name: str,
                          starts: np.ndarray | None = None, lengths: np.ndarray | None = None,
                          batch_frames: int = BATCH_FRAMES) -> pd.DataFrame:
    """What a build does for one set: features of all clips, batched, then one segmentation
    pass. ``batch_frames=1`` makes every clip a call of its own (the pre-batching build)."""
    fs = feature_set(name)
    s = clips["analysis_start"].to_numpy(np.int64) if starts is None else starts
    n = clips["analysis_frames"].to_numpy(np.int64) if lengths is None else lengths
    values = compute_clip_features(canonical, s, n, 30.0, fs.features, batch_frames=batch_frames)
    feats = ClipFeatures(fs.features, synthetic_ids(s.size), np.concatenate([[0], np.cumsum(n)]), values)
    return segments_from_clips(feats.clip_ids, name, feats.split(values), fs.cardinalities, fs.features, 30.0, 30.0)


def random_queries(table: pd.DataFrame, name: str, count: int, rng: np.random.Generator) -> list[RetrievalQuery]:
    """Fuzzy queries of 3-8 segments cut from random clips of a smoothed segments table."""
    fs = feature_set(name)
    clip_codes, _ = pd.factorize(table["clip_id"], sort=False)
    counts = np.bincount(clip_codes)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    codes = table["code"].to_numpy(np.int64)
    out = []
    while len(out) < count:                         # loop over queries: a few hundred
        L = int(rng.integers(3, 9))
        eligible = np.flatnonzero(counts >= L)
        c = int(rng.choice(eligible))
        k = first[c] + int(rng.integers(0, counts[c] - L + 1))
        out.append(RetrievalQuery([[int(x)] for x in codes[k:k + L]], fs.cardinalities, fs.features, name,
                                  min_frames=FUZZY_MIN_FRAMES))
    return out


def query_latency(index: InvertedIndex, table: pd.DataFrame, clips: pd.DataFrame,
                  queries: list[RetrievalQuery]) -> dict[str, float]:
    search(index, queries[0])                       # warm-up (first-touch of the arrays)
    mapper = HitMapper(index, table, clips)         # built once per index, as db.search does
    hits = [len(search(index, q)) for q in queries]
    core = back_to_back([functools.partial(search, index, q) for q in queries])
    full = back_to_back([functools.partial(lambda q: mapper.frame(search(index, q).positions, len(q)), q)
                         for q in queries])
    core_ms, full_ms = np.array(core) * 1e3, np.array(full) * 1e3
    return {"median_ms": float(np.median(core_ms)), "p99_ms": float(np.percentile(core_ms, 99)),
            "table_median_ms": float(np.median(full_ms)), "table_p99_ms": float(np.percentile(full_ms, 99)),
            "median_hits": float(np.median(hits))}


def dtw_comparison(db: wb.MotionDatabase, count: int, rng: np.random.Generator) -> dict[str, float]:
    """Median seconds per query, relational (db.search) and DTW, on the same random excerpts."""
    cases = []
    for i in range(count):                          # loop over queries: a few
        name = ("legs", "arms")[i % 2]
        clip, start, end = common.random_excerpt(db, name, rng)
        cases.append((name, clip, start, end, db.query_from_clip(clip, name, start, end)))
    for name, clip, start, end, q in cases[:2]:     # build the fuzzy indexes and the trajectories once
        db.search(q)
        dtw_search_database(db, clip, name, start, end)
    indexes = {
        name: database_index(db, name, feature_set(name).features, FUZZY_MIN_FRAMES)[0] for name in ("legs", "arms")
    }
    rel = back_to_back([functools.partial(db.search, q) for *_, q in cases])
    core = back_to_back([functools.partial(search, indexes[name], q) for name, *_, q in cases])
    dtw = [common.timed(lambda: dtw_search_database(db, clip, name, start, end))[1]  # noqa: B023 - called within this iteration
           for name, clip, start, end, _ in cases]
    lengths = [int(q.segments["frames"].sum()) for *_, q in cases]
    return {"relational_s": float(np.median(rel)), "core_s": float(np.median(core)), "dtw_s": float(np.median(dtw)),
            "speedup": float(np.median(dtw) / np.median(rel)), "speedup_core": float(np.median(dtw) / np.median(core)),
            "median_query_frames": float(np.median(lengths))}


def dtw_on_synthetic(canonical: np.ndarray, clips: pd.DataFrame, index: InvertedIndex, table: pd.DataFrame,
                     count: int, rng: np.random.Generator) -> dict[str, float]:
    """The same comparison on the synthetic database (legs): DTW scales with its size."""
    fs = feature_set("legs")
    joints = [ROLE_INDEX[r] for r in fs.joints]
    traj = facing_trajectory(canonical, joints)
    starts = clips["analysis_start"].to_numpy(np.int64)
    lengths = clips["analysis_frames"].to_numpy(np.int64)
    parts = [traj[a:a + n] for a, n in zip(starts, lengths)]
    ids = clips["clip_id"].tolist()
    mapper = HitMapper(index, table, clips)
    # the table lists clips in index order, so row k is index position k
    assert np.array_equal(index.seg_code, table["code"].to_numpy(np.int64))
    queries = random_queries(table, "legs", count, rng)
    excerpts = []
    for q in queries:                                       # loop over queries: a few
        k = int(search(index, q).positions[0])              # a place the query matches
        offset = int(starts[int(index.seg_clip[k])])
        first = int(table["start_frame"].to_numpy()[k]) + offset
        last = int(table["end_frame"].to_numpy()[k + len(q) - 1]) + offset
        excerpts.append(traj[first:last + 1])
    rel = back_to_back(
        [functools.partial(lambda q: mapper.frame(search(index, q).positions, len(q)), q) for q in queries]
    )
    dtw = [common.timed(lambda: dtw_search(x, parts, ids, clips))[1] for x in excerpts]  # noqa: B023 - called within this iteration
    return {"relational_s": float(np.median(rel)), "dtw_s": float(np.median(dtw)),
            "speedup": float(np.median(dtw) / np.median(rel))}


def main(argv: list[str] | None = None) -> dict:
    parser = common.base_parser(__doc__.splitlines()[0], runs=3)
    parser.add_argument("--frames", type=int, default=1_000_000, help="analysis frames of the synthetic database")
    parser.add_argument("--catalogue-runs", type=int, default=1, help="timed runs of the 40-feature catalogue")
    parser.add_argument("--queries", type=int, default=200, help="random fuzzy queries on the synthetic index")
    parser.add_argument("--dtw-queries", type=int, default=200,
                        help="random excerpts timed against DTW on the corpus (as many as the latency queries)")
    parser.add_argument("--dtw-synthetic-queries", type=int, default=3,
                        help="queries timed against DTW on the synthetic database (each DTW takes seconds)")
    parser.add_argument("--per-clip-frames", type=int, default=100_000,
                        help="frames (whole clips from the start) timed one call per clip, as a reference")
    parser.add_argument("--db", default=None, help="an existing database of the shared corpus (default: build one)")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    with tempfile.TemporaryDirectory() as tmp:
        db = common.corpus_database(args.db, Path(tmp))
        canonical, clips = synthetic_database(db, args.frames, args.seed)
        n_frames = int(canonical.shape[0])
        print(f"synthetic database: {n_frames:,} analysis frames in {len(clips):,} clips "
              f"(corpus x {len(clips) // max(int(db.clips['has_body'].sum()), 1)}, noise {NOISE_M * 1000:g} mm)",
              file=sys.stderr)

        # --- features + segmentation ------------------------------------------------------
        fps: dict[str, float] = {}
        tables: dict[str, pd.DataFrame] = {}
        takes = np.arange(0, n_frames, TAKE_FRAMES, dtype=np.int64)
        take_len = np.minimum(TAKE_FRAMES, n_frames - takes)
        all_starts = clips["analysis_start"].to_numpy(np.int64)
        all_lengths = clips["analysis_frames"].to_numpy(np.int64)
        head = max(1, int(np.searchsorted(all_starts, args.per_clip_frames)))
        head_frames = int(all_lengths[:head].sum())
        for name, runs in (("table1", args.runs), ("legs", args.runs), ("catalogue", args.catalogue_runs)):
            seconds = []
            for _ in range(max(runs, 1)):
                tables[name], t = common.timed(lambda: features_and_segments(canonical, clips, name))  # noqa: B023 - called within this iteration
                seconds.append(t)
            fps[name] = n_frames / common.median(seconds)
            _, t_long = common.timed(lambda: features_and_segments(canonical, clips, name, takes, take_len))  # noqa: B023 - called within this iteration
            fps[name + "_takes"] = n_frames / t_long
            _, t_one = common.timed(lambda: features_and_segments(canonical, clips, name, all_starts[:head],  # noqa: B023 - called within this iteration
                                                                  all_lengths[:head], batch_frames=1))
            fps[name + "_per_clip"] = head_frames / t_one
            print(f"  features+segments {name}: {fps[name]:,.0f} frames/s batched, "
                  f"{fps[name + '_takes']:,.0f} in 1-minute takes, "
                  f"{fps[name + '_per_clip']:,.0f} one call per clip", file=sys.stderr)

        # --- index build ----------------------------------------------------------------------
        label_clips = clips.assign(clip_id=synthetic_ids(len(clips)))
        ids = label_clips["clip_id"].tolist()
        build: dict[str, dict[str, float]] = {}
        indexes: dict[str, tuple[InvertedIndex, pd.DataFrame]] = {}
        for name in ("table1", "legs"):
            fs = feature_set(name)
            seg = tables[name]
            # each closure is called at once by common.timed, so binding the loop variables late is safe
            exact, t_exact = common.timed(
                lambda: InvertedIndex.from_segments(seg, fs.cardinalities, name, fs.features, ids))  # noqa: B023
            fuzzy_table, t_smooth = common.timed(
                lambda: smooth_segments(seg, fs.features, fs.cardinalities, FUZZY_MIN_FRAMES))  # noqa: B023
            fuzzy, t_fuzzy = common.timed(
                lambda: InvertedIndex.from_segments(fuzzy_table, fs.cardinalities, name, fs.features, ids))  # noqa: B023
            build[name] = {"exact_s": t_exact, "fuzzy_s": t_smooth + t_fuzzy, "segments": len(seg),
                           "fuzzy_segments": len(fuzzy_table)}
            indexes[name] = (fuzzy, fuzzy_table)

        # --- query latency on the synthetic index -------------------------------------------------
        latency = {name: query_latency(indexes[name][0], indexes[name][1], label_clips,
                                       random_queries(indexes[name][1], name, args.queries, rng))
                   for name in ("table1", "legs")}

        # --- against DTW on the real corpus ----------------------------------------------------------
        versus = dtw_comparison(db, args.dtw_queries, rng)
        versus_big = dtw_on_synthetic(canonical, label_clips, indexes["legs"][0], indexes["legs"][1],
                                      args.dtw_synthetic_queries, rng)

    figures = {
        "index_frames": n_frames,
        "index_clips": len(clips),
        "feature_fps_table1": fps["table1"],
        "feature_fps_catalogue": fps["catalogue"],
        "feature_fps_legs": fps["legs"],
        "feature_fps_table1_takes": fps["table1_takes"],
        "feature_fps_catalogue_takes": fps["catalogue_takes"],
        "feature_fps_table1_per_clip": fps["table1_per_clip"],
        "feature_fps_catalogue_per_clip": fps["catalogue_per_clip"],
        "feature_fps_legs_per_clip": fps["legs_per_clip"],
        "feature_batch_frames": BATCH_FRAMES,
        "index_build_s": build["table1"]["exact_s"] + build["table1"]["fuzzy_s"],
        "index_build_exact_s": build["table1"]["exact_s"],
        "index_build_fuzzy_s": build["table1"]["fuzzy_s"],
        "index_segments": build["table1"]["segments"],
        "index_fuzzy_segments": build["table1"]["fuzzy_segments"],
        "query_median_ms": latency["table1"]["median_ms"],
        "query_p99_ms": latency["table1"]["p99_ms"],
        "query_with_table_median_ms": latency["table1"]["table_median_ms"],
        "query_with_table_p99_ms": latency["table1"]["table_p99_ms"],
        "query_median_hits": latency["table1"]["median_hits"],
        "query_median_ms_legs": latency["legs"]["median_ms"],
        "query_p99_ms_legs": latency["legs"]["p99_ms"],
        "relational_query_s": versus["relational_s"],
        "dtw_query_s": versus["dtw_s"],
        "dtw_median_query_frames": versus["median_query_frames"],
        "relational_core_query_s": versus["core_s"],
        "speedup_vs_dtw": versus["speedup"],
        "speedup_vs_dtw_core": versus["speedup_core"],
        "synthetic_relational_query_s": versus_big["relational_s"],
        "synthetic_dtw_query_s": versus_big["dtw_s"],
        "speedup_vs_dtw_synthetic": versus_big["speedup"],
    }

    def verdict(key: str) -> str:
        value, target = figures[key], TARGETS[key]
        ok = value <= target if key.endswith("_ms") else value >= target
        return "yes" if ok else "NO"

    rows = [
        [
            "features+segments table1 (frames/s, database clips, batched)",
            fps["table1"],
            TARGETS["feature_fps_table1"],
            verdict("feature_fps_table1"),
        ],
        ["  same, in 1-minute takes", fps["table1_takes"], "-", "-"],
        [f"  same, one call per clip (first {head_frames:,} frames)", fps["table1_per_clip"], "-", "-"],
        [
            "features+segments catalogue (frames/s, database clips, batched)",
            fps["catalogue"],
            TARGETS["feature_fps_catalogue"],
            verdict("feature_fps_catalogue"),
        ],
        ["  same, in 1-minute takes", fps["catalogue_takes"], "-", "-"],
        [f"  same, one call per clip (first {head_frames:,} frames)", fps["catalogue_per_clip"], "-", "-"],
        ["features+segments legs (frames/s, database clips, batched)", fps["legs"], "-", "-"],
        [f"  same, one call per clip (first {head_frames:,} frames)", fps["legs_per_clip"], "-", "-"],
        [
            f"index build table1, exact + fuzzy (s, {build['table1']['segments']:,} segments)",
            figures["index_build_s"],
            "-",
            "-",
        ],
        [
            "query table1, fuzzy, median (ms)",
            figures["query_median_ms"],
            TARGETS["query_median_ms"],
            verdict("query_median_ms"),
        ],
        ["query table1, fuzzy, p99 (ms)", figures["query_p99_ms"], TARGETS["query_p99_ms"], verdict("query_p99_ms")],
        [
            "  with hits table, median / p99 (ms)",
            f"{figures['query_with_table_median_ms']:.3g} / {figures['query_with_table_p99_ms']:.3g}",
            "-",
            "-",
        ],
        [
            "query legs, fuzzy, median / p99 (ms)",
            f"{figures['query_median_ms_legs']:.3g} / {figures['query_p99_ms_legs']:.3g}",
            "-",
            "-",
        ],
        ["corpus: db.search per query, to hits table (s)", versus["relational_s"], "-", "-"],
        ["corpus: index search alone per query (s)", versus["core_s"], "-", "-"],
        [
            f"corpus: subsequence DTW per query (s, {versus['median_query_frames']:.0f} frames)",
            versus["dtw_s"],
            "-",
            "-",
        ],
        ["speed-up db.search vs DTW (x)", versus["speedup"], TARGETS["speedup_vs_dtw"], verdict("speedup_vs_dtw")],
        ["speed-up index search vs DTW (x)", versus["speedup_core"], "-", "-"],
        [
            f"{n_frames:,} frames, legs: query to hits table / DTW (s)",
            f"{versus_big['relational_s']:.3g} / {versus_big['dtw_s']:.3g}",
            "-",
            "-",
        ],
        [f"speed-up vs DTW on {n_frames:,} frames (x)", versus_big["speedup"], "-", "-"],
    ]
    common.print_table(["measure", "value", "target", "met"], rows,
                       title=f"relational retrieval, {n_frames:,} analysis frames in {len(clips):,} clips (one core)")
    if args.json:
        common.emit_json(figures)
    return figures


if __name__ == "__main__":
    main()
