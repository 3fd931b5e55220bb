"""Readers and writers: BVH, ASF/AMC, and the data manifest."""
from __future__ import annotations

from os import PathLike
from pathlib import Path

from ..core.motion import Motion
from ..errors import MotionFileError, WrongTypeError
from .bvh import read_bvh, write_bvh


def _is_path(value: object) -> bool:
    """A path object, or text that names a file rather than a number ("07.asf", "a/b")."""
    if isinstance(value, PathLike):
        return True
    if not isinstance(value, str):
        return False
    try:
        float(value)
        return False
    except ValueError:
        return "/" in value or "\\" in value or bool(Path(value).suffix)


def load_motion(path: str | PathLike[str], *, fps: float | None = None,
                asf: str | PathLike[str] | None = None) -> Motion:
    """Read a motion file by its extension.

    Args:
        path: a ``.bvh`` file, or an ``.amc`` file (then ``asf`` names its skeleton; when
            omitted, the ``.asf`` beside it whose name is the AMC's subject prefix is used,
            e.g. ``07.asf`` for ``07_05.amc``).
        fps: keyword only; frame rate overriding the file's (required for BVH files with
            ``Frame Time: 0``; AMC files carry no rate and default to 120 fps, the CMU
            capture rate).
        asf: keyword only; the ``.asf`` skeleton of an ``.amc`` file, e.g.
            ``load_motion("07_05.amc", asf="07.asf")``.

    Raises:
        MotionFileError: the file cannot be read; the message names the file and line.
        WrongTypeError: ``fps`` is a path (did you mean ``asf=``?).
    """
    if _is_path(fps):
        hint = " (an AMC file's skeleton goes in asf=)" if Path(str(fps)).suffix.lower() == ".asf" else ""
        raise WrongTypeError(f"load_motion: fps must be a frame rate (a number), got the path {str(fps)!r}{hint}")
    suffix = Path(path).suffix.lower()
    if suffix == ".bvh":
        return read_bvh(path, fps=fps)
    if suffix == ".amc":
        from .asfamc import read_amc

        return read_amc(path, asf=asf, fps=fps)
    raise MotionFileError(path, None, f"unknown motion file type {suffix!r} (expected .bvh or .amc)")


def save_bvh(motion: Motion, path: str | PathLike[str]) -> None:
    """Write ``motion`` to ``path`` as BVH (see :func:`workbench.io.bvh.write_bvh`)."""
    write_bvh(motion, path)


__all__ = ["load_motion", "save_bvh", "read_bvh", "write_bvh", "MotionFileError"]
