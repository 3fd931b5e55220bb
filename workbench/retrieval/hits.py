"""Hits tables: a query's hit positions in an index turned into clip frame ranges.

:class:`HitMapper` lays out, once per (index, segments table), everything a hits table
needs, so that a query's table costs a few gathers and one DataFrame assembled from ready
blocks (tens of microseconds). A table is made in two steps, :func:`hit_rows` (the hits as
arrays, filtered, in table order) and :func:`rows_frame` (the DataFrame), so that the
ranking (:mod:`workbench.retrieval.rank`) and the hit-list options in between --
:func:`order_by_score`, :func:`first_per_clip`, :func:`overlap_groups`, :func:`merge_groups`
-- work on arrays, not on DataFrames.
"""
from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..errors import QueryError, TableError

try:  # pandas >= 3: a DataFrame from ready-made column blocks, without per-column inference
    from pandas.api.internals import create_dataframe_from_blocks as _frame_from_blocks
except ImportError:  # pragma: no cover - older pandas: the plain constructor
    _frame_from_blocks = None
try:  # the blocks and block manager themselves (pandas internals): a third of the cost again
    from pandas._libs.internals import BlockPlacement as _BlockPlacement
    from pandas.core.internals.blocks import get_block_type as _get_block_type
    from pandas.core.internals.managers import BlockManager as _BlockManager
except ImportError:  # pragma: no cover - another pandas: create_dataframe_from_blocks
    _BlockManager = None

from .index import HITS_COLUMNS, InvertedIndex

if TYPE_CHECKING:  # pragma: no cover
    pass

#: The label columns of a hits table, taken from the clips table by each hit's clip.
_LABELS = ("clip_id", "action_class", "style", "source")

#: How overlapping (or touching) hits of one clip are shown (``overlaps=`` of ``db.search``).
OVERLAP_MODES: tuple[str, ...] = ("keep", "merge", "group")


class HitMapper:
    """Hits of one index as a hits table, by gathers from per-position arrays.

    Equivalent to :func:`workbench.index.hits_table` (plus exclusion, filters and the
    stored segment numbers of a smoothed table's ``first_seg``/``last_seg``), without its
    table joins. Built once per (index, segments table) pair: position ``p`` of the index
    is row ``row[p]`` of the table. Everything a query needs is laid out here so that a
    hits table costs a few gathers and one DataFrame assembled from ready blocks (tens of
    microseconds; the plain ``pd.DataFrame`` constructor alone takes ~150 us).

    index : the :class:`~workbench.index.InvertedIndex`; table : the segments table it was
    built from (clip_id, seg_no, start/end_frame (analysis), start/end_frame_native[,
    first_seg, last_seg]); clips : the clips table (clip_id, action_class, style, source,
    fps[, analysis_start, analysis_frames]).

    Besides the native frames it keeps, per position, the analysis frames
    (``start_analysis``, ``end_analysis``, within the clip) and, per index clip, the clip's
    first row in the stacked canonical array and its number of analysis frames
    (``clip_first_row``, ``clip_analysis_frames``; None when the clips table lacks them):
    what the ranking needs to cut a hit's window.
    """

    def __init__(self, index: InvertedIndex, table: pd.DataFrame, clips: pd.DataFrame):
        clip_index = pd.Index(index.clip_ids).get_indexer(table["clip_id"].astype(str))
        if np.any(clip_index < 0):
            raise TableError("segments table holds clips the index does not know")
        position = index.clip_offsets[clip_index] + table["seg_no"].to_numpy(np.int64)
        row = np.empty(index.n_segments, dtype=np.int64)
        row[position] = np.arange(len(table))
        self.index = index
        self.start_native = table["start_frame_native"].to_numpy(np.int64)[row]
        self.end_native = table["end_frame_native"].to_numpy(np.int64)[row]
        self.start_analysis = table["start_frame"].to_numpy(np.int64)[row] if "start_frame" in table.columns else None
        self.end_analysis = table["end_frame"].to_numpy(np.int64)[row] if "end_frame" in table.columns else None
        seg_no = table["seg_no"].to_numpy(np.int64)
        self.first_seg = (table["first_seg"].to_numpy(np.int64) if "first_seg" in table.columns else seg_no)[row]
        self.last_seg = (table["last_seg"].to_numpy(np.int64) if "last_seg" in table.columns else seg_no)[row]
        self.seg_clip = index.seg_clip
        info = clips.drop_duplicates("clip_id").set_index(clips.drop_duplicates("clip_id")["clip_id"].astype(str))
        info = info.reindex(index.clip_ids)
        self.clip_ids_str = np.asarray(index.clip_ids, dtype=str)
        #: index clip numbers of each clip id (one each; a list in case an id repeats)
        self.clip_numbers: dict[str, list[int]] = {}
        for k, cid in enumerate(self.clip_ids_str.tolist()):
            self.clip_numbers.setdefault(cid, []).append(k)
        # pandas arrays in the clips table's own dtypes, so a hit's labels are one take()
        # each -- except that arrow-backed strings become python-backed ones of the same
        # "str" dtype family: their take() is a numpy gather (~3 us, not ~20 us)
        self.labels = {"clip_id": _fast_take_array(pd.array(self.clip_ids_str, dtype=clips["clip_id"].dtype))}
        for c in ("action_class", "style", "source"):
            self.labels[c] = _fast_take_array(info[c].array)
        self.fps = info["fps"].to_numpy(np.float64)
        has_rows = {"analysis_start", "analysis_frames"} <= set(info.columns)
        self.clip_first_row = info["analysis_start"].to_numpy(np.int64) if has_rows else None
        self.clip_analysis_frames = info["analysis_frames"].to_numpy(np.int64) if has_rows else None
        self._analysis_rows: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._by_length: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        #: per-position tables of callers (e.g. the ranking's windows), keyed by what made them
        self.derived: dict[tuple, Any] = {}
        # rank of each clip id in sorted order: hits sort by clip_id, then start frame
        self.clip_rank = np.argsort(np.argsort(self.clip_ids_str, kind="stable"), kind="stable")
        # when the index lists clips in id order and segments in frame order, ascending
        # positions are already in hits-table order and need no sort
        in_clip = np.diff(self.seg_clip) == 0
        self.position_order_is_table_order = bool(
            np.all(np.diff(self.clip_rank) > 0) and np.all(np.diff(self.start_native)[in_clip] >= 0))
        self.columns = pd.Index(list(HITS_COLUMNS))
        self._places = [np.array([k]) for k in range(len(HITS_COLUMNS))]
        self._int_places = np.array([HITS_COLUMNS.index(c) for c in
                                     ("start_segment", "start_frame", "end_segment", "end_frame")])
        #: the four label columns' object arrays stacked (4, C), when each is a python-backed
        #: string array or an object array: a hit's labels are then one 2-D take, each row
        #: rewrapped as its column was (:func:`rows_frame`)
        self._label_matrix: np.ndarray | None = None
        arrays = [self.labels[c] for c in _LABELS]
        if all(_object_backed(v) for v in arrays):
            self._label_matrix = np.stack([v if isinstance(v, np.ndarray) else v._ndarray for v in arrays])
        #: the label columns' block classes, for :func:`rows_frame`'s direct path (None: not taken)
        self._label_blocks: list[Any] | None = None
        if _BlockManager is not None and _frame_from_blocks is not None:
            self._label_blocks = _direct_label_blocks(self)

    def analysis_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Per index position (P,) int64, as rows of the stacked canonical array (the clip's
        first row plus the analysis frame): the segment's first and last frame, and its
        clip's first and last frame -- what the ranking cuts a hit's window from, laid out
        once (cached). None when the tables lack analysis frames."""
        if self._analysis_rows is None and self.start_analysis is not None and self.end_analysis is not None \
                and self.clip_first_row is not None and self.clip_analysis_frames is not None:
            clip_first = self.clip_first_row[self.seg_clip]
            self._analysis_rows = (clip_first + self.start_analysis, clip_first + self.end_analysis, clip_first,
                                   clip_first + self.clip_analysis_frames[self.seg_clip] - 1)
        return self._analysis_rows

    def fixed_length_rows(self, length: int) -> tuple[np.ndarray, np.ndarray]:
        """What :func:`hit_rows` gathers for a hit of ``length`` >= 1 positions starting at
        each index position ``p`` (its last position ``p + length - 1``, clipped to the
        index): ints (4, P) int64 (start_segment, start_frame, end_segment, end_frame, NATIVE
        frames) and duration (P,) float64 seconds, computed as :func:`hit_rows` computes them,
        so that a query's hits are one gather from each (cached per length: a few lengths)."""
        cached = self._by_length.get(length)
        if cached is None:
            pos = np.arange(self.seg_clip.size, dtype=np.int64)
            last = np.minimum(pos + (length - 1), max(self.seg_clip.size - 1, 0))
            ints = np.empty((4, pos.size), dtype=np.int64)
            ints[0] = self.first_seg[pos]
            ints[1] = self.start_native[pos]
            ints[2] = self.last_seg[last]
            ints[3] = self.end_native[last]
            if len(self._by_length) >= 64:                   # queries of many lengths: start over
                self._by_length.clear()
            cached = self._by_length[length] = (ints, (ints[3] - ints[1] + 1) / self.fps[self.seg_clip])
        return cached

    def frame(self, positions: np.ndarray, length: int, exclude: Iterable[str] = (), max_hits: int | None = None,
              min_duration_s: float | None = None, max_duration_s: float | None = None) -> pd.DataFrame:
        """Hits table (columns of :data:`workbench.index.HITS_COLUMNS`; NATIVE frames,
        inclusive; sorted by clip_id, then start_frame) of hits at index ``positions`` (H,)
        of a query of ``length`` sets; clips in ``exclude`` dropped, then the duration
        bounds, then the first ``max_hits``."""
        return hits_frame(self, positions, length, set(exclude), max_hits, min_duration_s, max_duration_s)


#: The block class of int64 and float64 columns (pandas internals; None without them).
_NUMPY_BLOCK: Any = _get_block_type(np.dtype(np.float64)) if _BlockManager is not None else None


@functools.lru_cache(maxsize=1024)
def _row_index(n: int) -> pd.RangeIndex:
    """RangeIndex(n), shared by hits tables of one length (it is immutable; making one costs
    ~2 us, a tenth of a whole table)."""
    return pd.RangeIndex(n)


def _fast_take_array(values: Any) -> Any:
    """``values`` (a pandas array), arrow-backed strings turned python-backed (same dtype
    family and missing-value marker)."""
    dtype = values.dtype
    if isinstance(dtype, pd.StringDtype) and dtype.storage == "pyarrow":
        return pd.array(np.asarray(values, dtype=object), dtype=pd.StringDtype("python", na_value=dtype.na_value))
    if isinstance(values, pd.arrays.NumpyExtensionArray):      # plain numpy columns (e.g. object)
        return values.to_numpy()
    return values


@dataclass(frozen=True)
class HitRows:
    """Hits as arrays, one entry per hit (H,), before they become a table.

    first, last : int64 first and last index position of each hit.
    clip : int64 index clip (``HitMapper.index.clip_ids``) of each hit.
    ints : (4, H) int64 rows start_segment, start_frame, end_segment, end_frame (NATIVE
        frames, inclusive; the segments are stored segment numbers).
    duration : (H,) float64 seconds.
    """

    first: np.ndarray
    last: np.ndarray
    clip: np.ndarray
    ints: np.ndarray
    duration: np.ndarray

    def __len__(self) -> int:
        return int(self.clip.size)

    def take(self, sel: np.ndarray | slice) -> HitRows:
        """The hits ``sel`` (an index array or a slice), in that order."""
        if isinstance(sel, slice):
            return HitRows(self.first[sel], self.last[sel], self.clip[sel], self.ints[:, sel], self.duration[sel])
        # take(): one gather routine for all five (a 2-D fancy index is a slower one)
        return HitRows(self.first.take(sel), self.last.take(sel), self.clip.take(sel), self.ints.take(sel, axis=1),
                       self.duration.take(sel))

    @property
    def start_frame(self) -> np.ndarray:
        return self.ints[1]

    @property
    def end_frame(self) -> np.ndarray:
        return self.ints[3]


def hit_rows(a: HitMapper, positions: np.ndarray, length: int, drop: Iterable[str] = (),
             min_duration_s: float | None = None, max_duration_s: float | None = None, ascending: bool = False,
             last_positions: np.ndarray | None = None) -> HitRows:
    """The hits at index ``positions`` (H,) of a query of ``length`` sets, as arrays in hits-
    table order (clip_id, then start_frame); clips in ``drop`` and hits outside the duration
    bounds left out. ``ascending=True`` promises that ``positions`` ascend strictly (as
    :func:`~workbench.index.search_positions` returns them). ``last_positions`` (H,): each
    hit's last position, for hits of varying length (adaptive fuzzy hits); default
    ``positions + length - 1``."""
    drop = set(drop)
    pos = np.asarray(positions, dtype=np.int64)
    last = pos + (length - 1) if last_positions is None else np.asarray(last_positions, dtype=np.int64)
    clip = a.seg_clip.take(pos)
    if drop:                              # the dropped clips first: the rest is gathered for the kept hits only
        dropped = [k for c in drop for k in a.clip_numbers.get(c, ())]
        if dropped:
            keep = clip != dropped[0] if len(dropped) == 1 else ~np.isin(clip, dropped)
            kept = keep.nonzero()[0]
            pos, last, clip = pos.take(kept), last.take(kept), clip.take(kept)
    # rows: start_segment, start_frame, end_segment, end_frame (see _int_places)
    if last_positions is None and length >= 1 and a.seg_clip.size:
        by_position, durations = a.fixed_length_rows(length)     # the same values, laid out once
        ints = by_position.take(pos, axis=1)
        duration = durations.take(pos)
    else:
        ints = np.empty((4, pos.size), dtype=np.int64)   # row by row: 1-D gathers are the cheapest
        ints[0] = a.first_seg[pos]
        ints[1] = a.start_native[pos]
        ints[2] = a.last_seg[last]
        ints[3] = a.end_native[last]
        duration = (ints[3] - ints[1] + 1) / a.fps[clip]
    sel: np.ndarray | None = None
    if min_duration_s is not None or max_duration_s is not None:
        keep = np.ones(pos.size, dtype=bool)
        if min_duration_s is not None:
            keep &= duration >= min_duration_s
        if max_duration_s is not None:
            keep &= duration <= max_duration_s
        sel = keep.nonzero()[0]
    in_order = a.position_order_is_table_order and (
        ascending or pos.size < 2 or bool(np.all(pos[1:] > pos[:-1])))
    if not in_order:
        sel = np.arange(pos.size) if sel is None else sel
        sel = sel[np.lexsort((ints[1][sel], a.clip_rank[clip[sel]]))]
    if sel is None:
        return HitRows(pos, last, clip, ints, duration)
    return HitRows(pos[sel], last[sel], clip[sel], ints[:, sel], duration[sel])


def rows_frame(a: HitMapper, rows: HitRows, extra: Mapping[str, np.ndarray] | None = None) -> pd.DataFrame:
    """The hits table of ``rows`` (columns :data:`workbench.index.HITS_COLUMNS`, in the order
    of ``rows``), then the ``extra`` columns (name -> (H,) numpy array), in their order."""
    clip, ints, duration = rows.clip, rows.ints, rows.duration
    if a._label_matrix is not None:
        taken = a._label_matrix.take(clip, axis=1)
        labels = [taken[k] if isinstance(v, np.ndarray) else v._from_backing_data(taken[k])
                  for k, v in enumerate(a.labels[c] for c in _LABELS)]
    else:
        labels = [_take_labels(a.labels[c], clip) for c in _LABELS]
    n = clip.size
    extra = dict(extra or {})
    if _frame_from_blocks is None:  # older pandas
        data = dict(zip(HITS_COLUMNS[:4], labels))
        data.update({"start_segment": ints[0], "end_segment": ints[2], "start_frame": ints[1], "end_frame": ints[3],
                     "duration_s": duration})
        data.update(extra)
        return pd.DataFrame(data)
    if a._label_blocks is not None:
        return _direct_frame(a, labels, ints, duration, extra)
    blocks = [(col if not isinstance(col, np.ndarray) else col.reshape(1, -1), a._places[k])
              for k, col in enumerate(labels)]
    blocks += [(ints, a._int_places), (duration.reshape(1, -1), a._places[8])]
    if not extra:
        return _frame_from_blocks(blocks, index=_row_index(n), columns=a.columns)
    base = len(HITS_COLUMNS)
    blocks += [(np.asarray(v).reshape(1, -1), np.array([base + k])) for k, v in enumerate(extra.values())]
    return _frame_from_blocks(blocks, index=_row_index(n), columns=_columns(tuple(extra)))


def _direct_frame(a: HitMapper, labels: list[Any], ints: np.ndarray, duration: np.ndarray,
                  extra: dict[str, np.ndarray]) -> pd.DataFrame:
    """:func:`rows_frame` by pandas' block classes and block manager directly (what
    ``create_dataframe_from_blocks`` does, without its per-block checks, which
    :func:`_direct_label_blocks` made once): the float64 extra columns share one block
    with duration_s, the others get a block each."""
    assert a._label_blocks is not None
    n = duration.size
    blocks = [klass(col.reshape(1, -1) if two_d else col, ndim=2, placement=place)
              for (klass, place, two_d), col in zip(a._label_blocks, labels)]
    blocks.append(_NUMPY_BLOCK(ints, ndim=2, placement=_placement(tuple(a._int_places.tolist()))))
    base = len(HITS_COLUMNS)
    floats = [k for k, v in enumerate(extra.values()) if v.dtype == np.float64]
    values = np.empty((1 + len(floats), n))
    values[0] = duration
    for row, v in enumerate(v for v in extra.values() if v.dtype == np.float64):    # the extras: a few
        values[1 + row] = v
    blocks.append(_NUMPY_BLOCK(values, ndim=2, placement=_placement((base - 1, *(base + k for k in floats)))))
    for k, v in enumerate(extra.values()):                                           # the extras: a few
        if v.dtype != np.float64:
            v = np.asarray(v)
            blocks.append(_get_block_type(v.dtype)(v.reshape(1, -1), ndim=2, placement=_placement((base + k,))))
    columns = a.columns if not extra else _columns(tuple(extra))
    axes = [columns, _row_index(n)]
    return pd.DataFrame._from_mgr(_BlockManager(blocks, axes, verify_integrity=False), axes)


def _direct_label_blocks(a: HitMapper) -> list[Any] | None:
    """Per label column of ``a`` (clip_id, action_class, style, source): its block class,
    placement and whether its values need a 2-D shape (numpy arrays), when every class takes
    a one-row block as it is (no datetimes, no 2-D extension arrays) and a small table made
    this way equals ``create_dataframe_from_blocks``'; else None (that function is used)."""
    out = []
    for k, c in enumerate(("clip_id", "action_class", "style", "source")):        # four columns
        values = a.labels[c]
        dtype = values.dtype
        if isinstance(values, np.ndarray):
            if dtype.kind in "mM":
                return None
        elif getattr(dtype, "_supports_2d", False) or dtype.kind in "mM":
            return None
        out.append((_get_block_type(dtype), _placement((k,)), isinstance(values, np.ndarray)))
    try:                                             # one check per mapper, on its first clips
        clip = np.arange(min(3, len(a.clip_ids_str)), dtype=np.int64)
        ints = np.arange(4 * clip.size, dtype=np.int64).reshape(4, -1)
        rows = HitRows(clip, clip, clip, ints, clip * 0.5)
        labels = [_take_labels(a.labels[c], clip) for c in ("clip_id", "action_class", "style", "source")]
        saved, a._label_blocks = a._label_blocks, None
        expected = rows_frame(a, rows, {"score": clip * 0.25, "group": clip})
        a._label_blocks = out
        got = _direct_frame(a, labels, ints, rows.duration, {"score": clip * 0.25, "group": clip})
        a._label_blocks = saved
        pd.testing.assert_frame_equal(got, expected)
    except Exception:                               # noqa: BLE001 - any difference: the public path
        return None
    return out


@functools.lru_cache(maxsize=256)
def _placement(places: tuple[int, ...]) -> Any:
    """A pandas BlockPlacement of ``places`` (immutable, shared)."""
    return _BlockPlacement(np.array(places, dtype=np.intp))


def _object_backed(values: Any) -> bool:
    """Whether a label column of a :class:`HitMapper` is an object array, or a python-backed
    string array over one (whose take is a gather of that array, rewrapped)."""
    if isinstance(values, np.ndarray):
        return values.dtype == object and values.ndim == 1
    return isinstance(values, pd.arrays.StringArray) and hasattr(values, "_from_backing_data") \
        and getattr(values, "_ndarray", None) is not None and values._ndarray.dtype == object


def _take_labels(values: Any, clip: np.ndarray) -> Any:
    """``values.take(clip)`` (a label column of a :class:`HitMapper`; clip >= 0). A python-
    backed string array is taken on its object array and rewrapped, as its own take() does
    without pandas' generic take machinery (half the time, and far less code to run)."""
    if isinstance(values, np.ndarray):
        return values[clip]
    if isinstance(values, pd.arrays.StringArray) and hasattr(values, "_from_backing_data"):
        return values._from_backing_data(values._ndarray.take(clip))
    return values.take(clip)


@functools.lru_cache(maxsize=64)
def _columns(extra: tuple[str, ...]) -> pd.Index:
    """The columns of a hits table with ``extra`` columns after :data:`HITS_COLUMNS`
    (immutable and shared: building one costs ~1 ms with arrow-backed strings)."""
    return pd.Index([*HITS_COLUMNS, *extra])


def hits_frame(a: HitMapper, positions: np.ndarray, length: int, drop: set[str], max_hits: int | None,
                min_duration_s: float | None, max_duration_s: float | None, ascending: bool = False,
                last_positions: np.ndarray | None = None) -> pd.DataFrame:
    """The hits table of :meth:`HitMapper.frame`: :func:`hit_rows`, the first ``max_hits``,
    :func:`rows_frame`."""
    rows = hit_rows(a, positions, length, drop, min_duration_s, max_duration_s, ascending, last_positions)
    if max_hits is not None:
        rows = rows.take(slice(0, int(max_hits)))
    return rows_frame(a, rows)


# ----------------------------------------------------------------------------------------
# hit-list options: ranking order, one hit per clip, overlapping hits
# ----------------------------------------------------------------------------------------
def order_by_score(score: np.ndarray, clip_rank: np.ndarray, start_frame: np.ndarray,
                   in_table_order: bool = False) -> np.ndarray:
    """(H,) int64 order of hits by ascending ``score`` (NaN and inf last), ties by clip id
    (``clip_rank``, the rank of each hit's clip id in sorted order), then ``start_frame``.
    ``in_table_order=True`` promises that the hits come sorted by (clip_rank, start_frame)
    (as :func:`hit_rows` returns them): then a stable sort by score alone gives that order."""
    s = np.asarray(score, dtype=np.float64)
    s = np.where(np.isnan(s), np.inf, s)
    if in_table_order:
        return s.argsort(kind="stable").astype(np.int64, copy=False)
    return np.lexsort((np.asarray(start_frame), np.asarray(clip_rank), s)).astype(np.int64)


def first_per_clip(clip: np.ndarray) -> np.ndarray:
    """(K,) int64 ascending indices of the first hit of each clip in ``clip`` (H,): one hit
    per clip, the first in the given order (the best-scored after :func:`order_by_score`)."""
    clip = np.asarray(clip)
    if clip.size == 0:
        return np.zeros(0, np.int64)
    _, first = np.unique(clip, return_index=True)
    return np.sort(first).astype(np.int64)


def overlap_groups(clip: np.ndarray, start_frame: np.ndarray, end_frame: np.ndarray) -> np.ndarray:
    """(H,) int64 overlap group of each hit, numbered 0, 1, ... in the order the groups first
    appear in the given rows.

    Two hits of one clip are in one group when their frame ranges (inclusive) overlap or
    touch (``start <= other end + 1``), and groups are closed under that (a chain of
    overlapping hits is one group). Hits of different clips never share a group.
    """
    clip = np.asarray(clip, dtype=np.int64)
    start = np.asarray(start_frame, dtype=np.int64)
    end = np.asarray(end_frame, dtype=np.int64)
    h = clip.size
    if h == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort((start, clip))
    c, s, e = clip[order], start[order], end[order]
    # one running maximum of the end frames over all clips: offsetting each clip by more than
    # any frame span keeps a clip's maximum from reaching into the next clip
    span = int(max(e.max(), s.max()) - min(s.min(), 0) + 2)
    key_end = (c - c.min()) * span + e
    reach = np.maximum.accumulate(key_end)
    new = np.ones(h, dtype=bool)
    new[1:] = ((c[1:] - c.min()) * span + s[1:] > reach[:-1] + 1) | (c[1:] != c[:-1])
    group_sorted = np.cumsum(new) - 1
    group = np.empty(h, np.int64)
    group[order] = group_sorted
    # renumber in order of first appearance in the given rows
    _, first = np.unique(group, return_index=True)
    renumber = np.empty(first.size, np.int64)
    renumber[np.argsort(first, kind="stable")] = np.arange(first.size)
    return renumber[group]


def merge_groups(rows: HitRows, group: np.ndarray, fps: np.ndarray,
                 score: np.ndarray | None = None) -> tuple[HitRows, np.ndarray, np.ndarray | None]:
    """One row per overlap group (:func:`overlap_groups`), in group-number order.

    A merged row spans its group: start_frame/start_segment the least, end_frame/
    end_segment the greatest, duration ``(end - start + 1) / fps`` of its clip (``fps``
    (C,) per index clip), score the least; ``first``/``last`` positions those of the
    group's first hit in the given order. Returns the merged rows, ``n_merged`` (G,) int64
    hits per group and the merged score (None without ``score``).
    """
    group = np.asarray(group, dtype=np.int64)
    g = int(group.max()) + 1 if group.size else 0
    first_hit = np.full(g, group.size, np.int64)
    np.minimum.at(first_hit, group, np.arange(group.size, dtype=np.int64))
    ints = np.empty((4, g), np.int64)
    for row, reduce in ((0, np.minimum), (1, np.minimum), (2, np.maximum), (3, np.maximum)):   # four rows
        ints[row] = rows.ints[row][first_hit]
        reduce.at(ints[row], group, rows.ints[row])
    clip = rows.clip[first_hit]
    merged = HitRows(rows.first[first_hit], rows.last[first_hit], clip, ints,
                     (ints[3] - ints[1] + 1) / np.asarray(fps, np.float64)[clip])
    n_merged = np.bincount(group, minlength=g).astype(np.int64)
    merged_score = None
    if score is not None:
        merged_score = np.full(g, np.inf)
        np.minimum.at(merged_score, group, np.where(np.isnan(score), np.inf, score))
    return merged, n_merged, merged_score


def check_overlaps(overlaps: str) -> str:
    """``overlaps`` if it is one of :data:`OVERLAP_MODES`, else QueryError naming them."""
    if overlaps not in OVERLAP_MODES:
        raise QueryError(f"overlaps={overlaps!r}: expected one of {list(OVERLAP_MODES)}")
    return overlaps
