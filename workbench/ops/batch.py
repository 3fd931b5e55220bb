"""Assembly from hits tables: segment knots of a hit, ``wb.assemble``, and batches of pairs.

The database-facing side of :mod:`workbench.ops.assemble` (which is pure): a hit's segments
are those of the (fuzzy) segment sequence the query was matched against
(:func:`workbench.database.search.database_index`), so query segment ``l`` maps to the
``l``-th segment of that sequence, however many stored segments it merges.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..core.motion import Motion
from ..errors import AssemblyError
from .assemble import AssemblyParts, assemble_motions, critical_joints, figure_joints
from .correspond import Correspondence, correspond, segment_knots

HitLike = Any   # a row of a hits table (pd.Series) or a mapping with clip_id, start/end_segment


def _figure_feature_set(figure: str | Sequence[str]) -> str:
    return figure if isinstance(figure, str) and figure in ("arms", "legs") else (
        "legs" if isinstance(figure, str) and "leg" in figure.split("_") else "arms")


class SegmentLookup:
    """Native segment knots of hits, from the segment sequence a query was matched against.

    ``db``: the database; ``feature_set``, ``features``, ``min_frames``: that sequence (as
    in :func:`workbench.database.search.database_index`; defaults: all the set's features,
    the fuzzy rule's :data:`workbench.retrieval.query.FUZZY_MIN_FRAMES`). The table is split
    by clip once.
    """

    def __init__(self, db: Any, feature_set: str, features: Sequence[str] | None = None,
                 min_frames: int | None = None):
        from ..database.search import database_index
        from ..retrieval.query import FUZZY_MIN_FRAMES

        mf = FUZZY_MIN_FRAMES if min_frames is None else int(min_frames)
        _, table = database_index(db, feature_set, features, mf)
        seg = table["seg_no"].to_numpy(np.int64)
        self._first = table["first_seg"].to_numpy(np.int64) if "first_seg" in table.columns else seg
        self._last = table["last_seg"].to_numpy(np.int64) if "last_seg" in table.columns else seg
        self._start = table["start_frame_native"].to_numpy(np.int64)
        self._end = table["end_frame_native"].to_numpy(np.int64)
        codes, uniques = pd.factorize(table["clip_id"].astype(str), sort=False)
        order = np.argsort(codes, kind="stable")
        bounds = np.searchsorted(codes[order], np.arange(len(uniques) + 1))
        self._rows = {str(c): order[bounds[i]:bounds[i + 1]] for i, c in enumerate(uniques)}

    def knots(self, hit: HitLike) -> np.ndarray:
        """Knots ``(L + 1,)`` (native frames) of the hit's ``L`` segments."""
        clip = str(hit["clip_id"])
        rows = self._rows.get(clip)
        if rows is None:
            raise AssemblyError(f"clip {clip!r} has no segments in this sequence")
        first, last = self._first[rows], self._last[rows]
        i = np.searchsorted(first, int(hit["start_segment"]))
        k = np.searchsorted(last, int(hit["end_segment"]))
        s0, s1 = int(hit["start_segment"]), int(hit["end_segment"])
        if i >= rows.size or k >= rows.size or first[i] != s0 or last[k] != s1:
            raise AssemblyError(f"hit {clip} segments {s0}..{s1} do not start and end "
                                "on segments of this sequence: pass the query's feature_set / features / min_frames")
        r = rows[i:k + 1]
        knots = segment_knots(self._start[r], self._end[r])
        if "start_frame" in hit and (knots[0] != int(hit["start_frame"]) or knots[-1] != int(hit["end_frame"])):
            raise AssemblyError(f"hit {clip}: segments give frames {knots[0]}..{knots[-1]}, the hit says "
                                f"{hit['start_frame']}..{hit['end_frame']}")
        return knots


class AssemblyBatch:
    """Assemblies of ordered pairs (base, donor) of one hits table, computed on demand.

    ``table``: one row per assembly -- assembly_id, base, donor (row positions in
    ``hits``), base_clip, donor_clip, figure, method, adjust, adjust_space. ``batch[i]`` is assembly
    ``i``'s Motion; each clip's motion and unwrapped angles are read once per batch.

    Args:
        db: the database the hits come from.
        hits: a hits table of one query (``db.search(q)``).
        figure, critical_joint, method, adjust, smooth_sigma, adjust_space: see :func:`assemble`.
        pairs: ``None`` for all ``n (n - 1)`` ordered pairs, or a number of pairs drawn
            without replacement with ``seed``.
        same_rig_only: keep only pairs whose two clips share a skeleton (cross-rig pairs go
            through the role bone transfer of :mod:`workbench.ops.transfer`, slower).
        query: the RetrievalQuery of the hits (its features and fuzzy rule), if not the
            default fuzzy one of the figure's feature set.
    """

    def __init__(self, db: Any, hits: pd.DataFrame, figure: str | Sequence[str] = "arms",
                 critical_joint: str | Sequence[str] | None = None, method: str = "bezier", adjust: bool = True,
                 *, pairs: int | None = None, seed: int = 0, same_rig_only: bool = False, query: Any = None,
                 smooth_sigma: float = 0.0, trim: bool = True, adjust_space: str = "rotvec"):
        self.adjust_space = adjust_space
        self.db, self.hits = db, hits.reset_index(drop=True)
        self.figure, self.critical_joint, self.method, self.adjust = figure, critical_joint, method, adjust
        self.smooth_sigma, self.trim = smooth_sigma, trim
        fs = getattr(query, "feature_set", None) or _figure_feature_set(figure)
        self.segments = SegmentLookup(db, fs, getattr(query, "features", None), getattr(query, "min_frames", None))
        self._parts: dict[str, AssemblyParts] = {}
        self._joints: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._knots: dict[int, np.ndarray] = {}
        n = len(self.hits)
        b, d = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        keep = b != d
        if same_rig_only:
            skel = db.clips.set_index("clip_id")["skeleton"].reindex(self.hits["clip_id"].astype(str)).to_numpy()
            keep &= skel[b] == skel[d]
        b, d = b[keep], d[keep]
        if pairs is not None and pairs < b.size:
            pick = np.sort(np.random.default_rng(seed).choice(b.size, size=int(pairs), replace=False))
            b, d = b[pick], d[pick]
        clip = self.hits["clip_id"].astype(str).to_numpy()
        self._pairs, self._clips = (b, d), clip
        self.table = pd.DataFrame({"assembly_id": np.arange(b.size), "base": b, "donor": d,
                                   "base_clip": clip[b], "donor_clip": clip[d],
                                   "figure": [figure if isinstance(figure, str) else "+".join(figure)] * b.size,
                                   "method": method, "adjust": adjust, "adjust_space": adjust_space})

    def __len__(self) -> int:
        return len(self.table)

    def parts(self, clip_id: str) -> AssemblyParts:
        """The clip's motion and unwrapped angles (read once per batch)."""
        p = self._parts.get(clip_id)
        if p is None:
            p = self._parts[clip_id] = AssemblyParts.of(self.db.motion(clip_id))
        return p

    def knots(self, hit_row: int) -> np.ndarray:
        k = self._knots.get(hit_row)
        if k is None:
            k = self._knots[hit_row] = self.segments.knots(self.hits.iloc[hit_row])
        return k

    def joints(self, parts: AssemblyParts) -> tuple[np.ndarray, np.ndarray]:
        """(figure joints, critical joints) on the clip's rig."""
        skel = parts.motion.skeleton
        key = (skel.joint_names,)
        got = self._joints.get(key)
        if got is None:
            from ..retrieval.query import infer_body_map

            bm = infer_body_map(parts.motion)
            got = self._joints[key] = (figure_joints(skel, bm, self.figure),
                                       critical_joints(skel, bm, self.figure, self.critical_joint))
        return got

    def correspondence(self, i: int) -> Correspondence:
        """Segment correspondence of assembly ``i`` (with what was trimmed)."""
        b, d = int(self._pairs[0][i]), int(self._pairs[1][i])
        bp, dp = self.parts(self._clips[b]), self.parts(self._clips[d])
        return correspond(self.knots(b), self.knots(d), bp.motion.fps, dp.motion.fps, self.trim)

    def __getitem__(self, i: int) -> Motion:
        b, d = int(self._pairs[0][i]), int(self._pairs[1][i])
        bp, dp = self.parts(self._clips[b]), self.parts(self._clips[d])
        joints, critical = self.joints(bp)
        corr = correspond(self.knots(b), self.knots(d), bp.motion.fps, dp.motion.fps, self.trim)
        return assemble_motions(bp, dp, corr, joints, critical, self.method, self.adjust, self.smooth_sigma,
                                self.adjust_space)

    def __iter__(self):
        return (self[i] for i in range(len(self)))


def assemble(db: Any, base: HitLike | Motion, donor: HitLike, figure: str | Sequence[str] = "arms",
             critical_joint: str | Sequence[str] | None = None, method: str = "bezier", adjust: bool = True,
             *, base_knots: Sequence[int] | None = None, query: Any = None, trim: bool = True,
             smooth_sigma: float = 0.0, adjust_space: str = "rotvec") -> Motion:
    """A new motion: ``base`` with the partial ``figure`` of ``donor``, aligned segment by
    segment to the base's timing and with the critical joint statistically adjusted.

    Args:
        db: the database the hits come from.
        base: a row of ``db.search(...)``, or a Motion (e.g. an edited query) with
            ``base_knots``, its segments' knots in its own frames (see
            :mod:`workbench.ops.correspond`).
        donor: a row of the same hits table.
        figure: ``"arms"``, ``"legs"`` (or one side: ``"left_arm"`` ...), or role / joint names
            whose subtrees make the figure.
        critical_joint: role or joint name(s); default: the shoulders for arms, the chest for
            legs (thesis section 3.2.2).
        method: ``"bezier"`` (unwrapped Euler angles, thesis), ``"slerp"`` or ``"squad"``
            (quaternions, C0 / C1), see :mod:`workbench.ops.align`.
        adjust: apply the statistical adjustment to the critical joint.
        query: the hits' RetrievalQuery, when not the default fuzzy query of the figure's set.
        trim: trim the donor's first/last segment to the base's duration.
        smooth_sigma: an extra Gaussian pass over the aligned angles (frames; 0 = none).
        adjust_space: ``"rotvec"`` (default), ``"euler"`` (thesis) or ``"euler_auto"``,
            see :func:`workbench.ops.assemble.adjust_critical`.

    Returns:
        a Motion on the base's rig over the base hit's frames (at its frame rate).
    """
    fs = getattr(query, "feature_set", None) or _figure_feature_set(figure)
    lookup = SegmentLookup(db, fs, getattr(query, "features", None), getattr(query, "min_frames", None))
    dp = AssemblyParts.of(db.motion(str(donor["clip_id"])))
    if isinstance(base, Motion):
        if base_knots is None:
            raise AssemblyError("a Motion base needs base_knots: its segments' knots in its own frames")
        bp, bk = AssemblyParts.of(base), np.asarray(base_knots, dtype=np.int64)
    else:
        bp, bk = AssemblyParts.of(db.motion(str(base["clip_id"]))), lookup.knots(base)
    from ..retrieval.query import infer_body_map

    bm = infer_body_map(bp.motion)
    skel = bp.motion.skeleton
    corr = correspond(bk, lookup.knots(donor), bp.motion.fps, dp.motion.fps, trim)
    return assemble_motions(bp, dp, corr, figure_joints(skel, bm, figure),
                            critical_joints(skel, bm, figure, critical_joint), method, adjust, smooth_sigma,
                            adjust_space)
