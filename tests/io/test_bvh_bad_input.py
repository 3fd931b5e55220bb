"""Broken BVH files must raise ``wb.MotionFileError`` naming the file (and line), quickly and
without taking the interpreter down; unusual but valid files must read correctly.

Each broken file is loaded in a forked child process with a timeout: a hang fails the test
instead of the run, and a crash (segfault, abort, MemoryError, RecursionError) shows up as
the child's exit code or exception type. Valid files are compared with the test's own
reference FK (``tests/_reference.py``) on every frame.
"""
from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

import _reference as ref
import numpy as np
import pytest

import workbench as wb
from workbench.io import bvh as bvh_module

HANG_TIMEOUT_S = 30.0      # the child is killed after this
QUICK_S = 5.0              # and must have answered within this (generous on a loaded machine)

# A small valid file. Line numbers matter below: 1 HIERARCHY ... 16 MOTION, 17 Frames,
# 18 Frame Time, 19-20 the two frames.
BASE_LINES = [
    "HIERARCHY",                                                              # 1
    "ROOT Hips",                                                              # 2
    "{",                                                                      # 3
    "\tOFFSET 0 0 0",                                                         # 4
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",  # 5
    "\tJOINT Spine",                                                          # 6
    "\t{",                                                                    # 7
    "\t\tOFFSET 0 10 0",                                                      # 8
    "\t\tCHANNELS 3 Zrotation Xrotation Yrotation",                           # 9
    "\t\tEnd Site",                                                           # 10
    "\t\t{",                                                                  # 11
    "\t\t\tOFFSET 0 5 0",                                                     # 12
    "\t\t}",                                                                  # 13
    "\t}",                                                                    # 14
    "}",                                                                      # 15
    "MOTION",                                                                 # 16
    "Frames: 2",                                                              # 17
    "Frame Time: 0.04",                                                       # 18
    "1 2 3 10 20 30 5 6 7",                                                   # 19
    "4 5 6 40 50 60 8 9 10",                                                  # 20
]


def base(**replace: str) -> list[str]:
    """BASE_LINES with some lines replaced: ``base(l20="...")`` (1-based line numbers)."""
    lines = list(BASE_LINES)
    for key, text in replace.items():
        lines[int(key[1:]) - 1] = text
    return lines


def text(lines: list[str]) -> bytes:
    return ("\n".join(lines) + "\n").encode()


# ------------------------------------------------------------------------------------------
# running a load in a child process
# ------------------------------------------------------------------------------------------
def _child(conn, path: str, fps) -> None:
    try:
        motion = wb.load_motion(path, fps=fps)
        conn.send(("ok", f"{motion.n_frames}x{motion.n_joints}", None, None))
    except BaseException as exc:       # noqa: BLE001 - the parent judges what came back
        cls = type(exc)
        conn.send((f"{cls.__module__}.{cls.__qualname__}", str(exc),
                   getattr(exc, "line", None), getattr(exc, "path", None)))
    finally:
        conn.close()


def load_in_child(path: Path, fps: float | None = None) -> tuple[str, str, int | None, str | None, float]:
    """``(exception class or "ok", message, exc.line, exc.path, seconds)`` from a forked child."""
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, str(path), fps))
    start = time.monotonic()
    proc.start()
    send.close()
    try:
        if not receive.poll(HANG_TIMEOUT_S):
            proc.kill()
            pytest.fail(f"loading {path.name} hung for more than {HANG_TIMEOUT_S} s")
        try:
            kind, message, line, exc_path = receive.recv()
        except EOFError:
            proc.join(5)
            pytest.fail(f"loading {path.name} crashed the interpreter (exit code {proc.exitcode})")
        elapsed = time.monotonic() - start
    finally:
        proc.join(5)
        receive.close()
    assert proc.exitcode == 0, f"child exit code {proc.exitcode}"
    return kind, message, line, exc_path, elapsed


def assert_motion_file_error(path: Path, line: int | None, *fragments: str, fps=None) -> str:
    kind, message, err_line, err_path, elapsed = load_in_child(path, fps)
    assert kind == "workbench.errors.MotionFileError", f"{kind}: {message}"
    assert err_path == str(path)
    assert err_line == line, message
    prefix = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(prefix), message
    for fragment in fragments:
        assert fragment in message, message
    assert elapsed < QUICK_S, f"took {elapsed:.1f} s"
    return message


# ------------------------------------------------------------------------------------------
# the broken corpus: name -> (file bytes, expected line or None, message fragments)
# ------------------------------------------------------------------------------------------
_rng = np.random.default_rng(20240601)
_junk_with_nul = bytes(_rng.integers(0, 256, 4096, dtype=np.uint8))
_junk_with_nul = b"\x07\x01" + b"\x00" + _junk_with_nul     # a NUL on line 1 for sure
_junk_no_nul = bytes(_rng.integers(1, 256, 4096, dtype=np.uint8))

BROKEN: dict[str, tuple[bytes, int | None, tuple[str, ...]]] = {
    "truncated_header": (text(BASE_LINES[:8]), 8, ("file ends inside joint 'Spine'",)),
    "truncated_mid_line": (text(BASE_LINES[:4])[:-3], 4, ("OFFSET needs 3 numbers",)),
    "no_motion": (text(BASE_LINES[:15]), 15, ("no MOTION",)),
    "no_motion_but_a_joint_named_so": (text(base(l6="\tJOINT MOTION")[:15]), 15, ("no MOTION",)),
    "too_few_values": (text(base(l20="4 5 6 40 50 60 8 9")), 20, ("frame 1 has 8 values", "9 channels")),
    "too_many_values": (text(base(l19="1 2 3 10 20 30 5 6 7 8")), 19, ("frame 0 has 10 values",)),
    # The right total, split wrongly between the lines: only a per-line count catches it.
    "value_moved_to_previous_line": (text(base(l19="1 2 3 10 20 30 5 6 7 4", l20="5 6 40 50 60 8 9 10")), 19,
                                     ("frame 0 has 10 values",)),
    "nan_value": (text(base(l20="4 5 6 nan 50 60 8 9 10")), 20, ("value 4", "'nan' is not finite")),
    "NaN_value": (text(base(l19="1 2 3 10 20 30 5 NaN 7")), 19, ("'NaN' is not finite",)),
    "inf_value": (text(base(l19="1 2 inf 10 20 30 5 6 7")), 19, ("'inf' is not finite",)),
    "minus_inf_value": (text(base(l20="4 5 6 40 50 60 8 9 -inf")), 20, ("'-inf' is not finite",)),
    "overflow_value": (text(base(l20="4 5 6 40 50 60 8 9 1e999")), 20, ("'1e999' is not finite",)),
    "word_value": (text(base(l20="4 5 6 40 abc 60 8 9 10")), 20, ("value 5", "'abc' is not a number")),
    "hex_value": (text(base(l19="1 2 3 0x10 20 30 5 6 7")), 19, ("'0x10' is not a number",)),
    "underscore_value": (text(base(l19="1 2 3 1_0 20 30 5 6 7")), 19, ("'1_0' is not a number",)),
    "malformed_exponent": (text(base(l20="4 5 6 40 50 1e 8 9 10")), 20, ("'1e' is not a number",)),
    "unicode_separator": (text(base(l19="1 2 3 10 20 30 5 6\u20287")), 19, ("value 8", "is not a number")),
    # An ASCII control byte is no white space to bytes.split() (nor to the strict rules):
    # "6\x1c7" is one token, not two values.
    "control_byte_separator": (text(base(l19="1 2 3 10 20 30 5 6\x1c7")), 19, ("value 8", "is not a number")),
    # A control byte beside a line break or at a line's start leaves the count of values
    # right (the fast path must refuse it by the byte itself): the edges of both ranges
    # bytes.split() does not split at, 0x00-0x08 and 0x0e-0x1f.
    "control_byte_line_end_x08": (text(base(l19="1 2 3 10 20 30 5 6 7\x08")), 19, ("value 9", "is not a number")),
    "control_byte_line_end_x1f": (text(base(l20="4 5 6 40 50 60 8 9 10\x1f")), 20, ("value 9", "is not a number")),
    "control_byte_line_start_x0e": (text(base(l20="\x0e4 5 6 40 50 60 8 9 10")), 20,
                                    ("value 1", "is not a number")),
    "control_byte_line_end_x01": (text(base(l19="1 2 3 10 20 30 5 6 7\x01")), 19, ("value 9", "is not a number")),
    # The right number of line breaks overall is not enough: here frame 0 is split over two
    # lines (the break before frame 1's first value is there, one break too many).
    "frame_split_over_two_lines": (text(base(l19="1 2 3 10 20\n30 5 6 7")), 19, ("frame 0 has 5 values",)),
    "comma_decimal": (text(base(l20="4 5 6 40 50 60,5 8 9 10")), 20, ("'60,5' is not a number",)),
    # The same kinds of bad values in a block with mixed tab/space separators, which the
    # reader's token path handles even above SMALL_BLOCK_BYTES (pyarrow's CSV reader refuses it).
    "mixed_layout_hex": (text(base(l19="1\t2 3 0x10 20 30 5 6 7")), 19, ("'0x10' is not a number",)),
    "mixed_layout_nan_parens": (text(base(l20="4\t5 6 40 nan(1) 60 8 9 10")), 20, ("'nan(1)' is not a number",)),
    "mixed_layout_infinity": (text(base(l19="1\t2 3 Infinity 20 30 5 6 7")), 19, ("'Infinity' is not finite",)),
    "mixed_layout_overflow": (text(base(l20="4\t5 6 40 50 60 8 9 -1e400")), 20, ("'-1e400' is not finite",)),
    "mixed_layout_date": (text(base(l20="4\t5 6 2020-01-01 50 60 8 9 10")), 20, ("'2020-01-01' is not a number",)),
    "mixed_layout_too_few": (text(base(l19="1\t2 3 10 20 30 5 6")), 19, ("frame 0 has 8 values",)),
    "nan_parens": (text(base(l20="4 5 6 40 nan(1) 60 8 9 10")), 20, ("'nan(1)' is not a number",)),
    "boolean_column": (text(base(l19="1 2 3 True 20 30 5 6 7", l20="4 5 6 False 50 60 8 9 10")), 19,
                       ("'True' is not a number",)),
    "time_value": (text(base(l19="1 2 3 12:30:00 20 30 5 6 7", l20="4 5 6 12:31:00 50 60 8 9 10")), 19,
                   ("'12:30:00' is not a number",)),
    "unknown_channel": (text(base(l9="\t\tCHANNELS 3 Zrotation Xrotation Wrotation")), 9,
                        ("unknown channel 'Wrotation'",)),
    "duplicate_channel": (text(base(l9="\t\tCHANNELS 3 Zrotation Xrotation Zrotation")), 9,
                          ("listed twice",)),
    "duplicate_joint_name": (text(base(l6="\tJOINT Hips")), 6, ("duplicate joint name 'Hips'", "line 2")),
    "frames_more_than_data": (text(base(l17="Frames: 5")), 17, ("Frames: 5 but only 2 frame lines",)),
    "frames_absurdly_large": (text(base(l17="Frames: 100000000000")), 17, ("more than this reader holds",)),
    "frames_fewer_than_data": (text(base(l17="Frames: 1")), 20, ("more frame lines than 'Frames: 1'",)),
    "frames_zero_with_data": (text(base(l17="Frames: 0")), 19, ("frame data after 'Frames: 0'",)),
    "frames_not_integer": (text(base(l17="Frames: 2.5")), 17, ("bad Frames line",)),
    "frames_line_missing": (text(BASE_LINES[:16] + BASE_LINES[17:]), 17, ("without a 'Frames: N' line",)),
    "frame_time_word": (text(base(l18="Frame Time: fast")), 18, ("bad Frame Time line",)),
    "frame_time_negative": (text(base(l18="Frame Time: -0.04")), 18, ("bad Frame Time line",)),
    "frame_time_zero": (text(base(l18="Frame Time: 0")), 18, ("Frame Time is 0", "pass fps=")),
    "binary_junk_with_nul": (_junk_with_nul, 1, ("binary data",)),
    "binary_junk_no_nul": (_junk_no_nul, None, ()),     # line checked separately below
    "nul_in_frames": (text(base(l20="4 5 6 40 50\x00 60 8 9 10")), 20, ("binary data",)),
    "non_utf8_header": (text(base(l6="\tJOINT Wirbels\u00e4ule")).replace("\u00e4".encode(), b"\xe4"), 6,
                        ("not UTF-8",)),
    "empty_file": (b"", None, ("empty file",)),
    "whitespace_only": (b" \n\t\r\n\n   \n", None, ("only white space",)),
    "channels_count_too_big": (text(base(l5="\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation")),
                               5, ("CHANNELS 6 but 5 channel names",)),
    "channels_count_too_small": (text(base(l9="\t\tCHANNELS 2 Zrotation Xrotation Yrotation")), 9,
                                 ("CHANNELS 2 but 3 channel names",)),
    "channels_count_word": (text(base(l9="\t\tCHANNELS three Zrotation Xrotation Yrotation")), 9,
                            ("'three' is not an integer",)),
    "offset_missing_number": (text(base(l8="\t\tOFFSET 0 10")), 8, ("OFFSET needs 3 numbers, found 2",)),
    "offset_extra_number": (text(base(l8="\t\tOFFSET 0 10 0 4")), 8, ("OFFSET needs 3 numbers",)),
    "offset_not_number": (text(base(l8="\t\tOFFSET 0 ten 0")), 8, ("'ten' is not a number",)),
    "offset_nan": (text(base(l12="\t\t\tOFFSET 0 nan 0")), 12, ("'nan' is not finite",)),
    "offset_absent": (text(BASE_LINES[:7] + BASE_LINES[8:]), 6, ("joint 'Spine' has no OFFSET",)),
    "second_channels": (text(BASE_LINES[:9] + [BASE_LINES[8]] + BASE_LINES[9:]), 10, ("second CHANNELS",)),
    "unbalanced_close": (text(BASE_LINES[:15] + ["}"] + BASE_LINES[15:]), 16, ("unbalanced '}'",)),
    "joint_without_name": (text(base(l6="\tJOINT")), 6, ("JOINT without a name",)),
    "joint_outside_root": (text(BASE_LINES[:15] + ["JOINT Tail", "{", "OFFSET 0 0 1", "}"] + BASE_LINES[15:]),
                           16, ("JOINT outside any ROOT",)),
    "no_hierarchy_keyword": (text(BASE_LINES[1:]), 1, ("expected HIERARCHY, found 'ROOT'",)),
    "hierarchy_without_joints": (text(["HIERARCHY"] + BASE_LINES[15:]), 1, ("defines no joints",)),
    "unexpected_token": (text(base(l7="\t{ SCALE 2")), 7, ("unexpected 'SCALE'",)),
    "wrong_extension_contents": (b"#!/bin/sh\necho hello\n", 1, ("expected HIERARCHY",)),
}


# The reader picks its frame-parsing path by the block's size (bvh.SMALL_BLOCK_BYTES): every
# case runs through both, the threshold set so that the test's block is "small" or "large".
# Each also runs with the hierarchy cache warm (BASE_LINES' header read once before, so a
# case with that header takes the cached Skeleton) and cold. The children are forked, so
# they inherit the patched threshold and the cache.
FRAME_PATHS = {"small_block_path": 1 << 62, "large_block_path": -1}


@pytest.fixture(params=[f"{p}-{c}" for p in sorted(FRAME_PATHS) for c in ("cold_cache", "warm_cache")])
def frame_path(request, monkeypatch) -> str:
    name, cache = request.param.split("-")
    monkeypatch.setattr(bvh_module, "SMALL_BLOCK_BYTES", FRAME_PATHS[name])
    monkeypatch.setattr(bvh_module, "_SKELETON_CACHE", {})
    if cache == "warm_cache":
        bvh_module.parse_bvh(text(BASE_LINES))
        assert len(bvh_module._SKELETON_CACHE) == 1
    return request.param


def test_frame_paths_are_taken_by_size(monkeypatch):
    """The threshold really routes: the CSV reader runs above it and never below it."""
    calls = []
    real_arrow = bvh_module._parse_frames_arrow

    def spy(*args):
        calls.append(len(args[0]) - args[1])
        return real_arrow(*args)

    monkeypatch.setattr(bvh_module, "_parse_frames_arrow", spy)
    data = text(BASE_LINES)
    block_bytes = len("\n".join(BASE_LINES[18:]) + "\n")
    monkeypatch.setattr(bvh_module, "SMALL_BLOCK_BYTES", block_bytes)
    small = bvh_module.parse_bvh(data)
    assert calls == []
    monkeypatch.setattr(bvh_module, "SMALL_BLOCK_BYTES", block_bytes - 1)
    large = bvh_module.parse_bvh(data)
    assert calls == [block_bytes]
    np.testing.assert_array_equal(small.euler_angles(), large.euler_angles())
    np.testing.assert_array_equal(small.translations, large.translations)


@pytest.mark.parametrize("case", sorted(BROKEN), ids=sorted(BROKEN))
def test_broken_file_raises_motion_file_error(tmp_path: Path, case: str, frame_path: str):
    data, line, fragments = BROKEN[case]
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(data)
    if case == "binary_junk_no_nul":
        kind, message, err_line, err_path, elapsed = load_in_child(path)
        assert kind == "workbench.errors.MotionFileError", f"{kind}: {message}"
        assert err_path == str(path) and message.startswith(f"{path}:")
        assert elapsed < QUICK_S
        return
    assert_motion_file_error(path, line, *fragments)


def test_frame_time_zero_reads_with_fps(tmp_path: Path):
    path = tmp_path / "zero.bvh"
    path.write_bytes(text(base(l18="Frame Time: 0")))
    assert wb.load_motion(path, fps=50).fps == 50.0


def test_deeply_nested_joints(tmp_path: Path):
    depth = 10**6
    path = tmp_path / "deep.bvh"
    with open(path, "w") as f:
        f.write("HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\n")
        # Joint i's JOINT line is line 2 + 3 i.
        f.writelines(f"JOINT j{i}\n{{\nOFFSET 0 1 0\n" for i in range(1, depth))
        f.write("}\n" * depth)
        f.write("MOTION\nFrames: 1\nFrame Time: 0.01\n\n")
    # Joint 1000 is the first one nested 1000 deep.
    assert_motion_file_error(path, 2 + 3 * 1000, "nested deeper than 1000")
    # The same without MOTION goes through the other path (parse, then report MOTION missing).
    no_motion = tmp_path / "deep_no_motion.bvh"
    no_motion.write_bytes(path.read_bytes().rsplit(b"MOTION", 1)[0])
    assert_motion_file_error(no_motion, 2 + 3 * 1000, "nested deeper than 1000")


def test_directory_and_missing_file(tmp_path: Path):
    folder = tmp_path / "folder.bvh"
    folder.mkdir()
    assert_motion_file_error(folder, None, "cannot read file")
    assert_motion_file_error(tmp_path / "missing.bvh", None, "cannot read file", "No such file")


def test_unknown_extension(tmp_path: Path):
    path = tmp_path / "motion.fbx"
    path.write_bytes(text(BASE_LINES))
    assert_motion_file_error(path, None, "unknown motion file type '.fbx'")


def test_bad_fps_argument(tmp_path: Path):
    path = tmp_path / "ok.bvh"
    path.write_bytes(text(BASE_LINES))
    for fps in (0, -30, float("nan"), float("inf"), "fast"):
        with pytest.raises(wb.MotionFileError) as info:
            wb.load_motion(path, fps=fps)
        assert str(info.value) == f"{path}: fps must be a positive number, got {fps!r}"


# ------------------------------------------------------------------------------------------
# unusual but valid files
# ------------------------------------------------------------------------------------------
def _variant(lines: list[str], frames: list[str]) -> list[str]:
    return lines + ["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.04"] + frames


def _skeleton(root_channels: str, spine_channels: str, spine_name: str = "Spine",
              end_site: bool = True, root_offset: str = "0 0 0") -> list[str]:
    lines = ["HIERARCHY", "ROOT Hips", "{", f"\tOFFSET {root_offset}", f"\tCHANNELS {root_channels}",
             f"\tJOINT {spine_name}", "\t{", "\t\tOFFSET 0 10 0"]
    if spine_channels is not None:
        lines.append(f"\t\tCHANNELS {spine_channels}")
    lines += ["\t\tJOINT Neck", "\t\t{", "\t\t\tOFFSET 1 4 0", "\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation"]
    if end_site:
        lines += ["\t\t\tEnd Site", "\t\t\t{", "\t\t\t\tOFFSET 0 5 0", "\t\t\t}"]
    return lines + ["\t\t}", "\t}", "}"]


SIX_ZXY = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
VALID: dict[str, bytes] = {
    "crlf": text(BASE_LINES).replace(b"\n", b"\r\n"),
    "cr_only": text(BASE_LINES).replace(b"\n", b"\r"),
    "utf8_bom": b"\xef\xbb\xbf" + text(BASE_LINES),
    "tabs_everywhere": text([line.replace(" ", "\t") for line in BASE_LINES[:15]] + BASE_LINES[15:18]
                            + [v.replace(" ", "\t") for v in BASE_LINES[18:]]),
    "multiple_spaces": text(BASE_LINES[:18] + ["1   2  3 10    20 30 5 6 7", "  4 5 6 40 50 60 8 9 10   "]),
    "trailing_blank_lines": text(BASE_LINES) + b"\n\n   \n\t\n\n",
    "blank_lines_in_motion_header": text(BASE_LINES[:16] + ["", "Frames: 2", "", "Frame Time: 0.04", ""]
                                         + BASE_LINES[18:]),
    "no_end_site": text(_variant(_skeleton(SIX_ZXY, "3 Zrotation Xrotation Yrotation", end_site=False),
                                 ["1 2 3 10 20 30 5 6 7 1 2 3", "4 5 6 40 50 60 8 9 10 4 5 6"])),
    "zero_channels": text(_variant(_skeleton(SIX_ZXY, "0"),
                                   ["1 2 3 10 20 30 1 2 3", "4 5 6 40 50 60 4 5 6"])),
    "no_channels_line": text(_variant(_skeleton(SIX_ZXY, None),
                                      ["1 2 3 10 20 30 1 2 3", "4 5 6 40 50 60 4 5 6"])),
    "six_channels_child": text(_variant(_skeleton(SIX_ZXY, SIX_ZXY),
                                        ["1 2 3 10 20 30 0.5 11 -2 5 6 7 1 2 3",
                                         "4 5 6 40 50 60 -1 9 3 8 9 10 4 5 6"])),
    "mixed_position_rotation_order": text(_variant(
        _skeleton("6 Zrotation Xposition Yrotation Yposition Xrotation Zposition",
                  "4 Yposition Xrotation Zrotation Xposition"),
        ["30 1 -20 2 10 3 12 25 -40 0.5 1 2 3", "-60 4 50 5 40 6 8 -15 80 -1 4 5 6"])),
    "partial_position_channels": text(_variant(_skeleton(SIX_ZXY, "2 Yposition Zrotation"),
                                               ["1 2 3 10 20 30 12 45 1 2 3", "4 5 6 40 50 60 7 -45 4 5 6"])),
    "rotation_only_root": text(_variant(_skeleton("3 Zrotation Yrotation Xrotation",
                                                  "3 Zrotation Xrotation Yrotation", root_offset="1 2 3"),
                                        ["10 20 30 5 6 7 1 2 3", "40 50 60 8 9 10 4 5 6"])),
    "zyx_and_xyz_orders": text(_variant(
        _skeleton("6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
                  "3 Xrotation Yrotation Zrotation"),
        ["1 2 3 10 20 30 5 6 7 1 2 3", "4 5 6 40 50 60 8 9 10 4 5 6"])),
    "two_rotation_channels": text(_variant(_skeleton(SIX_ZXY, "2 Yrotation Xrotation"),
                                           ["1 2 3 10 20 30 35 -12 1 2 3", "4 5 6 40 50 60 -70 8 4 5 6"])),
    "lowercase_channel_names": text(_variant(
        _skeleton("6 xposition yposition zposition zrotation xrotation yrotation",
                  "3 ZROTATION XROTATION YROTATION"),
        ["1 2 3 10 20 30 5 6 7 1 2 3", "4 5 6 40 50 60 8 9 10 4 5 6"])),
    "name_with_spaces_and_digits": text(_variant(_skeleton(SIX_ZXY, "3 Zrotation Xrotation Yrotation",
                                                           spine_name="Spine 01  upper"),
                                                 ["1 2 3 10 20 30 5 6 7 1 2 3", "4 5 6 40 50 60 8 9 10 4 5 6"])),
    "braces_on_keyword_lines": text(["HIERARCHY", "ROOT Hips {", "OFFSET 0 0 0", f"CHANNELS {SIX_ZXY}",
                                     "JOINT Spine {", "OFFSET 0 10 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
                                     "End Site {", "OFFSET 0 5 0", "}", "}", "}"]
                                    + BASE_LINES[15:]),
    "exponents_and_signs": text(BASE_LINES[:18] + ["1e0 +2 3.0E+00 1.0e1 20. .3e2 5 6 7",
                                                   "-4 5 6 40 50 60 8 9 -1e-3"]),
    "integer_columns_then_floats": text(BASE_LINES[:16] + ["Frames: 3", "Frame Time: 0.04",
                                                            "0 0 0 0 0 0 0 0 0", "1 2 3 10 20 30 5 6 7",
                                                            "4.5 5 6 40 50 60.25 8 9 10"]),
    "frames_zero": text(BASE_LINES[:16] + ["Frames: 0", "Frame Time: 0.04"]),
    # The MOTION line is looked for from the first "MOTION" bytes on: here a joint's name.
    "joint_named_motion": text(_variant(_skeleton(SIX_ZXY, "3 Zrotation Xrotation Yrotation", spine_name="MOTION"),
                                        ["1 2 3 10 20 30 5 6 7 1 2 3", "4 5 6 40 50 60 8 9 10 4 5 6"])),
    # Not one line break per frame line: the per-line count decides.
    "blank_line_between_frames": text(BASE_LINES[:19] + ["", "  "] + BASE_LINES[19:]),
    "blank_line_before_frames_no_final_break": text(BASE_LINES[:18] + [""] + BASE_LINES[18:]).rstrip(b"\n"),
}


def _expected_frames(data: bytes) -> int:
    return int(next(line for line in data.decode("utf-8-sig").splitlines() if line.startswith("Frames:"))
               .split(":")[1])


@pytest.mark.parametrize("case", sorted(VALID), ids=sorted(VALID))
def test_unusual_valid_file_reads(tmp_path: Path, case: str, frame_path: str):
    data = VALID[case]
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(data)
    motion = wb.load_motion(path)
    reference = ref.parse(data.decode("utf-8-sig"))
    frames = list(range(reference.n_data_lines))
    assert motion.n_frames == len(frames) == _expected_frames(data)
    assert motion.joint_names == [j.name for j in reference.joints]
    assert motion.fps == 25.0
    if frames:
        np.testing.assert_allclose(motion.global_positions(), ref.positions(reference, frames),
                                   rtol=0, atol=1e-9)
    # And it survives the writer.
    out = tmp_path / "out.bvh"
    wb.save_bvh(motion, out)
    back = wb.load_motion(out)
    assert back.joint_names == motion.joint_names
    np.testing.assert_allclose(back.global_positions(), motion.global_positions(), rtol=0, atol=1e-9)


def test_unusual_files_parse_details(tmp_path: Path):
    def load(case: str) -> wb.Motion:
        path = tmp_path / f"{case}.bvh"
        path.write_bytes(VALID[case])
        return wb.load_motion(path)

    assert load("name_with_spaces_and_digits").joint_names == ["Hips", "Spine 01  upper", "Neck"]
    m = load("zero_channels")
    assert m.skeleton.channels[1] == ()
    # A joint without channels sits at its parent + R_parent · OFFSET on every frame.
    np.testing.assert_array_equal(m.translations[:, 1], [[0, 10, 0], [0, 10, 0]])
    m = load("mixed_position_rotation_order")
    assert m.skeleton.channels[0] == ("Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation",
                                      "Zposition")
    assert m.skeleton.rotation_order(0) == "ZYX"
    np.testing.assert_array_equal(m.translations[:, 0], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(m.global_positions()[:, 0], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(m.translations[:, 1], [[0.5, 12, 0], [-1, 8, 0]])
    m = load("partial_position_channels")
    # Yposition replaces only the offset's y: OFFSET 0 10 0 with Yposition 12 -> (0, 12, 0).
    np.testing.assert_array_equal(m.translations[:, 1], [[0, 12, 0], [0, 7, 0]])
    m = load("rotation_only_root")
    np.testing.assert_array_equal(m.global_positions()[:, 0], [[1, 2, 3], [1, 2, 3]])
    m = load("no_end_site")
    assert m.skeleton.end_sites == {}
    m = load("frames_zero")
    assert m.n_frames == 0 and m.global_positions().shape == (0, 2, 3)
    # A 90 degree root rotation about Z (ZXY, so applied first) turns Spine's +Y offset to -X.
    path = tmp_path / "turn.bvh"
    path.write_bytes(text(BASE_LINES[:16] + ["Frames: 1", "Frame Time: 0.04", "0 0 0 90 0 0 0 0 0"]))
    np.testing.assert_allclose(wb.load_motion(path).global_positions()[0], [[0, 0, 0], [-10, 0, 0]],
                               atol=1e-12)


def test_missing_frame_time_needs_fps(tmp_path: Path):
    path = tmp_path / "no_frame_time.bvh"
    path.write_bytes(text(BASE_LINES[:17] + BASE_LINES[18:]))
    assert_motion_file_error(path, 17, "no 'Frame Time:' line")
    m = wb.load_motion(path, fps=120)
    assert m.fps == 120.0 and m.n_frames == 2


def test_zero_channel_skeleton_round_trips(tmp_path: Path):
    path = tmp_path / "static.bvh"
    path.write_bytes(text(["HIERARCHY", "ROOT a", "{", "OFFSET 1 2 3", "CHANNELS 0", "}", "MOTION",
                           "Frames: 4", "Frame Time: 0.5"]))
    m = wb.load_motion(path)
    assert m.n_frames == 4 and m.fps == 2.0
    np.testing.assert_array_equal(m.global_positions(), np.tile([1.0, 2.0, 3.0], (4, 1, 1)))
    out = tmp_path / "out.bvh"
    wb.save_bvh(m, out)
    assert wb.load_motion(out).n_frames == 4


def test_writer_refuses_what_bvh_cannot_hold(tmp_path: Path):
    path = tmp_path / "ok.bvh"
    path.write_bytes(text(BASE_LINES))
    m = wb.load_motion(path)
    bad_names = wb.Skeleton(("Hips", "Spine {2}"), m.skeleton.parents, m.skeleton.offsets, m.skeleton.channels)
    with pytest.raises(ValueError, match="cannot be written"):
        wb.save_bvh(wb.Motion(bad_names, m.rotations, m.translations, m.fps), tmp_path / "names.bvh")
    trans = m.translations.copy()
    trans[1, 0, 2] = np.nan
    with pytest.raises(ValueError, match="frame 1, channel 3"):
        wb.save_bvh(wb.Motion(m.skeleton, m.rotations, trans, m.fps), tmp_path / "nan.bvh")
    assert sorted(os.listdir(tmp_path)) == ["ok.bvh"]      # nothing half-written left behind
