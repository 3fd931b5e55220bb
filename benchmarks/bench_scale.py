"""Database builds at scale: in-process against a local Dask cluster, 10^5 to 10^7 analysis frames.

For each ``--frames`` size a synthetic corpus is written as BVH files into a temporary
folder (``--tmp``): the shared corpus's BVH clips (sources without a frame-rate override),
repeated in a seeded shuffled order until the corpus holds the size in analysis frames.
Each copy is a file of its own, perturbed: every ``OFFSET`` of its skeleton is scaled by
``1 + 0.02 z`` (z standard normal, seeded per copy), so each copy has its own bone lengths,
canonical positions and bytes. Copies keep every ``round(fps / 30)``-th frame of the clip,
so a file's frames are (about) its analysis frames at 30 fps.

Each corpus is then built twice into fresh database folders, each build in a fresh Python
process: in-process (``build_database(..., scheduler=None)``) and on a ``LocalCluster`` of
``--workers`` worker processes of one thread (``scheduler=Client``, the cluster's start
included in the time). Printed per build: wall seconds, analysis frames/s, peak resident
memory (``ru_maxrss``) of the build process and of each Dask worker, partitions; per size:
the ratio in-process / Dask time, and whether the two databases hold the same clips and
segments. On the largest database: query latency of ``--queries`` random fuzzy queries of
3-8 segments (``table1``, as ``bench_retrieval``: :func:`workbench.retrieval.index.search`
on the fuzzy index, median and p99, and with the hits table), and ``db.search`` of the
Bandai walk (legs) with its hit count.

Usage: ``python benchmarks/bench_scale.py [--frames 100000,1000000,10000000] [--workers 2]
[--tmp DIR] [--queries 200] [--json]``. Disk: about 1.5 kB per frame while a size runs
(BVH text, two databases and their caches), removed after each size unless ``--keep``.
Targets (issue "Scale past one machine"): the 10^7-frame build completes with peak memory
per process < 4 GiB; query median < 2 ms at 10^7 frames.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()

TARGET_PEAK_MB = 4096.0
TARGET_QUERY_MS = 2.0
ANALYSIS_FPS = 30.0
_OFFSET = re.compile(rb"^([ \t]*OFFSET)[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)[ \t\r]*$", re.MULTILINE)


# ------------------------------------------------------------------------------ corpus
class BaseClip:
    """One shared-corpus BVH file, split once into its hierarchy and its (subsampled) frames."""

    def __init__(self, source: str, rel: str, text: bytes, default_fps: float | None):
        head, _, motion = text.partition(b"MOTION")
        lines = motion.strip().splitlines()
        frame_time = float(lines[1].split(b":")[1])
        fps = 1.0 / frame_time if frame_time > 0 else float(default_fps or 30.0)
        self.step = max(1, round(fps / ANALYSIS_FPS))
        frames = [ln for ln in lines[2:] if ln.strip()][:: self.step]
        self.source, self.rel, self.head = source, rel, head
        self.frame_time = self.step / fps
        self.frames = len(frames)
        self.body = b"\n".join(frames) + b"\n"
        duration = (self.frames - 1) * self.frame_time
        self.analysis_frames = int(np.floor(duration * ANALYSIS_FPS + 1e-9)) + 1

    def copy(self, rng: np.random.Generator) -> bytes:
        """The clip with every OFFSET scaled by 1 + 0.02 z (one z per OFFSET)."""
        def scaled(m: re.Match) -> bytes:
            k = 1.0 + 0.02 * rng.standard_normal()
            xyz = " ".join(f"{float(v) * k:.6f}" for v in m.groups()[1:])
            return m.group(1) + b" " + xyz.encode()
        head = _OFFSET.sub(scaled, self.head)
        return (head + b"MOTION\nFrames: %d\nFrame Time: %.8f\n" % (self.frames, self.frame_time) + self.body)


def base_clips(mocap: Path) -> list[BaseClip]:
    """BVH clips of the manifest's sources without a frame-rate override (their synthetic
    copies are not in the manifest, so a build reads them at their own Frame Time)."""
    from workbench.io.manifest import default_manifest_path, load_manifest

    man = load_manifest(default_manifest_path())
    out = []
    for entry in man.motion_files():
        spec = man.sources.get(entry.source)
        if not entry.path.lower().endswith(".bvh") or spec is None or spec.fps_override:
            continue
        out.append(BaseClip(entry.source, entry.path, (mocap / entry.path).read_bytes(), None))
    return out


def write_corpus(dest: Path, bases: list[BaseClip], frames: int, seed: int) -> dict[str, int]:
    """Write copies of ``bases`` into ``dest`` until they hold ``frames`` analysis frames."""
    rng = np.random.default_rng(seed)
    total = files = size = 0
    rep = 0
    while total < frames:
        for k in rng.permutation(len(bases)):          # loop over files: ~175 frames each
            base = bases[int(k)]
            inner = base.rel.split("/", 1)[1]
            path = dest / base.source / f"rep{rep:05d}" / inner
            path.parent.mkdir(parents=True, exist_ok=True)
            data = base.copy(rng)
            path.write_bytes(data)
            total += base.analysis_frames
            files += 1
            size += len(data)
            if total >= frames:
                break
        rep += 1
    return {"files": files, "analysis_frames_planned": total, "bytes": size}


# ------------------------------------------------------------------------------ one build (child process)
CHILD = r"""
import json, logging, resource, sys, time
sys.path.insert(0, sys.argv[1])
data, db, workers, partition_bytes = sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
import workbench as wb
def peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
t0 = time.perf_counter()
worker_mb = []
if workers == 0:
    report = wb.build_database(data, db, progress=False, partition_bytes=partition_bytes)
else:
    import distributed
    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster) as client:
        report = wb.build_database(data, db, progress=False, scheduler=client, partition_bytes=partition_bytes)
        worker_mb = sorted(client.run(peak_mb).values())
seconds = time.perf_counter() - t0
print(json.dumps({"seconds": seconds, "frames": report.analysis_frames, "clips": report.clips,
                  "skipped": len(report.skipped), "partitions": report.partitions,
                  "driver_mb": peak_mb(), "worker_mb": worker_mb}))
"""


def run_build(data: Path, db: Path, workers: int, partition_bytes: int) -> dict:
    """Build ``data`` into ``db`` in a fresh process (``workers`` 0: in-process); its figures."""
    out = subprocess.run([sys.executable, "-c", CHILD, str(common.REPO_ROOT), str(data), str(db), str(workers),
                          str(partition_bytes)], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"build of {data} (workers={workers}) failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def same_database(a: Path, b: Path) -> bool:
    """Whether two databases hold the same clips table, canonical positions and segments."""
    import workbench as wb

    da, dbb = wb.open_database(a), wb.open_database(b)
    if not da.clips.equals(dbb.clips):
        return False
    for start in range(0, da.canonical_all.shape[0], 1 << 20):     # a million frames at a time
        if not np.array_equal(da.canonical_all[start:start + (1 << 20)], dbb.canonical_all[start:start + (1 << 20)]):
            return False
    sets = json.loads((da.generation / "retrieval.json").read_text())["sets"]
    return all(da.segments(s).equals(dbb.segments(s)) for s in sets)


# ------------------------------------------------------------------------------ queries
def query_figures(db_dir: Path, count: int, seed: int) -> dict[str, float]:
    import bench_retrieval as br

    import workbench as wb
    from workbench.database.search import database_index
    from workbench.retrieval.query import FUZZY_MIN_FRAMES

    db = wb.open_database(db_dir)
    index, table = database_index(db, "table1", min_frames=FUZZY_MIN_FRAMES)
    rng = np.random.default_rng(seed)
    latency = br.query_latency(index, table, db.clips, br.random_queries(table, "table1", count, rng))
    ids = db.clips["clip_id"]
    walks = ids[ids.str.endswith("dataset-1_walk_normal_001")]
    # the Bandai walk's gait cycle; in a corpus too small to hold it, the longest clip's start
    walk = walks.iloc[0] if len(walks) else ids.iloc[int(db.clips["frames"].to_numpy().argmax())]
    q = db.query_from_clip(walk, "legs", 3, min(51, int(db.clip(walk)["frames"]) - 1))
    hits = db.search(q)
    times = []
    for _ in range(9):
        t0 = time.perf_counter()
        db.search(q)
        times.append(time.perf_counter() - t0)
    return {"query_median_ms": latency["median_ms"], "query_p99_ms": latency["p99_ms"],
            "query_with_table_median_ms": latency["table_median_ms"], "query_median_hits": latency["median_hits"],
            "walk_search_ms": common.median(times) * 1e3, "walk_hits": len(hits), "walk_clip": str(walk),
            "index_segments": int(index.n_segments)}


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> dict:
    parser = common.base_parser(__doc__.splitlines()[0], runs=1)
    parser.add_argument("--frames", default="100000,1000000,10000000",
                        help="comma-separated corpus sizes in analysis frames")
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes (one thread each)")
    parser.add_argument("--tmp", default=None, help="folder for the corpora and databases (default: system temp)")
    parser.add_argument("--queries", type=int, default=200, help="random fuzzy queries on the largest database")
    parser.add_argument("--partition-bytes", type=int, default=None, help="bytes of files per build task")
    parser.add_argument("--keep", action="store_true", help="keep the corpora and databases")
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args(argv)
    from workbench.database.partition import PARTITION_BYTES

    sizes = [int(float(s)) for s in args.frames.split(",")]
    partition_bytes = args.partition_bytes or PARTITION_BYTES
    bases = base_clips(common.mocap_root())
    print(f"{len(bases)} base clips, {sum(b.analysis_frames for b in bases):,} analysis frames", file=sys.stderr)
    rows, per_size = [], []
    tmp_root = Path(tempfile.mkdtemp(prefix="bench_scale_", dir=args.tmp))
    queries: dict[str, float] = {}
    try:
        for size in sizes:
            work = tmp_root / f"n{size}"
            corpus, t_write = common.timed(lambda: write_corpus(work / "data", bases, size, args.seed))  # noqa: B023
            print(f"corpus {size:,}: {corpus['files']:,} files, {corpus['bytes'] / 2**20:,.0f} MB written in "
                  f"{t_write:.1f} s", file=sys.stderr)
            inproc = run_build(work / "data", work / "db_inprocess", 0, partition_bytes)
            print(f"  in-process {inproc['seconds']:.1f} s", file=sys.stderr)
            dask = run_build(work / "data", work / "db_dask", args.workers, partition_bytes)
            print(f"  dask       {dask['seconds']:.1f} s", file=sys.stderr)
            same = same_database(work / "db_inprocess", work / "db_dask")
            if size == max(sizes):
                queries = query_figures(work / "db_dask", args.queries, args.seed)
            per_size.append({"frames": dask["frames"], "files": corpus["files"], "mb": corpus["bytes"] / 2**20,
                             "inprocess": inproc, "dask": dask, "same": same})
            for mode, r in (("in-process", inproc), (f"dask {args.workers} workers", dask)):
                rows.append([f"{r['frames']:,}", mode, f"{r['seconds']:.1f}", f"{r['frames'] / r['seconds']:,.0f}",
                             f"{r['driver_mb']:,.0f}",
                             " / ".join(f"{m:,.0f}" for m in r["worker_mb"]) or "-", r["partitions"],
                             "yes" if same else "NO"])
            if not args.keep:
                shutil.rmtree(work, ignore_errors=True)
    finally:
        if not args.keep:
            shutil.rmtree(tmp_root, ignore_errors=True)

    common.print_table(["frames", "build", "seconds", "frames/s", "peak MB (build)", "peak MB (workers)",
                        "partitions", "same db"], rows, title="Database build: in-process against Dask")
    largest = per_size[-1]
    ratios = [f"{s['frames']:,}: {s['inprocess']['seconds'] / s['dask']['seconds']:.2f}x" for s in per_size]
    print("in-process time / Dask time: " + ", ".join(ratios))
    peak = max(max([s["inprocess"]["driver_mb"], s["dask"]["driver_mb"], *s["dask"]["worker_mb"]]) for s in per_size)
    print(f"largest process: {peak:,.0f} MB (target < {TARGET_PEAK_MB:,.0f}: "
          f"{'met' if peak < TARGET_PEAK_MB else 'NOT met'})")
    if queries:
        print(f"queries on {largest['frames']:,} frames ({queries['index_segments']:,} fuzzy segments): "
              f"median {queries['query_median_ms']:.3f} ms, p99 {queries['query_p99_ms']:.3f} ms "
              f"(target median < {TARGET_QUERY_MS:g} ms: "
              f"{'met' if queries['query_median_ms'] < TARGET_QUERY_MS else 'NOT met'}); with the hits table "
              f"{queries['query_with_table_median_ms']:.3f} ms (median {queries['query_median_hits']:.0f} hits); "
              f"db.search of {queries['walk_clip']}: {queries['walk_search_ms']:.1f} ms "
              f"for {queries['walk_hits']:,} hits")
    figures = {
        "frames": largest["frames"],
        "build_s_inprocess": largest["inprocess"]["seconds"],
        "build_s_dask": largest["dask"]["seconds"],
        "ratio_inprocess_over_dask": largest["inprocess"]["seconds"] / largest["dask"]["seconds"],
        "fps_inprocess": largest["frames"] / largest["inprocess"]["seconds"],
        "fps_dask": largest["frames"] / largest["dask"]["seconds"],
        "peak_rss_mb": peak,
        "peak_rss_mb_inprocess": largest["inprocess"]["driver_mb"],
        "peak_rss_mb_dask_driver": largest["dask"]["driver_mb"],
        "peak_rss_mb_dask_worker": max(largest["dask"]["worker_mb"], default=0.0),
        "workers": args.workers,
        "partitions": largest["dask"]["partitions"],
        "same_database": all(s["same"] for s in per_size),
        "sizes": [{"frames": s["frames"], "files": s["files"], "build_s_inprocess": s["inprocess"]["seconds"],
                   "build_s_dask": s["dask"]["seconds"]} for s in per_size],
        **queries,
    }
    if args.json:
        common.emit_json(figures)
    return figures


if __name__ == "__main__":
    main()
