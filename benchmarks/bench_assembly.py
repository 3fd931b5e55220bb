"""Partial-figure assembly speed: all ordered pairs of 30 real punch hits.

The punch query of the thesis sets (Bandai ``dataset-1_punch_normal_002``, arms, native
frames 40-120, fuzzy, own clip excluded) is run on the corpus database; its first 30 hits
on one rig (the CMU boxing takes, ``cmu_bfa_m21``, 60 fps: the rig with the most punch hits;
one rig, so no pair goes through the slower cross-rig transfer) give 30 * 29 = 870 ordered
(base, donor) pairs, each assembled with :class:`workbench.ops.batch.AssemblyBatch` with its
defaults (Bezier alignment, statistical adjustment of both shoulders on rotation vectors,
``adjust_space="rotvec"``). Clip motions and angles are read once per batch (untimed warm-up run), as
a batch does; the timed runs assemble every pair. Reported: median over ``--runs`` of
assemblies per second, median milliseconds per assembly.

Usage: ``python benchmarks/bench_assembly.py [--runs 5] [--db DB] [--adjust-space rotvec|euler|euler_auto]
[--json]``. Without
``--db`` the corpus database is built in a temporary folder from ``../shared/mocap``.
Target: >= 200 assemblies/s.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402
from workbench.ops.batch import AssemblyBatch  # noqa: E402

PUNCH, PUNCH_FRAMES = "bandai_ds1/dataset-1_punch_normal_002", (40, 120)
N_HITS = 30
TARGET = 200.0


def main() -> None:
    parser = common.base_parser(__doc__.splitlines()[0])
    parser.add_argument("--db", help="an existing corpus database folder")
    parser.add_argument("--adjust-space", default="rotvec", choices=("rotvec", "euler", "euler_auto"),
                        help="where the critical joint's adjustment runs (default: the assembly's default)")
    args = parser.parse_args()
    tmp = None
    if args.db:
        db_dir = Path(args.db)
    else:
        tmp = tempfile.TemporaryDirectory()
        db_dir = Path(tmp.name) / "db"
        wb.build_database(common.mocap_root(), db_dir, progress=False)
    db = wb.open_database(db_dir)
    hits = db.search(db.query_from_clip(PUNCH, "arms", *PUNCH_FRAMES), exclude_clip=True)
    rig = hits["source"].value_counts().index[0]
    hits = hits[hits["source"] == rig].head(N_HITS)
    batch = AssemblyBatch(db, hits, "arms", adjust_space=args.adjust_space)
    for i in range(len(batch)):          # warm-up: clip motions, angles, knots read once
        batch[i]
    per_run = []
    for _ in range(args.runs):
        _, seconds = common.timed(lambda: [batch[i] for i in range(len(batch))])
        per_run.append(seconds)
    one = []
    for i in range(0, len(batch), 7):
        t0 = time.perf_counter()
        batch[i]
        one.append(time.perf_counter() - t0)
    seconds = common.median(per_run)
    figures = {
        "assemblies_per_s": common.rate(len(batch), seconds),
        "pairs": len(batch),
        "hits": len(hits),
        "rig": rig,
        "median_ms_per_assembly": float(np.median(one) * 1e3),
        "frames_per_assembly": float(np.mean([batch.correspondence(i).n_frames for i in range(0, len(batch), 7)])),
        "adjust_space": args.adjust_space,
        "runs": args.runs,
        "target_assemblies_per_s": TARGET,
    }
    common.print_table(["figure", "value"], [[k, v] for k, v in figures.items()],
                       title=f"assembly of all ordered pairs of {len(hits)} punch hits ({rig})")
    if args.json:
        common.emit_json(figures)
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
