"""Segments: mixed-radix codes, run-length merge, segments tables (synthetic data)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.core.geometry import analysis_to_native
from workbench.retrieval.segments import (
    SEGMENT_COLUMNS,
    decode_codes,
    encode_vectors,
    run_lengths,
    segments_from_clips,
    segments_table,
)


def test_encode_first_feature_most_significant() -> None:
    values = np.array([[0, 0], [0, 1], [1, 0], [1, 1]], dtype=np.int8)
    assert encode_vectors(values, [2, 2]).tolist() == [0, 1, 2, 3]
    # mixed radix (3, 2, 4): code = a*8 + b*4 + c
    mixed = np.array([[2, 1, 3], [1, 0, 2], [0, 1, 0]], dtype=np.int8)
    assert encode_vectors(mixed, [3, 2, 4]).tolist() == [23, 10, 4]
    assert decode_codes(np.array([23, 10, 4]), [3, 2, 4]).tolist() == mixed.tolist()
    assert decode_codes(np.array([23]), [3, 2, 4]).dtype == np.int8


def test_encode_rejects_out_of_range_values() -> None:
    values = np.array([[0, 1], [2, 0]], dtype=np.int8)
    with pytest.raises(ValueError, match=r"values\[1, 0\] = 2 outside 0..1"):
        encode_vectors(values, [2, 2])
    with pytest.raises(ValueError, match="expected shape"):
        encode_vectors(values, [2, 2, 2])
    with pytest.raises(ValueError, match="codes\\[0\\] = 4"):
        decode_codes(np.array([4]), [2, 2])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(2, 4), min_size=1, max_size=7), st.integers(0, 50), st.integers(0, 2**32 - 1))
def test_codes_round_trip(card: list[int], frames: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    values = (rng.integers(0, 2**16, size=(frames, len(card))) % np.array(card)).astype(np.int8)
    codes = encode_vectors(values, card)
    assert codes.dtype == np.int64
    assert np.all((codes >= 0) & (codes < np.prod(card)))
    assert np.array_equal(decode_codes(codes, card), values)
    # distinct vectors get distinct codes
    assert np.unique(codes).size == np.unique(values, axis=0).shape[0]


def test_run_lengths_exact() -> None:
    starts, ends = run_lengths(np.array([5, 5, 1, 1, 1, 5, 2]))
    assert starts.tolist() == [0, 2, 5, 6]
    assert ends.tolist() == [1, 4, 5, 6]
    starts, ends = run_lengths(np.array([7, 7, 7, 7]), breaks=np.array([0, 2]))
    assert starts.tolist() == [0, 2] and ends.tolist() == [1, 3]
    starts, ends = run_lengths(np.array([], dtype=np.int64))
    assert starts.size == 0 and ends.size == 0


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(1, 9)), min_size=1, max_size=40))
def test_segment_count_equals_number_of_runs(runs: list[tuple[int, int]]) -> None:
    # make consecutive run codes distinct so each listed run is a true run
    codes_per_run = [runs[0][0]]
    for code, _ in runs[1:]:
        codes_per_run.append(code if code != codes_per_run[-1] else (code + 1) % 4)
    lengths = np.array([n for _, n in runs])
    frames = np.repeat(np.array(codes_per_run), lengths)
    starts, ends = run_lengths(frames)
    expected_starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    assert starts.size == len(runs)
    assert starts.tolist() == expected_starts.tolist()
    assert ends.tolist() == (np.cumsum(lengths) - 1).tolist()
    assert frames[starts].tolist() == codes_per_run


def test_analysis_to_native_tiles_native_frames() -> None:
    # 30 fps analysis -> 120 fps native: ratio 4
    s, e = analysis_to_native(np.array([0, 2, 5]), np.array([1, 4, 9]), 30.0, 120.0)
    assert s.tolist() == [0, 8, 20] and e.tolist() == [7, 19, 39]
    # 30 -> 100 fps: ratio 10/3, round half up
    s, e = analysis_to_native(np.array([0, 3]), np.array([2, 4]), 30.0, 100.0)
    assert s.tolist() == [0, 10] and e.tolist() == [9, 16]
    # clipped to the native frame count
    s, e = analysis_to_native(np.array([0, 3]), np.array([2, 4]), 30.0, 100.0, native_frames=15)
    assert e.tolist() == [9, 14]
    # native slower than analysis: a one-frame segment keeps end >= start
    s, e = analysis_to_native(np.array([0, 1]), np.array([0, 1]), 30.0, 10.0)
    assert s.tolist() == [0, 0] and e.tolist() == [0, 0]


def test_segments_table_columns_and_values() -> None:
    values = np.array([[1, 0], [1, 0], [0, 0], [0, 1], [0, 1], [0, 1]], dtype=np.int8)
    table = segments_table("clip_a", "legs", values, [2, 2], ["F1", "F2"], 30.0, 120.0, native_frames=22)
    assert list(table.columns) == list(SEGMENT_COLUMNS) + ["F1", "F2"]
    assert table["clip_id"].tolist() == ["clip_a"] * 3
    assert table["feature_set"].tolist() == ["legs"] * 3
    assert table["seg_no"].tolist() == [0, 1, 2]
    assert table["start_frame"].tolist() == [0, 2, 3]
    assert table["end_frame"].tolist() == [1, 2, 5]
    assert table["start_frame_native"].tolist() == [0, 8, 12]
    assert table["end_frame_native"].tolist() == [7, 11, 21]
    assert table["code"].tolist() == [2, 0, 1]
    assert table["F1"].tolist() == [1, 0, 0] and table["F2"].tolist() == [0, 0, 1]
    assert table["F1"].dtype == np.int8


def test_segments_table_rejects_bad_names() -> None:
    values = np.zeros((3, 2), dtype=np.int8)
    with pytest.raises(ValueError, match="clash"):
        segments_table("c", "legs", values, [2, 2], ["F1", "code"], 30.0, 30.0)
    with pytest.raises(ValueError, match="2 names|1 names"):
        segments_table("c", "legs", values, [2, 2], ["F1"], 30.0, 30.0)


def test_segments_from_clips_breaks_at_clip_boundaries() -> None:
    a = np.array([[0, 1], [0, 1], [1, 1]], dtype=np.int8)
    b = np.array([[1, 1], [1, 1], [0, 0]], dtype=np.int8)  # starts with a's last vector
    empty = np.zeros((0, 2), dtype=np.int8)
    table = segments_from_clips(["a", "e", "b"], "s", [a, empty, b], [2, 2], ["x", "y"], 30.0, [30.0, 60.0, 60.0])
    assert table["clip_id"].tolist() == ["a", "a", "b", "b"]
    assert table["seg_no"].tolist() == [0, 1, 0, 1]
    assert table["start_frame"].tolist() == [0, 2, 0, 2]
    assert table["end_frame"].tolist() == [1, 2, 1, 2]
    assert table["start_frame_native"].tolist() == [0, 2, 0, 4]
    assert table["end_frame_native"].tolist() == [1, 2, 3, 5]
    assert table["code"].tolist() == [1, 3, 3, 0]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 40), min_size=1, max_size=8), st.integers(0, 2**32 - 1))
def test_segments_from_clips_equals_per_clip_tables(lengths: list[int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    card = [2, 3, 2]
    # rows drawn with repetition in sorted order, so runs are often longer than one frame
    values = []
    for n in lengths:
        rows = (rng.integers(0, 6, size=(n, 3)) % np.array(card)).astype(np.int8)
        values.append(rows[np.sort(rng.integers(0, n, size=n))] if n else rows)
    ids = [f"c{i}" for i in range(len(lengths))]
    fps = rng.choice([30.0, 60.0, 100.0, 120.0], size=len(lengths))
    whole = segments_from_clips(ids, "s", values, card, ["p", "q", "r"], 30.0, fps)
    parts = [segments_table(c, "s", v, card, ["p", "q", "r"], 30.0, f) for c, v, f in zip(ids, values, fps)]
    expected = pd.concat(parts, ignore_index=True)
    pd.testing.assert_frame_equal(whole.reset_index(drop=True), expected, check_dtype=False)
    assert len(whole) == sum(int(run_lengths(encode_vectors(v, card))[0].size) for v in values)
