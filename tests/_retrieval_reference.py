"""Brute-force hits of set queries, for the tests (no ``workbench`` import, on purpose).

A database is a list of clips, each the list of its segments' codes ``w_0 .. w_{M-1}``; a
query is a list of sets ``V_1 .. V_L`` of codes. Results are ``(clip, first, last)``
triples of 0-based segment numbers, sorted.
"""
from __future__ import annotations


def sets_hits(clips: list[list[int]], sets: list[set[int]]) -> list[tuple[int, int, int]]:
    """Thesis 3.1.2, literally: every k with ``w_{k+l} in V_l`` for l = 0 .. L-1."""
    L = len(sets)
    hits = []
    for c, w in enumerate(clips):
        for k in range(len(w) - L + 1):
            if all(w[k + l] in sets[l] for l in range(L)):
                hits.append((c, k, k + L - 1))
    return hits


def adaptive_hits_by_cuts(clips: list[list[int]], sets: list[set[int]]) -> list[tuple[int, int, int]]:
    """Adaptive fuzzy hits by enumeration: every stretch ``w_k .. w_e``, maximal (``w_{k-1}``
    not in V_1, ``w_{e+1}`` not in V_L), that can be cut into L non-empty consecutive runs,
    run l all in V_l -- every cut is tried, nothing assumes consecutive sets disjoint.
    Cubic per clip: for small cases."""
    hits = []
    for c, w in enumerate(clips):
        n = len(w)
        for k in range(n):
            if k > 0 and w[k - 1] in sets[0]:
                continue
            for e in range(k, n):
                if e < n - 1 and w[e + 1] in sets[-1]:
                    continue
                starts = {k}                          # where the next run may begin
                for V in sets:
                    ends = set()
                    for s in starts:
                        p = s
                        while p <= e and w[p] in V:
                            p += 1
                            ends.add(p)
                    starts = ends
                if e + 1 in starts:
                    hits.append((c, k, e))
    return hits


def adaptive_hits_by_runs(clips: list[list[int]], sets: list[set[int]]) -> list[tuple[int, int, int]]:
    """Adaptive fuzzy hits by merging runs: from each segment that opens a run of V_1, take
    the whole run of consecutive segments in V_1 as one segment, then the whole run in V_2
    right after it, and so on (linear per start: for the real corpus)."""
    hits = []
    for c, w in enumerate(clips):
        n = len(w)
        for k in range(n):
            if w[k] not in sets[0] or (k > 0 and w[k - 1] in sets[0]):
                continue
            p, ok = k, True
            for V in sets:
                run = 0
                while p + run < n and w[p + run] in V:
                    run += 1
                if run == 0:
                    ok = False
                    break
                p += run
            if ok:
                hits.append((c, k, p - 1))
    return hits


def reference_hits(db, feature_set: str, sets, adaptive: bool, exclude: str | None = None) -> list[tuple]:
    """Hits ``(clip_id, start_segment, end_segment, start_frame, end_frame)`` of a database
    by :func:`sets_hits` (or :func:`adaptive_hits_by_runs`) on its exact stored segments
    (``db.segments(feature_set)``: code, seg_no, native frames), sorted by clip id, then
    start; ``sets`` are arrays or sets of codes."""
    seg = db.segments(feature_set).sort_values(["clip_id", "seg_no"])
    ids, clips, frames = [], [], []
    for clip_id, g in seg.groupby("clip_id", sort=True):
        ids.append(clip_id)
        clips.append(g["code"].tolist())
        frames.append((g["start_frame_native"].tolist(), g["end_frame_native"].tolist()))
    wanted = [{int(c) for c in s} for s in sets]
    triples = (adaptive_hits_by_runs if adaptive else sets_hits)(clips, wanted)
    return [(ids[c], a, b, frames[c][0][a], frames[c][1][b]) for c, a, b in triples if ids[c] != exclude]


def as_rows(hits) -> list[tuple]:
    """A hits table's (clip_id, start_segment, end_segment, start_frame, end_frame) rows."""
    cols = ["clip_id", "start_segment", "end_segment", "start_frame", "end_frame"]
    return [tuple(r) for r in hits[cols].itertuples(index=False, name=None)]
