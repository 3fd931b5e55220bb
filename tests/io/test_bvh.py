"""BVH reader/writer unit tests on small synthetic files with exact expected values."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import workbench as wb
from workbench.io.bvh import bvh_header, channel_columns, fps_from_frame_time, local_to_channels, parse_bvh, read_bvh

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 5 1
\t\t\tCHANNELS 0
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 3 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
1 90 2 0 0 0 0 0 0
1 90 2 90 0 0 0 0 0
1 90 2 0 0 0 0 0 90
"""


def test_parse_small_file_by_hand():
    m = parse_bvh(SMALL, path="small.bvh")
    sk = m.skeleton
    assert sk.joint_names == ("Hips", "Chest", "Head")
    np.testing.assert_array_equal(sk.parents, [-1, 0, 1])
    np.testing.assert_array_equal(sk.offsets, [[0, 0, 0], [0, 10, 0], [0, 5, 1]])
    assert sk.channels[1] == ("Zrotation", "Yrotation", "Xrotation") and sk.channels[2] == ()
    assert list(sk.end_sites) == [2]
    np.testing.assert_array_equal(sk.end_sites[2], [0, 3, 0])
    assert m.fps == 30.0 and m.n_frames == 3 and m.source == "small.bvh"
    pos = m.global_positions()
    # Frame 0: nothing rotated: Hips at its channels, Chest 10 up, Head 5 up and 1 forward.
    np.testing.assert_allclose(pos[0], [[1, 90, 2], [1, 100, 2], [1, 105, 3]], atol=1e-12)
    # Frame 1: Hips Zrotation 90 turns +Y into -X for everything above.
    np.testing.assert_allclose(pos[1], [[1, 90, 2], [-9, 90, 2], [-14, 90, 3]], atol=1e-12)
    # Frame 2: Chest Xrotation 90 (its last channel) turns the Head offset (0, 5, 1) into (0, -1, 5).
    np.testing.assert_allclose(pos[2], [[1, 90, 2], [1, 100, 2], [1, 99, 7]], atol=1e-12)
    np.testing.assert_array_equal(m.euler_angles()[2, 1], [0, 0, 90])   # in the Chest's order Z Y X


def test_read_bvh_names_the_path(tmp_path: Path):
    path = tmp_path / "small.bvh"
    path.write_text(SMALL)
    m = read_bvh(path)
    assert m.source == str(path)
    assert read_bvh(path, fps=50).fps == 50.0


def test_fps_from_frame_time():
    assert fps_from_frame_time(0.0333333) == 30.0
    assert fps_from_frame_time(0.016667) == 60.0
    assert fps_from_frame_time(0.00833333) == 120.0
    assert fps_from_frame_time(0.01) == 100.0
    assert fps_from_frame_time(1 / 29.97) == pytest.approx(29.97)     # not snapped: 0.1 % off 30


def test_channel_columns():
    sk = parse_bvh(SMALL).skeleton
    pos_cols, rot_cols = channel_columns(sk)
    np.testing.assert_array_equal(pos_cols, [[0, 1, 2], [-1, -1, -1], [-1, -1, -1]])
    # rot_cols[j, k] is the column of axis rotation_order(j)[k]: Hips ZXY -> 3 4 5, Chest ZYX -> 6 7 8.
    np.testing.assert_array_equal(rot_cols, [[3, 4, 5], [6, 7, 8], [-1, -1, -1]])
    mixed = wb.Skeleton(("a",), [-1], np.zeros((1, 3)),
                        (("Yrotation", "Zposition", "Xrotation", "Xposition"),))
    pos_cols, rot_cols = channel_columns(mixed)
    np.testing.assert_array_equal(pos_cols, [[3, -1, 1]])
    assert mixed.rotation_order(0) == "YXZ"
    np.testing.assert_array_equal(rot_cols, [[0, 2, -1]])


def test_writer_output_is_exact(tmp_path: Path):
    m = parse_bvh(SMALL)
    out = tmp_path / "out.bvh"
    wb.save_bvh(m, out)
    expected = SMALL.replace("Frame Time: 0.0333333", "Frame Time: 0.03333333333")
    assert out.read_text() == expected
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]     # no temp file left behind
    assert bvh_header(m.skeleton) == SMALL.split("MOTION")[0]


def test_local_to_channels_from_quaternions():
    m = parse_bvh(SMALL)
    q = wb.Motion(m.skeleton, m.rotations, m.translations, m.fps)
    np.testing.assert_allclose(local_to_channels(q), local_to_channels(m), atol=1e-12)
    np.testing.assert_array_equal(local_to_channels(m)[1], [1, 90, 2, 90, 0, 0, 0, 0, 0])


def test_two_rotation_channels_round_trip_from_quaternions(tmp_path: Path):
    """Regression: a joint with 2 rotation channels whose middle angle is beyond +-90 deg.

    scipy's Euler split of such a rotation puts 180 deg into the (unwritten) third axis;
    the writer must pick the other solution, or the written file rotates differently.
    """
    sk = wb.Skeleton(("a", "b"), [-1, 0], np.array([[0, 0, 0], [0, 1, 0.]]),
                     (("Xrotation", "Yrotation"), ("Zrotation", "Xrotation")))
    euler = np.array([[[120, 30, 0], [10, 150, 0]], [[-170, -100, 0], [0, 95, 0]]], dtype=float)
    m = wb.Motion.from_euler(sk, euler, np.tile(sk.offsets, (2, 1, 1)), 30)
    q = wb.Motion(sk, m.rotations, m.translations, 30)
    values = local_to_channels(q)
    np.testing.assert_allclose(values, [[120, 30, 10, 150], [-170, -100, 0, 95]], atol=1e-9)
    out = tmp_path / "two.bvh"
    wb.save_bvh(q, out)
    np.testing.assert_allclose(wb.load_motion(out).local_matrices(), m.local_matrices(), atol=1e-12)


def test_fast_and_fallback_paths_agree(tmp_path: Path):
    m = parse_bvh(SMALL)
    # Tabs between values send the block to the token path even when it is large.
    body = SMALL.split("Frame Time: 0.0333333\n")[1]
    tabbed = SMALL.replace(body, body.replace(" ", "\t"))
    mixed = SMALL.replace(body, body.replace(" ", " \t ", 3))
    for variant in (tabbed, mixed):
        other = parse_bvh(variant)
        np.testing.assert_array_equal(other.euler_angles(), m.euler_angles())
        np.testing.assert_array_equal(other.translations, m.translations)


def test_large_random_block_reads_exactly(tmp_path: Path):
    """Enough frames for pyarrow to read the block in several chunks and threads."""
    rng = np.random.default_rng(8)
    values = np.round(rng.uniform(-180, 180, (20000, 9)), 6)
    head = SMALL.split("MOTION")[0]
    text = head + "MOTION\nFrames: 20000\nFrame Time: 0.01\n" + "\n".join(
        " ".join(repr(float(v)) for v in row) for row in values) + "\n"
    m = parse_bvh(text)
    np.testing.assert_array_equal(m.translations[:, 0], values[:, :3])
    np.testing.assert_array_equal(m.euler_angles()[:, 0], values[:, 3:6])
    np.testing.assert_array_equal(m.euler_angles()[:, 1], values[:, 6:9])
    # The same with one bad value near the end: the error names its line.
    lines = text.split("\n")
    bad_line = len(head.split("\n")) + 3 + 19990        # 1-based line of frame 19990
    lines[bad_line - 1] = lines[bad_line - 1].replace(" ", " x", 1)
    with pytest.raises(wb.MotionFileError) as info:
        parse_bvh("\n".join(lines), path="big.bvh")
    assert str(info.value).startswith(f"big.bvh:{bad_line}: frame 19990, value 2: ")


def test_error_message_format():
    err = wb.MotionFileError("a.bvh", 12, "bad thing")
    assert str(err) == "a.bvh:12: bad thing" and err.path == "a.bvh" and err.line == 12
    assert err.reason == "bad thing"
    assert str(wb.MotionFileError(Path("b.bvh"), None, "gone")) == "b.bvh: gone"
    assert str(wb.MotionFileError(None, 3, "where")) == "<motion>:3: where"
    assert isinstance(err, ValueError)


def test_parse_bvh_default_path_in_messages():
    with pytest.raises(wb.MotionFileError, match=r"^<bvh>:9: "):
        parse_bvh(SMALL.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Yrotation"))


def test_end_site_round_trip_and_root_rotation(tmp_path: Path):
    m = parse_bvh(SMALL)
    rot = Rotation.from_euler("ZXY", [[0, 0, 0], [90, 0, 0], [0, 0, 0]], degrees=True)
    np.testing.assert_allclose(m.local_matrices()[:, 0], rot.as_matrix(), atol=1e-12)
    out = tmp_path / "o.bvh"
    wb.save_bvh(m, out)
    back = wb.load_motion(out)
    np.testing.assert_array_equal(back.skeleton.end_sites[2], [0, 3, 0])
    assert os.path.getsize(out) > 0


def test_motion_file_error_pickles():
    import pickle

    err = wb.MotionFileError("a.bvh", 3, "bad value")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is wb.MotionFileError
    assert (str(back), back.path, back.line, back.reason) == ("a.bvh:3: bad value", "a.bvh", 3, "bad value")


def test_hierarchy_cache_shares_skeletons_and_keeps_errors(tmp_path, monkeypatch):
    """Files with the same header share one Skeleton, equal to a fresh parse; a bad frame
    block after a cached header still names its own file and line; a bad header is never
    cached and fails every time."""
    from workbench.io import bvh as bvh_module

    monkeypatch.setattr(bvh_module, "_SKELETON_CACHE", {})
    header = ("HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition "
              "Zrotation Xrotation Yrotation\n\tJOINT Spine\n\t{\n\t\tOFFSET 0 10 0\n\t\tCHANNELS 3 "
              "Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 5 0\n\t\t}\n\t}\n}\n")
    motion = "MOTION\nFrames: 2\nFrame Time: 0.04\n1 2 3 10 20 30 5 6 7\n4 5 6 40 50 60 8 9 10\n"
    a = parse_bvh(header + motion, path="a.bvh")
    b = parse_bvh(header + motion.replace("4 5 6", "7 8 9"), path="b.bvh")
    assert a.skeleton is b.skeleton and len(bvh_module._SKELETON_CACHE) == 1
    assert not a.skeleton.end_sites[1].flags.writeable and not a.skeleton.offsets.flags.writeable
    fresh = bvh_module._parse_hierarchy(header, "c.bvh", at_end="MOTION comes")
    assert fresh is not a.skeleton
    assert fresh.joint_names == a.skeleton.joint_names and fresh.channels == a.skeleton.channels
    np.testing.assert_array_equal(fresh.offsets, a.skeleton.offsets)
    np.testing.assert_array_equal(fresh.parents, a.skeleton.parents)
    assert fresh.end_sites.keys() == a.skeleton.end_sites.keys()
    np.testing.assert_array_equal(fresh.end_sites[1], a.skeleton.end_sites[1])
    np.testing.assert_array_equal(b.translations[1, 0], [7, 8, 9])
    with pytest.raises(wb.MotionFileError) as info:
        parse_bvh(header + motion.replace("8 9 10", "8 9 x"), path="d.bvh")
    assert (info.value.path, info.value.line) == ("d.bvh", 20)
    bad = header.replace("OFFSET 0 10 0", "OFFSET 0 ten 0")
    for name in ("e.bvh", "f.bvh"):
        with pytest.raises(wb.MotionFileError) as info:
            parse_bvh(bad + motion, path=name)
        assert (info.value.path, info.value.line) == (name, 8) and "'ten' is not a number" in str(info.value)
    assert len(bvh_module._SKELETON_CACHE) == 1
    # Bounded: the oldest header goes first.
    monkeypatch.setattr(bvh_module, "_SKELETON_CACHE_SIZE", 2)
    for k in range(3):
        parse_bvh(header.replace("Spine", f"Spine{k}") + motion)
    assert len(bvh_module._SKELETON_CACHE) == 2
    assert header.encode() not in bvh_module._SKELETON_CACHE


def test_control_byte_check_matches_bytes_split():
    """The token path's byte check (a numpy compare, not bytes.translate) refuses exactly
    the bytes below 0x21 that bytes.split() does not split at, checked on every byte value."""
    from workbench.io.bvh import _has_control_bytes

    for b in range(256):
        splits = len((b"1" + bytes([b]) + b"2").split()) == 2
        expected = b <= 0x20 and not splits
        got = _has_control_bytes(np.frombuffer(b"12 3\n" + bytes([b]) + b" 4", dtype=np.uint8))
        assert got == expected, f"byte 0x{b:02x}"


@pytest.mark.parametrize("motion_head", [
    b"MOTION\nFrames: 2\nFrame Time: 0.04\n",
    b"MOTION\r\nFrames:\t2\r\nFrame Time:\t0.04\r\n",
    b"MOTION \n  Frames :  2 \t\n\tFrame  Time:0.04  \n\n \n",
    b"MOTION\nFrames: 0002\nFrame Time: 4e-2\n\r\n\t",
    b"MOTION\nFrames: 2\nFrame Time: -0\n",
    b"MOTION\nFrames: 2\nFrame Time: 0.04\n",          # followed by no frame data at all
    # not the common layout: the line loop reads these
    b"MOTION\n\nFrames: 2\nFrame Time: 0.04\n",
    b"MOTION\nFrame Time: 0.04\nFrames: 2\n",
    b"MOTION\nframes: 2\nFrame Time: 0.04\n",
])
def test_motion_header_fast_match_equals_line_loop(motion_head: bytes):
    """The one-regex read of the lines after MOTION gives the line loop's fields exactly
    (frame count and time, the text, every line number, where the frame block starts)."""
    from workbench.io import bvh

    data = b"HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\n" + motion_head + b"1\n2\n"
    match = bvh._find_motion_line(data)
    assert match is not None
    pos, motion_line = match.end(), data.count(b"\n", 0, match.start()) + 1
    fast = bvh._parse_motion_header(data, pos, motion_line, "x.bvh")
    slow = bvh._parse_motion_header_lines(data, pos, motion_line, "x.bvh")
    assert {k: getattr(fast, k) for k in fast.__slots__} == {k: getattr(slow, k) for k in slow.__slots__}
    assert fast.frames == 2 and parse_bvh(data, fps=25).n_frames == 2
