"""BVH reader and writer.

Honours every channel of every joint: 0-6 channels on any joint, position channels (which
*replace* the joint's OFFSET, as MotionBuilder writes and Blender reads them) and rotation
channels in any order (applied intrinsically in file order). ``End Site`` may be present or
absent; tabs, CRLF and trailing blank lines are fine; ``Frame Time: 0`` needs ``fps=``.

The MOTION block is parsed by one vectorised call over the whole text: each line break is
turned into a ``nan`` marker, so a single ``np.fromstring`` yields the values *and* the
position of every line break, from which the per-line value counts are checked exactly. Only
when that check fails does a slow per-line pass run, to name the offending line.
"""
from __future__ import annotations

import os
import re
import warnings
from os import PathLike
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from ..errors import MotionFileError
from ..motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton

MAX_DEPTH = 1000          # deeper nesting is not a body; refuse it instead of recursing
MAX_JOINTS = 10_000
_VALID_CHANNELS = set(POSITION_CHANNELS) | set(ROTATION_CHANNELS)
_VALID_CHANNELS_LOWER = {c.lower(): c for c in _VALID_CHANNELS}
_ALL_SPACE_RE = re.compile(rb"\s*\Z")
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES_RE = re.compile(rb"^[ \t]*Frames[ \t]*:?[ \t]*(\S*)[ \t]*\r?$", re.MULTILINE)
_FRAME_TIME_RE = re.compile(rb"^[ \t]*Frame[ \t]+Time[ \t]*:?[ \t]*(\S*)[ \t]*\r?$", re.MULTILINE)


# ----------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------
def read_bvh(path: str | PathLike[str], fps: float | None = None) -> Motion:
    """Read a BVH file into a :class:`~workbench.motion.Motion`.

    Args:
        path: the ``.bvh`` file.
        fps: frame rate to use instead of the file's; required when the file's
            ``Frame Time`` is 0 or absent.

    Raises:
        MotionFileError: for anything unreadable, naming the file and line.
    """
    path = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise MotionFileError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    return parse_bvh(data, path=path, fps=fps)


def parse_bvh(data: bytes | str, path: str = "<bvh>", fps: float | None = None) -> Motion:
    """Parse BVH text (bytes or str) into a Motion; ``path`` is only used in messages."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    if _ALL_SPACE_RE.match(data):
        raise MotionFileError(path, None, "empty file")
    if b"\x00" in data[:65536]:
        raise MotionFileError(path, None, "binary data (NUL bytes): not a BVH text file")
    match = _MOTION_RE.search(data)
    if match is None:
        header_hint = "no HIERARCHY either" if b"HIERARCHY" not in data[:4096] else "HIERARCHY has no MOTION section"
        raise MotionFileError(path, _count_lines(data) or None, f"no MOTION line ({header_hint})")
    header = data[: match.start()]
    try:
        header_text = header.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = header[: exc.start].count(b"\n") + 1
        raise MotionFileError(path, line, "header is not UTF-8 text") from None
    skeleton = _parse_hierarchy(header_text, path)
    motion_line = header.count(b"\n") + 1
    frames, frame_time, body, body_line = _parse_motion_header(data, match.end(), motion_line, path)
    if fps is None:
        if frame_time is None or frame_time <= 0:
            raise MotionFileError(
                path, body_line - 1,
                f"Frame Time is {frame_time if frame_time is not None else 'missing'}: "
                "pass fps= (or set the source's frame rate in data_manifest.yaml)")
        fps = fps_from_frame_time(frame_time)
    elif not (np.isfinite(fps) and fps > 0):
        raise MotionFileError(path, None, f"fps must be a positive number, got {fps!r}")
    sink = _parse_frames(body, frames, skeleton, body_line, path)
    return Motion.from_euler(skeleton, sink.euler, sink.translations, fps, source=path)


def fps_from_frame_time(frame_time: float) -> float:
    """``1 / frame_time``, snapped to the nearest integer rate when within 0.05 %.

    Files print the frame time with six digits (``0.016667``, ``0.0333333``), which makes
    59.9988 or 30.00003 fps; the capture rate was 60 or 30.
    """
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= 5e-4 * nearest else fps


def _count_lines(data: bytes) -> int:
    return data.count(b"\n") + (0 if data.endswith(b"\n") else 1)


def _tokens(text: str):
    """Yield ``(token, line_number)``; braces are tokens of their own even without spaces."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        for tok in line.replace("{", " { ").replace("}", " } ").split():
            yield tok, lineno


def _parse_hierarchy(text: str, path: str) -> Skeleton:
    toks = list(_tokens(text))
    n = len(toks)
    i = 0

    def err(k: int, message: str) -> MotionFileError:
        line = toks[min(k, n - 1)][1] if n else 1
        return MotionFileError(path, line, message)

    def number(k: int, what: str) -> float:
        if k >= n:
            raise err(k, f"file ends inside {what}")
        tok = toks[k][0]
        try:
            val = float(tok)
        except ValueError:
            raise err(k, f"{what}: {tok!r} is not a number") from None
        if not np.isfinite(val):
            raise err(k, f"{what}: {tok!r} is not finite")
        return val

    if n == 0 or toks[0][0] != "HIERARCHY":
        raise err(0, f"expected HIERARCHY, found {toks[0][0]!r}" if n else "no HIERARCHY")
    i = 1
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: dict[int, np.ndarray] = {}
    # Stack entries: index of the joint whose block is open, or -2 for an End Site block.
    stack: list[int] = []
    seen_names: dict[str, int] = {}
    while i < n:
        tok, line = toks[i]
        if tok in ("ROOT", "JOINT"):
            if tok == "ROOT" and stack:
                raise err(i, "ROOT inside another joint")
            if tok == "JOINT" and not stack:
                raise err(i, "JOINT outside any ROOT")
            if stack and stack[-1] == -2:
                raise err(i, "JOINT inside an End Site")
            if i + 2 >= n or toks[i + 1][0] in ("{", "}"):
                raise err(i, f"{tok} without a name")
            name = toks[i + 1][0]
            if toks[i + 1][1] != line:
                raise err(i, f"{tok} without a name")
            # A name may contain spaces: take the rest of the line.
            k = i + 2
            while k < n and toks[k][1] == line and toks[k][0] != "{":
                name += " " + toks[k][0]
                k += 1
            if name in seen_names:
                raise err(i, f"duplicate joint name {name!r} (first at line {seen_names[name]})")
            if len(names) >= MAX_JOINTS:
                raise err(i, f"more than {MAX_JOINTS} joints")
            if k >= n or toks[k][0] != "{":
                raise err(min(k, n - 1), f"expected '{{' after {tok} {name}")
            if len(stack) >= MAX_DEPTH:
                raise err(i, f"joints nested deeper than {MAX_DEPTH} levels")
            seen_names[name] = line
            parents.append(stack[-1] if stack else -1)
            names.append(name)
            offsets.append((0.0, 0.0, 0.0))
            channels.append(())
            stack.append(len(names) - 1)
            i = k + 1
        elif tok == "End":
            if not stack or stack[-1] == -2:
                raise err(i, "End Site outside a joint")
            k = i + 1
            if k < n and toks[k][0] == "Site":
                k += 1
            if k >= n or toks[k][0] != "{":
                raise err(min(k, n - 1), "expected '{' after End Site")
            stack.append(-2)
            end_sites[stack[-2]] = np.zeros(3)
            i = k + 1
        elif tok == "OFFSET":
            if not stack:
                raise err(i, "OFFSET outside a joint")
            xyz = (number(i + 1, "OFFSET"), number(i + 2, "OFFSET"), number(i + 3, "OFFSET"))
            if stack[-1] == -2:
                end_sites[stack[-2]] = np.array(xyz)
            else:
                offsets[stack[-1]] = xyz
            i += 4
        elif tok == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise err(i, "CHANNELS outside a joint")
            if i + 1 >= n:
                raise err(i, "file ends inside CHANNELS")
            try:
                count = int(toks[i + 1][0])
            except ValueError:
                raise err(i + 1, f"CHANNELS count {toks[i + 1][0]!r} is not an integer") from None
            if not 0 <= count <= 6:
                raise err(i + 1, f"CHANNELS count {count} is not between 0 and 6")
            chans = []
            for k in range(i + 2, i + 2 + count):
                if k >= n:
                    raise err(k, "file ends inside CHANNELS")
                cname = _VALID_CHANNELS_LOWER.get(toks[k][0].lower())
                if cname is None:
                    raise err(k, f"unknown channel {toks[k][0]!r} (expected one of "
                                 "Xposition Yposition Zposition Xrotation Yrotation Zrotation)")
                if cname in chans:
                    raise err(k, f"channel {cname} listed twice")
                chans.append(cname)
            channels[stack[-1]] = tuple(chans)
            i += 2 + count
        elif tok == "}":
            if not stack:
                raise err(i, "unbalanced '}'")
            stack.pop()
            i += 1
        elif tok == "HIERARCHY":
            raise err(i, "second HIERARCHY")
        else:
            raise err(i, f"unexpected {tok!r} in HIERARCHY")
    if stack:
        raise err(n - 1, f"{len(stack)} unclosed '{{' before MOTION")
    if not names:
        raise err(0, "HIERARCHY defines no joints")
    return Skeleton(tuple(names), np.array(parents, dtype=np.int64), np.array(offsets),
                    tuple(channels), end_sites)


def _parse_motion_header(data: bytes, pos: int, motion_line: int, path: str):
    """Return ``(frames, frame_time or None, body bytes, first body line number)``."""
    rest = memoryview(data)[pos:]
    line = motion_line
    lines_seen = 0
    frames = None
    frame_time = None
    # Look at the first few non-empty lines after MOTION for Frames: and Frame Time:.
    cursor = 0
    head = bytes(rest[:4096])        # Frames/Frame Time sit in the first lines
    while cursor < len(head) and lines_seen < 4:
        nl = head.find(b"\n", cursor)
        end = len(head) if nl < 0 else nl
        raw = head[cursor:end]
        this_line = line + head[:cursor].count(b"\n")
        stripped = raw.strip()
        if not stripped:
            cursor = end + 1
            if nl < 0:
                break
            continue
        low = stripped.lower()
        if low.startswith(b"frames"):
            m = _FRAMES_RE.match(raw)
            try:
                frames = int(m.group(1)) if m else None
            except ValueError:
                frames = None
            if frames is None or frames < 0:
                raise MotionFileError(path, this_line, f"bad Frames line {stripped[:60]!r}")
        elif low.startswith(b"frame time"):
            m = _FRAME_TIME_RE.match(raw)
            try:
                frame_time = float(m.group(1)) if m else None
            except ValueError:
                frame_time = None
            if frame_time is None or not np.isfinite(frame_time) or frame_time < 0:
                raise MotionFileError(path, this_line, f"bad Frame Time line {stripped[:60]!r}")
        else:
            break
        lines_seen += 1
        cursor = end + 1
        if nl < 0:
            break
    if frames is None:
        raise MotionFileError(path, line + 1, "MOTION without a 'Frames:' line")
    body = rest[min(cursor, len(rest)):]
    body_line = line + head[: min(cursor, len(head))].count(b"\n")
    return frames, frame_time, body, body_line


class _FrameSink:
    """Destination of every channel column: a column of the translations or Euler arrays.

    ``translations (F, J, 3)`` starts as the OFFSETs; each position channel overwrites its
    component. ``euler (F, J, 3)`` (degrees, joint ``j`` in ``rotation_order(j)``) starts at
    zero, so a joint with fewer than 3 rotation channels has zero for the missing axes.
    """

    def __init__(self, skeleton: Skeleton, frames: int):
        n = skeleton.n_joints
        self.translations = np.empty((frames, n, 3))
        self.translations[:] = skeleton.offsets
        self.euler = np.zeros((frames, n, 3))
        pos_cols, rot_cols = channel_columns(skeleton)
        flat_t = self.translations.reshape(frames, n * 3)
        flat_e = self.euler.reshape(frames, n * 3)
        self.targets: list[tuple[np.ndarray, int]] = [None] * skeleton.n_channels  # type: ignore[list-item]
        for (j, a) in zip(*np.nonzero(pos_cols >= 0)):
            self.targets[pos_cols[j, a]] = (flat_t, 3 * j + a)
        for (j, k) in zip(*np.nonzero(rot_cols >= 0)):
            self.targets[rot_cols[j, k]] = (flat_e, 3 * j + k)

    def fill(self, values: np.ndarray) -> None:
        """Copy frame rows ``(F, C)`` into place, one column at a time (strided copies)."""
        for c, (dest, d) in enumerate(self.targets):
            dest[:, d] = values[:, c]


def _parse_frames(body, frames: int, skeleton: Skeleton, body_line: int, path: str) -> _FrameSink:
    """Read the frame block into a :class:`_FrameSink`, or raise a MotionFileError naming the line."""
    n_channels = skeleton.n_channels
    sink = _FrameSink(skeleton, frames)
    if frames == 0:
        if bytes(body).strip():
            raise MotionFileError(path, body_line, "Frames: 0 but frame data follows")
        return sink
    if n_channels and _parse_frames_arrow(body, frames, n_channels, sink):
        return sink
    body = bytes(body)
    # One nan marker per line break: values and line structure from one vectorised parse.
    marked = body.replace(b"\n", b" nan ") + b" nan"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        flat = np.fromstring(marked, dtype=np.float64, sep=" ")
    breaks = np.flatnonzero(np.isnan(flat))
    n_lines = body.count(b"\n") + 1
    if len(breaks) == n_lines:
        counts = np.diff(breaks, prepend=-1) - 1
        data_lines = counts > 0
        if (len(flat) - n_lines == frames * n_channels and np.count_nonzero(data_lines) == frames
                and np.all(counts[data_lines] == n_channels)):
            values = np.delete(flat, breaks).reshape(frames, n_channels)
            if np.isfinite(values).all():
                sink.fill(values)
                return sink
    _diagnose_frames(body, frames, n_channels, body_line, path)
    raise MotionFileError(path, body_line, "frame data could not be read")  # pragma: no cover


def _parse_frames_arrow(body, frames: int, n_channels: int, sink: _FrameSink) -> bool:
    """Fast path: pyarrow's multithreaded CSV reader with a space delimiter.

    Returns False (and the caller falls back) unless the block is regular: every row has
    the same layout, all ``n_channels`` values present and finite. Repeated separators (the
    karate files write two spaces) appear as columns that are empty on every row; a row
    with a different layout makes pyarrow raise or leaves a partly empty column.
    """
    try:
        table = pa_csv.read_csv(
            pa.py_buffer(body),
            read_options=pa_csv.ReadOptions(autogenerate_column_names=True, use_threads=True),
            parse_options=pa_csv.ParseOptions(delimiter=" ", quote_char=False),
            convert_options=pa_csv.ConvertOptions(quoted_strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return False
    if table.num_rows != frames:
        return False
    columns = []
    for col in table.columns:
        if col.null_count == table.num_rows:
            continue                      # an empty field between doubled separators
        if col.null_count or not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            return False
        columns.append(col)
    if len(columns) != n_channels:
        return False
    for col, (dest, d) in zip(columns, sink.targets):
        row = 0
        for chunk in col.chunks:
            n = len(chunk)
            dest[row:row + n, d] = chunk.to_numpy(zero_copy_only=False)
            row += n
    return bool(np.isfinite(sink.translations).all() and np.isfinite(sink.euler).all())


def _diagnose_frames(body: bytes, frames: int, n_channels: int, body_line: int, path: str) -> None:
    """Slow path, only after the fast parse failed: find and report the first bad line."""
    text = body.decode("utf-8", errors="replace")
    frame = 0
    for k, raw in enumerate(text.split("\n")):
        line = body_line + k
        toks = raw.split()
        if not toks:
            continue
        if frame >= frames:
            raise MotionFileError(path, line, f"more frame lines than Frames: {frames}")
        if len(toks) != n_channels:
            raise MotionFileError(path, line, f"frame {frame} has {len(toks)} values, "
                                              f"the hierarchy defines {n_channels} channels")
        for col, tok in enumerate(toks):
            try:
                val = float(tok)
            except ValueError:
                raise MotionFileError(path, line, f"frame {frame}, value {col + 1}: {tok[:40]!r} is not a number") from None
            if not np.isfinite(val):
                raise MotionFileError(path, line, f"frame {frame}, value {col + 1}: {tok!r} is not finite")
        frame += 1
    if frame < frames:
        raise MotionFileError(path, body_line + text.count("\n"),
                              f"Frames: {frames} but only {frame} frame lines")


def channel_columns(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Column of each joint's position and rotation channels in a frame row.

    Returns ``(pos_cols (J, 3), rot_cols (J, 3))`` int64, ``-1`` where a joint lacks that
    channel. ``pos_cols[j, a]`` is the column of axis ``a`` (x, y, z); ``rot_cols[j, k]``
    the column of the ``k``-th axis of ``skeleton.rotation_order(j)``.
    """
    n = skeleton.n_joints
    pos_cols = np.full((n, 3), -1, dtype=np.int64)
    rot_cols = np.full((n, 3), -1, dtype=np.int64)
    col = 0
    for j, chans in enumerate(skeleton.channels):
        order = skeleton.rotation_order(j)
        for c in chans:
            if c in POSITION_CHANNELS:
                pos_cols[j, "XYZ".index(c[0])] = col
            else:
                rot_cols[j, order.index(c[0])] = col
            col += 1
    return pos_cols, rot_cols


def local_to_channels(motion: Motion) -> np.ndarray:
    """The frame rows ``(F, C)`` in the file's channel order."""
    pos_cols, rot_cols = channel_columns(motion.skeleton)
    values = np.zeros((motion.n_frames, motion.skeleton.n_channels))
    jj, aa = np.nonzero(pos_cols >= 0)
    values[:, pos_cols[jj, aa]] = motion.translations[:, jj, aa]
    euler = motion.euler_angles()
    jj, kk = np.nonzero(rot_cols >= 0)
    values[:, rot_cols[jj, kk]] = euler[:, jj, kk]
    return values


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:.10g}"


def bvh_header(skeleton: Skeleton) -> str:
    """The HIERARCHY section for ``skeleton`` (tab-indented, one joint per block)."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(skeleton.parents):
        children.setdefault(int(p), []).append(j)
    out = ["HIERARCHY"]
    # Iterative depth-first walk in file order; the stack holds (joint, depth, closing?).
    stack: list[tuple[int, int, bool]] = [(r, 0, False) for r in reversed(children.get(-1, []))]
    while stack:
        j, depth, closing = stack.pop()
        pad = "\t" * depth
        if closing:
            if j in skeleton.end_sites:
                e = skeleton.end_sites[j]
                out += [f"{pad}\tEnd Site", f"{pad}\t{{",
                        f"{pad}\t\tOFFSET {_fmt(e[0])} {_fmt(e[1])} {_fmt(e[2])}", f"{pad}\t}}"]
            out.append(f"{pad}}}")
            continue
        kind = "ROOT" if skeleton.parents[j] < 0 else "JOINT"
        o = skeleton.offsets[j]
        chans = skeleton.channels[j]
        out += [f"{pad}{kind} {skeleton.joint_names[j]}", f"{pad}{{",
                f"{pad}\tOFFSET {_fmt(o[0])} {_fmt(o[1])} {_fmt(o[2])}",
                f"{pad}\tCHANNELS {len(chans)}" + "".join(" " + c for c in chans)]
        stack.append((j, depth, True))
        for c in reversed(children.get(j, [])):
            stack.append((c, depth + 1, False))
    return "\n".join(out) + "\n"


def write_bvh(motion: Motion, path: str | PathLike[str]) -> None:
    """Write ``motion`` as BVH with its own channel layout (atomic: temp file, then rename).

    Values are written with 10 significant digits, so read -> write -> read reproduces
    rotations and positions to well within 1e-6.
    """
    path = Path(path)
    values = local_to_channels(motion)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", newline="\n") as f:
            f.write(bvh_header(motion.skeleton))
            f.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {1.0 / motion.fps:.10g}\n")
            if values.size:
                np.savetxt(f, values, fmt="%.10g", delimiter=" ")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
