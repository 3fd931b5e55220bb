"""ASF/AMC reader (Acclaim skeleton + motion; the native format of CMU and HDM05).

The skeleton file (ASF) defines bones by a rest ``direction`` (a unit vector in the global
frame), a ``length``, a local coordinate frame ``axis`` (three angles and their order) and
the rotational degrees of freedom (``dof``); the motion file (AMC) gives, per frame, the root
translation and rotation and each bone's dof values.

Conventions (Acclaim ASF definition V1.10, M. Schafer 1994/95, and "Acclaim Format - ASF line
details" of the CMU graphics lab, graphics.cs.cmu.edu/nsp/course/cs229/info/ACCLAIMdef.html):

* Rotations listed in an ``axis`` order (``XYZ``), a root ``order`` (``RX RY RZ``) or a
  ``dof`` line (``rx ry rz``) are applied about fixed axes in the order written: ``rx ry rz``
  is ``R = Rz · Ry · Rx`` (column vectors), i.e. scipy's *extrinsic* ``"xyz"``. The values of
  ``axis`` and ``orientation`` are the x, y, z angles, whatever the order token.
* A bone's transform relative to its parent is, in column-vector form, ``B · C · M · C⁻¹``
  (the specification's row-vector ``L = C⁻¹ M C B``): ``C`` the bone's ``axis`` rotation,
  ``M`` its dof rotation, ``B`` the translation by the *parent's* ``direction * length``
  expressed in the global rest frame. So in this package's model (identity rest rotations,
  BVH-style offsets in the rest frame) a bone's local rotation is ``C · M · C⁻¹``.
  Geometric check (``tests/test_asfamc.py``): the knee dof ``ltibia rx`` with ``axis 0 0 20``
  turns about ``C·x̂ = (cos 20°, sin 20°, 0)``, which is perpendicular to the tibia direction
  ``(0.342, -0.940, 0)``, so the angle between thigh and shin equals the ``rx`` value exactly;
  with ``C⁻¹ · M · C`` it would not.
* One joint per bone, located at the bone's *start*: the joint named like the bone carries
  the bone's rotation, and its children are offset by its ``direction * length``. The joint
  ``root`` sits at the root position; bones hanging from the root start there (offset 0).
  Leaf bones get an End Site at their ``direction * length`` so the whole figure is drawn.
* Root: translation = ASF ``position`` + the AMC ``TX TY TZ`` values (the ASF position is a
  pre-set offset of all the motion data; CMU and HDM05 write 0 0 0), rotation ``C · M · C⁻¹``
  with ``C`` from ``orientation`` in the root ``axis`` order and ``M`` from ``RX RY RZ`` in
  the ``order`` line's order.
* Angles are degrees unless the ASF says ``angle rad`` or the AMC header ``:RADIANS`` (an AMC
  ``:DEGREES``/``:RADIANS`` line overrides the ASF unit for the AMC values).
* Lengths stay in ASF file units. ``length L`` in ``:units`` is the multiplier from inches to
  file units (CMU/HDM05: ``length 0.45``, i.e. one unit is 1/0.45 inch), so one file unit is
  ``0.0254 / L`` metres (CMU FAQ: "(1.0/0.45)*2.54/100.0"); see :func:`asf_length_to_metres`.
* Every bone with dofs must have exactly one line in every frame (CMU writes
  ``:FULLY-SPECIFIED`` files); a missing or repeated bone line is an error naming the frame's
  line, not a silent zero. Bones without dofs may be omitted (CMU omits them).
* Only rotational dofs (``rx ry rz``) are supported on bones; ``tx ty tz l`` on a bone is
  reported as unsupported.

In the :class:`~workbench.motion.Skeleton` a joint with dofs gets three rotation channels in
the reverse of its dof order (``rx ry rz`` -> ``Zrotation Yrotation Xrotation``, the intrinsic
equivalent), so for bones whose ``axis`` is ``0 0 0`` a BVH export writes the AMC values
themselves; joints without dofs get no channels.

The AMC text is read without a Python loop per line or value, in one of two ways. A file
in the regular layout (every frame its number, then the same bone lines in the same order,
single spaces, one line break per line, as CMU writes them) is read in one pass over all its
tokens, with one string -> float cast for every number, then checked exactly against the
first frame's layout (:func:`_parse_amc_regular`). Any other file, and any file failing a
check, goes to the line reader (:func:`_parse_amc_lines`): the lines become one fixed-width
byte matrix, each line's first token is classified (frame number, bone, comment) with array
operations, and each bone's values are parsed by one cast over its rows; it reads every
layout described above and, only after a check failed, a slow per-row pass names the
offending line. Both give the same values, bit for bit.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from os import PathLike
from pathlib import Path
from typing import cast

import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation

from ..core import kinematics
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import MotionFileError, UnknownNameError
from .bvh import _cast_to_float64, float_tokens

DEFAULT_FPS = 120.0            # CMU (and HDM05) capture rate; AMC files carry no rate
INCH_IN_METRES = 0.0254
ROOT_NAME = "root"
MAX_LINE_BYTES = 4096          # an AMC line holds a name and at most a few numbers

_ROTATION_DOFS = ("rx", "ry", "rz")
_TRANSLATION_DOFS = ("tx", "ty", "tz")
_BONE_KEYS = {"id", "name", "direction", "length", "axis", "dof", "limits", "bodymass", "cofmass"}
_SECTIONS = {":version", ":name", ":units", ":documentation", ":root", ":bonedata", ":hierarchy"}
_strings = getattr(np, "strings", np.char)    # numpy >= 2 ufuncs; np.char on older numpy


# ----------------------------------------------------------------------------------------
# the skeleton file
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class AsfBone:
    """One ``begin ... end`` block of ``:bonedata``.

    Attributes:
        id: the ``id`` value (``-1`` when absent).
        name: bone name (the AMC line label).
        direction: float64 ``(3,)`` unit vector of the bone in the global rest frame (the
            file's vector normalised; zero for a zero-length bone).
        length: bone length, ASF file units.
        axis_deg: float64 ``(3,)`` x, y, z angles of the bone's local frame, degrees.
        axis_order: order those angles apply in, e.g. ``"XYZ"`` (fixed axes, left first).
        dof: dof tokens in file (= AMC value) order, lowercase, e.g. ``("rx", "ry", "rz")``.
        limits: float64 ``(len(dof), 2)`` min/max per dof, as written (angles in the ASF
            angle unit); ``inf`` where the file says so, empty when the file has none.
        line: line of the block's ``begin`` in the ASF.
    """

    id: int
    name: str
    direction: np.ndarray
    length: float
    axis_deg: np.ndarray
    axis_order: str
    dof: tuple[str, ...]
    limits: np.ndarray
    line: int

    @property
    def offset(self) -> np.ndarray:
        """``direction * length`` ``(3,)``: where the bone ends, from its start, rest frame."""
        return self.direction * self.length


@dataclass(frozen=True, eq=False)
class AsfSkeleton:
    """The contents of an ASF file.

    Attributes:
        path: the file it was read from.
        version, name, documentation: the header fields (``""`` when absent).
        mass, length: the ``:units`` multipliers (1.0 when absent); ``length`` is file units
            per inch (see :attr:`units_to_metres`).
        angle: ``"deg"`` or ``"rad"``, the ASF angle unit.
        root_order: the root's AMC value order, uppercase, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
        root_axis: the order of the root ``orientation`` angles, e.g. ``"XYZ"``.
        root_position: float64 ``(3,)`` root pre-set position, file units.
        root_orientation_deg: float64 ``(3,)`` root pre-set orientation x, y, z, degrees.
        bones: the bones in file order.
        hierarchy: parent name -> child names, in file order (``"root"`` for the root).
    """

    path: str
    version: str
    name: str
    documentation: str
    mass: float
    length: float
    angle: str
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray
    root_orientation_deg: np.ndarray
    bones: tuple[AsfBone, ...]
    hierarchy: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def units_to_metres(self) -> float:
        """Metres per ASF length unit: ``0.0254 / length`` (CMU ``length 0.45``: 0.0564444)."""
        return INCH_IN_METRES / self.length

    @cached_property
    def bone_index(self) -> dict[str, int]:
        return {b.name: i for i, b in enumerate(self.bones)}

    def bone(self, name: str) -> AsfBone:
        try:
            return self.bones[self.bone_index[name]]
        except KeyError:
            raise UnknownNameError(f"no bone named {name!r} in {self.path}") from None

    @cached_property
    def joint_bones(self) -> tuple[AsfBone | None, ...]:
        """The bone of each joint of :attr:`skeleton` (``None`` for the root joint)."""
        order = _depth_first(self.hierarchy)
        return (None,) + tuple(self.bone(n) for n in order[1:])

    @property
    def _child_bones(self) -> tuple[AsfBone, ...]:
        """:attr:`joint_bones` of joints 1.. (every joint but the root has a bone)."""
        return cast("tuple[AsfBone, ...]", self.joint_bones[1:])

    @cached_property
    def skeleton(self) -> Skeleton:
        """The joint hierarchy (see the module docstring): joint 0 is ``root``, then one
        joint per bone in depth-first order of ``:hierarchy``; file units."""
        bones = self._child_bones
        names = [ROOT_NAME] + [b.name for b in bones]
        index = {n: j for j, n in enumerate(names)}
        parents = np.full(len(names), -1, dtype=np.int64)
        offsets = np.zeros((len(names), 3))
        offsets[0] = self.root_position
        for parent, children in self.hierarchy.items():
            for child in children:
                j = index[child]
                parents[j] = index[parent]
                if parent != ROOT_NAME:
                    offsets[j] = self.bone(parent).offset
        channels: list[tuple[str, ...]] = [_root_channels(self.root_order)]
        channels += [_rotation_channels(b.dof) for b in bones]
        has_child = np.zeros(len(names), dtype=bool)
        has_child[parents[1:]] = True
        end_sites = {j: bones[j - 1].offset.copy() for j in range(1, len(names)) if not has_child[j]}
        return Skeleton(tuple(names), parents, offsets, tuple(channels), end_sites)

    @cached_property
    def axis_rotations(self) -> Rotation:
        """``C`` of every joint of :attr:`skeleton` (root: ``orientation`` in ``root_axis``)."""
        axes = [(self.root_axis, self.root_orientation_deg)]
        axes += [(b.axis_order, b.axis_deg) for b in self._child_bones]
        # x, y, z angles applied about fixed axes in the order token ("XYZ": x first), one
        # scipy call per distinct order (CMU: all XYZ), not one per bone.
        quats = np.empty((len(axes), 4))
        by_order: dict[str, list[int]] = {}
        for j, (order, _) in enumerate(axes):
            by_order.setdefault(order, []).append(j)
        for order, joints in by_order.items():
            xyz = np.array([axes[j][1] for j in joints])
            quats[joints] = Rotation.from_euler(order.lower(), xyz[:, ["XYZ".index(a) for a in order]],
                                                degrees=True).as_quat()
        return Rotation.from_quat(quats)


def _root_channels(order: tuple[str, ...]) -> tuple[str, ...]:
    positions = tuple(f"{t[1]}position" for t in order if t[0] == "T")
    return positions + _rotation_channels(tuple(t.lower() for t in order if t[0] == "R"))


def _rotation_channels(dof: tuple[str, ...]) -> tuple[str, ...]:
    """Three BVH rotation channels, intrinsic equivalent of the dofs' fixed-axes order."""
    axes = [d[1].upper() for d in dof if d in _ROTATION_DOFS]
    if not axes:
        return ()
    axes = axes[::-1] + [a for a in "XYZ" if a not in axes]
    return tuple(f"{a}rotation" for a in axes)


def _depth_first(hierarchy: dict[str, tuple[str, ...]]) -> list[str]:
    order: list[str] = []
    stack = [ROOT_NAME]
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(reversed(hierarchy.get(name, ())))
    return order


def asf_length_to_metres(asf: AsfSkeleton) -> float:
    """Metres per ASF length unit (``asf.units_to_metres``), for the body model's unit."""
    return asf.units_to_metres


def read_asf(path: str | PathLike[str]) -> AsfSkeleton:
    """Read an ASF skeleton file.

    Raises:
        MotionFileError: anything unreadable, naming the file and line.
    """
    path = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise MotionFileError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    if b"\x00" in data:
        raise MotionFileError(path, None, "binary data (NUL bytes): not an ASF text file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return parse_asf(text, path)


def parse_asf(text: str, path: str = "<asf>") -> AsfSkeleton:
    """Parse ASF text; ``path`` is only used in messages and kept as :attr:`AsfSkeleton.path`."""
    # Each line as (line number, tokens): '#' starts a comment; commas and parentheses are
    # whitespace (the specification's words).
    lines: list[tuple[int, list[str]]] = []
    raw_lines = text.splitlines()
    for k, raw in enumerate(raw_lines, start=1):
        content = raw.split("#", 1)[0]
        toks = content.replace(",", " ").replace("(", " ").replace(")", " ").split()
        if toks:
            lines.append((k, toks))
    if not lines:
        raise MotionFileError(path, None, "empty file (no ASF keywords)")
    last_line = len(raw_lines)

    # Split into keyword sections: a line whose first token starts with ':'.
    sections: dict[str, tuple[int, list[str], list[tuple[int, list[str]]]]] = {}
    current: list[tuple[int, list[str]]] | None = None
    for lineno, toks in lines:
        if toks[0].startswith(":"):
            key = toks[0].lower()
            if key in sections and key in _SECTIONS:
                raise MotionFileError(path, lineno, f"second {toks[0]} section (first at line {sections[key][0]})")
            current = []
            sections[key] = (lineno, toks[1:], current)
        elif current is None:
            raise MotionFileError(path, lineno, f"{toks[0]!r} before any ':' keyword")
        else:
            current.append((lineno, toks))
    # Documentation is free text: taken from the raw lines, not the tokens.
    documentation = ""
    if ":documentation" in sections:
        start = sections[":documentation"][0]
        nxt = min((s[0] for s in sections.values() if s[0] > start), default=last_line + 1)
        documentation = "\n".join(r.strip() for r in raw_lines[start:nxt - 1]).strip()

    def head(key: str) -> str:
        return " ".join(sections[key][1]) if key in sections else ""

    mass, length, angle = _parse_units(sections.get(":units"), path)
    def section(key: str):
        if key not in sections:
            raise MotionFileError(path, last_line, f"no {key} section (truncated file?)")
        return sections[key]

    # Parsed in file order, so a truncated file is reported where it was cut.
    root_order, root_axis, root_pos, root_ori = _parse_root(section(":root"), angle, path)
    bones = _parse_bonedata(section(":bonedata"), angle, path, last_line)
    hierarchy = _parse_hierarchy(section(":hierarchy"), bones, path, last_line)
    return AsfSkeleton(path, head(":version"), head(":name"), documentation, mass, length, angle,
                       root_order, root_axis, root_pos, root_ori, tuple(bones), hierarchy)


def _number(path: str, lineno: int, tok: str, what: str) -> float:
    try:
        val = float(tok)
    except ValueError:
        raise MotionFileError(path, lineno, f"{what}: {tok!r} is not a number") from None
    if math.isnan(val):               # math, not numpy: this runs per ASF number
        raise MotionFileError(path, lineno, f"{what}: {tok!r} is not a number")
    return val


def _numbers(path: str, lineno: int, toks: list[str], count: int, what: str) -> np.ndarray:
    if len(toks) != count:
        raise MotionFileError(path, lineno, f"{what} needs {count} numbers, found {len(toks)}")
    vals = [_number(path, lineno, t, what) for t in toks]
    if not all(map(math.isfinite, vals)):
        raise MotionFileError(path, lineno, f"{what}: values must be finite, got {' '.join(toks)}")
    return np.array(vals)


def _axis_order(path: str, lineno: int, tok: str, what: str) -> str:
    order = tok.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise MotionFileError(path, lineno, f"{what} order {tok!r} is not a permutation of XYZ")
    return order


def _parse_units(section, path: str) -> tuple[float, float, str]:
    mass, length, angle = 1.0, 1.0, "deg"
    if section is None:
        return mass, length, angle
    for lineno, toks in section[2]:
        key = toks[0].lower()
        if len(toks) != 2:
            raise MotionFileError(path, lineno, f":units {toks[0]} needs one value, found {len(toks) - 1}")
        if key == "angle":
            angle = toks[1].lower()
            if angle not in ("deg", "rad"):
                raise MotionFileError(path, lineno, f":units angle {toks[1]!r} is not 'deg' or 'rad'")
        elif key in ("mass", "length"):
            val = _number(path, lineno, toks[1], f":units {key}")
            if not (np.isfinite(val) and val > 0):
                raise MotionFileError(path, lineno, f":units {key} must be a positive number, got {toks[1]!r}")
            if key == "mass":
                mass = val
            else:
                length = val
        # other unit entries do not affect kinematics
    return mass, length, angle


def _to_degrees(values: np.ndarray, angle: str) -> np.ndarray:
    return np.rad2deg(values) if angle == "rad" else values


def _parse_root(section, angle: str, path: str):
    start, _, body = section
    order: tuple[str, ...] = ()
    axis = "XYZ"
    position = np.zeros(3)
    orientation = np.zeros(3)
    for lineno, toks in body:
        key, vals = toks[0].lower(), toks[1:]
        if key == "order":
            order = tuple(v.upper() for v in vals)
            bad = [v for v in order if v not in ("TX", "TY", "TZ", "RX", "RY", "RZ")]
            if bad:
                raise MotionFileError(path, lineno, f":root order: unknown token {bad[0]!r} "
                                                    "(expected TX TY TZ RX RY RZ)")
            if len(set(order)) != len(order):
                raise MotionFileError(path, lineno, ":root order lists a token twice")
        elif key == "axis":
            if len(vals) != 1:
                raise MotionFileError(path, lineno, ":root axis needs one order token, e.g. XYZ")
            axis = _axis_order(path, lineno, vals[0], ":root axis")
        elif key == "position":
            position = _numbers(path, lineno, vals, 3, ":root position")
        elif key == "orientation":
            orientation = _to_degrees(_numbers(path, lineno, vals, 3, ":root orientation"), angle)
        else:
            raise MotionFileError(path, lineno, f"unknown :root entry {toks[0]!r}")
    return order, axis, position, orientation


def _parse_bonedata(section, angle: str, path: str, last_line: int) -> list[AsfBone]:
    start, _, body = section
    bones: list[AsfBone] = []
    seen: dict[str, int] = {}
    i = 0
    while i < len(body):
        lineno, toks = body[i]
        if toks != ["begin"]:
            raise MotionFileError(path, lineno, f"expected 'begin' of a bone, found {' '.join(toks)!r}")
        begin = lineno
        entries: dict[str, tuple[int, list[str]]] = {}
        i += 1
        while True:
            if i >= len(body):
                raise MotionFileError(path, last_line, f"file ends inside the bone block begun at line {begin} "
                                                       "(no 'end'; truncated file?)")
            lineno, toks = body[i]
            key = toks[0].lower()
            if key == "end":
                if len(toks) != 1:
                    raise MotionFileError(path, lineno, "unexpected text after 'end'")
                i += 1
                break
            if key == "begin":
                raise MotionFileError(path, lineno,
                                      f"'begin' inside the bone block begun at line {begin} (missing 'end')")
            if key not in _BONE_KEYS:
                # limits continue on the following lines as bare numbers: "(-70.0 70.0)".
                if "limits" in entries and _is_number(toks[0]):
                    entries["limits"][1].extend(toks)
                    i += 1
                    continue
                raise MotionFileError(path, lineno, f"unknown bone entry {toks[0]!r}")
            if key in entries:
                raise MotionFileError(path, lineno, f"{key} given twice in the bone block begun at line {begin}")
            entries[key] = (lineno, list(toks[1:]))
            i += 1
        bones.append(_make_bone(entries, begin, angle, path))
        name = bones[-1].name
        if name == ROOT_NAME:
            raise MotionFileError(path, begin, f"a bone may not be called {ROOT_NAME!r}")
        if name in seen:
            raise MotionFileError(path, begin, f"duplicate bone name {name!r} (first at line {seen[name]})")
        seen[name] = begin
    if not bones:
        raise MotionFileError(path, start, ":bonedata defines no bones")
    return bones


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _make_bone(entries: dict[str, tuple[int, list[str]]], begin: int, angle: str, path: str) -> AsfBone:
    for key in ("name", "direction", "length"):
        if key not in entries:
            raise MotionFileError(path, begin, f"bone block without '{key}'")
    lineno, vals = entries["name"]
    if len(vals) != 1:
        raise MotionFileError(path, lineno, "name needs exactly one token")
    name = vals[0]
    bone_id = -1
    if "id" in entries:
        lineno, vals = entries["id"]
        if len(vals) != 1 or not vals[0].lstrip("-").isdigit():
            raise MotionFileError(path, lineno, f"id must be an integer, got {' '.join(vals)!r}")
        bone_id = int(vals[0])
    lineno, vals = entries["direction"]
    direction = _numbers(path, lineno, vals, 3, f"bone {name}: direction")
    lineno_len, vals = entries["length"]
    length = float(_numbers(path, lineno_len, vals, 1, f"bone {name}: length")[0])
    if length < 0:
        raise MotionFileError(path, lineno_len, f"bone {name}: negative length {length}")
    norm = float(np.linalg.norm(direction))
    if norm > 0:
        direction = direction / norm
    elif length > 0:
        raise MotionFileError(path, lineno, f"bone {name}: zero direction vector with length {length}")
    axis = np.zeros(3)
    axis_order = "XYZ"
    if "axis" in entries:
        lineno, vals = entries["axis"]
        if len(vals) != 4:
            raise MotionFileError(path, lineno, f"bone {name}: axis needs three angles and an order, e.g. '0 0 20 XYZ'")
        axis = _to_degrees(_numbers(path, lineno, vals[:3], 3, f"bone {name}: axis"), angle)
        axis_order = _axis_order(path, lineno, vals[3], f"bone {name}: axis")
    dof: tuple[str, ...] = ()
    if "dof" in entries:
        lineno, vals = entries["dof"]
        dof = tuple(v.lower() for v in vals)
        for d in dof:
            if d in _TRANSLATION_DOFS or d == "l":
                raise MotionFileError(path, lineno, f"bone {name}: dof {d!r} (translation/length) is not supported; "
                                                    "only rx ry rz")
            if d not in _ROTATION_DOFS:
                raise MotionFileError(path, lineno, f"bone {name}: unknown dof {d!r} (expected rx ry rz)")
        if len(set(dof)) != len(dof):
            raise MotionFileError(path, lineno, f"bone {name}: a dof is listed twice")
    limits = np.zeros((0, 2))
    if "limits" in entries:
        lineno, vals = entries["limits"]
        if "dof" not in entries:
            raise MotionFileError(path, lineno, f"bone {name}: limits without dof")
        limits = np.array([_number(path, lineno, v, f"bone {name}: limits") for v in vals])
        if limits.size != 2 * len(dof):
            raise MotionFileError(path, lineno, f"bone {name}: {len(dof)} dofs need {2 * len(dof)} limit values, "
                                                f"found {limits.size}")
        limits = limits.reshape(len(dof), 2)
    return AsfBone(bone_id, name, direction, length, axis, axis_order, dof, limits, begin)


def _parse_hierarchy(section, bones: list[AsfBone], path: str, last_line: int) -> dict[str, tuple[str, ...]]:
    start, _, body = section
    known = {b.name for b in bones}
    if not body or body[0][1] != ["begin"]:
        raise MotionFileError(path, body[0][0] if body else start, ":hierarchy must start with 'begin'")
    children: dict[str, list[str]] = {}
    parent_of: dict[str, tuple[str, int]] = {}
    closed = False
    for lineno, toks in body[1:]:
        if closed:
            raise MotionFileError(path, lineno, f"text after the end of :hierarchy: {' '.join(toks)!r}")
        if toks == ["end"]:
            closed = True
            continue
        parent = toks[0]
        if parent != ROOT_NAME and parent not in known:
            raise MotionFileError(path, lineno, f":hierarchy: unknown bone {parent!r}")
        if len(toks) < 2:
            raise MotionFileError(path, lineno, f":hierarchy: {parent!r} lists no children")
        for child in toks[1:]:
            if child not in known:
                what = "the root cannot be a child" if child == ROOT_NAME else f"unknown bone {child!r}"
                raise MotionFileError(path, lineno, f":hierarchy: {what}")
            if child in parent_of:
                raise MotionFileError(path, lineno, f":hierarchy: bone {child!r} already has parent "
                                                    f"{parent_of[child][0]!r} (line {parent_of[child][1]})")
            parent_of[child] = (parent, lineno)
            children.setdefault(parent, []).append(child)
    if not closed:
        raise MotionFileError(path, last_line, f"file ends inside :hierarchy (begun at line {start}; no 'end')")
    hierarchy = {p: tuple(c) for p, c in children.items()}
    # Every bone has at most one parent and the root none, so the walk from the root is a
    # tree walk; a bone it misses is unconnected (or in a cycle away from the root).
    reached = set(_depth_first(hierarchy))
    for b in bones:
        if b.name not in reached:
            raise MotionFileError(path, b.line, f"bone {b.name!r} is not connected to the root in :hierarchy")
    return hierarchy


# ----------------------------------------------------------------------------------------
# the motion file
# ----------------------------------------------------------------------------------------
def asf_for_amc(amc_path: str | PathLike[str]) -> Path:
    """The ASF beside an AMC named by its subject prefix: ``07_05.amc`` -> ``07.asf``.

    Raises:
        MotionFileError: no such file (naming the AMC and the file looked for).
    """
    amc = Path(amc_path)
    subject = amc.stem.split("_", 1)[0]
    candidates = [amc.with_name(subject + ".asf"), amc.with_name(subject + ".ASF")]
    if subject != amc.stem:
        candidates += [amc.with_name(amc.stem + ".asf")]
    for c in candidates:
        if c.is_file():
            return c
    raise MotionFileError(str(amc), None, f"no skeleton file {candidates[0].name} beside the AMC; pass asf=PATH")


def read_amc(path: str | PathLike[str], asf: str | PathLike[str] | AsfSkeleton | None = None,
             fps: float | None = None) -> Motion:
    """Read an AMC motion with its ASF skeleton into a :class:`~workbench.motion.Motion`.

    Args:
        path: the ``.amc`` file.
        asf: the skeleton: an :class:`AsfSkeleton` (read once, reuse for many motions), a
            path, or ``None`` for :func:`asf_for_amc` (``07_05.amc`` -> ``07.asf`` beside it).
        fps: frame rate; AMC files carry none, default :data:`DEFAULT_FPS` (120, CMU).

    Returns:
        A Motion whose joints are ``root`` and the ASF bones (see the module docstring),
        rotations ``(F, J, 4)`` quaternions ``(x, y, z, w)``, translations in ASF file units;
        ``source`` is the AMC path. Metres per unit: ``asf_length_to_metres(read_asf(...))``.

    Raises:
        MotionFileError: anything unreadable in either file, naming the file and line.
    """
    path = str(path)
    if asf is None:
        asf = asf_for_amc(path)
    skel = asf if isinstance(asf, AsfSkeleton) else read_asf(asf)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise MotionFileError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    return parse_amc(data, skel, path=path, fps=fps)


def parse_amc(data: bytes | str, asf: AsfSkeleton, path: str = "<amc>", fps: float | None = None) -> Motion:
    """Parse AMC text (bytes or str) against ``asf``; ``path`` is used in messages and as source."""
    if fps is None:
        fps = DEFAULT_FPS
    else:
        try:
            rate = float(fps)
        except (TypeError, ValueError):      # a path or text: say so, not "ufunc 'isfinite'"
            rate = float("nan")
        if not (np.isfinite(rate) and rate > 0):
            raise MotionFileError(path, None, f"fps must be a positive number, got {fps!r}")
        fps = rate
    if isinstance(data, str):
        data = data.encode("utf-8")
    if b"\x00" in data:
        raise MotionFileError(path, None, "binary data (NUL bytes): not an AMC text file")
    values, angle = _parse_amc_values(data, asf, path)
    rotations, translations = _amc_to_local(values, asf, angle)
    return Motion(asf.skeleton, rotations, translations, fps, source=path)


def _joint_value_labels(asf: AsfSkeleton) -> list[tuple[str, ...]]:
    """Per joint of ``asf.skeleton``, the labels of its AMC values in file order."""
    return [tuple(t.lower() for t in asf.root_order)] + [b.dof for b in asf._child_bones]


def _parse_amc_values(data: bytes, asf: AsfSkeleton, path: str) -> tuple[list[np.ndarray], str]:
    """Each joint's AMC values ``(F, n_values)`` (in its dof order) and the angle unit.

    A file in the regular layout goes through :func:`_parse_amc_regular` in one pass; any
    other (or a bad one) through :func:`_parse_amc_lines`, which reads every layout the
    module docstring allows and names the line of the first error. Both give the same
    values, bit for bit, wherever the first one answers.
    """
    regular = _parse_amc_regular(data, asf)
    if regular is not None:
        return regular
    return _parse_amc_lines(data, asf, path)


_HEADER_MAX_LINES = 1000          # lines before the first frame number the regular reader scans
_NAME_PAD = bytes(8)              # after the text, so an 8-byte window may start at any byte
_LINE_BREAK, _SPACE = 10, 32


def _amc_header(data: bytes, angle: str) -> tuple[int, str] | None:
    """Byte offset of the first frame-number line and the angle unit its header sets.

    The header's lines are blank, ``#`` comments or ``:`` keywords (``:DEGREES`` and
    ``:RADIANS`` override the ASF's ``angle``). None for anything else (bone data before
    the first frame, no frame number in the first lines, an over-long line): the line
    reader then gives the verdict.
    """
    pos, n = 0, len(data)
    for _ in range(_HEADER_MAX_LINES):
        end = data.find(b"\n", pos)
        end = n if end < 0 else end
        if end - pos >= MAX_LINE_BYTES:
            return None
        line = data[pos:end].translate(_WHITESPACE).strip()
        if line.isdigit():
            return pos, angle
        if line and line[:1] != b"#":
            if line[:1] != b":":
                return None
            word = line.split()[0].upper()
            if word == b":DEGREES":
                angle = "deg"
            elif word == b":RADIANS":
                angle = "rad"
        if end >= n:
            return None
        pos = end + 1
    return None


def _first_frame_lines(body: bytes, n: int, asf: AsfSkeleton) -> list[int] | None:
    """The joint of each bone line of the first frame, in order (``body[:n]`` starts at its
    frame number line).

    None unless each line is a known name with as many values as its dofs, and every
    joint with dofs has exactly one line (a bone without dofs may have a line).
    """
    labels = _joint_value_labels(asf)
    name_to_joint = {name.encode(): j for j, name in enumerate(asf.skeleton.joint_names)}
    joints: list[int] = []
    pos = body.find(b"\n", 0, n) + 1
    while 0 < pos < n and len(joints) <= 2 * len(labels):
        end = body.find(b"\n", pos, n)
        end = n if end < 0 else end
        toks = body[pos:end].split()
        if not toks or (len(toks) == 1 and toks[0].isdigit()):
            break                             # the next frame (or a blank line)
        j = name_to_joint.get(toks[0], -1)
        if j < 0 or len(toks) - 1 != len(labels[j]) or (labels[j] and j in joints):
            return None
        joints.append(j)
        pos = end + 1
    if len({j for j in joints if labels[j]}) != sum(1 for lab in labels if lab):
        return None
    return joints


def _parse_amc_regular(data: bytes, asf: AsfSkeleton) -> tuple[list[np.ndarray], str] | None:
    """The values of an AMC file in the regular layout, in one pass; None for any other.

    The regular layout (as CMU writes it): after the header, every frame is its number on a
    line, then the same bone lines in the same order as the first frame, one line per
    joint with dofs (and any bones without dofs), values separated by one space, lines by
    one line break (LF or CRLF), no blank lines or comments between the frames.

    So the file's tokens (runs of bytes above 0x20) are frames of a fixed ``T`` tokens:
    the frame number, then per bone line its name and values. Token boundaries come from
    one numpy compare, and, as in :func:`~workbench.io.bvh.float_tokens`, they are the
    offsets of a pyarrow string array whose elements alternate token, separator; with the
    separators and the bone names marked null, one string -> float64 cast converts every
    frame number and value where it lies. Then everything is checked exactly, against
    the layout the first frame sets: the token count (a multiple of ``T``), every
    separator (one byte: a line break after a line's last token, a space elsewhere),
    each name token (its length and bytes), each frame-number token (digits only, counting
    up by one), every value (finite), every line's length (under ``MAX_LINE_BYTES``).
    Any mismatch returns None, and :func:`_parse_amc_lines` reads or diagnoses the file.
    """
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n")
        if b"\r" in data:
            return None
    head = _amc_header(data, asf.angle)
    if head is None:
        return None
    start, angle = head
    buf = b"".join((memoryview(data)[start:], _NAME_PAD))
    n = len(buf) - len(_NAME_PAD)
    line_joints = _first_frame_lines(buf, n, asf)
    if line_joints is None:
        return None
    labels = _joint_value_labels(asf)
    names = [asf.skeleton.joint_names[j].encode() for j in line_joints]

    # The first frame's layout: token kinds and the separator after each token.
    line_first = [0]                          # first token of each line (frame number's first)
    name_tokens: list[int] = []
    value_tokens: dict[int, list[int]] = {}
    t = 1
    for j in line_joints:
        line_first.append(t)
        name_tokens.append(t)
        value_tokens[j] = list(range(t + 1, t + 1 + len(labels[j])))
        t += 1 + len(labels[j])
    n_per_frame = t
    line_last = [k - 1 for k in line_first[1:]] + [n_per_frame - 1]
    separators = np.full(n_per_frame, _SPACE, dtype=np.uint8)
    separators[line_last] = _LINE_BREAK

    raw = np.frombuffer(buf, dtype=np.uint8)
    solid = np.zeros(n + 2, dtype=bool)
    np.greater(raw[:n], 0x20, out=solid[1:-1])
    bounds = np.flatnonzero(solid[1:] != solid[:-1])
    n_tokens = len(bounds) // 2
    if n_tokens == 0 or n_tokens % n_per_frame:
        return None
    n_frames = n_tokens // n_per_frame
    # One byte between tokens, the first token at the start, only (short) white space after
    # the last.
    if int(bounds[-1] - bounds[0]) - int(np.count_nonzero(solid)) != n_tokens - 1 or bounds[0] != 0:
        return None
    if n - bounds[-1] >= MAX_LINE_BYTES or buf[bounds[-1]:n].strip(b" \t\n\x0b\x0c"):
        return None
    starts = bounds[0::2].reshape(n_frames, n_per_frame)
    ends = bounds[1::2].reshape(n_frames, n_per_frame)
    after = raw[ends]                          # the separator after each token
    after[-1, -1] = _LINE_BREAK               # (the last token's: a line break or the end)
    if not np.array_equal(after, np.broadcast_to(separators, after.shape)):
        return None
    if int((ends[:, line_last] - starts[:, line_first]).max()) >= MAX_LINE_BYTES:
        return None

    # One cast: the frame numbers and values valid, the names and separators null.
    valid = np.zeros(2 * n_per_frame, dtype=bool)
    valid[0::2] = True
    valid[2 * np.array(name_tokens, dtype=np.int64)] = False
    bitmap = np.packbits(np.tile(valid, 8), bitorder="little")      # 8 frames' bits
    bitmap = np.tile(bitmap, -(-n_frames // 8))
    items = pa.Array.from_buffers(pa.large_string(), 2 * n_tokens - 1,
                                  [pa.py_buffer(bitmap), pa.py_buffer(bounds), pa.py_buffer(buf)])
    try:
        table = _cast_to_float64(items)[::2].reshape(n_frames, n_per_frame)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None

    # Frame numbers: digits only (at most 8), counting up by one.
    numbers = table[:, 0]
    if not (0 <= numbers[0] < 1e8 and np.array_equal(numbers, numbers[0] + np.arange(n_frames))):
        return None
    digit_len = ends[:, 0] - starts[:, 0]
    if int(digit_len.max()) > 8:
        return None
    window = raw[starts[:, :1] + np.arange(8)]                      # (F, 8)
    if not np.all(((window - 48) < 10) | (np.arange(8) >= digit_len[:, None])):
        return None
    # Names: the length and the bytes of every name token, 8 bytes at a time.
    if names:
        name_len = np.array([len(s) for s in names], dtype=np.int64)
        name_starts = starts[:, name_tokens]
        if not np.array_equal(ends[:, name_tokens] - name_starts, np.broadcast_to(name_len, name_starts.shape)):
            return None
        windows = np.ndarray((n + 1,), dtype="<u8", buffer=buf, strides=(1,))
        for w in range(0, int(name_len.max()), 8):
            cols = np.flatnonzero(name_len > w)
            chunk = [s[w:w + 8] for s in (names[c] for c in cols)]
            expect = np.array([int.from_bytes(c, "little") for c in chunk], dtype=np.uint64)
            mask = np.array([(1 << (8 * len(c))) - 1 for c in chunk], dtype=np.uint64)
            got = windows[name_starts[:, cols] + w] & mask
            if not np.array_equal(got, np.broadcast_to(expect, got.shape)):
                return None
    # The values, joint by joint; all finite.
    columns = [k for j in range(len(labels)) for k in value_tokens.get(j, ())]
    every = table[:, columns]
    if not np.isfinite(every).all():
        return None
    values: list[np.ndarray] = []
    col = 0
    for lab in labels:
        values.append(every[:, col:col + len(lab)])
        col += len(lab)
    return values, angle


def _parse_amc_lines(data: bytes, asf: AsfSkeleton, path: str) -> tuple[list[np.ndarray], str]:
    """Each joint's AMC values ``(F, n_values)`` (in its dof order) and the angle unit, for
    any layout: the line reader (see the module docstring), which names the line of an error."""
    lines = data.translate(_WHITESPACE).split(b"\n")
    n_lines = len(lines)
    lengths = np.fromiter(map(len, lines), dtype=np.int64, count=n_lines)
    if lengths.max(initial=0) > MAX_LINE_BYTES:
        k = int(np.argmax(lengths > MAX_LINE_BYTES))
        raise MotionFileError(path, k + 1, f"line longer than {MAX_LINE_BYTES} bytes: not an AMC frame line")
    text = _strings.strip(np.array(lines, dtype=bytes))
    width = max(text.dtype.itemsize, 1)
    text = text.astype(f"S{width}")
    mat = text.view(np.uint8).reshape(n_lines, width)
    length = _strings.str_len(text).astype(np.int64)

    # Classify each line by its first token, looking only as far as the longest joint name.
    labels = _joint_value_labels(asf)
    names = list(asf.skeleton.joint_names)
    key_width = min(max(len(n.encode()) for n in names) + 1, width)
    head = mat[:, :key_width]
    space = head == 32
    first_len = np.where(space.any(axis=1), space.argmax(axis=1), np.minimum(length, key_width))
    is_frame = _strings.isdigit(text)
    is_comment = mat[:, 0] == ord("#")
    is_keyword = mat[:, 0] == ord(":")
    is_blank = length == 0

    frame_lines = np.flatnonzero(is_frame)
    if frame_lines.size == 0:
        raise MotionFileError(path, None, "no frame numbers: not an AMC motion (or no frames)")
    first = int(frame_lines[0])
    angle = asf.angle
    for k in range(first):
        if is_blank[k] or is_comment[k]:
            continue
        if not is_keyword[k]:
            raise MotionFileError(path, k + 1, "bone data before the first frame number")
        word = bytes(text[k]).split()[0].upper()
        if word == b":DEGREES":
            angle = "deg"
        elif word == b":RADIANS":
            angle = "rad"
        # :FULLY-SPECIFIED and other header keywords do not change the reading

    # Joint of each line's first token: compare the first token, NUL-padded to key_width.
    key_mat = np.where(np.arange(key_width)[None, :] < first_len[:, None], head, 0).astype(np.uint8)
    keys = np.ascontiguousarray(key_mat).view(f"S{key_width}").ravel()
    uniq, inverse = np.unique(keys, return_inverse=True)
    name_to_joint = {n.encode(): j for j, n in enumerate(names)}
    uniq_joint = np.array([name_to_joint.get(bytes(u), -1) for u in uniq], dtype=np.int64)
    joint = uniq_joint[inverse.ravel()]
    joint[first_len >= key_width] = -1           # a longer token cannot be a joint name
    body = np.arange(n_lines) >= first
    is_data = body & ~(is_frame | is_blank | is_comment)
    unknown = np.flatnonzero(is_data & (joint < 0))
    if unknown.size:
        k = int(unknown[0])
        token = bytes(text[k]).split()[0].decode("utf-8", "replace")
        what = "keyword" if is_keyword[k] else "bone"
        raise MotionFileError(path, k + 1, f"unknown {what} {token[:40]!r} (the ASF's bones are "
                                           f"{', '.join(names[1:])})")

    # Frame numbers must count up by one.
    n_frames = frame_lines.size
    numbers = _fromstring(b" ".join(text[frame_lines].tolist()), np.int64)
    if numbers is None or numbers.size != n_frames:     # pragma: no cover (digit-only lines)
        raise MotionFileError(path, int(frame_lines[0]) + 1, "frame numbers could not be read")
    steps = np.flatnonzero(np.diff(numbers) != 1)
    if steps.size:
        k = int(frame_lines[steps[0] + 1])
        raise MotionFileError(path, k + 1, f"frame number {numbers[steps[0] + 1]} follows {numbers[steps[0]]} "
                                           "(frames must count up by one)")
    frame_of_line = np.cumsum(is_frame) - 1

    # Group the data lines by joint with one stable sort.
    data_lines = np.flatnonzero(is_data)
    data_joint = joint[data_lines]
    order = np.argsort(data_joint, kind="stable")
    sorted_lines = data_lines[order]
    bounds = np.searchsorted(data_joint[order], np.arange(len(names) + 1))
    values: list[np.ndarray] = []
    for j, name in enumerate(names):
        rows = sorted_lines[bounds[j]:bounds[j + 1]]
        n_values = len(labels[j])
        if n_values == 0:
            if rows.size:
                _check_counts(mat, length, rows, len(name.encode()), 0, name, labels[j], path)
            values.append(np.zeros((n_frames, 0)))
            continue
        _check_one_per_frame(rows, frame_of_line, frame_lines, numbers, name, path)
        values.append(_parse_rows(mat, length, rows, len(name.encode()), n_values, name, labels[j], path))
    return values, angle


_WHITESPACE = bytes.maketrans(b"\t\r\x0b\x0c", b"    ")


def _fromstring(buf: bytes, dtype) -> np.ndarray | None:
    """Space-separated numbers, or ``None`` when the text is not all numbers.

    numpy < 2.3 warns and returns the numbers read so far, newer numpy raises; either way
    the caller's count check (or ``None``) sends it to the diagnosing slow path.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        try:
            return np.fromstring(buf, dtype=dtype, sep=" ")
        except ValueError:
            return None


def _check_one_per_frame(rows: np.ndarray, frame_of_line: np.ndarray, frame_lines: np.ndarray,
                         numbers: np.ndarray, name: str, path: str) -> None:
    n_frames = frame_lines.size
    frames = frame_of_line[rows]
    if rows.size == n_frames and np.array_equal(frames, np.arange(n_frames)):
        return
    counts = np.bincount(frames, minlength=n_frames)
    twice = np.flatnonzero(counts > 1)
    missing = np.flatnonzero(counts == 0)
    if twice.size and (not missing.size or twice[0] <= missing[0]):
        f = int(twice[0])
        k = int(rows[np.flatnonzero(frames == f)[1]])
        raise MotionFileError(path, k + 1, f"bone {name!r} given twice in frame {numbers[f]}")
    f = int(missing[0])
    raise MotionFileError(path, int(frame_lines[f]) + 1,
                          f"frame {numbers[f]} has no line for bone {name!r}"
                          + (" (file ends inside the frame: truncated?)" if f == n_frames - 1 else ""))


def _check_counts(mat: np.ndarray, length: np.ndarray, rows: np.ndarray, name_len: int, n_values: int,
                  name: str, labels: tuple[str, ...], path: str) -> np.ndarray:
    """The value bytes of ``rows`` (after the name), spaces for padding; checks the token count."""
    end = max(int(length[rows].max()), name_len)
    block = mat[rows, name_len:end + 1]       # one padding column keeps the rows apart
    block[block == 0] = 32
    token = block != 32
    starts = token.copy()
    starts[:, 1:] &= ~token[:, :-1]
    counts = starts.sum(axis=1)
    bad = np.flatnonzero(counts != n_values)
    if bad.size:
        k = int(bad[0])
        dofs = " ".join(labels) if labels else "none"
        raise MotionFileError(path, int(rows[k]) + 1, f"bone {name!r} has {counts[k]} values, "
                                                      f"the ASF gives it {n_values} (dof: {dofs})")
    return block


def _parse_rows(mat: np.ndarray, length: np.ndarray, rows: np.ndarray, name_len: int, n_values: int,
                name: str, labels: tuple[str, ...], path: str) -> np.ndarray:
    """Values ``(len(rows), n_values)`` of one joint's lines, by one :func:`~workbench.io.bvh.float_tokens` call."""
    block = _check_counts(mat, length, rows, name_len, n_values, name, labels, path)
    tokens = float_tokens(block.tobytes(), rows.size * n_values)
    if tokens is not None and np.isfinite(tokens[0]).all():
        return np.ascontiguousarray(tokens[0]).reshape(rows.size, n_values)
    # Slow path, only after the fast parse failed: find the first bad value.
    for r, k in enumerate(rows):
        for v, tok in enumerate(bytes(block[r]).split()):
            try:
                val = float(tok)
            except ValueError:
                val = None
            if val is None or not np.isfinite(val):
                shown = tok[:40].decode("utf-8", "replace")
                raise MotionFileError(path, int(k) + 1, f"bone {name!r}, value {v + 1} ({labels[v]}): "
                                                        f"{shown!r} is not a finite number")
    raise MotionFileError(path, int(rows[0]) + 1, f"values of bone {name!r} could not be read")  # pragma: no cover


def _amc_to_local(values: list[np.ndarray], asf: AsfSkeleton, angle: str) -> tuple[np.ndarray, np.ndarray]:
    """Local quaternions ``(F, J, 4)`` (x, y, z, w) and translations ``(F, J, 3)``.

    A joint's rotation ``C · M · C⁻¹`` is ``M``'s fixed-axes rotations about the axes
    turned by ``C`` (conjugation turns each factor's axis), so the joints with ``k``
    rotation dofs get their quaternions from one
    :func:`~workbench.core.kinematics.fixed_axes_to_quaternions` call (``k`` = 1, 2, 3).
    """
    skeleton = asf.skeleton
    n_frames = values[0].shape[0]
    n_joints = skeleton.n_joints
    groups, trans_cols = _amc_layout(asf)
    table = values[0] if len(values) == 1 else np.concatenate(values, axis=1)    # (F, all values)
    translations = np.empty((n_frames, n_joints, 3))
    translations[:] = skeleton.offsets
    for axis, col in trans_cols:
        translations[:, 0, axis] += table[:, col]
    rotations = np.zeros((n_frames, n_joints, 4))
    rotations[..., 3] = 1.0
    scale = 0.5 if angle == "rad" else np.pi / 360.0      # half the angle, radians
    for joints, columns, axes in groups:
        rotations[:, joints] = kinematics.fixed_axes_to_quaternions(table[:, columns] * scale, axes)
    return rotations, translations


def _amc_layout(asf: AsfSkeleton) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], list[tuple[int, int]]]:
    """Where :func:`_amc_to_local` finds each joint's rotation dofs and the root translation.

    Returns ``(groups, translations)``: per number ``k`` of rotation dofs, ``(joints (n,),
    columns (n, k), axes (n, k, 3))``: the joints, the columns of their rotation dofs (in
    file order) in the value table (every joint's values side by side), and each dof's
    axis turned by the joint's ``C``; and the root's translation dofs as ``(axis, column)``.
    """
    labels = _joint_value_labels(asf)
    c = asf.axis_rotations.as_matrix()                  # (J, 3, 3)
    by_count: dict[int, tuple[list[int], list[list[int]], list[np.ndarray]]] = {}
    translations: list[tuple[int, int]] = []
    col = 0
    for j, lab in enumerate(labels):
        cols, axes = [], []
        for d in lab:
            axis = "xyz".index(d[1])
            if d[0] == "r":
                cols.append(col)
                axes.append(c[j][:, axis])
            elif j == 0:
                translations.append((axis, col))
            col += 1
        if cols:
            group = by_count.setdefault(len(cols), ([], [], []))
            group[0].append(j)
            group[1].append(cols)
            group[2].append(np.array(axes))
    groups = [(np.array(js), np.array(cols, dtype=np.int64), np.array(axes))
              for _, (js, cols, axes) in sorted(by_count.items())]
    return groups, translations


__all__ = ["AsfBone", "AsfSkeleton", "DEFAULT_FPS", "asf_for_amc", "asf_length_to_metres",
           "parse_amc", "parse_asf", "read_amc", "read_asf"]
