"""BVH reader and writer.

Honours every channel of every joint: 0-6 channels on any joint, position channels (which
*replace* the joint's OFFSET, as MotionBuilder writes and Blender reads them) and rotation
channels in any order (applied intrinsically in file order). ``End Site`` may be present or
absent; tabs, CRLF (or CR-only) line endings, a UTF-8 byte-order mark and trailing blank lines
are fine; ``Frame Time: 0`` needs ``fps=``.

The MOTION block is read by vectorised calls over the whole text. A large block (over
``SMALL_BLOCK_BYTES``) goes to pyarrow's multithreaded CSV reader first. A small one, or a
large one whose layout is irregular (tab and space separators mixed, as in the CMU files),
takes the token path (:func:`float_tokens`): numpy checks that every byte up to 0x20 is
ASCII white space and finds every token's boundaries in the bytes, and those boundaries
serve directly as the offsets of a pyarrow string array that one string -> float64 cast
converts (no split, no copy; it refuses any token that is not a number); the line breaks
then give the per-line value counts, checked exactly. Only when a check fails
does a slow per-line pass run, to name the offending line; it applies the strict rules
(decimal numbers only, finite, one per channel on every line).

The hierarchy is parsed once per distinct header (``_SKELETON_CACHE``, keyed by its exact
bytes): files of one rig share one read-only Skeleton, and with it the per-skeleton set-up
of the frame sink and of FK.
"""
from __future__ import annotations

import codecs
import math
import re
import threading
import weakref
from itertools import repeat
from os import PathLike
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from ..core.motion import Motion
from ..core.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Skeleton
from ..durable import atomic_open
from ..errors import MotionError, MotionFileError

MAX_DEPTH = 1000          # deeper nesting is not a body; refuse it instead of recursing
MAX_JOINTS = 10_000
# Frames x joints the reader will allocate (about 48 bytes each: Euler angles and
# translations); 5e7 is e.g. 100 joints for 500 000 frames, over an hour at 120 fps.
MAX_FRAME_JOINTS = 50_000_000
_VALID_CHANNELS = set(POSITION_CHANNELS) | set(ROTATION_CHANNELS)
_VALID_CHANNELS_LOWER = {c.lower(): c for c in _VALID_CHANNELS}
_CHANNEL_HINT = "Xposition Yposition Zposition Xrotation Yrotation Zrotation"
_ALL_SPACE_RE = re.compile(rb"\s*\Z")
_SPACE_RE = re.compile(rb"\s*")
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES_RE = re.compile(rb"Frames\s*:?\s*(\S*)", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(rb"Frame\s+Time\s*:?\s*(\S*)", re.IGNORECASE)
_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_COUNT_RE = re.compile(r"[0-9]+")
_NAME_RE = re.compile(r"(?:^|[\s{}])(?:ROOT|JOINT)[ \t]+([^{}]*)")
# Frames x joints above which the reader counts the block's lines before allocating.
_EXACT_COUNT_ABOVE = 2_000_000
# Frame blocks of at most this many bytes skip pyarrow's CSV reader for the token path
# (_parse_frames_tokens). The CSV reader's set-up grows with the column count (about 1 ms
# for Bandai's 138 columns, single- or multithreaded), the token path has none but parses
# on one thread. Measured with the token path as it is now (load_motion, min of 7 x 3,
# 2 shared cores at load 5-6), CMU content_box (96 columns) repeated: 1.84 MB 31-35 vs
# 25-34 ms (tokens vs CSV), 3.7 MB 66 vs 59, 7.3 MB 130 vs 114, 18.3 MB 335 vs 299; a
# Bandai file (0.18 MB) 1.5 ms on the token path, of which 0.84 ms is the float cast.
SMALL_BLOCK_BYTES = 1_000_000
_NON_FINITE_WORDS = {"nan", "inf", "infinity"}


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
        # Unbuffered: one read of the whole file into the bytes object, without the
        # BufferedReader (and Path object) that Path.read_bytes sets up around it, which
        # cost about 40 us a file, 0.04 s over the corpus's 606 files.
        with open(path, "rb", buffering=0) as f:
            data = f.readall()
    except OSError as exc:
        raise MotionFileError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    return parse_bvh(data, path=path, fps=fps)


def parse_bvh(data: bytes | str, path: str = "<bvh>", fps: float | None = None) -> Motion:
    """Parse BVH text (bytes or str) into a Motion; ``path`` is only used in messages."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    if fps is not None:
        try:
            rate = float(fps)
        except (TypeError, ValueError):
            rate = float("nan")
        if not (np.isfinite(rate) and rate > 0):
            raise MotionFileError(path, None, f"fps must be a positive number, got {fps!r}")
        fps = rate
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    if _ALL_SPACE_RE.match(data):
        raise MotionFileError(path, None, "empty file" if not data else "file holds only white space")
    nul = data.find(b"\x00")
    if nul >= 0:
        raise MotionFileError(path, data.count(b"\n", 0, nul) + 1,
                              "binary data (NUL byte): not a BVH text file")
    if b"\n" not in data and b"\r" in data:
        data = data.replace(b"\r", b"\n")          # classic Mac line endings
    match = _find_motion_line(data)
    if match is None:
        # Parse what is there: a truncated or malformed hierarchy gets its own message.
        _parse_hierarchy(_decode_header(data, path), path, at_end="file ends")
        raise MotionFileError(path, _count_lines(data), "no MOTION section after the HIERARCHY")
    header = data[: match.start()]
    skeleton = _skeleton_of_header(header, path)
    motion_line = header.count(b"\n") + 1
    head = _parse_motion_header(data, match.end(), motion_line, path)
    if fps is None:
        if head.frame_time is None:
            raise MotionFileError(path, head.frames_line,
                                  "no 'Frame Time:' line after 'Frames:': pass fps=")
        if head.frame_time <= 0:
            raise MotionFileError(
                path, head.frame_time_line,
                f"Frame Time is {head.frame_time_text}, so the frame rate is unknown: pass fps= "
                "(or set the source's frame rate in data_manifest.yaml)")
        fps = fps_from_frame_time(head.frame_time)
    sink = _parse_frames(data, head, skeleton, path)
    return Motion.from_euler(skeleton, sink.euler, sink.translations, fps, source=path)



def _find_motion_line(data: bytes) -> re.Match[bytes] | None:
    """The first ``MOTION`` line (``_MOTION_RE``), searched from the line of the first
    ``MOTION`` bytes: a match holds them, so none starts on an earlier line, and the
    regex does not step through the whole header (a few hundred microseconds on 20 kB)."""
    first = data.find(b"MOTION")
    if first < 0:
        return None
    return _MOTION_RE.search(data, data.rfind(b"\n", 0, first) + 1)

# Parsed hierarchies by their exact header bytes. A corpus is many takes of few rigs (the
# shared one: 606 BVH files, 14 distinct headers), so most files skip the hierarchy parse
# and share one (immutable) Skeleton; per-skeleton set-up keyed on it then runs once per rig.
_SKELETON_CACHE: dict[bytes, Skeleton] = {}
_SKELETON_CACHE_SIZE = 64
_SKELETON_CACHE_MAX_HEADER = 1 << 20       # a header longer than this is not kept
_SKELETON_CACHE_LOCK = threading.Lock()


def _skeleton_of_header(header: bytes, path: str) -> Skeleton:
    """The Skeleton of a header (everything before MOTION): from the cache, or parsed
    (errors name ``path``) and remembered. Only successfully parsed headers are kept."""
    skeleton = _SKELETON_CACHE.get(header)
    if skeleton is not None:
        return skeleton
    skeleton = _parse_hierarchy(_decode_header(header, path), path, at_end="MOTION comes")
    if len(header) <= _SKELETON_CACHE_MAX_HEADER:
        with _SKELETON_CACHE_LOCK:
            while len(_SKELETON_CACHE) >= _SKELETON_CACHE_SIZE:
                del _SKELETON_CACHE[next(iter(_SKELETON_CACHE))]      # oldest first
            _SKELETON_CACHE[header] = skeleton
    return skeleton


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


def _decode_header(header: bytes, path: str) -> str:
    try:
        return header.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = header.count(b"\n", 0, exc.start) + 1
        raise MotionFileError(path, line, "header is not UTF-8 text") from None


_TOKEN_CHUNK_LINES = 4096
# Headers up to this many characters are tokenised in one pass (real ones are 2-20 kB);
# longer ones lazily, in chunks of _TOKEN_CHUNK_LINES lines.
_EAGER_HEADER_CHARS = 1 << 20


class _HeaderTokens:
    """The header's tokens as ``(token, line)`` pairs: all at once for a header of up to
    ``_EAGER_HEADER_CHARS``, else lazily in chunks of lines.

    Braces are tokens of their own even without spaces around them. Chunks end at line
    ends, so once a token of line ``L`` is in :attr:`items`, all of line ``L`` is. Being
    lazy, a long file with a million nested joints is refused at ``MAX_DEPTH`` after a few
    thousand lines instead of tokenising all of it.
    """

    def __init__(self, text: str):
        self._text = text
        self._pos = 0                         # where the next untokenised line starts
        self.items: list[tuple[str, int]] = []
        self.lines: list[str] = []            # raw text of the lines tokenised so far

    def have(self, k: int) -> bool:
        """Whether token ``k`` exists (tokenising further lines as needed)."""
        items, text = self.items, self._text
        if not self.lines and len(text) <= _EAGER_HEADER_CHARS:
            self._tokenise_all()
        while len(items) <= k:
            if self._pos > len(text) or (self._pos == len(text) and self.lines):
                return False
            for _ in range(_TOKEN_CHUNK_LINES):
                end = text.find("\n", self._pos)
                if end < 0:
                    end = len(text)
                raw = text[self._pos:end].rstrip("\r")
                self._pos = end + 1
                if end == len(text) and not raw and self.lines:
                    break                     # no empty last "line" after a final line break
                self.lines.append(raw)
                line = len(self.lines)
                if "{" in raw or "}" in raw:
                    raw = raw.replace("{", " { ").replace("}", " } ")
                items.extend(zip(raw.split(), repeat(line)))
                if self._pos > len(text):
                    break
        return True

    def _tokenise_all(self) -> None:
        """Every line at once, for a header small enough that laziness buys nothing: one
        ``split`` instead of a ``find`` and a slice per line (same lines, same tokens)."""
        text = self._text
        raws = [raw.rstrip("\r") for raw in text.split("\n")]
        if len(raws) > 1 and not raws[-1]:
            raws.pop()                        # no empty last "line" after a final line break
        self._pos = len(text) + 1
        self.lines.extend(raws)
        items = self.items
        for line, raw in enumerate(raws, 1):
            if "{" in raw or "}" in raw:
                raw = raw.replace("{", " { ").replace("}", " } ")
            items.extend(zip(raw.split(), repeat(line)))

    def last_line(self) -> int:
        return max(len(self.lines), 1)


def _number(tok: str, path: str, line: int, what: str) -> float:
    if _NUMBER_RE.fullmatch(tok):
        value = float(tok)
        if math.isfinite(value):          # math, not numpy: this runs per header number
            return value
    if _NUMBER_RE.fullmatch(tok) or tok.lower().lstrip("+-") in _NON_FINITE_WORDS:
        raise MotionFileError(path, line, f"{what}: {tok[:40]!r} is not finite")
    raise MotionFileError(path, line, f"{what}: {tok[:40]!r} is not a number")


class _Block:
    """An open ``{`` in the hierarchy: a joint's block or an End Site's."""

    __slots__ = ("joint", "end_site", "line", "has_offset", "has_channels")

    def __init__(self, joint: int, end_site: bool, line: int):
        self.joint, self.end_site, self.line = joint, end_site, line
        self.has_offset = self.has_channels = False


def _parse_hierarchy(text: str, path: str, at_end: str) -> Skeleton:
    """Parse the HIERARCHY section; ``at_end`` completes "... before" in the unclosed message."""
    stream = _HeaderTokens(text)
    toks = stream.items
    have = stream.have   # only called past the end of what is tokenised: see the `<` tests

    def err(line: int, message: str) -> MotionFileError:
        return MotionFileError(path, max(line, 1), message)

    def line_words(k: int, line: int) -> int:
        """Index just past the tokens from ``k`` on that are on ``line``, up to a brace."""
        while (k < len(toks) or have(k)) and toks[k][1] == line and toks[k][0] not in ("{", "}"):
            k += 1
        return k

    if not have(0) or toks[0][0] != "HIERARCHY":
        raise err(toks[0][1] if toks else stream.last_line(),
                  f"expected HIERARCHY, found {toks[0][0][:40]!r}" if toks else "no HIERARCHY before MOTION")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[_Block] = []
    seen_names: dict[str, int] = {}
    i = 1
    while i < len(toks) or have(i):
        tok, line = toks[i]
        if tok in ("ROOT", "JOINT"):
            if tok == "ROOT" and stack:
                raise err(line, "ROOT inside another joint")
            if tok == "JOINT" and not stack:
                raise err(line, "JOINT outside any ROOT")
            if stack and stack[-1].end_site:
                raise err(line, "JOINT inside an End Site")
            k = line_words(i + 1, line)
            words = [t for t, _ in toks[i + 1:k]]
            if not words:
                raise err(line, f"{tok} without a name")
            name = " ".join(words)
            # Keep the name's own spacing ("Left  Arm", tabs) when the raw line agrees.
            raw = _NAME_RE.search(stream.lines[line - 1])
            if raw is not None and raw.group(1).split() == words:
                name = raw.group(1).strip()
            if name in seen_names:
                raise err(line, f"duplicate joint name {name!r} (first at line {seen_names[name]})")
            if len(names) >= MAX_JOINTS:
                raise err(line, f"more than {MAX_JOINTS} joints")
            if len(stack) >= MAX_DEPTH:
                raise err(line, f"joints nested deeper than {MAX_DEPTH} levels")
            if not (k < len(toks) or have(k)):
                raise err(line, f"expected '{{' after {tok} {name}, found the end of the header")
            if toks[k][0] != "{":
                raise err(toks[k][1], f"expected '{{' after {tok} {name}, found {toks[k][0][:40]!r}")
            seen_names[name] = line
            parents.append(stack[-1].joint if stack else -1)
            names.append(name)
            offsets.append((0.0, 0.0, 0.0))
            channels.append(())
            stack.append(_Block(len(names) - 1, False, line))
            i = k + 1
        elif tok == "End":
            if not stack or stack[-1].end_site:
                raise err(line, "End Site outside a joint")
            k = i + 1
            if (k < len(toks) or have(k)) and toks[k] == ("Site", line):
                k += 1
            joint = stack[-1].joint
            if joint in end_sites:
                raise err(line, f"second End Site in joint {names[joint]!r}")
            if not (k < len(toks) or have(k)) or toks[k][0] != "{":
                raise err(toks[k][1] if k < len(toks) else line, "expected '{' after End Site")
            end_sites[joint] = np.zeros(3)
            stack.append(_Block(joint, True, line))
            i = k + 1
        elif tok == "OFFSET":
            if not stack:
                raise err(line, "OFFSET outside a joint")
            block = stack[-1]
            if block.has_offset:
                raise err(line, "second OFFSET in the same block")
            k = line_words(i + 1, line)
            if k - i - 1 != 3:
                found = k - i - 1
                for t, _ in toks[i + 1:k]:
                    _number(t, path, line, "OFFSET")      # a bad token is the better message
                raise err(line, f"OFFSET needs 3 numbers, found {found}")
            ox, oy, oz = (_number(t, path, line, "OFFSET") for t, _ in toks[i + 1:k])
            xyz = (ox, oy, oz)
            block.has_offset = True
            if block.end_site:
                end_site = np.array(xyz)
                end_site.setflags(write=False)      # skeletons are shared: see _SKELETON_CACHE
                end_sites[block.joint] = end_site
            else:
                offsets[block.joint] = xyz
            i = k
        elif tok == "CHANNELS":
            if not stack or stack[-1].end_site:
                raise err(line, "CHANNELS outside a joint")
            block = stack[-1]
            if block.has_channels:
                raise err(line, f"second CHANNELS line in joint {names[block.joint]!r}")
            k = line_words(i + 1, line)
            words = [t for t, _ in toks[i + 1:k]]
            if not words or not _COUNT_RE.fullmatch(words[0]):
                raise err(line, "CHANNELS count " + (f"{words[0][:40]!r} is not an integer" if words
                                                     else "missing"))
            count = int(words[0])
            chans: list[str] = []
            for word in words[1:]:
                cname = _VALID_CHANNELS_LOWER.get(word.lower())
                if cname is None:
                    raise err(line, f"unknown channel {word[:40]!r} (expected one of {_CHANNEL_HINT})")
                if cname in chans:
                    raise err(line, f"channel {cname} listed twice")
                chans.append(cname)
            if count != len(chans):
                raise err(line, f"CHANNELS {count} but {len(chans)} channel names follow")
            block.has_channels = True
            channels[block.joint] = tuple(chans)
            i = k
        elif tok == "}":
            if not stack:
                raise err(line, "unbalanced '}'")
            block = stack.pop()
            if not block.has_offset:
                what = "End Site" if block.end_site else f"joint {names[block.joint]!r}"
                raise err(block.line, f"{what} has no OFFSET")
            i += 1
        elif tok == "HIERARCHY":
            raise err(line, "second HIERARCHY")
        else:
            raise err(line, f"unexpected {tok[:40]!r} in HIERARCHY")
    if stack:
        block = stack[-1]
        what = "an End Site" if block.end_site else f"joint {names[block.joint]!r}"
        raise err(stream.last_line(), f"{at_end} inside {what} (opened at line {block.line}): "
                                      f"{len(stack)} '{{' not closed")
    if not names:
        raise err(stream.last_line(), "HIERARCHY defines no joints")
    return Skeleton(tuple(names), np.array(parents, dtype=np.int64), np.array(offsets),
                    tuple(channels), end_sites)


class _MotionHeader:
    """What the lines after MOTION say, with the line numbers for messages."""

    __slots__ = ("frames", "frames_line", "frame_time", "frame_time_text", "frame_time_line",
                 "body_start", "body_line")

    def __init__(self) -> None:
        self.frames: int | None = None
        self.frames_line = 0
        self.frame_time: float | None = None
        self.frame_time_text = ""
        self.frame_time_line = 0
        self.body_start = 0               # byte offset of the frame block
        self.body_line = 0                # its first line number


# The two lines after MOTION as nearly every file writes them: "Frames: N" on the next line,
# "Frame Time: t" on the one after (spaces or tabs around the words and values, CRLF or LF).
_MOTION_HEAD_RE = re.compile(rb"\r?\n[ \t]*Frames[ \t]*:[ \t]*([0-9]+)[ \t]*\r?\n"
                             rb"[ \t]*Frame[ \t]+Time[ \t]*:[ \t]*(\S+)[ \t]*\r?\n")


def _parse_motion_header(data: bytes, pos: int, motion_line: int, path: str) -> _MotionHeader:
    """Read ``Frames:`` and ``Frame Time:`` (either order, blank lines allowed) after MOTION.

    The common layout (``_MOTION_HEAD_RE`` with a valid frame time) is read by one regex
    match, a few microseconds instead of the line loop's 30 (about 0.015 s over the
    corpus); anything else, and every error, goes to :func:`_parse_motion_header_lines`,
    whose result the fast one equals field for field.
    """
    m = _MOTION_HEAD_RE.match(data, pos)
    if m is not None:
        value = m.group(2).decode("ascii", "replace")
        frame_time = float(value) if _NUMBER_RE.fullmatch(value) else -1.0
        if math.isfinite(frame_time) and frame_time >= 0:
            head = _MotionHeader()
            head.frames, head.frames_line = int(m.group(1)), motion_line + 1
            head.frame_time, head.frame_time_text, head.frame_time_line = frame_time, value, motion_line + 2
            end = m.end() - 1                     # the Frame Time line's break
            skip_end = _SPACE_RE.match(data, end).end()  # type: ignore[union-attr]  # \s* always matches
            head.body_start = skip_end
            head.body_line = head.frame_time_line + data.count(b"\n", end, skip_end)
            return head
    return _parse_motion_header_lines(data, pos, motion_line, path)


def _parse_motion_header_lines(data: bytes, pos: int, motion_line: int, path: str) -> _MotionHeader:
    """:func:`_parse_motion_header` line by line: any layout, and the error messages."""
    head = _MotionHeader()
    n = len(data)
    line = motion_line
    cursor = pos
    while True:
        # Skip white space (the rest of the previous line, blank lines) in one regex step.
        skip_end = _SPACE_RE.match(data, cursor).end()  # type: ignore[union-attr]  # \s* always matches
        line += data.count(b"\n", cursor, skip_end)
        cursor = skip_end
        if cursor >= n or (head.frames is not None and head.frame_time is not None):
            break
        end = data.find(b"\n", cursor)
        end = n if end < 0 else end
        text = data[cursor:end].strip()
        shown = text[:60].decode("utf-8", "replace")
        if (m := _FRAMES_RE.fullmatch(text)) and head.frames is None:
            if not _COUNT_RE.fullmatch(m.group(1).decode("ascii", "replace")):
                raise MotionFileError(path, line, f"bad Frames line {shown!r}: expected 'Frames: N'")
            head.frames, head.frames_line = int(m.group(1)), line
        elif (m := _FRAME_TIME_RE.fullmatch(text)) and head.frame_time is None:
            value = m.group(1).decode("ascii", "replace")
            if not _NUMBER_RE.fullmatch(value) or not np.isfinite(float(value)) or float(value) < 0:
                raise MotionFileError(path, line, f"bad Frame Time line {shown!r}: "
                                                  "expected 'Frame Time: seconds'")
            head.frame_time, head.frame_time_text, head.frame_time_line = float(value), value, line
        elif text[:5].lower() == b"frame":
            raise MotionFileError(path, line, f"bad or repeated Frames/Frame Time line {shown!r}")
        else:
            break
        cursor = end
    if head.frames is None:
        raise MotionFileError(path, motion_line + 1 if cursor < n else motion_line,
                              "MOTION without a 'Frames: N' line")
    head.body_start, head.body_line = cursor, line
    return head


class _FrameSink:
    """Destination of every channel column: a column of the translations or Euler arrays.

    ``translations (F, J, 3)`` starts as the OFFSETs; each position channel overwrites its
    component. ``euler (F, J, 3)`` (degrees, joint ``j`` in ``rotation_order(j)``) starts at
    zero, so a joint with fewer than 3 rotation channels has zero for the missing axes.
    """

    def __init__(self, skeleton: Skeleton, frames: int):
        n = skeleton.n_joints
        # Channel-major storage: each channel's frames are contiguous, so filling a column
        # is a contiguous copy; the (F, J, 3) arrays are transposed views of it.
        trans_cm = np.empty((n, 3, frames))
        trans_cm[:] = skeleton.offsets[:, :, None]
        euler_cm = np.zeros((n, 3, frames))
        self.translations = trans_cm.transpose(2, 0, 1)
        self.euler = euler_cm.transpose(2, 0, 1)
        self._rows_t = trans_cm.reshape(n * 3, frames)
        self._rows_e = euler_cm.reshape(n * 3, frames)
        self._pos_rows, self._pos_channels, self._rot_rows, self._rot_channels = _sink_layout(skeleton)
        self._n_channels = skeleton.n_channels

    @property
    def targets(self) -> list[np.ndarray]:
        """Per channel ``c`` in file order, the ``(F,)`` row its values are copied into."""
        targets: list[np.ndarray] = [None] * self._n_channels  # type: ignore[list-item]
        for row, c in zip(self._pos_rows.tolist(), self._pos_channels.tolist()):
            targets[c] = self._rows_t[row]
        for row, c in zip(self._rot_rows.tolist(), self._rot_channels.tolist()):
            targets[c] = self._rows_e[row]
        return targets

    def fill(self, values: np.ndarray) -> None:
        """Copy frame rows ``(F, C)`` into place: two gathers, whatever the channel count."""
        self._rows_t[self._pos_rows] = values[:, self._pos_channels].T
        self._rows_e[self._rot_rows] = values[:, self._rot_channels].T


_SINK_LAYOUTS: weakref.WeakKeyDictionary[Skeleton, tuple[np.ndarray, ...]] = weakref.WeakKeyDictionary()


def _sink_layout(skeleton: Skeleton) -> tuple[np.ndarray, ...]:
    """``(pos_rows, pos_channels, rot_rows, rot_channels)`` of :class:`_FrameSink`, once per skeleton.

    Row of the channel-major arrays each position / rotation channel lands in, and the
    channel's column in a frame row: ``rows[pos_rows] = values[:, pos_channels].T``.
    """
    layout = _SINK_LAYOUTS.get(skeleton)
    if layout is None:
        pos_cols, rot_cols = channel_columns(skeleton)
        pos_rows = np.flatnonzero(pos_cols.reshape(-1) >= 0)
        rot_rows = np.flatnonzero(rot_cols.reshape(-1) >= 0)
        layout = (pos_rows, pos_cols.reshape(-1)[pos_rows], rot_rows, rot_cols.reshape(-1)[rot_rows])
        for a in layout:
            a.setflags(write=False)
        _SINK_LAYOUTS[skeleton] = layout
    return layout


def _parse_frames(data: bytes, head: _MotionHeader, skeleton: Skeleton, path: str) -> _FrameSink:
    """Read the frame block into a :class:`_FrameSink`, or raise a MotionFileError naming the line."""
    frames, body_line = head.frames, head.body_line
    assert frames is not None, "_parse_motion_header raises without a 'Frames:' line"
    n_channels = skeleton.n_channels
    start = head.body_start
    if frames * max(skeleton.n_joints, 1) > MAX_FRAME_JOINTS:
        raise MotionFileError(path, head.frames_line,
                              f"Frames: {frames} x {skeleton.n_joints} joints is more than this "
                              f"reader holds in memory ({MAX_FRAME_JOINTS} frame-joints)")
    if frames == 0 or n_channels == 0:
        # Nothing to read: any frame data is an error (a channel-less skeleton's frames are
        # empty lines, or none at all).
        body = data[start:]
        if body.strip():
            line = body_line + body.count(b"\n", 0, len(body) - len(body.lstrip()))
            raise MotionFileError(path, line, "frame data after 'Frames: 0'" if frames == 0
                                  else "frame data, but the hierarchy defines no channels")
        return _FrameSink(skeleton, frames)
    # Cheap checks before allocating anything. Each frame needs a line of at least
    # 2 * n_channels bytes (values, separators, line break); a big allocation gets an exact
    # line count first, so a huge 'Frames:' over a short block allocates nothing.
    n_body = len(data) - start
    if (frames > (n_body + 1) // (2 * n_channels)
            or (frames * skeleton.n_joints > _EXACT_COUNT_ABOVE and frames > data.count(b"\n", start) + 1)):
        _diagnose_frames(data[start:], head, n_channels, path)
    sink = _FrameSink(skeleton, frames)
    # Large blocks: pyarrow's CSV reader on a zero-copy view. Its float64 columns refuse
    # hex ("0x10") and its finiteness check refuses nan/inf, so nothing the strict rules
    # reject gets in. Small blocks skip it: its set-up costs more than their numbers.
    if n_body > SMALL_BLOCK_BYTES and _parse_frames_arrow(data, start, frames, n_channels, sink):
        return sink
    # A view, not a copy: the token path only reads the block (numpy and pyarrow take the
    # buffer as it is), and a copy of a 160 kB block costs 20-40 us with its page faults.
    block = memoryview(data)[start:]
    values = _parse_frames_tokens(block, frames, n_channels)
    if values is not None:
        sink.fill(values)
        return sink
    _diagnose_frames(data[start:], head, n_channels, path)
    raise MotionFileError(path, body_line, "frame data could not be read")  # pragma: no cover


# The bytes a frame block may hold under the strict rules are the characters of a decimal
# number (_NUMBER_RE) and the ASCII white space bytes.split() splits at (\t \n \x0b \x0c
# \r and space): all of the white space bytes are <= 0x20 and all of the others above it.
# The token path checks only the bytes <= 0x20 itself (_has_control_bytes); any other byte
# is left to the string -> float64 cast, which refuses every token that is not a decimal
# number or a spelling of nan / inf / infinity, and those are refused as not finite.
_EVERY_OTHER = b"\x55" * (1 << 15)        # validity bitmap 1, 0, 1, 0, ... (LSB first)


def _parse_frames_tokens(body: bytes | memoryview, frames: int, n_channels: int) -> np.ndarray | None:
    """The frame rows ``(frames, n_channels)`` of a block, or None if anything is off.

    Any layout: values separated by any run of ASCII white space (:func:`float_tokens`).
    The newlines' positions among the token boundaries give each line's value count,
    checked exactly. None for a token that is not a number, a count, a non-finite value:
    the caller then finds the line.
    """
    tokens = float_tokens(body, frames * n_channels)
    if tokens is None:
        return None
    values, bounds, raw = tokens
    # The common layout, one line break between consecutive frame lines and none inside
    # one, is recognised without locating the breaks: the byte before the first token of
    # each frame after the first is a line break (so each of those frames - 1 separators
    # holds at least one), and the block holds exactly frames - 1 breaks besides those
    # before the first token and after the last (so each holds exactly one, and no other
    # separator any). Any other layout (blank lines, indented lines) takes the general
    # check, the count of tokens on each non-empty line.
    step = 2 * n_channels
    n_breaks = int(np.count_nonzero(raw == 10))
    outer = int(np.count_nonzero(raw[:bounds[0]] == 10)) + int(np.count_nonzero(raw[bounds[-1]:] == 10))
    if not (n_breaks == frames - 1 + outer and (raw[bounds[step::step] - 1] == 10).all()):
        # Tokens starting before each line break (a boundary index below it, rounded up to a start).
        before = (np.searchsorted(bounds, np.flatnonzero(raw == 10)) + 1) // 2
        counts = np.diff(before, prepend=0, append=len(values))
        counts = counts[counts > 0]
        if len(counts) != frames or np.any(counts != n_channels):
            return None
    values = values.reshape(frames, n_channels)
    return values if np.isfinite(values).all() else None


def _has_control_bytes(raw: np.ndarray) -> bool:
    """Whether ``raw`` (uint8) holds a byte below 0x21 other than the separators
    (0x09-0x0d and 0x20): one of 0x00-0x08 or 0x0e-0x1f.

    Two compares of the array (with an unsigned wrap-around for the second range) instead
    of ``bytes.translate``, which cost 2-3x more on a corpus file (0.8 vs 0.35 ns a byte).
    """
    if np.count_nonzero(raw < 0x09):
        return True
    shifted = raw - np.uint8(0x0E)            # 0x0e-0x1f -> 0-17; 0x00-0x0d wrap to >= 242
    return bool(np.count_nonzero(shifted < 0x12))


def float_tokens(text: bytes | memoryview,
                 expected: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The numbers of ASCII-white-space separated text, or None if a token is not one.

    The bytes up to 0x20 must all be white space (:func:`_has_control_bytes`); numpy then
    finds every token's start and end in the bytes (where "above 0x20" changes), and those
    boundaries are, as they stand, the offsets of a pyarrow string array whose elements
    alternate token, separator, token, ...: with the separators marked null, one string ->
    float64 cast (the number grammar of pyarrow's CSV reader) converts every token in
    place, with no split and no copy of the text, and refuses any token that is not a
    number (letters, other bytes above 0x20), except nan / inf, left to the caller's
    finiteness check.

    Args:
        text: the bytes.
        expected: the number of tokens required, if known (None is returned for another
            count before anything is converted).

    Returns:
        ``(values (N,) float64, bounds (2N,) int64, raw (len(text),) uint8)``: the values
        (a strided view; not checked for finiteness), token ``k`` spanning
        ``text[bounds[2k]:bounds[2k + 1]]``, and the text as bytes; or None.
    """
    raw = np.frombuffer(text, dtype=np.uint8)
    if _has_control_bytes(raw):
        return None                       # a byte below 0x21 that is no separator (NUL, ESC, ...)
    solid = np.zeros(len(raw) + 2, dtype=bool)
    np.greater(raw, 0x20, out=solid[1:-1])
    # bounds[2k], bounds[2k + 1]: start and end (exclusive) of token k
    bounds = np.flatnonzero(solid[1:] != solid[:-1])
    if not len(bounds) or (expected is not None and len(bounds) != 2 * expected):
        return None
    n_items = len(bounds) - 1             # tokens and the separators between them
    n_bitmap = (n_items + 7) // 8
    valid = _EVERY_OTHER[:n_bitmap] if n_bitmap <= len(_EVERY_OTHER) else b"\x55" * n_bitmap
    items = pa.Array.from_buffers(pa.large_string(), n_items,
                                  [pa.py_buffer(valid), pa.py_buffer(bounds), pa.py_buffer(text)])
    try:
        flat = _cast_to_float64(items)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    return flat[::2], bounds, raw


def _cast_to_float64(items: pa.Array) -> np.ndarray:
    """``items.cast(float64)`` as a numpy array (values undefined where ``items`` is null).

    One thread: splitting the cast in two halves on two threads (pyarrow releases the GIL)
    was slower on the 2 loaded shared cores, 28 corpus files 134-159 vs 93-125 ms.
    """
    parsed = items.cast(pa.float64())
    return np.frombuffer(parsed.buffers()[1], dtype=np.float64, count=len(parsed), offset=8 * parsed.offset)


def _parse_frames_arrow(data: bytes, start: int, frames: int, n_channels: int, sink: _FrameSink) -> bool:
    """Fast path: pyarrow's multithreaded CSV reader with a space delimiter.

    Returns False (and the caller falls back) unless the block is regular: every row has
    the same layout, all ``n_channels`` values present and finite. Repeated separators (the
    karate files write two spaces) appear as columns that are empty on every row; a row
    with a different layout makes pyarrow raise or leaves a partly empty column.
    """
    # Declare every field of the first line float64: pyarrow then skips type inference,
    # which halves its time; an empty field (doubled separator) reads as null.
    eol = data.find(b"\n", start, start + (1 << 16))
    first_line = data[start:eol if eol >= 0 else start + (1 << 16)]
    n_fields = first_line.rstrip(b"\r").count(b" ") + 1
    try:
        table = pa_csv.read_csv(
            pa.py_buffer(memoryview(data)[start:]),
            read_options=pa_csv.ReadOptions(autogenerate_column_names=True, use_threads=True),
            parse_options=pa_csv.ParseOptions(delimiter=" ", quote_char=False),
            convert_options=pa_csv.ConvertOptions(
                column_types={f"f{k}": pa.float64() for k in range(n_fields)},
                null_values=[""],             # only an empty field is missing; "nan" stays NaN
                quoted_strings_can_be_null=False))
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
    for col, dest in zip(columns, sink.targets):
        row = 0
        for chunk in col.chunks:
            n = len(chunk)
            dest[row:row + n] = chunk.to_numpy(zero_copy_only=False)
            row += n
    return bool(np.isfinite(sink.translations).all() and np.isfinite(sink.euler).all())


def _diagnose_frames(body: bytes, head: _MotionHeader, n_channels: int, path: str) -> None:
    """Slow path, only after a fast check failed: find and report the first bad line."""
    frames, body_line = head.frames, head.body_line
    assert frames is not None, "_parse_motion_header raises without a 'Frames:' line"
    frame = 0
    # Split bytes, not decoded text: bytes.split() knows only ASCII white space, as the C
    # parsers of the fast paths do (str.split() would also split at e.g. U+0085 or \x1c).
    for k, raw in enumerate(body.split(b"\n")):
        line = body_line + k
        toks = raw.split()
        if not toks:
            continue
        if frame >= frames:
            raise MotionFileError(path, line, f"more frame lines than 'Frames: {frames}' "
                                              f"(line {head.frames_line}) says")
        for col, tok in enumerate(toks):
            _number(tok.decode("utf-8", "replace"), path, line, f"frame {frame}, value {col + 1}")
        if len(toks) != n_channels:
            raise MotionFileError(path, line, f"frame {frame} has {len(toks)} values, "
                                              f"the hierarchy defines {n_channels} channels")
        frame += 1
    if frame < frames:
        raise MotionFileError(path, head.frames_line,
                              f"Frames: {frames} but only {frame} frame lines follow")
    # Every line is well-formed for the strict per-line rules; the fast paths then read it.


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
    for j, (chans, order) in enumerate(zip(skeleton.channels, skeleton.rotation_orders)):
        for c in chans:
            if c in POSITION_CHANNELS:
                pos_cols[j, "XYZ".index(c[0])] = col
            else:
                rot_cols[j, order.index(c[0])] = col
            col += 1
    return pos_cols, rot_cols


def _wrap_degrees(angles: np.ndarray) -> np.ndarray:
    return (angles + 180.0) % 360.0 - 180.0


def local_to_channels(motion: Motion) -> np.ndarray:
    """The frame rows ``(F, C)`` in the file's channel order."""
    skeleton = motion.skeleton
    pos_cols, rot_cols = channel_columns(skeleton)
    values = np.zeros((motion.n_frames, skeleton.n_channels))
    jj, aa = np.nonzero(pos_cols >= 0)
    values[:, pos_cols[jj, aa]] = motion.translations[:, jj, aa]
    euler = motion.euler_angles()
    # A joint with two rotation channels drops the third (padded) angle, so its rotation
    # must come out of the Euler split with that angle at 0. scipy's split keeps the
    # middle angle in [-90, 90]; when the channels' middle angle lay outside, the split
    # is the other Tait-Bryan solution (a + 180, 180 - b, c + 180) of the same rotation,
    # with c near +-180. Switch those frames back to the solution with c near 0.
    two = [j for j in range(skeleton.n_joints) if len(skeleton.rotation_axes(j)) == 2]
    if two:
        e = euler[:, two]
        flip = np.abs(e[..., 2]) > 90.0
        e[..., 0] = np.where(flip, _wrap_degrees(e[..., 0] + 180.0), e[..., 0])
        e[..., 1] = np.where(flip, _wrap_degrees(180.0 - e[..., 1]), e[..., 1])
        e[..., 2] = np.where(flip, _wrap_degrees(e[..., 2] + 180.0), e[..., 2])
        euler[:, two] = e
    jj, kk = np.nonzero(rot_cols >= 0)
    values[:, rot_cols[jj, kk]] = euler[:, jj, kk]
    return values


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
_VALUE_FMT = "%.12g"   # 12 significant digits: 1e-8 absolute even for values near 1e4 (mm)
_BAD_NAME_RE = re.compile(r"[{}\r\n]|^\s|\s$")


def _fmt(x: float) -> str:
    return _VALUE_FMT % x


def _check_writable(skeleton: Skeleton) -> None:
    for j, name in enumerate(skeleton.joint_names):
        if not name or _BAD_NAME_RE.search(name):
            raise MotionError(f"joint {j} name {name!r} cannot be written to BVH "
                              "(empty, a brace, a line break, or white space at either end)")
    if not np.isfinite(skeleton.offsets).all():
        raise MotionError("skeleton offsets are not all finite")
    for j, e in skeleton.end_sites.items():
        if not np.isfinite(e).all():
            raise MotionError(f"End Site offset of joint {skeleton.joint_names[j]!r} is not finite")


def bvh_header(skeleton: Skeleton) -> str:
    """The HIERARCHY section for ``skeleton`` (tab-indented, one joint per block)."""
    _check_writable(skeleton)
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


def _frame_time_text(fps: float) -> str:
    # Integer rates print short (0.0333333333) and the reader snaps them back exactly;
    # other rates get every digit so 1 / frame_time returns the same float.
    if float(fps).is_integer():
        return f"{1.0 / fps:.10g}"
    return repr(1.0 / fps)


def write_bvh(motion: Motion, path: str | PathLike[str]) -> None:
    """Write ``motion`` as BVH with its own channel layout (atomic: temp file, then rename).

    Values are written with 12 significant digits, so read -> write -> read reproduces
    rotations and positions to well within 1e-6. A joint's rotation is written as Euler
    angles in its own channel order; a joint with fewer than three rotation channels can
    only carry rotations about those axes.

    Raises:
        ValueError: a joint name BVH cannot hold, or non-finite values.
    """
    path = Path(path)
    header = bvh_header(motion.skeleton)
    values = local_to_channels(motion)
    if not np.isfinite(values).all():
        frame, col = np.argwhere(~np.isfinite(values))[0]
        raise MotionError(f"frame {frame}, channel {col + 1}: {values[frame, col]} cannot be written")
    with atomic_open(path, "w", newline="\n") as f:
        f.write(header)
        f.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {_frame_time_text(motion.fps)}\n")
        if values.size:
            np.savetxt(f, values, fmt=_VALUE_FMT, delimiter=" ")
