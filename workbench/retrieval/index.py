"""Inverted-list index over feature segments, fuzzy queries and hits (thesis 3.1.2).

Terms (thesis 3.1.2, after Müller, Röder and Clausen 2005):

* The database of one feature set is the concatenation of every clip's segment sequence
  ``w_1 .. w_M``; a *global position* ``k`` (0-based here) names one segment. Clips occupy
  contiguous position ranges ``clip_offsets[c] .. clip_offsets[c + 1] - 1`` in clip order and
  ``seg_no`` (0-based) order within a clip.
* The inverted list ``L(v)`` of a feature vector ``v`` is the sorted array of positions whose
  segment has vector ``v``; it is stored in CSR form (``list_codes`` sorted, ``list_offsets``,
  ``list_positions``), keyed by the mixed-radix code of :func:`workbench.segments.encode_vectors`.
* A query is a sequence of sets of allowed vectors ``V_1 .. V_L`` with consecutive sets
  disjoint. A hit is a position ``k`` with ``w_{k+l-1} in V_l`` for every ``l`` and all of
  ``k .. k+L-1`` in one clip:

      Hit = ∩_l (L(V_l) − l + 1),   L(V) = ∪_{v in V} L(v)   (computed per clip)

Fuzziness: a query built from a segment sequence is made fuzzy by *masking* features: a
masked feature may take any value, so ``V_l`` is every vector that agrees with the source
segment on the unmasked features. Two consecutive source segments that differ only in masked
features then give the same set; they are merged into one set (``overlap="merge"``), which is
exactly the segment sequence the source would have had if it had been segmented on the
unmasked features alone. Other overlaps (possible with per-segment masks or hand-written
sets) are merged into their union under ``overlap="merge"`` or rejected with
``overlap="error"``. A known consequence: under the formula above a database stretch that
splits into several segments only in masked features (or into several vectors of one set)
is not re-merged, so a hit may start or end inside such a stretch, and a stretch whose
segments all lie in one ``V_l`` fills several set positions. Müller et al. (2005) call the
remedy "adaptive fuzzy hits": :func:`search_adaptive_positions` merges database segments
that fall consecutively into the same ``V_l`` before matching. Hamming-distance fuzziness is
not offered because its neighbourhoods overlap for almost every pair of consecutive
segments. (:mod:`workbench.retrieval.query` names these ways of matching: ``fuzzy="sets"``
is the formula above, the thesis's; ``fuzzy="adaptive"`` Müller's.)

:func:`search` drives the intersection with the smallest ``L(V_l)`` and tests the other
positions with a boolean table over codes, which is equivalent to the literal intersection
done by :func:`search_reference`.
"""
from __future__ import annotations

import bisect
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import pandas as pd

from ..durable import atomic_open
from ..errors import OutOfRangeError, QueryError, TableError, UnknownNameError
from .segments import SEGMENT_COLUMNS, decode_codes, encode_vectors, radix_weights, run_lengths, validate_cardinalities

__all__ = [
    "HITS_COLUMNS",
    "Hits",
    "GramLists",
    "InvertedIndex",
    "Query",
    "clip_labels",
    "counts_by_class",
    "filter_sort_hits",
    "hits_table",
    "search",
    "search_adaptive_positions",
    "search_reference",
]

INDEX_FORMAT_VERSION = 1
HITS_COLUMNS: tuple[str, ...] = (
    "clip_id", "action_class", "style", "source", "start_segment", "end_segment",
    "start_frame", "end_frame", "duration_s",
)


# --------------------------------------------------------------------------------------
# index
# --------------------------------------------------------------------------------------

# code spaces up to this size get a dense code -> rank table (int64, 2 MiB at most)
_DENSE_CODES = 1 << 18


class InvertedIndex:
    """Inverted lists over the segments of one feature set; numpy arrays only.

    Attributes
    ----------
    feature_set : str
    feature_names : tuple[str, ...] (n,)
    cardinalities : (n,) int64
    clip_ids : (C,) str
    clip_offsets : (C + 1,) int64, clip ``c`` holds positions ``clip_offsets[c] .. clip_offsets[c+1]-1``
    seg_code : (S,) int64 code of each global position
    list_codes : (U,) int64 sorted distinct codes present
    list_offsets : (U + 1,) int64, ``L(list_codes[u]) = list_positions[list_offsets[u]:list_offsets[u+1]]``
    list_positions : (S,) int64 positions grouped by code, ascending within a code
    seg_rank : (S,) int32 index ``u`` of each position's code in ``list_codes`` (derived)
    seg_clip, seg_no, seg_left : (S,) clip index, 0-based segment number within the clip and
        number of later segments in the same clip (derived)
    """

    def __init__(
        self,
        *,
        feature_set: str,
        feature_names: Sequence[str],
        cardinalities: Sequence[int] | np.ndarray,
        clip_ids: Sequence[str] | np.ndarray,
        clip_offsets: np.ndarray,
        seg_code: np.ndarray,
        list_codes: np.ndarray,
        list_offsets: np.ndarray,
        list_positions: np.ndarray,
        source: str = "arrays",
    ) -> None:
        self.feature_set = str(feature_set)
        self.cardinalities = validate_cardinalities(cardinalities)
        self.feature_names = tuple(str(x) for x in feature_names)
        self.clip_ids = np.asarray(clip_ids, dtype=str).reshape(-1)
        self.clip_offsets = np.asarray(clip_offsets, dtype=np.int64).reshape(-1)
        self.seg_code = np.asarray(seg_code, dtype=np.int64).reshape(-1)
        self.list_codes = np.asarray(list_codes, dtype=np.int64).reshape(-1)
        self.list_offsets = np.asarray(list_offsets, dtype=np.int64).reshape(-1)
        self.list_positions = np.asarray(list_positions, dtype=np.int64).reshape(-1)
        self._validate(source)
        n_seg = self.seg_code.size
        counts = np.diff(self.list_offsets)
        small = np.int32 if n_seg < 2**31 else np.int64
        self.seg_rank = np.empty(n_seg, dtype=small)
        self.seg_rank[self.list_positions] = np.repeat(np.arange(self.list_codes.size, dtype=small), counts)
        clip_len = np.diff(self.clip_offsets)
        self.seg_clip = np.repeat(np.arange(self.clip_ids.size, dtype=np.int64), clip_len)
        pos = np.arange(n_seg, dtype=np.int64)
        self.seg_no: np.ndarray = (pos - self.clip_offsets[:-1][self.seg_clip]).astype(small)
        self.seg_left: np.ndarray = (self.clip_offsets[1:][self.seg_clip] - 1 - pos).astype(small)
        self.list_counts = counts
        self.list_count_list: list[int] = counts.tolist()       # per-query sums over a few lists
        self.list_offset_list: list[int] = self.list_offsets.tolist()
        self._code_rank: np.ndarray | None = None             # made by ranks_of on first use
        self.card_list = self.cardinalities.tolist()           # for a cheap per-query check
        self._grams: dict[int, GramLists | None] = {}          # made by gram_lists on first use

    def _validate(self, source: str) -> None:
        n_seg = self.seg_code.size
        n_feat = self.cardinalities.size
        if len(self.feature_names) != n_feat:
            raise TableError(f"{source}: feature_names has {len(self.feature_names)} names for {n_feat} features")
        if self.clip_offsets.size != self.clip_ids.size + 1:
            raise TableError(
                f"{source}: clip_offsets has {self.clip_offsets.size} entries for {self.clip_ids.size} clips"
            )
        if self.clip_offsets[0] != 0 or self.clip_offsets[-1] != n_seg or np.any(np.diff(self.clip_offsets) < 0):
            raise TableError(f"{source}: clip_offsets must rise from 0 to the segment count {n_seg}")
        if self.list_offsets.size != self.list_codes.size + 1:
            raise TableError(
                f"{source}: list_offsets has {self.list_offsets.size} entries for {self.list_codes.size} codes"
            )
        if self.list_positions.size != n_seg:
            raise TableError(f"{source}: list_positions has {self.list_positions.size} entries for {n_seg} segments")
        if self.list_offsets[0] != 0 or self.list_offsets[-1] != n_seg or np.any(np.diff(self.list_offsets) <= 0):
            raise TableError(f"{source}: list_offsets must rise strictly from 0 to {n_seg}")
        if np.any(np.diff(self.list_codes) <= 0):
            raise TableError(f"{source}: list_codes must be strictly increasing")
        size = int(np.prod(self.cardinalities))
        if n_seg and (self.seg_code.min() < 0 or self.seg_code.max() >= size):
            raise TableError(f"{source}: seg_code outside 0..{size - 1}")
        if n_seg and (self.list_positions.min() < 0 or self.list_positions.max() >= n_seg):
            raise TableError(f"{source}: list_positions outside 0..{n_seg - 1}")
        # every position appears under its own code, ascending within a code (O(S), cheap)
        expected = np.repeat(self.list_codes, np.diff(self.list_offsets))
        if not np.array_equal(self.seg_code[self.list_positions], expected):
            raise TableError(f"{source}: list_positions do not match seg_code")
        step = np.diff(self.list_positions)
        new_list = np.zeros(max(n_seg - 1, 0), dtype=bool)
        inner = self.list_offsets[1:-1] - 1
        new_list[inner] = True
        if np.any((step <= 0) & ~new_list):
            raise TableError(f"{source}: list_positions must ascend within each inverted list")

    # ---- construction ---------------------------------------------------------------

    @classmethod
    def from_arrays(
        cls,
        codes: np.ndarray,
        clip_index: np.ndarray,
        seg_no: np.ndarray,
        clip_ids: Sequence[str],
        cardinalities: Sequence[int] | np.ndarray,
        feature_set: str = "",
        feature_names: Sequence[str] | None = None,
    ) -> InvertedIndex:
        """Build from per-segment arrays.

        Parameters
        ----------
        codes : (S,) int64 segment codes.
        clip_index : (S,) int index into ``clip_ids``.
        seg_no : (S,) int 0-based segment number within its clip; each clip's numbers must
            be exactly ``0 .. M_c - 1`` (any row order).
        clip_ids : (C,) clip ids; clips keep this order in the index.
        cardinalities : (n,) values per feature.
        """
        card = validate_cardinalities(cardinalities)
        names = tuple(feature_names) if feature_names is not None else tuple(f"f{j}" for j in range(card.size))
        codes = np.asarray(codes, dtype=np.int64).reshape(-1)
        clip_index = np.asarray(clip_index, dtype=np.int64).reshape(-1)
        seg_no = np.asarray(seg_no, dtype=np.int64).reshape(-1)
        ids = np.asarray([str(c) for c in clip_ids], dtype=str)
        if not (codes.size == clip_index.size == seg_no.size):
            raise TableError(
                f"codes, clip_index, seg_no: lengths {codes.size}, {clip_index.size}, {seg_no.size} differ"
            )
        if clip_index.size and (clip_index.min() < 0 or clip_index.max() >= ids.size):
            raise TableError(f"clip_index outside 0..{ids.size - 1}")
        order = np.lexsort((seg_no, clip_index))
        clip_sorted = clip_index[order]
        counts = np.bincount(clip_sorted, minlength=ids.size)
        clip_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        expected = np.arange(codes.size, dtype=np.int64) - clip_offsets[:-1][clip_sorted]
        bad = np.flatnonzero(seg_no[order] != expected)
        if bad.size:
            c = ids[clip_sorted[bad[0]]]
            raise TableError(f"seg_no of clip {str(c)!r}: segment numbers must be 0..M-1 without gaps or repeats "
                             f"(found {int(seg_no[order][bad[0]])} where {int(expected[bad[0]])} was expected)")
        seg_code = codes[order]
        list_codes, seg_rank, list_counts = np.unique(seg_code, return_inverse=True, return_counts=True)
        list_positions = np.argsort(seg_rank, kind="stable").astype(np.int64)
        list_offsets = np.concatenate([[0], np.cumsum(list_counts)]).astype(np.int64)
        return cls(feature_set=feature_set, feature_names=names, cardinalities=card, clip_ids=ids,
                   clip_offsets=clip_offsets, seg_code=seg_code, list_codes=list_codes,
                   list_offsets=list_offsets, list_positions=list_positions)

    @classmethod
    def from_segments(
        cls,
        segments: pd.DataFrame,
        cardinalities: Sequence[int] | np.ndarray,
        feature_set: str | None = None,
        feature_names: Sequence[str] | None = None,
        clip_ids: Sequence[str] | None = None,
    ) -> InvertedIndex:
        """Build from a segments table (:func:`workbench.segments.segments_from_clips`).

        Parameters
        ----------
        segments : table with columns clip_id, feature_set, seg_no, code and one column per
            feature. Rows of other feature sets are dropped when ``feature_set`` is given;
            otherwise the table must hold exactly one feature set.
        cardinalities : (n,) values per feature.
        feature_names : the vector columns; default: every column not in ``SEGMENT_COLUMNS``.
        clip_ids : clip order in the index (e.g. the clips table's order, which may include
            clips without segments); default: order of first appearance.
        """
        for col in ("clip_id", "seg_no", "code"):
            if col not in segments.columns:
                raise TableError(f"segments: missing column {col!r}")
        seg = segments
        if "feature_set" in seg.columns:
            sets = pd.unique(seg["feature_set"])
            if feature_set is not None:
                mine = (seg["feature_set"] == feature_set).to_numpy()
                if not mine.all():          # (a build's tables hold one set: no copy)
                    seg = seg[mine]
            elif len(sets) > 1:
                raise TableError(f"segments: holds feature sets {list(sets)}; pass feature_set=")
            elif len(sets) == 1:
                feature_set = str(sets[0])
        card = validate_cardinalities(cardinalities)
        if feature_names is None:
            feature_names = [c for c in segments.columns if c not in SEGMENT_COLUMNS]
        names = [str(x) for x in feature_names]
        if len(names) != card.size:
            raise TableError(f"segments: {len(names)} feature columns {names} for {card.size} cardinalities")
        missing = [n for n in names if n not in seg.columns]
        if missing:
            raise TableError(f"segments: missing feature columns {missing}")
        codes = seg["code"].to_numpy(dtype=np.int64)
        recomputed = encode_vectors(seg[names].to_numpy(), card)
        bad = np.flatnonzero(recomputed != codes)
        if bad.size:
            row = seg.index[bad[0]]
            raise TableError(f"segments row {row!r}: code {int(codes[bad[0]])} does not encode the vector "
                             f"{seg[names].iloc[bad[0]].tolist()} (expected {int(recomputed[bad[0]])})")
        if clip_ids is None:
            clip_index, uniques = pd.factorize(seg["clip_id"].astype(str), sort=False)
            ids = [str(u) for u in uniques]
        else:
            ids = [str(c) for c in clip_ids]
            clip_index = pd.Index(ids).get_indexer(seg["clip_id"].astype(str))
            if np.any(clip_index < 0):
                unknown = seg["clip_id"].to_numpy()[clip_index < 0][0]
                raise TableError(f"segments: clip_id {str(unknown)!r} not in clip_ids")
        return cls.from_arrays(codes, clip_index, seg["seg_no"].to_numpy(), ids, card,
                               feature_set=feature_set or "", feature_names=names)

    @classmethod
    def concatenate(cls, pieces: Sequence[InvertedIndex], clip_ids: Sequence[str] | None = None) -> InvertedIndex:
        """One index over the clips of several indexes of one feature set (a build's partitions).

        Parameters
        ----------
        pieces : indexes of the same feature set (names, cardinalities), over disjoint clips.
        clip_ids : clip order of the result, a permutation of every piece's clips; default:
            the pieces' clips in the pieces' order.

        Returns
        -------
        The index :meth:`from_arrays` would build from all the pieces' segments: a clip keeps
        its segments and their codes; global positions follow ``clip_ids``; each inverted
        list is the union of the pieces' lists for its code, ascending.
        """
        if not pieces:
            raise TableError("concatenate: no indexes given")
        first = pieces[0]
        for k, piece in enumerate(pieces[1:], start=1):
            if (piece.feature_set, piece.feature_names) != (first.feature_set, first.feature_names) or \
                    not np.array_equal(piece.cardinalities, first.cardinalities):
                raise TableError(f"concatenate: index {k} is of feature set {piece.feature_set!r} "
                                 f"{list(piece.feature_names)}, index 0 of {first.feature_set!r} "
                                 f"{list(first.feature_names)}")
        ids = np.concatenate([p.clip_ids for p in pieces]).astype(str)
        seg_clip = np.concatenate([p.seg_clip + base for p, base in
                                   zip(pieces, np.cumsum([0] + [p.clip_ids.size for p in pieces[:-1]]))])
        seg_no = np.concatenate([p.seg_no for p in pieces]).astype(np.int64)
        seg_code = np.concatenate([p.seg_code for p in pieces])
        if clip_ids is not None:
            order = [str(c) for c in clip_ids]
            target = pd.Index(order)
            if len(order) != ids.size or not target.is_unique or target.get_indexer(pd.Index(ids)).min(initial=0) < 0:
                raise TableError(f"concatenate: clip_ids must order exactly the pieces' {ids.size} distinct clips")
            seg_clip = target.get_indexer(pd.Index(ids))[seg_clip]
            ids = np.asarray(order, dtype=str)
        return cls.from_arrays(seg_code, seg_clip, seg_no, ids.tolist(), first.cardinalities,
                               feature_set=first.feature_set, feature_names=first.feature_names)

    # ---- persistence ----------------------------------------------------------------

    def save(self, path: str | os.PathLike, durable: bool = True) -> Path:
        """Write the index to ``path`` (npz, no pickles) atomically (:func:`workbench.durable.atomic_open`).

        ``durable=False`` skips the fsync, for a file inside a folder that is fsynced as a
        whole later (a database generation being built)."""
        path = Path(path)
        arrays: dict[str, Any] = {
            "format_version": np.array(INDEX_FORMAT_VERSION, dtype=np.int64),
            "feature_set": np.array(self.feature_set, dtype=str),
            "feature_names": np.array(self.feature_names, dtype=str).reshape(-1),
            "cardinalities": self.cardinalities,
            "clip_ids": self.clip_ids,
            "clip_offsets": self.clip_offsets,
            "seg_code": self.seg_code,
            "list_codes": self.list_codes,
            "list_offsets": self.list_offsets,
            "list_positions": self.list_positions,
        }
        with atomic_open(path, durable=durable) as f:
            np.savez(f, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> InvertedIndex:
        """Read an index written by :meth:`save`; a damaged file raises ValueError naming it."""
        path = Path(path)
        required = ("format_version", "feature_set", "feature_names", "cardinalities", "clip_ids",
                    "clip_offsets", "seg_code", "list_codes", "list_offsets", "list_positions")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in required if k not in z.files]
                if missing:
                    raise TableError(f"{path}: not a workbench index, missing fields {missing}")
                data = {k: z[k] for k in required}
        except (OSError, EOFError, ValueError) as exc:
            if isinstance(exc, ValueError) and str(exc).startswith(str(path)):
                raise
            raise TableError(f"{path}: cannot read index ({exc})") from exc
        version = int(data["format_version"])
        if version != INDEX_FORMAT_VERSION:
            raise TableError(f"{path}: format_version {version}, this code reads {INDEX_FORMAT_VERSION}")
        return cls(feature_set=str(data["feature_set"]), feature_names=list(data["feature_names"]),
                   cardinalities=data["cardinalities"], clip_ids=data["clip_ids"],
                   clip_offsets=data["clip_offsets"], seg_code=data["seg_code"],
                   list_codes=data["list_codes"], list_offsets=data["list_offsets"],
                   list_positions=data["list_positions"], source=str(path))

    # ---- access ---------------------------------------------------------------------

    @property
    def n_segments(self) -> int:
        return int(self.seg_code.size)

    @property
    def n_clips(self) -> int:
        return int(self.clip_ids.size)

    def __len__(self) -> int:
        return self.n_segments

    def __repr__(self) -> str:
        return (f"InvertedIndex(feature_set={self.feature_set!r}, features={list(self.feature_names)}, "
                f"clips={self.n_clips}, segments={self.n_segments}, lists={self.list_codes.size})")

    def ranks_of(self, codes: np.ndarray) -> np.ndarray:
        """Rank ``u`` in ``list_codes`` of each code (N,) int64; -1 where the index lacks it."""
        # a dense code -> rank table when the code space is small (one gather per query),
        # else binary search over list_codes
        if self._code_rank is None and int(np.prod(self.cardinalities)) <= _DENSE_CODES:
            table = np.full(int(np.prod(self.cardinalities)), -1, dtype=np.int64)
            table[self.list_codes] = np.arange(self.list_codes.size, dtype=np.int64)
            self._code_rank = table
        if self._code_rank is not None:
            return self._code_rank.take(codes)           # a fresh int64 array
        if self.list_codes.size == 0:
            return np.full(codes.shape, -1, dtype=np.int64)
        r = np.minimum(np.searchsorted(self.list_codes, codes), self.list_codes.size - 1)
        return np.where(self.list_codes[r] == codes, r, -1)

    def gram_lists(self, length: int) -> GramLists | None:
        """The :class:`GramLists` of runs of ``length`` >= 2 positions (cached per length), or
        None when their codes would not fit an int64 (``U ** length`` >= 2**62) or the
        index is too large for a table per length (:data:`_MAX_GRAM_POSITIONS`)."""
        if length in self._grams:
            return self._grams[length]
        u = self.list_codes.size
        grams = None
        if length >= 2 and u ** length < 2**62 and self.n_segments * length <= _MAX_GRAM_POSITIONS:
            grams = GramLists.build(self.seg_rank, self.seg_left, u, length)
        if len(self._grams) >= 16:                              # queries of many lengths: start over
            self._grams.clear()
        self._grams[length] = grams
        return grams

    def postings(self, vector: Sequence[int] | int) -> np.ndarray:
        """Inverted list ``L(v)``: (K,) int64 ascending global positions (0-based).

        ``vector`` is a feature vector (n,) or its code.
        """
        code = (int(cast(int, vector)) if np.ndim(vector) == 0
                else int(encode_vectors(np.asarray(vector).reshape(1, -1), self.cardinalities)[0]))
        u = int(np.searchsorted(self.list_codes, code))
        if u == self.list_codes.size or self.list_codes[u] != code:
            return np.zeros(0, dtype=np.int64)
        return self.list_positions[self.list_offsets[u]:self.list_offsets[u + 1]]

    def vectors_at(self, positions: np.ndarray) -> np.ndarray:
        """Feature vectors (K, n) int8 of the segments at global ``positions`` (K,)."""
        return decode_codes(self.seg_code[np.asarray(positions, dtype=np.int64)], self.cardinalities)

    def position(self, clip_id: str, seg_no: int) -> int:
        """Global position of segment ``seg_no`` (0-based) of clip ``clip_id``."""
        where = np.flatnonzero(self.clip_ids == str(clip_id))
        if where.size == 0:
            raise UnknownNameError(f"clip {clip_id!r} is not in the index")
        c = int(where[0])
        n = int(self.clip_offsets[c + 1] - self.clip_offsets[c])
        if not 0 <= seg_no < n:
            raise OutOfRangeError(f"clip {clip_id!r} has segments 0..{n - 1}, not {seg_no}")
        return int(self.clip_offsets[c] + seg_no)


#: :meth:`InvertedIndex.gram_lists` makes tables of at most this many positions x length
#: (each a few int64 arrays of the index's size; 4M: ~100 MB for a very large index).
_MAX_GRAM_POSITIONS = 1 << 22

#: :class:`GramLists` with at most this many codes keep them as python lists too.
_GRAM_LIST_CODES = 1 << 16


@dataclass(frozen=True, eq=False)
class GramLists:
    """Inverted lists of runs of ``length`` consecutive positions of one clip, by their codes.

    The run starting at position ``k`` (all of ``k .. k + length - 1`` in one clip) has the
    code ``sum_l seg_rank[k + l] * U ** (length - 1 - l)`` (``U`` the index's distinct codes):
    one number per sequence of ``length`` segment vectors. A query of ``length`` sets of one
    vector each then has one code, and its hits are that code's list (:func:`search_positions`),
    one slice instead of a pass over candidates per set.

    length : L >= 2; n_codes : U; codes : (G,) int64 sorted distinct run codes present;
    offsets : (G + 1,) int64, the runs of ``codes[g]`` start at ``positions[offsets[g]:offsets[g + 1]]``;
    positions : (R,) int64 first positions, ascending within a code.
    """

    length: int
    n_codes: int
    codes: np.ndarray
    offsets: np.ndarray
    positions: np.ndarray
    #: ``codes`` and ``offsets`` as python lists when there are few codes (a look-up then
    #: runs no array code but the final slice), else None
    code_list: list[int] | None = None
    offset_list: list[int] | None = None

    @classmethod
    def build(cls, seg_rank: np.ndarray, seg_left: np.ndarray, n_codes: int, length: int) -> GramLists:
        """From an index's ``seg_rank`` and ``seg_left`` (S,) (:class:`InvertedIndex`)."""
        start = (seg_left >= length - 1).nonzero()[0].astype(np.int64)      # runs inside one clip
        code = seg_rank[start].astype(np.int64)
        for l in range(1, length):                                           # loop over run offsets: a few
            code *= n_codes
            code += seg_rank[start + l]
        order = code.argsort(kind="stable")                                  # ascending positions within a code
        code = code[order]
        first = np.ones(code.size, dtype=bool)
        first[1:] = code[1:] != code[:-1]
        opens = first.nonzero()[0]
        codes, offsets = code[opens], np.append(opens, code.size).astype(np.int64)
        small = codes.size <= _GRAM_LIST_CODES
        return cls(length, n_codes, codes, offsets, start[order], codes.tolist() if small else None,
                   offsets.tolist() if small else None)

    def lookup(self, ranks: Sequence[int]) -> np.ndarray:
        """Ascending first positions (H,) int64 (a fresh array) of the runs whose segments have
        the code ranks ``ranks`` (``length`` ints, each in ``0 .. U - 1``)."""
        code = 0
        for r in ranks:                                                      # loop over the sets: a few
            code = code * self.n_codes + r
        if self.code_list is not None and self.offset_list is not None:
            g = bisect.bisect_left(self.code_list, code)
            if g == len(self.code_list) or self.code_list[g] != code:
                return np.zeros(0, np.int64)
            return self.positions[self.offset_list[g]:self.offset_list[g + 1]].copy()
        g = int(self.codes.searchsorted(code))
        if g == self.codes.size or int(self.codes[g]) != code:
            return np.zeros(0, np.int64)
        return self.positions[int(self.offsets[g]):int(self.offsets[g + 1])].copy()


# --------------------------------------------------------------------------------------
# query
# --------------------------------------------------------------------------------------

def _expand_masked(vector: np.ndarray, card: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Codes of every vector matching ``vector`` (n,) where entries < 0 are wildcards."""
    masked = vector < 0
    if np.any(vector[~masked] >= card[~masked]):
        bad = int(np.flatnonzero(~masked & (vector >= card))[0])
        raise QueryError(f"feature {bad}: value {int(vector[bad])} outside 0..{int(card[bad]) - 1}")
    codes = np.array([int(np.where(masked, 0, vector) @ weights)], dtype=np.int64)
    for j in np.flatnonzero(masked):  # loop over masked features only: few
        codes = (codes[:, None] + np.arange(card[j], dtype=np.int64) * weights[j]).ravel()
    return np.sort(codes)


def _resolve_mask(mask: object, n_sets: int, names: Sequence[str] | None, n_feat: int) -> np.ndarray:
    """Mask as bool (n_sets, n_feat): None, feature indices/names, (n_feat,) or (n_sets, n_feat) bools."""
    if mask is None:
        return np.zeros((n_sets, n_feat), dtype=bool)
    arr = np.asarray(mask)
    if arr.dtype == bool:
        if arr.shape == (n_feat,):
            return np.broadcast_to(arr, (n_sets, n_feat)).copy()
        if arr.shape == (n_sets, n_feat):
            return arr.copy()
        raise QueryError(f"mask: boolean mask must have shape ({n_feat},) or ({n_sets}, {n_feat}), got {arr.shape}")
    out = np.zeros(n_feat, dtype=bool)
    for m in (mask if isinstance(mask, Iterable) and not isinstance(mask, str) else [mask]):
        if isinstance(m, str):
            if names is None or m not in names:
                raise QueryError(f"mask: unknown feature {m!r} (features: {list(names or [])})")
            out[list(names).index(m)] = True
        else:
            j = int(m)  # type: ignore[arg-type]  # int() itself refuses a non-number
            if not 0 <= j < n_feat:
                raise QueryError(f"mask: feature index {j} outside 0..{n_feat - 1}")
            out[j] = True
    return np.broadcast_to(out, (n_sets, n_feat)).copy()


class Query:
    """A sequence of sets of allowed feature vectors ``V_1 .. V_L`` over one feature set.

    Attributes
    ----------
    sets : tuple of L arrays, each sorted distinct int64 codes (the vectors of ``V_l``)
    cardinalities : (n,) int64
    feature_names : tuple[str, ...] | None
    feature_set : str | None (checked against the index by :func:`search` when both are set)

    Consecutive sets must be disjoint (thesis 3.1.2). ``overlap="error"`` raises on a
    violation; ``overlap="merge"`` replaces each run of overlapping consecutive sets by their
    union (the run is treated as one fuzzy segment).
    """

    def __init__(
        self,
        sets: Sequence[Iterable[int]],
        cardinalities: Sequence[int] | np.ndarray,
        feature_names: Sequence[str] | None = None,
        feature_set: str | None = None,
        overlap: Literal["error", "merge"] = "error",
    ) -> None:
        self.cardinalities = validate_cardinalities(cardinalities)
        self.feature_names = None if feature_names is None else tuple(str(x) for x in feature_names)
        if self.feature_names is not None and len(self.feature_names) != self.cardinalities.size:
            raise QueryError(f"feature_names: {len(self.feature_names)} names for {self.cardinalities.size} features")
        self.feature_set = feature_set
        size = int(np.prod(self.cardinalities))
        clean: list[np.ndarray] = []
        for l, s in enumerate(sets):
            a = np.unique(np.asarray(list(s) if not isinstance(s, np.ndarray) else s, dtype=np.int64))
            if a.size == 0:
                raise QueryError(f"query set V_{l + 1} is empty")
            if a[0] < 0 or a[-1] >= size:
                raise QueryError(f"query set V_{l + 1}: codes must lie in 0..{size - 1}")
            clean.append(a)
        if not clean:
            raise QueryError("a query needs at least one set of vectors")
        if overlap == "merge":
            merged = [clean[0]]
            for a in clean[1:]:
                if np.intersect1d(merged[-1], a, assume_unique=True).size:
                    merged[-1] = np.union1d(merged[-1], a)
                else:
                    merged.append(a)
            clean = merged
        elif overlap == "error":
            for l in range(len(clean) - 1):
                common = np.intersect1d(clean[l], clean[l + 1], assume_unique=True)
                if common.size:
                    vecs = [tuple(int(x) for x in v) for v in decode_codes(common, self.cardinalities)]
                    raise QueryError(
                        f"query sets V_{l + 1} and V_{l + 2} share vectors {vecs}; consecutive sets must be "
                        "disjoint (thesis 3.1.2) -- merge them or use overlap='merge'")
        else:
            raise QueryError(f"overlap={overlap!r}: expected 'error' or 'merge'")
        self.sets: tuple[np.ndarray, ...] = tuple(clean)

    # ---- builders -------------------------------------------------------------------

    @classmethod
    def from_vectors(
        cls,
        vectors: Sequence[object],
        cardinalities: Sequence[int] | np.ndarray,
        feature_names: Sequence[str] | None = None,
        feature_set: str | None = None,
        overlap: Literal["error", "merge"] = "error",
    ) -> Query:
        """Hand-written query.

        ``vectors[l]`` is either one vector (n,) whose entries are values, or ``None``/``-1``
        for a masked feature (any value), or a list of such vectors (their union is V_l).
        Example (thesis 3.1.2): ``Query.from_vectors([(1, 0), (0, 0), (0, 1)], [2, 2])``.
        """
        card = validate_cardinalities(cardinalities)
        weights = radix_weights(card)
        sets = []
        for l, item in enumerate(vectors):
            group = list(item) if not isinstance(item, np.ndarray) else item.tolist()  # type: ignore[call-overload]
            is_group = len(group) > 0 and all(
                isinstance(x, (list, tuple, np.ndarray)) for x in group)
            members = group if is_group else [group]
            codes = []
            for vec in members:
                v = np.array([-1 if x is None else int(x) for x in vec], dtype=np.int64)
                if v.size != card.size:
                    raise QueryError(f"query vector {l + 1}: {v.size} entries for {card.size} features")
                try:
                    codes.append(_expand_masked(v, card, weights))
                except ValueError as exc:
                    raise QueryError(f"query vector {l + 1}: {exc}") from None
            sets.append(np.concatenate(codes))
        return cls(sets, card, feature_names, feature_set, overlap)

    @classmethod
    def from_segments(
        cls,
        segments: np.ndarray | pd.DataFrame,
        cardinalities: Sequence[int] | np.ndarray,
        mask: object = None,
        feature_names: Sequence[str] | None = None,
        feature_set: str | None = None,
        overlap: Literal["error", "merge"] = "merge",
    ) -> Query:
        """Query from a segment sequence (a clip excerpt or a query motion's own segments).

        Parameters
        ----------
        segments : (K, n) int vectors in sequence order, or a segments table (rows in order;
            the vector is read from the ``feature_names`` columns).
        mask : None (exact), feature indices or names masked in every set, or a bool array
            (n,) or (K, n) (per segment). A masked feature may take any value.
        overlap : consecutive sets that coincide after masking (source segments differing
            only in masked features) are merged by the default ``"merge"``.
        """
        card = validate_cardinalities(cardinalities)
        if isinstance(segments, pd.DataFrame):
            if feature_names is None:
                feature_names = [c for c in segments.columns if c not in SEGMENT_COLUMNS]
            if feature_set is None and "feature_set" in segments.columns and segments["feature_set"].nunique() == 1:
                feature_set = str(segments["feature_set"].iloc[0])
            vecs = segments[list(feature_names)].to_numpy(dtype=np.int64)
        else:
            vecs = np.asarray(segments, dtype=np.int64)
        if vecs.ndim != 2 or vecs.shape[1] != card.size:
            raise QueryError(f"segments: expected shape (K, {card.size}), got {vecs.shape}")
        m = _resolve_mask(mask, vecs.shape[0], feature_names, card.size)
        vecs = np.where(m, -1, vecs)
        weights = radix_weights(card)
        sets = [_expand_masked(v, card, weights) for v in vecs]  # loop over query segments: few
        return cls(sets, card, feature_names, feature_set, overlap)

    @classmethod
    def exact_from_values(
        cls,
        values: np.ndarray,
        cardinalities: Sequence[int] | np.ndarray,
        mask: object = None,
        feature_names: Sequence[str] | None = None,
        feature_set: str | None = None,
    ) -> Query:
        """EXACT query from a query motion's per-frame feature matrix ``values`` (F, n) int8.

        The frames are run-length merged into segments, every segment -- however short --
        becomes one set (``mask`` aside), then as :meth:`from_segments`. No transition is
        dropped: this is not :func:`workbench.retrieval.query.query_from_values`, which
        builds a :class:`~workbench.retrieval.query.RetrievalQuery` under one of the fuzzy
        modes (``fuzzy="transitions"`` by default). ``Query.from_values`` is the old name
        of this method, kept as an alias.
        """
        codes = encode_vectors(values, cardinalities)
        starts, _ = run_lengths(codes)
        return cls.from_segments(np.asarray(values)[starts], cardinalities, mask, feature_names, feature_set)

    @classmethod
    def from_values(
        cls,
        values: np.ndarray,
        cardinalities: Sequence[int] | np.ndarray,
        mask: object = None,
        feature_names: Sequence[str] | None = None,
        feature_set: str | None = None,
    ) -> Query:
        """Alias of :meth:`exact_from_values` (EXACT segments; kept for old code). For a
        fuzzy query from a feature matrix use :func:`workbench.retrieval.query.query_from_values`."""
        return cls.exact_from_values(values, cardinalities, mask, feature_names, feature_set)

    @classmethod
    def from_index(
        cls, index: InvertedIndex, position: int, length: int, mask: object = None,
    ) -> Query:
        """Query from the excerpt ``position .. position+length-1`` of the index (one clip)."""
        if length < 1:
            raise QueryError(f"length = {length}: must be >= 1")
        if not 0 <= position < index.n_segments:
            raise OutOfRangeError(f"position {position} outside 0..{index.n_segments - 1}")
        if index.seg_left[position] < length - 1:
            clip = index.clip_ids[index.seg_clip[position]]
            raise OutOfRangeError(f"excerpt of {length} segments from position {position} "
                                  f"runs past the end of clip {str(clip)!r}")
        vecs = index.vectors_at(np.arange(position, position + length))
        return cls.from_segments(vecs, index.cardinalities, mask, index.feature_names, index.feature_set)

    # ---- access ---------------------------------------------------------------------

    def flat_codes(self) -> tuple[np.ndarray, np.ndarray]:
        """All codes of all sets, concatenated (N,) int64, and the set of each (N,) int64
        (cached: what :func:`search_positions` reads on every call)."""
        cached = getattr(self, "_flat", None)
        if cached is None or cached[0] is not self.sets:
            codes = np.concatenate(self.sets)
            set_of = np.repeat(np.arange(len(self.sets), dtype=np.int64), [s.size for s in self.sets])
            cached = self._flat = (self.sets, codes, set_of)
        return cached[1], cached[2]

    def __len__(self) -> int:
        return len(self.sets)

    def vectors(self, l: int) -> np.ndarray:
        """Vectors (|V_l|, n) int8 of set ``l`` (0-based)."""
        return decode_codes(self.sets[l], self.cardinalities)

    def __repr__(self) -> str:
        parts = []
        for s in self.sets:
            vecs = decode_codes(s, self.cardinalities)
            parts.append("{" + ", ".join("(" + ",".join(str(int(x)) for x in v) + ")" for v in vecs) + "}")
        return f"Query(feature_set={self.feature_set!r}, L={len(self)}: " + " ".join(parts) + ")"


# --------------------------------------------------------------------------------------
# search
# --------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Hits:
    """Search result: hit ``i`` covers segments ``start_segment[i] .. start_segment[i] + n_segments - 1``
    (0-based; the thesis counts from 1) of clip ``clip_ids[clip_index[i]]``.

    positions : (H,) int64 ascending global positions (0-based) of the first segment
    clip_index : (H,) int64
    start_segment : (H,) int64 0-based segment number within the clip
    n_segments : int query length L
    clip_ids : (C,) str the index's clip ids
    feature_set : str
    """

    positions: np.ndarray
    clip_index: np.ndarray
    start_segment: np.ndarray
    n_segments: int
    clip_ids: np.ndarray
    feature_set: str

    def __len__(self) -> int:
        return int(self.positions.size)

    @property
    def end_segment(self) -> np.ndarray:
        """(H,) int64 last segment (0-based, inclusive) of each hit."""
        return self.start_segment + (self.n_segments - 1)

    @property
    def clip_id(self) -> np.ndarray:
        """(H,) clip id of each hit."""
        return self.clip_ids[self.clip_index]

    def to_frame(self) -> pd.DataFrame:
        """Hits as a table: clip_id, start_segment, end_segment (0-based, inclusive)."""
        return pd.DataFrame({"clip_id": self.clip_id.astype(object),
                             "start_segment": self.start_segment, "end_segment": self.end_segment})


def _check_compatible(index: InvertedIndex, query: Query) -> None:
    if not np.array_equal(index.cardinalities, query.cardinalities):
        raise QueryError(f"query cardinalities {query.cardinalities.tolist()} differ from the index's "
                         f"{index.cardinalities.tolist()} (feature set {index.feature_set!r})")
    if query.feature_set and index.feature_set and query.feature_set != index.feature_set:
        raise QueryError(f"query is for feature set {query.feature_set!r}, index for {index.feature_set!r}")


def _make_hits(index: InvertedIndex, positions: np.ndarray, length: int) -> Hits:
    positions = np.asarray(positions, dtype=np.int64)
    return Hits(positions=positions, clip_index=index.seg_clip[positions],
                start_segment=index.seg_no[positions].astype(np.int64), n_segments=length,
                clip_ids=index.clip_ids, feature_set=index.feature_set)


def search(index: InvertedIndex, query: Query) -> Hits:
    """All hits of ``query`` in ``index`` (thesis 3.1.2), fast path.

    Equivalent to ``∩_l (L(V_l) − l + 1)`` per clip (:func:`search_reference`); see
    :func:`search_positions` for how. Returns a :class:`Hits`."""
    return _make_hits(index, search_positions(index, query), len(query))


def search_positions(index: InvertedIndex, query: Query) -> np.ndarray:
    """Ascending global positions (H,) int64 of the first segment of every hit.

    The set with the shortest inverted list ``L(V_d)`` gives the candidates ``k = p − d``;
    candidates whose ``k .. k+L−1`` leave the clip are dropped; the other sets are then
    tested one by one, in order of increasing list length, on the code rank at ``k + l``
    (against the set's one rank, or a boolean table (L, U) of allowed ranks when a set
    holds several vectors). (A single (K, L) window gather was
    measured slower: numpy's 2-D gathers and row reductions cost more than the shrinking
    candidate arrays save.) Cost ~ |L(V_d)| · L gathers and ~3 numpy calls per set,
    independent of the database size otherwise. A query of one vector per set (L >= 2) is
    instead one look-up in the index's lists of runs of L segments
    (:meth:`InvertedIndex.gram_lists`, made on first use per L): the same positions.
    """
    if query.cardinalities.tolist() != index.card_list or (
            query.feature_set and index.feature_set and query.feature_set != index.feature_set):
        _check_compatible(index, query)                      # raises, naming the mismatch
    L = len(query)
    if index.list_codes.size == 0:
        return np.zeros(0, np.int64)
    codes, set_of = query.flat_codes()
    ranks = index.ranks_of(codes)                            # -1: code absent from the index
    # the per-set bookkeeping on python lists: a query has a few sets of a few codes, and
    # on so few numbers a numpy call (each its own code path, slow when the caches are
    # cold) costs more than the loop
    rank_list = ranks.tolist()
    if rank_list and min(rank_list) < 0:
        present = ranks >= 0
        ranks, set_of = ranks[present], set_of[present]
        rank_list = ranks.tolist()
    counts = index.list_count_list
    sizes = [0] * L
    for l, u in zip(set_of.tolist(), rank_list):             # loop over the query's codes: a few
        sizes[l] += counts[u]
    d = min(range(L), key=sizes.__getitem__)                 # the first of the shortest lists
    if sizes[d] == 0:
        return np.zeros(0, np.int64)
    if len(rank_list) == L and L > 1:                        # one code per set: the run's code list
        grams = index.gram_lists(L)
        if grams is not None:
            return grams.lookup(rank_list)
    offsets = index.list_offset_list
    if len(rank_list) == L:                                  # one code per set: rank d is set d's
        u = rank_list[d]
        cand = index.list_positions[offsets[u]:offsets[u + 1]]
        several = False
    else:
        rd = ranks[set_of == d].tolist()
        cand = np.concatenate([index.list_positions[offsets[u]:offsets[u + 1]] for u in rd])
        several = len(rd) > 1
    # keep only candidates whose whole window k .. k+L-1 lies in the candidate's clip
    if d > 0 and d < L - 1:
        cand = cand[(index.seg_no[cand] >= d) & (index.seg_left[cand] >= L - 1 - d)]
    elif d > 0:
        cand = cand[index.seg_no[cand] >= d]
    elif d < L - 1:
        cand = cand[index.seg_left[cand] >= L - 1 - d]
    k = cand - d if d else cand
    if L > 1 and k.size:
        seg_rank = index.seg_rank
        # sets in order of increasing list length, each test shrinking the candidates the
        # next one gathers; seg_rank[l:][k] is the rank at k + l without forming k + l
        order = sorted(range(L), key=sizes.__getitem__)[1:]  # stable: d, the first shortest, leads
        if len(rank_list) == L:                              # one rank per set: compare
            wanted = rank_list
            for l in order:
                k = k[seg_rank[l:][k] == wanted[l]]
                if k.size == 0:
                    break
        else:                                                # sets of ranks: a table (L, U)
            allowed = np.zeros((L, index.list_codes.size), dtype=bool)
            allowed[set_of, ranks] = True
            for l in order:
                k = k[allowed[l][seg_rank[l:][k]]]
                if k.size == 0:
                    break
    if several:
        k = np.sort(k)
    elif L == 1:                                             # never hand out the index's own list
        k = k.copy()
    return k


def search_adaptive_positions(index: InvertedIndex, query: Query) -> tuple[np.ndarray, np.ndarray]:
    """Adaptive fuzzy hits (Müller, Röder and Clausen 2005): first and last global positions.

    Database segments that fall consecutively into the same set are merged before matching:
    for each set ``V_l`` the clip's segment sequence is cut into maximal runs of consecutive
    segments whose vectors lie in ``V_l`` (a "``V_l``-run"), and a hit is a chain of runs

        run_1 of V_1, run_2 of V_2, ..., run_L of V_L,   run_{l+1} starting right after run_l

    inside one clip. Because consecutive sets are disjoint (:class:`Query` enforces it), a
    segment after a ``V_l``-run cannot itself lie in ``V_l``, so every run in the chain is a
    whole maximal run and the chain from a given first run is unique: hits are maximal
    (``w_{k-1} not in V_1`` and ``w_{e+1} not in V_L``). With singleton sets every run is one
    segment (neighbouring exact segments differ) and the hits are those of :func:`search`.

    Returns
    -------
    first, last : (H,) int64 global positions of each hit's first and last segment
        (inclusive), ``first`` ascending. A hit covers ``last - first + 1 >= L`` segments.
    """
    _check_compatible(index, query)
    L = len(query)
    empty = np.zeros(0, np.int64)
    if index.list_codes.size == 0:
        return empty, empty.copy()
    codes, set_of = query.flat_codes()
    ranks = index.ranks_of(codes)
    present = ranks >= 0
    ranks, set_of = ranks[present], set_of[present]
    run_start: list[np.ndarray] = []
    run_end: list[np.ndarray] = []
    for l in range(L):                               # loop over query sets: few
        rl = ranks[set_of == l]
        if rl.size == 0:
            return empty, empty.copy()
        lo, hi = index.list_offsets[rl].tolist(), index.list_offsets[rl + 1].tolist()
        pos = np.concatenate([index.list_positions[a:b] for a, b in zip(lo, hi)])   # L(V_l)
        if rl.size > 1:
            pos = np.sort(pos)
        # a run starts where the previous position is not the previous segment of the clip
        starts = np.ones(pos.size, dtype=bool)
        starts[1:] = (pos[1:] != pos[:-1] + 1) | (index.seg_no[pos[1:]] == 0)
        first_i = np.flatnonzero(starts)
        last_i = np.r_[first_i[1:] - 1, pos.size - 1]
        run_start.append(pos[first_i])
        run_end.append(pos[last_i])
    first = run_start[0]
    end = run_end[0]
    for l in range(1, L):
        ok = index.seg_left[end] > 0                 # the clip goes on after the run
        first, end = first[ok], end[ok]
        nxt = end + 1
        j = np.minimum(np.searchsorted(run_start[l], nxt), max(run_start[l].size - 1, 0))
        ok = run_start[l][j] == nxt
        first, end = first[ok], run_end[l][j[ok]]
        if first.size == 0:
            break
    return first.astype(np.int64), end.astype(np.int64)


def search_reference(index: InvertedIndex, query: Query) -> Hits:
    """Literal evaluation of ``Hit = ∩_l (L(V_l) − l + 1)`` per clip with ``np.intersect1d``.

    Slow (a Python loop over clips); kept as the specification that :func:`search` is tested
    against.
    """
    _check_compatible(index, query)
    L = len(query)
    found = []
    for c in range(index.n_clips):
        a, b = index.clip_offsets[c], index.clip_offsets[c + 1]
        local_codes = index.seg_code[a:b]  # w_1 .. w_M of clip c (0-based positions here)
        hit: np.ndarray | None = None
        for l, V in enumerate(query.sets):
            L_V = np.flatnonzero(np.isin(local_codes, V))  # L(V) = ∪_{v∈V} L(v)
            shifted = L_V - l
            hit = shifted if hit is None else np.intersect1d(hit, shifted)
        assert hit is not None
        found.append(hit[hit >= 0] + a)
    positions = np.concatenate(found) if found else np.zeros(0, np.int64)
    return _make_hits(index, positions, L)


# --------------------------------------------------------------------------------------
# hits tables
# --------------------------------------------------------------------------------------

def clip_labels(clip_id: np.ndarray, clips: pd.DataFrame) -> pd.DataFrame:
    """Columns action_class, style, source, fps of ``clips`` for each of the (H,) ``clip_id``, in order.

    Raises ValueError naming the clip ids that have no row in ``clips``.
    """
    for col in ("clip_id", "action_class", "style", "source", "fps"):
        if col not in clips.columns:
            raise TableError(f"clips: missing column {col!r}")
    table = clips.drop_duplicates("clip_id")
    pos = pd.Index(table["clip_id"].astype(str)).get_indexer(pd.Index(np.asarray(clip_id, dtype=str)))
    if np.any(pos < 0):
        missing = sorted({str(c) for c in np.asarray(clip_id, dtype=str)[pos < 0]})
        raise TableError(f"clips: no row for clip_id {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    return table.iloc[pos][["action_class", "style", "source", "fps"]].reset_index(drop=True)


def filter_sort_hits(
    df: pd.DataFrame,
    max_hits: int | None,
    min_duration_s: float | None,
    max_duration_s: float | None,
    sort_by: Sequence[str],
) -> pd.DataFrame:
    """Keep hits with ``min_duration_s <= duration_s <= max_duration_s``, sort (stable) by
    ``sort_by`` and keep the first ``max_hits`` rows (None: no bound)."""
    keep = np.ones(len(df), dtype=bool)
    if min_duration_s is not None:
        keep &= df["duration_s"].to_numpy() >= min_duration_s
    if max_duration_s is not None:
        keep &= df["duration_s"].to_numpy() <= max_duration_s
    df = df[keep].sort_values(list(sort_by), kind="stable").reset_index(drop=True)
    if max_hits is not None:
        df = df.head(int(max_hits))
    return df


def hits_table(
    index_hits: Hits,
    segments: pd.DataFrame,
    clips: pd.DataFrame,
    max_hits: int | None = None,
    min_duration_s: float | None = None,
    max_duration_s: float | None = None,
) -> pd.DataFrame:
    """Hits mapped back to native frame ranges of their clips.

    Parameters
    ----------
    index_hits : result of :func:`search`.
    segments : the segments table the index was built from (other feature sets are ignored).
    clips : clips table (clip_id, source, action_class, style, fps, ...).
    max_hits : keep the first ``max_hits`` rows after sorting.
    min_duration_s, max_duration_s : keep hits whose duration lies within these bounds.

    Returns
    -------
    DataFrame with columns clip_id, action_class, style, source, start_segment, end_segment
    (0-based, inclusive), start_frame, end_frame (NATIVE frames, inclusive) and duration_s
    ``= (end_frame - start_frame + 1) / fps``; sorted by clip_id, then start_frame.
    """
    seg = segments
    if "feature_set" in seg.columns and index_hits.feature_set:
        seg = seg[seg["feature_set"] == index_hits.feature_set]
    for col in ("clip_id", "seg_no", "start_frame_native", "end_frame_native"):
        if col not in seg.columns:
            raise TableError(f"segments: missing column {col!r}")
    clip_id = index_hits.clip_id.astype(str)
    start_seg = index_hits.start_segment
    end_seg = index_hits.end_segment
    # (clip_id, seg_no) -> row of the segments table, vectorised through a MultiIndex
    key = pd.MultiIndex.from_arrays([seg["clip_id"].astype(str).to_numpy(), seg["seg_no"].to_numpy(np.int64)])
    first = key.get_indexer(pd.MultiIndex.from_arrays([clip_id, start_seg]))
    last = key.get_indexer(pd.MultiIndex.from_arrays([clip_id, end_seg]))
    if np.any(first < 0) or np.any(last < 0):
        i = int(np.flatnonzero((first < 0) | (last < 0))[0])
        raise TableError(
            f"segments: no rows for clip {str(clip_id[i])!r} segments {int(start_seg[i])}..{int(end_seg[i])}"
            " -- was the index built from this table?"
        )
    start_frame = seg["start_frame_native"].to_numpy(np.int64)[first]
    end_frame = seg["end_frame_native"].to_numpy(np.int64)[last]
    info = clip_labels(clip_id, clips)
    df = pd.DataFrame({
        "clip_id": clip_id.astype(object),
        "action_class": info["action_class"].to_numpy(),
        "style": info["style"].to_numpy(),
        "source": info["source"].to_numpy(),
        "start_segment": start_seg.astype(np.int64),
        "end_segment": end_seg.astype(np.int64),
        "start_frame": start_frame,
        "end_frame": end_frame,
        "duration_s": (end_frame - start_frame + 1) / info["fps"].to_numpy(np.float64),
    })
    return filter_sort_hits(df, max_hits, min_duration_s, max_duration_s, ("clip_id", "start_frame"))


def counts_by_class(hits: pd.DataFrame) -> pd.DataFrame:
    """Hits and distinct clips per action class: columns action_class, hits, clips; most hits first."""
    if "action_class" not in hits.columns or "clip_id" not in hits.columns:
        raise TableError("hits: needs columns 'action_class' and 'clip_id'")
    g = hits.groupby("action_class", dropna=False, sort=True)
    out = pd.DataFrame({"hits": g.size(), "clips": g["clip_id"].nunique()}).reset_index()
    return out.sort_values(["hits", "action_class"], ascending=[False, True], kind="stable").reset_index(drop=True)
