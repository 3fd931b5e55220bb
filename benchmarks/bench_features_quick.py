"""Quick benchmark: relational feature extraction + run-length segmentation, frames per second.

Synthetic walk (workbench.features.synthetic), float32, tiled to ``--frames`` frames
(default 1,000,000), one core. For each feature set: ``compute_features`` then
``segments.encode_vectors`` + ``segments.run_lengths``; best of ``--repeat`` runs.

Targets (lead's benchmark): table1 >= 1,000,000 frames/s, catalogue >= 200,000 frames/s.

    .venv/bin/python benchmarks/bench_features_quick.py [--frames N] [--repeat R] [--json]
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from workbench import segments
from workbench.features import compute_features, feature_set
from workbench.features.synthetic import synthetic_walk

TARGETS = {"table1": 1_000_000, "legs": None, "arms_motion": None, "catalogue": 200_000}


def walk_frames(n_frames: int) -> np.ndarray:
    """(n_frames, R, 3) float32: a 3000-frame noisy curved walk tiled (jumps at tile borders)."""
    base = synthetic_walk(3000, 30.0, turn_deg_per_s=12.0, noise_m=0.003, seed=1)
    reps = -(-n_frames // base.shape[0])
    return np.ascontiguousarray(np.tile(base, (reps, 1, 1))[:n_frames])


def time_set(pos: np.ndarray, name: str, repeat: int) -> dict:
    fs = feature_set(name)
    best_features = best_total = float("inf")
    n_segments = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        values = compute_features(pos, 30.0, fs)
        t1 = time.perf_counter()
        codes = segments.encode_vectors(values, fs.cardinalities)
        starts, _ = segments.run_lengths(codes)
        t2 = time.perf_counter()
        best_features = min(best_features, t1 - t0)
        best_total = min(best_total, t2 - t0)
        n_segments = int(starts.size)
    n = pos.shape[0]
    return {
        "feature_set": name,
        "n_features": fs.n_features,
        "frames": n,
        "segments": n_segments,
        "features_s": best_features,
        "total_s": best_total,
        "frames_per_s": n / best_total,
        "target_frames_per_s": TARGETS.get(name),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="end with one JSON line of figures")
    args = parser.parse_args()

    pos = walk_frames(args.frames)
    rows = [time_set(pos, name, args.repeat) for name in TARGETS]
    print(f"{'feature set':<12} {'n':>3} {'frames':>9} {'segments':>9} {'features s':>11} "
          f"{'+segments s':>12} {'frames/s':>12} {'target':>10}  ok")
    for r in rows:
        target = r["target_frames_per_s"]
        ok = "" if target is None else ("yes" if r["frames_per_s"] >= target else "NO")
        print(f"{r['feature_set']:<12} {r['n_features']:>3} {r['frames']:>9} {r['segments']:>9} "
              f"{r['features_s']:>11.3f} {r['total_s']:>12.3f} {r['frames_per_s']:>12,.0f} "
              f"{'' if target is None else f'{target:,}':>10}  {ok}")
    if args.json:
        print(json.dumps({"benchmark": "features_quick", "results": rows}))


if __name__ == "__main__":
    main()
