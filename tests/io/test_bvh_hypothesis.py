"""Property tests: random valid skeletons and motions, written as BVH text, read back.

Hypothesis draws a random tree of 1-30 joints with random channel layouts (0, 3 or 6
channels; rotation orders and position channels anywhere in the list), random End Sites and
offsets, and frames of random angles in [-180, 180] degrees and translations. The test writes
the file with its own plain text writer, reads it with the package, and checks

* forward kinematics against the test's reference FK (``tests/_reference.py``),
* that each channel value lands where it belongs (Euler angles, translations),
* the round trip through ``wb.save_bvh``: rotations equal as matrices, positions within 1e-6.

A second property mutates such files (bytes deleted, inserted, replaced, truncated): each
must either read or raise ``wb.MotionFileError`` naming the file and a line inside it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import _reference as ref
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import workbench as wb

POSITIONS = ("Xposition", "Yposition", "Zposition")
ROTATIONS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass
class FileSpec:
    names: list[str]
    parents: list[int]
    offsets: list[tuple[float, float, float]]
    channels: list[tuple[str, ...]]
    end_sites: dict[int, tuple[float, float, float]]
    rows: list[list[float]]          # frame rows in channel order
    frame_time: float


coordinate = st.floats(-100, 100, allow_nan=False, width=32)
name_part = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,6}( [A-Za-z0-9]{1,3})?", fullmatch=True)


@st.composite
def channel_layouts(draw) -> tuple[str, ...]:
    kind = draw(st.sampled_from(["none", "rot3", "pos3", "six", "rot_partial"]))
    if kind == "none":
        return ()
    if kind == "rot3":
        return tuple(draw(st.permutations(ROTATIONS)))
    if kind == "pos3":
        return tuple(draw(st.permutations(POSITIONS)))
    if kind == "rot_partial":     # 1 or 2 rotation channels
        return tuple(draw(st.permutations(ROTATIONS)))[: draw(st.integers(1, 2))]
    return tuple(draw(st.permutations(POSITIONS + ROTATIONS)))


@st.composite
def bvh_files(draw) -> FileSpec:
    n = draw(st.integers(1, 30))
    # A random tree in depth-first file order: joint j hangs off joint j-1 or one of its
    # ancestors (the only joints whose blocks are still open when j is written).
    parents = [-1]
    for j in range(1, n):
        open_blocks = [j - 1]
        while parents[open_blocks[-1]] >= 0:
            open_blocks.append(parents[open_blocks[-1]])
        parents.append(draw(st.sampled_from(open_blocks)))
    names = [f"{draw(name_part)}_{j}" for j in range(n)]
    offsets = [tuple(draw(coordinate) for _ in range(3)) for _ in range(n)]
    channels = [draw(channel_layouts()) for _ in range(n)]
    leaves = [j for j in range(n) if j not in parents]
    end_sites = {j: tuple(draw(coordinate) for _ in range(3)) for j in leaves if draw(st.booleans())}
    n_frames = draw(st.integers(1, 12))
    angle = st.floats(-180, 180, allow_nan=False)
    position = st.floats(-500, 500, allow_nan=False)
    rows = []
    for _ in range(n_frames):
        row = []
        for chans in channels:
            row += [draw(position if c in POSITIONS else angle) for c in chans]
        rows.append(row)
    frame_time = draw(st.sampled_from([1 / 24, 1 / 30, 1 / 60, 0.01, 1 / 120, 0.0333333]))
    return FileSpec(names, parents, offsets, channels, end_sites, rows, frame_time)


def write_text(spec: FileSpec) -> str:
    """The test's own BVH writer (independent of ``wb.save_bvh``); full float precision."""
    children = {j: [c for c in range(len(spec.names)) if spec.parents[c] == j] for j in range(-1, len(spec.names))}
    out = ["HIERARCHY"]

    def block(j: int, depth: int) -> None:
        pad = "  " * depth
        out.append(f"{pad}{'ROOT' if spec.parents[j] < 0 else 'JOINT'} {spec.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET " + " ".join(repr(float(v)) for v in spec.offsets[j]))
        out.append(f"{pad}  CHANNELS {len(spec.channels[j])} " + " ".join(spec.channels[j]))
        for c in children[j]:
            block(c, depth + 1)
        if j in spec.end_sites:
            out.extend([f"{pad}  End Site", f"{pad}  {{",
                        f"{pad}    OFFSET " + " ".join(repr(float(v)) for v in spec.end_sites[j]), f"{pad}  }}"])
        out.append(f"{pad}}}")

    block(0, 0)
    out += ["MOTION", f"Frames: {len(spec.rows)}", f"Frame Time: {spec.frame_time!r}"]
    out += [" ".join(repr(v) for v in row) for row in spec.rows]
    return "\n".join(out) + "\n"


def _rotation_matrices(quat: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(quat.shape[:-1] + (3, 3))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(spec=bvh_files())
def test_random_files_read_like_the_reference(spec: FileSpec, tmp_path: Path):
    content = write_text(spec)
    path = tmp_path / "random.bvh"
    path.write_text(content)
    motion = wb.load_motion(path)
    reference = ref.parse(content)
    frames = list(range(len(spec.rows)))

    assert motion.joint_names == spec.names
    assert motion.skeleton.channels == tuple(spec.channels)
    np.testing.assert_array_equal(motion.parents, spec.parents)
    assert sorted(motion.skeleton.end_sites) == sorted(spec.end_sites)
    assert motion.fps == wb.io.bvh.fps_from_frame_time(spec.frame_time)

    # FK against the reference, positions and global rotations.
    np.testing.assert_allclose(motion.global_positions(), ref.positions(reference, frames), rtol=0, atol=1e-8)
    np.testing.assert_allclose(_rotation_matrices(motion.global_rotations()), ref.rotations(reference, frames),
                               rtol=0, atol=1e-9)

    # Every channel value where it belongs.
    euler = motion.euler_angles()
    col = 0
    for j, chans in enumerate(spec.channels):
        order = motion.skeleton.rotation_order(j)
        expected_t = np.tile(np.array(spec.offsets[j], dtype=float), (len(frames), 1))
        for c in chans:
            values = np.array([row[col] for row in spec.rows])
            if c in POSITIONS:
                expected_t[:, "XYZ".index(c[0])] = values
            else:
                np.testing.assert_array_equal(euler[:, j, order.index(c[0])], values)
            col += 1
        np.testing.assert_array_equal(motion.translations[:, j], expected_t)

    # Round trip through the package writer.
    out = tmp_path / "written.bvh"
    wb.save_bvh(motion, out)
    back = wb.load_motion(out)
    assert back.joint_names == motion.joint_names
    assert back.skeleton.channels == motion.skeleton.channels
    assert back.fps == motion.fps
    np.testing.assert_allclose(back.local_matrices(), motion.local_matrices(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.global_positions(), motion.global_positions(), rtol=0, atol=1e-6)

    # The same round trip from the quaternion form (euler angles recomputed by the writer).
    quat_form = wb.Motion(motion.skeleton, motion.rotations, motion.translations, motion.fps)
    wb.save_bvh(quat_form, out)
    back = wb.load_motion(out)
    np.testing.assert_allclose(back.local_matrices(), motion.local_matrices(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.global_positions(), motion.global_positions(), rtol=0, atol=1e-6)


# ------------------------------------------------------------------------------------------
# mutated files: read, or MotionFileError naming the file; nothing else
# ------------------------------------------------------------------------------------------
_PIECES = [b"{", b"}", b"JOINT", b"ROOT", b"End Site", b"OFFSET", b"CHANNELS", b"MOTION", b"Frames:",
           b"Frame Time:", b"\n", b"\r\n", b"\r", b" ", b"\t", b"nan", b"-", b".", b"e", b"0", b"7",
           b"\x00", b"\xff", b"Xrotation", b"Zposition", b"6", b"1e999", b"\xc3"]


@st.composite
def mutated_files(draw) -> bytes:
    spec = draw(bvh_files())
    data = bytearray(write_text(spec).encode())
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, len(data)))
        op = draw(st.sampled_from(["delete", "insert", "replace", "truncate"]))
        if op == "delete":
            del data[pos:pos + draw(st.integers(1, 20))]
        elif op == "insert":
            data[pos:pos] = draw(st.sampled_from(_PIECES))
        elif op == "replace" and data:
            data[min(pos, len(data) - 1)] = draw(st.integers(0, 255))
        else:
            del data[pos:]
    return bytes(data)


@settings(max_examples=200, deadline=None)
@given(data=mutated_files())
def test_mutated_files_read_or_raise_motion_file_error(data: bytes):
    try:
        motion = wb.io.bvh.parse_bvh(data, path="mutated.bvh", fps=None)
    except wb.MotionFileError as exc:
        assert type(exc) is wb.MotionFileError
        assert str(exc).startswith("mutated.bvh")
        if exc.line is not None:
            assert str(exc).startswith(f"mutated.bvh:{exc.line}: ")
            assert 1 <= exc.line <= max(data.count(b"\n"), data.count(b"\r")) + 1
    else:
        assert np.isfinite(motion.global_positions()).all()
