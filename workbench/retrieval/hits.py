"""Hits tables: a query's hit positions in an index turned into clip frame ranges.

:class:`HitMapper` lays out, once per (index, segments table), everything a hits table
needs, so that a query's table costs a few gathers and one DataFrame assembled from ready
blocks (tens of microseconds).
"""
from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..errors import TableError

try:  # pandas >= 3: a DataFrame from ready-made column blocks, without per-column inference
    from pandas.api.internals import create_dataframe_from_blocks as _frame_from_blocks
except ImportError:  # pragma: no cover - older pandas: the plain constructor
    _frame_from_blocks = None

from .index import HITS_COLUMNS, InvertedIndex

if TYPE_CHECKING:  # pragma: no cover
    pass


class HitMapper:
    """Hits of one index as a hits table, by gathers from per-position arrays.

    Equivalent to :func:`workbench.index.hits_table` (plus exclusion, filters and the
    stored segment numbers of a smoothed table's ``first_seg``/``last_seg``), without its
    table joins. Built once per (index, segments table) pair: position ``p`` of the index
    is row ``row[p]`` of the table. Everything a query needs is laid out here so that a
    hits table costs a few gathers and one DataFrame assembled from ready blocks (tens of
    microseconds; the plain ``pd.DataFrame`` constructor alone takes ~150 us).

    index : the :class:`~workbench.index.InvertedIndex`; table : the segments table it was
    built from (clip_id, seg_no, start/end_frame_native[, first_seg, last_seg]); clips : the
    clips table (clip_id, action_class, style, source, fps).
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
        seg_no = table["seg_no"].to_numpy(np.int64)
        self.first_seg = (table["first_seg"].to_numpy(np.int64) if "first_seg" in table.columns else seg_no)[row]
        self.last_seg = (table["last_seg"].to_numpy(np.int64) if "last_seg" in table.columns else seg_no)[row]
        self.seg_clip = index.seg_clip
        info = clips.drop_duplicates("clip_id").set_index(clips.drop_duplicates("clip_id")["clip_id"].astype(str))
        info = info.reindex(index.clip_ids)
        self.clip_ids_str = np.asarray(index.clip_ids, dtype=str)
        # pandas arrays in the clips table's own dtypes, so a hit's labels are one take()
        # each -- except that arrow-backed strings become python-backed ones of the same
        # "str" dtype family: their take() is a numpy gather (~3 us, not ~20 us)
        self.labels = {"clip_id": _fast_take_array(pd.array(self.clip_ids_str, dtype=clips["clip_id"].dtype))}
        for c in ("action_class", "style", "source"):
            self.labels[c] = _fast_take_array(info[c].array)
        self.fps = info["fps"].to_numpy(np.float64)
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

    def frame(self, positions: np.ndarray, length: int, exclude: Iterable[str] = (), max_hits: int | None = None,
              min_duration_s: float | None = None, max_duration_s: float | None = None) -> pd.DataFrame:
        """Hits table (columns of :data:`workbench.index.HITS_COLUMNS`; NATIVE frames,
        inclusive; sorted by clip_id, then start_frame) of hits at index ``positions`` (H,)
        of a query of ``length`` sets; clips in ``exclude`` dropped, then the duration
        bounds, then the first ``max_hits``."""
        return hits_frame(self, positions, length, set(exclude), max_hits, min_duration_s, max_duration_s)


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


def hits_frame(a: HitMapper, positions: np.ndarray, length: int, drop: set[str], max_hits: int | None,
                min_duration_s: float | None, max_duration_s: float | None, ascending: bool = False,
                last_positions: np.ndarray | None = None) -> pd.DataFrame:
    """The hits table of :meth:`HitMapper.frame`; ``ascending=True`` promises that
    ``positions`` ascend strictly (as :func:`~workbench.index.search_positions` returns them).
    ``last_positions`` (H,): each hit's last position, for hits of varying length (adaptive
    fuzzy hits); default ``positions + length - 1``."""
    pos = np.asarray(positions, dtype=np.int64)
    last = pos + (length - 1) if last_positions is None else np.asarray(last_positions, dtype=np.int64)
    clip = a.seg_clip[pos]
    # rows: start_segment, start_frame, end_segment, end_frame (see _int_places)
    ints = np.empty((4, pos.size), dtype=np.int64)       # row by row: 1-D gathers are the cheapest
    ints[0] = a.first_seg[pos]
    ints[1] = a.start_native[pos]
    ints[2] = a.last_seg[last]
    ints[3] = a.end_native[last]
    duration = (ints[3] - ints[1] + 1) / a.fps[clip]
    if drop or min_duration_s is not None or max_duration_s is not None:
        keep = np.ones(pos.size, dtype=bool)
        if drop:
            keep &= ~np.isin(a.clip_ids_str, list(drop))[clip]
        if min_duration_s is not None:
            keep &= duration >= min_duration_s
        if max_duration_s is not None:
            keep &= duration <= max_duration_s
        sel = np.flatnonzero(keep)
    else:
        sel = None
    in_order = a.position_order_is_table_order and (
        ascending or pos.size < 2 or bool(np.all(pos[1:] > pos[:-1])))
    if not in_order:
        sel = np.arange(pos.size) if sel is None else sel
        sel = sel[np.lexsort((ints[1][sel], a.clip_rank[clip[sel]]))]
    if max_hits is not None:
        sel = (np.arange(pos.size) if sel is None else sel)[:int(max_hits)]
    if sel is not None:
        clip, ints, duration = clip[sel], ints[:, sel], duration[sel]
    labels = [a.labels[c].take(clip) if not isinstance(a.labels[c], np.ndarray) else a.labels[c][clip]
              for c in ("clip_id", "action_class", "style", "source")]
    n = clip.size
    if _frame_from_blocks is None:  # older pandas
        data = dict(zip(HITS_COLUMNS[:4], labels))
        data.update({"start_segment": ints[0], "end_segment": ints[2], "start_frame": ints[1], "end_frame": ints[3],
                     "duration_s": duration})
        return pd.DataFrame(data)
    blocks = [(col if not isinstance(col, np.ndarray) else col.reshape(1, -1), a._places[k])
              for k, col in enumerate(labels)]
    blocks += [(ints, a._int_places), (duration.reshape(1, -1), a._places[8])]
    return _frame_from_blocks(blocks, index=_row_index(n), columns=a.columns)
