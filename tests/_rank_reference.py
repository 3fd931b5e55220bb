"""Brute-force ranking scores, for the tests (no ``workbench`` import, on purpose).

Plain Python loops over DTW cells: a trajectory is a list of frames, a frame a list of
floats. The definition re-implemented (workbench.retrieval.rank's module doc):

* a hit ``(clip, start, end)`` (analysis frames, inclusive) has the window
  ``max(start - pad, 0) .. min(end + pad, n - 1)``, ``pad = floor(margin * (end - start + 1))``;
* windows of one clip that overlap or touch, chained, form a group; the group's stretch runs
  from its least first to its greatest last frame;
* the DTW sees every ``step``-th frame of the query (from frame 0) and of the stretch (from
  its first frame); steps (1,1), (2,1), (1,2), the skipped cell charged, open begin;
* the score is the least ``D[m-1][j] / m`` over stepped stretch frames ``j`` inside the
  hit's own window (inf when there is none or no alignment fits).
"""
from __future__ import annotations

import math

INF = float("inf")


def distance(a: list[float], b: list[float]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def subsequence_costs(query: list[list[float]], frames: list[list[float]]) -> list[float]:
    """``D[m-1][j] / m`` for every end frame j: the cheapest alignment of the whole query
    ending at j, starting anywhere (open begin)."""
    m, n = len(query), len(frames)
    c = [[distance(query[i], frames[j]) for j in range(n)] for i in range(m)]
    D = [[INF] * n for _ in range(m)]
    for j in range(n):
        D[0][j] = c[0][j]
    for i in range(1, m):
        for j in range(n):
            best = INF
            if j >= 1:
                best = min(best, D[i - 1][j - 1])
                if i >= 2:
                    best = min(best, D[i - 2][j - 1] + c[i - 1][j])
            if j >= 2:
                best = min(best, D[i - 1][j - 2] + c[i][j - 1])
            D[i][j] = c[i][j] + best
    return [D[m - 1][j] / m for j in range(n)]


def windows(hits: list[tuple[int, int, int]], clip_frames: list[int], margin: float) -> list[tuple[int, int]]:
    out = []
    for clip, start, end in hits:
        pad = math.floor(margin * (end - start + 1))
        out.append((max(start - pad, 0), min(end + pad, clip_frames[clip] - 1)))
    return out


def stretches(hits: list[tuple[int, int, int]], wins: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The stretch of each hit's group: grow a hit's window by every window of its clip that
    overlaps or touches it, until nothing changes."""
    out = []
    for k, (clip, _, _) in enumerate(hits):
        lo, hi = wins[k]
        changed = True
        while changed:
            changed = False
            for o, (c2, _, _) in enumerate(hits):
                a, b = wins[o]
                if c2 == clip and a <= hi + 1 and b >= lo - 1 and (a < lo or b > hi):
                    lo, hi = min(lo, a), max(hi, b)
                    changed = True
        out.append((lo, hi))
    return out


def rank_scores(query: list[list[float]], clips: list[list[list[float]]], hits: list[tuple[int, int, int]],
                margin: float, step: int, only: list[int] | None = None) -> list[float]:
    """Score of each hit ``(clip index, start, end)`` of ``clips`` (one trajectory each), or
    of the hits numbered ``only`` (every hit still counts for the stretches)."""
    q = query[::step]
    wins = windows(hits, [len(c) for c in clips], margin)
    groups = stretches(hits, wins)
    out = []
    for k in (range(len(hits)) if only is None else only):
        (clip, _, _), (w0, w1), (g0, g1) = hits[k], wins[k], groups[k]
        frames = list(range(g0, g1 + 1, step))
        costs = subsequence_costs(q, [clips[clip][f] for f in frames])
        inside = [cost for f, cost in zip(frames, costs) if w0 <= f <= w1]
        out.append(min(inside) if inside else INF)
    return out
