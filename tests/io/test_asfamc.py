"""ASF/AMC reader: a synthetic chain with hand-computed positions, the CMU files with physical
checks, an independent reference FK, a BVH round trip, and bad input."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from _mocap import MOCAP
from conftest import require_data
from scipy.spatial.transform import Rotation

import workbench as wb
from workbench.io import asfamc
from workbench.io.asfamc import AsfSkeleton, asf_for_amc, asf_length_to_metres, parse_asf, read_amc, read_asf

CMU = MOCAP / "cmu_asfamc"
realdata = pytest.mark.realdata

# ----------------------------------------------------------------------------------------
# synthetic chain: root -> upper -> lower -> tip
# ----------------------------------------------------------------------------------------
CHAIN_ASF = """\
# synthetic three-bone chain
:version 1.10
:name chain
:units
  mass 1.0
  length 0.45
  angle deg
:documentation
   upper has a local frame turned 90 deg about Z;
   lower has two dofs (rx rz), tip none.
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 1 0 0
     length 2
     axis 0 0 90  XYZ
    dof rx
    limits (-180.0 180.0)
  end
  begin
     id 2
     name lower
     direction 0 1 0
     length 3
     axis 0 0 0 XYZ
    dof rx rz
    limits (-180.0 180.0)
           (-180.0 180.0)
  end
  begin
     id 3
     name tip
     direction 0 0 1
     length 1
     axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root upper
    upper lower
    lower tip
  end
"""

CHAIN_AMC = """\
#!OML:ASF chain.asf
:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 0 0 0
upper 90
lower 0 90
2
root 0 0 0 0 90 0
upper 0
lower 0 0
3
root 0 0 0 0 0 0
upper 0
lower 90 90
"""

# Worked by hand, Ry(t)(x, y, z) = (x cos t + z sin t, y, -x sin t + z cos t),
# Rz(90)(x, y, z) = (-y, x, z), Rx(90)(x, y, z) = (x, -z, y):
# frame 1: upper: C = Rz(90), M = Rx(90), so C M C^-1 turns 90 deg about C x = +Y, i.e. Ry(90);
#   lower joint = root (1,2,3) + Ry(90)(2,0,0) = (1,2,3) + (0,0,-2) = (1,2,1);
#   lower: M = Rz(90) (rx 0), global Ry(90) Rz(90); tip = lower + Ry(90)(Rz(90)(0,3,0))
#   = (1,2,1) + Ry(90)(-3,0,0) = (1,2,1) + (0,0,3) = (1,2,4); tip End Site
#   = tip + Ry(90)Rz(90)(0,0,1) = (1,2,4) + (1,0,0) = (2,2,4).
# frame 2: root rotation ry 90 (= Ry(90)), other bones at rest: lower = Ry(90)(2,0,0) = (0,0,-2);
#   tip = lower + Ry(90)(0,3,0) = (0,3,-2); End Site = tip + Ry(90)(0,0,1) = (1,3,-2).
# frame 3: lower "rx 90, rz 90" applies x first then z about fixed axes: M = Rz(90) Rx(90);
#   M(0,3,0) = Rz(90)(0,0,3) = (0,0,3), so tip = (2,0,0) + (0,0,3) = (2,0,3);
#   M(0,0,1) = Rz(90)(0,-1,0) = (1,0,0), End Site = (3,0,3).
EXPECTED_JOINTS = np.array([
    [[1, 2, 3], [1, 2, 3], [1, 2, 1], [1, 2, 4]],
    [[0, 0, 0], [0, 0, 0], [0, 0, -2], [0, 3, -2]],
    [[0, 0, 0], [0, 0, 0], [2, 0, 0], [2, 0, 3]],
], dtype=float)
EXPECTED_TIP_END = np.array([[2, 2, 4], [1, 3, -2], [3, 0, 3]], dtype=float)


def _line(text: str, fragment: str) -> int:
    """1-based number of the first line of ``text`` containing ``fragment``."""
    return next(k for k, line in enumerate(text.splitlines(), start=1) if fragment in line)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture()
def chain(tmp_path: Path) -> tuple[Path, Path]:
    return _write(tmp_path, "chain.asf", CHAIN_ASF), _write(tmp_path, "chain_01.amc", CHAIN_AMC)


def _end_site_positions(m: wb.Motion) -> dict[int, np.ndarray]:
    rot, pos = m.global_transforms()
    return {j: pos[:, j] + np.einsum("fij,j->fi", rot[:, j], e) for j, e in m.skeleton.end_sites.items()}


def test_read_asf_fields(chain):
    asf = read_asf(chain[0])
    assert asf.name == "chain" and asf.version == "1.10"
    assert (asf.mass, asf.length, asf.angle) == (1.0, 0.45, "deg")
    assert asf.root_order == ("TX", "TY", "TZ", "RX", "RY", "RZ") and asf.root_axis == "XYZ"
    assert asf.documentation.startswith("upper has a local frame")
    assert [b.name for b in asf.bones] == ["upper", "lower", "tip"]
    assert [b.id for b in asf.bones] == [1, 2, 3]
    upper, lower, tip = asf.bones
    np.testing.assert_array_equal(upper.axis_deg, [0, 0, 90])
    assert upper.axis_order == "XYZ" and upper.dof == ("rx",) and upper.length == 2.0
    assert lower.dof == ("rx", "rz") and tip.dof == ()
    np.testing.assert_array_equal(lower.limits, [[-180, 180], [-180, 180]])
    assert tip.limits.shape == (0, 2)
    assert asf.hierarchy == {"root": ("upper",), "upper": ("lower",), "lower": ("tip",)}
    assert [b.line for b in asf.bones] == [17, 26, 36]
    assert asf.units_to_metres == pytest.approx(0.0254 / 0.45, rel=1e-15)
    assert asf_length_to_metres(asf) == asf.units_to_metres


def test_chain_skeleton_layout(chain):
    s = read_asf(chain[0]).skeleton
    assert s.joint_names == ("root", "upper", "lower", "tip")
    np.testing.assert_array_equal(s.parents, [-1, 0, 1, 2])
    # each joint sits at its bone's start: offset = the parent bone's direction * length
    np.testing.assert_array_equal(s.offsets, [[0, 0, 0], [0, 0, 0], [2, 0, 0], [0, 3, 0]])
    assert list(s.end_sites) == [3]
    np.testing.assert_array_equal(s.end_sites[3], [0, 0, 1])
    assert s.channels == (
        ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),
        ("Xrotation", "Yrotation", "Zrotation"),
        ("Zrotation", "Xrotation", "Yrotation"),
        (),
    )


def test_chain_positions_exact(chain):
    m = read_amc(chain[1], asf=chain[0])
    assert m.n_frames == 3 and m.fps == 120.0 and m.source == str(chain[1])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    np.testing.assert_allclose(_end_site_positions(m)[3], EXPECTED_TIP_END, atol=1e-12)


def test_chain_default_asf_and_fps(chain):
    # chain_01.amc -> chain.asf beside it; fps overridable
    assert asf_for_amc(chain[1]) == chain[0]
    m = wb.load_motion(chain[1], fps=60.0)
    assert m.fps == 60.0
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    m2 = read_amc(chain[1], asf=read_asf(chain[0]))      # an AsfSkeleton object works too
    np.testing.assert_allclose(m2.global_positions(), EXPECTED_JOINTS, atol=1e-12)


def test_chain_radians(tmp_path, chain):
    amc = CHAIN_AMC.replace(":DEGREES", ":RADIANS").replace(" 90", f" {np.pi / 2!r}")
    m = read_amc(_write(tmp_path, "rad.amc", amc), asf=chain[0])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    asf_rad = CHAIN_ASF.replace("angle deg", "angle rad").replace("0 0 90  XYZ", f"0 0 {np.pi / 2!r} XYZ")
    asf = parse_asf(asf_rad, "rad.asf")
    np.testing.assert_allclose(asf.bone("upper").axis_deg, [0, 0, 90], atol=1e-12)
    m = read_amc(_write(tmp_path, "rad2.amc", amc.replace(":RADIANS", "")), asf=asf)
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)


def test_chain_root_position_and_orientation(tmp_path, chain):
    # position is a pre-set offset of the motion; orientation only turns the root's dof axes
    asf_text = CHAIN_ASF.replace("position 0 0 0", "position 10 0 0").replace(
        "orientation 0 0 0", "orientation 0 0 90")
    amc = "1\nroot 0 0 0 90 0 0\nupper 0\nlower 0 0\n"
    m = read_amc(_write(tmp_path, "o.amc", amc), asf=_write(tmp_path, "o.asf", asf_text))
    # root rx 90 about the C-turned x axis (+Y): Ry(90) takes upper (2,0,0) to (0,0,-2)
    np.testing.assert_allclose(m.global_positions()[0],
                               [[10, 0, 0], [10, 0, 0], [10, 0, -2], [10, 3, -2]], atol=1e-12)


def test_chain_bvh_round_trip(tmp_path, chain):
    m = read_amc(chain[1], asf=chain[0])
    wb.save_bvh(m, tmp_path / "chain.bvh")
    back = wb.load_motion(tmp_path / "chain.bvh")
    assert back.joint_names == m.joint_names and back.fps == m.fps
    np.testing.assert_allclose(back.global_positions(), EXPECTED_JOINTS, atol=1e-9)
    np.testing.assert_allclose(_end_site_positions(back)[3], EXPECTED_TIP_END, atol=1e-9)


def test_amc_comments_blank_lines_and_no_dof_bone(tmp_path, chain):
    # a no-dof bone may appear with no values; comments and blank lines are skipped
    amc = CHAIN_AMC.replace("lower 0 0\n", "lower 0 0\ntip\n# a comment\n\n")
    m = read_amc(_write(tmp_path, "c.amc", amc), asf=chain[0])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    # CRLF line ends and tabs
    amc = CHAIN_AMC.replace("\n", "\r\n").replace("lower 0 90", "lower\t0\t 90")
    m = read_amc(_write(tmp_path, "crlf.amc", amc), asf=chain[0])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    m = read_amc(chain[1], asf=_write(tmp_path, "crlf.asf", CHAIN_ASF.replace("\n", "\r\n")))
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)
    # bones in another order within a frame
    amc = CHAIN_AMC.replace("upper 90\nlower 0 90\n", "lower 0 90\nupper 90\n")
    m = read_amc(_write(tmp_path, "d.amc", amc), asf=chain[0])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)


# ----------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------
def _raises(path: Path, line: int | None, *words: str, **kw) -> None:
    with pytest.raises(wb.MotionFileError) as info:
        if path.suffix == ".asf":
            read_asf(path)
        else:
            read_amc(path, **kw)
    err = info.value
    assert err.path == str(path) and err.line == line, str(err)
    msg = str(err)
    assert msg.startswith(f"{path}:{line}:" if line else f"{path}:")
    for w in words:
        assert w in msg, msg


def test_truncated_asf(tmp_path):
    lines = CHAIN_ASF.splitlines(keepends=True)
    cut = _line(CHAIN_ASF, "length 3")            # the file ends inside the 'lower' bone block
    p = _write(tmp_path, "t.asf", "".join(lines[:cut]))
    _raises(p, cut, "file ends inside the bone block begun at line 26", "truncated")
    cut = _line(CHAIN_ASF, "upper lower")         # ... inside the hierarchy
    p = _write(tmp_path, "t2.asf", "".join(lines[:cut]))
    _raises(p, cut, "file ends inside :hierarchy (begun at line 43")


def test_asf_missing_sections_and_bad_fields(tmp_path):
    text = CHAIN_ASF
    no_bonedata = text[:text.index(":bonedata")] + text[text.index(":hierarchy"):]
    p = _write(tmp_path, "nb.asf", no_bonedata)
    _raises(p, len(no_bonedata.splitlines()), "no :bonedata section")
    cases = [
        ("length 3", "length three", ("bone lower: length", "'three' is not a number")),
        ("dof rx rz", "dof rx tz", ("bone lower", "'tz'", "not supported")),
        ("lower tip", "lower toe", (":hierarchy: unknown bone 'toe'",)),
        ("0 0 90  XYZ", "0 0 90 XYQ", ("bone upper: axis order 'XYQ' is not a permutation of XYZ",)),
        ("direction 0 1 0", "direction 0 1", ("bone lower: direction needs 3 numbers, found 2",)),
        ("    dof rx\n", "    dof rx\n    stiffness 3\n", ("unknown bone entry 'stiffness'",)),
    ]
    for k, (old, new, words) in enumerate(cases):
        bad = text.replace(old, new)
        _raises(_write(tmp_path, f"bad{k}.asf", bad), _line(bad, new.strip().splitlines()[-1]), *words)
    # a missing entry is reported at the block's 'begin'
    bad = text.replace("     direction 0 0 1\n", "")
    _raises(_write(tmp_path, "nodir.asf", bad), 36, "bone block without 'direction'")
    bad = text.replace("    upper lower\n", "")
    _raises(_write(tmp_path, "orphan.asf", bad), 26, "bone 'lower' is not connected to the root")
    bad = text.replace("    upper lower\n", "    tip lower\n")          # lower <-> tip cycle
    _raises(_write(tmp_path, "cycle.asf", bad), 26, "bone 'lower' is not connected to the root")
    bad = text.replace("    lower tip\n", "    lower tip\n    upper tip\n")
    _raises(_write(tmp_path, "twice.asf", bad), 48, "bone 'tip' already has parent 'lower' (line 47)")


def test_unknown_bone_in_amc(tmp_path, chain):
    p = _write(tmp_path, "u.amc", CHAIN_AMC.replace("upper 0\nlower 0 0\n3", "upper 0\nelbow 5\nlower 0 0\n3"))
    _raises(p, 11, "unknown bone 'elbow'", "upper, lower, tip", asf=chain[0])


def test_non_numeric_value_in_amc(tmp_path, chain):
    p = _write(tmp_path, "n.amc", CHAIN_AMC.replace("lower 0 90", "lower 0 9O"))
    _raises(p, 7, "bone 'lower', value 2 (rz)", "'9O' is not a finite number", asf=chain[0])
    p = _write(tmp_path, "n2.amc", CHAIN_AMC.replace("root 0 0 0 0 90 0", "root 0 0 nan 0 90 0"))
    _raises(p, 9, "bone 'root', value 3 (tz)", asf=chain[0])


def test_amc_wrong_counts_missing_and_repeated_bones(tmp_path, chain):
    p = _write(tmp_path, "w.amc", CHAIN_AMC.replace("upper 90", "upper 90 1"))
    _raises(p, 6, "bone 'upper' has 2 values, the ASF gives it 1 (dof: rx)", asf=chain[0])
    p = _write(tmp_path, "m.amc", CHAIN_AMC.replace("2\nroot 0 0 0 0 90 0\nupper 0\n", "2\nroot 0 0 0 0 90 0\n"))
    _raises(p, 8, "frame 2 has no line for bone 'upper'", asf=chain[0])
    p = _write(tmp_path, "r.amc", CHAIN_AMC.replace("upper 0\nlower 0 0\n", "upper 0\nupper 0\nlower 0 0\n"))
    _raises(p, 11, "bone 'upper' given twice in frame 2", asf=chain[0])
    truncated = CHAIN_AMC[: CHAIN_AMC.rindex("lower 90 90")]
    p = _write(tmp_path, "tr.amc", truncated)
    _raises(p, 12, "frame 3 has no line for bone 'lower'", "truncated", asf=chain[0])
    p = _write(tmp_path, "j.amc", CHAIN_AMC.replace("\n3\n", "\n4\n"))
    _raises(p, 12, "frame number 4 follows 2", asf=chain[0])
    p = _write(tmp_path, "h.amc", "upper 1\n" + CHAIN_AMC)
    _raises(p, 1, "bone data before the first frame number", asf=chain[0])
    p = _write(tmp_path, "e.amc", ":FULLY-SPECIFIED\n:DEGREES\n")
    _raises(p, None, "no frame numbers", asf=chain[0])


def test_amc_without_skeleton(tmp_path):
    p = _write(tmp_path, "42_01.amc", CHAIN_AMC)
    _raises(p, None, "no skeleton file 42.asf beside the AMC", "asf=")
    with pytest.raises(wb.MotionFileError, match="42_01.amc"):
        wb.load_motion(p)


def test_load_motion_takes_its_options_by_keyword(chain):
    """A new user wrote ``load_motion("x.amc", "x.asf")`` and got numpy's "ufunc 'isfinite'
    not supported": the options are keyword-only, and a path given as fps says so."""
    asf, amc = chain
    with pytest.raises(TypeError, match="1 positional argument"):
        wb.load_motion(amc, asf)
    for fps in (asf, str(asf), "chain.asf"):
        with pytest.raises(wb.WrongTypeError) as info:
            wb.load_motion(amc, fps=fps)
        assert isinstance(info.value, TypeError) and isinstance(info.value, wb.WorkbenchError)
        assert str(info.value) == (f"load_motion: fps must be a frame rate (a number), got the path "
                                   f"{str(fps)!r} (an AMC file's skeleton goes in asf=)")
    with pytest.raises(wb.WrongTypeError, match="got the path 'walk/x'$"):
        wb.load_motion(amc, fps="walk/x")
    m = wb.load_motion(amc, asf=asf, fps="60")           # a number as text is still a number
    assert m.fps == 60.0
    assert wb.load_motion(amc, asf=asf).n_frames == m.n_frames


def test_amc_fps_that_is_not_a_number(chain):
    asf, amc = chain
    for fps in ("fast", object(), 0, float("nan")):
        _raises(amc, None, f"fps must be a positive number, got {fps!r}", asf=asf, fps=fps)


# ----------------------------------------------------------------------------------------
# the regular-layout reader against the line reader
# ----------------------------------------------------------------------------------------
def _chain_asf() -> AsfSkeleton:
    return parse_asf(CHAIN_ASF, "chain.asf")


def _long_chain_amc(n_frames: int, first: int = 1) -> str:
    """CHAIN_AMC's layout over ``n_frames`` frames of random values in assorted formats."""
    rng = np.random.default_rng(n_frames)
    fmts = ["%.6g", "%.17g", "%e", "%.3f", "%d"]
    out = ["#!OML:ASF chain.asf", ":FULLY-SPECIFIED", ":DEGREES"]   # CHAIN_AMC's header
    for f in range(first, first + n_frames):
        v = rng.uniform(-400, 400, 9)
        v[rng.random(9) < 0.1] = 0.0
        s = [fmts[rng.integers(len(fmts))] % x for x in v]
        out += [str(f), "root " + " ".join(s[:6]), "upper " + s[6], "lower " + " ".join(s[7:])]
    return "\n".join(out) + "\n"


def _tip_each_frame(text: str) -> str:
    return "".join(line + ("tip\n" if line.startswith("lower") else "") for line in text.splitlines(keepends=True))


REGULAR_AMC = {
    "plain": CHAIN_AMC,
    "crlf": CHAIN_AMC.replace("\n", "\r\n"),
    "radians": CHAIN_AMC.replace(":DEGREES", ":RADIANS"),
    "no final line break": CHAIN_AMC.rstrip("\n"),
    "blank lines at the end": CHAIN_AMC + "\n \n\n",
    "no header": CHAIN_AMC[CHAIN_AMC.index("1\n"):],
    "a no-dof bone in every frame": _tip_each_frame(CHAIN_AMC),
    "another bone order, every frame": CHAIN_AMC.replace("upper 90\nlower 0 90\n", "lower 0 90\nupper 90\n")
                                                .replace("upper 0\nlower 0 0\n", "lower 0 0\nupper 0\n")
                                                .replace("upper 0\nlower 90 90\n", "lower 90 90\nupper 0\n"),
    "one frame": CHAIN_AMC[:CHAIN_AMC.index("2\n")],
    "a frame number with a zero in front": CHAIN_AMC.replace("\n2\n", "\n02\n"),
    "long, from frame 0": _long_chain_amc(3000, first=0),
    "long, CRLF": _long_chain_amc(1500).replace("\n", "\r\n"),
}


def _same_values(a: tuple[list[np.ndarray], str], b: tuple[list[np.ndarray], str]) -> None:
    assert a[1] == b[1]
    assert len(a[0]) == len(b[0])
    for x, y in zip(a[0], b[0]):
        assert x.shape == y.shape and np.array_equal(x, y)      # bit for bit


@pytest.mark.parametrize("name", list(REGULAR_AMC))
def test_regular_reader_answers_and_agrees_with_line_reader(name):
    data = REGULAR_AMC[name].encode()
    asf = _chain_asf()
    regular = asfamc._parse_amc_regular(data, asf)
    assert regular is not None, name
    _same_values(regular, asfamc._parse_amc_lines(data, asf, "x.amc"))
    assert regular[1] == ("rad" if name == "radians" else "deg")



def test_a_regular_file_never_reaches_the_line_reader(monkeypatch, chain):
    def refuse(*args):
        raise AssertionError("the line reader was called for a regular file")

    monkeypatch.setattr(asfamc, "_parse_amc_lines", refuse)
    m = read_amc(chain[1], asf=chain[0])
    np.testing.assert_allclose(m.global_positions(), EXPECTED_JOINTS, atol=1e-12)

IRREGULAR_AMC = {
    "comment between frames": CHAIN_AMC.replace("\n2\n", "\n# two\n2\n"),
    "blank line between frames": CHAIN_AMC.replace("\n2\n", "\n\n2\n"),
    "tab": CHAIN_AMC.replace("lower 0 90", "lower\t0 90"),
    "two spaces": CHAIN_AMC.replace("lower 0 90", "lower 0  90"),
    "leading space": CHAIN_AMC.replace("upper 0\n", " upper 0\n"),
    "leading space before the first frame number": CHAIN_AMC.replace("\n1\n", "\n  1\n"),
    "trailing space": CHAIN_AMC.replace("upper 0\n", "upper 0 \n"),
    "frame number with a trailing space": CHAIN_AMC.replace("\n2\n", "\n2 \n"),
    "bone order changes": CHAIN_AMC.replace("upper 0\nlower 0 0\n", "lower 0 0\nupper 0\n"),
    "a no-dof bone in one frame": CHAIN_AMC.replace("lower 0 0\n", "lower 0 0\ntip\n"),
}


@pytest.mark.parametrize("name", list(IRREGULAR_AMC))
def test_irregular_layouts_go_to_the_line_reader(name):
    """Layouts the module docstring allows but the regular reader does not take: it says
    None, and the line reader reads the same values as from the plain file."""
    asf = _chain_asf()
    data = IRREGULAR_AMC[name].encode()
    assert asfamc._parse_amc_regular(data, asf) is None, name
    plain = asfamc._parse_amc_lines(CHAIN_AMC.encode(), asf, "x.amc")
    _same_values(asfamc._parse_amc_values(data, asf, "x.amc"), plain)


# (old, new, line of the error, words of the message): each breaks one check of the regular reader
BAD_REGULAR_AMC = [
    ("upper 0\nlower 0 0", "uppex 0\nlower 0 0", 10, ("unknown bone 'uppex'",)),       # same length
    ("upper 0\nlower 0 0", "upper 0\nlowe 0 0", 11, ("unknown bone 'lowe'",)),
    ("upper 0\nlower 0 0", "upper 0 lower\n0 0", 11, ("unknown bone '0'",)),          # same tokens
    ("lower 0 90", "lower 0\x0190", 7, ("bone 'lower' has 1 values",)),                  # control byte
    ("\n2\n", "\n+2\n", 8, ("unknown bone '+2'",)),                                       # cast reads 2
    ("\n3\n", "\n3e0\n", 12, ("unknown bone '3e0'",)),
    ("\n3\n", "\n4\n", 12, ("frame number", "(frames must count up by one)")),
    ("upper 90", "upper " + "0" * 5000 + "90", 6, ("line longer than 4096 bytes",)),
    ("lower 90 90", "lower 90 inf", 15, ("bone 'lower', value 2 (rz)", "'inf' is not a finite number")),
    ("lower 90 90", "lower 90 1e999", 15, ("'1e999' is not a finite number",)),
    ("lower 90 90", "lower 90 0x5", 15, ("'0x5' is not a finite number",)),
    ("lower 0 90\n2\n", "lower 0 90\r2\n", 11, ("frame number", "(frames must count up by one)")),  # a bare CR
    ("lower 90 90\n", "lower 90 90\n\x01\n", 16, ("unknown bone",)),                   # after the last frame
    ("lower 90 90\n", "lower 90 90\n" + " " * 5000 + "\n", 16, ("line longer than 4096 bytes",)),
    ("\n1\n", "\n" + " " * 5000 + "1\n", 4, ("line longer than 4096 bytes",)),
    (":DEGREES\n", ":DEGREES\nupper 5\n", 4, ("bone data before the first frame number",)),
]


@pytest.mark.parametrize("case", BAD_REGULAR_AMC, ids=[c[1][:20] for c in BAD_REGULAR_AMC])
def test_bad_amc_regular_reader_declines_and_the_error_names_the_line(tmp_path, chain, case):
    old, new, line, words = case
    assert old in CHAIN_AMC
    text = CHAIN_AMC.replace(old, new, 1)
    assert asfamc._parse_amc_regular(text.encode(), _chain_asf()) is None
    p = tmp_path / "bad.amc"
    p.write_bytes(text.encode())
    _raises(p, line, *words, asf=chain[0])
    # the same error in a long file, after 1997 good frames (4 lines each)
    if not old.startswith(":"):                   # an error among the frames, not in the header
        frames = text.split("\n", 3)[-1]            # CHAIN_AMC's frames, after its 3 header lines
        renumbered = "".join(f"{t[:len(t) - len(t.lstrip())]}{int(t) + 1997}\n" if t.strip().isdigit() else t
                             for t in frames.splitlines(keepends=True))
        text, line = _long_chain_amc(1997) + renumbered, line + 4 * 1997
    else:
        text = _long_chain_amc(1997).replace(old, new, 1)
    assert asfamc._parse_amc_regular(text.encode(), _chain_asf()) is None
    p.write_bytes(text.encode())
    _raises(p, line, *words, asf=chain[0])


# ----------------------------------------------------------------------------------------
# the CMU files
# ----------------------------------------------------------------------------------------
CMU_CLIPS = ["07_05", "09_06", "135_06"]
EXTREMITIES = ("hand", "finger", "thumb", "toes", "wrist")


@pytest.fixture(scope="module")
def cmu() -> dict[str, tuple[wb.Motion, AsfSkeleton]]:
    require_data()
    out = {}
    for stem in CMU_CLIPS:
        asf = read_asf(CMU / f"{stem.split('_')[0]}.asf")
        out[stem] = (wb.load_motion(CMU / f"{stem}.amc"), asf)
    return out


def _metres(m: wb.Motion, asf: AsfSkeleton) -> np.ndarray:
    return m.global_positions() * asf.units_to_metres


@realdata
def test_cmu_read(cmu):
    frames = {"07_05": 517, "09_06": 141, "135_06": 3261}
    for stem, (m, asf) in cmu.items():
        assert m.n_frames == frames[stem] and m.fps == 120.0
        assert m.joint_names[0] == "root" and len(m.joint_names) == 31
        assert asf.length == 0.45 and asf.units_to_metres == pytest.approx(0.056444444444, rel=1e-9)
        assert np.isfinite(m.rotations).all()
        # the hip joints have no dof: identity rotation on every frame
        for bone in ("lhipjoint", "rhipjoint"):
            np.testing.assert_allclose(np.abs(m.rotations[:, m.skeleton.index(bone), 3]), 1.0, atol=1e-15)


@realdata
def test_cmu_figure_size_and_ground(cmu):
    for stem, (m, asf) in cmu.items():
        s = m.skeleton
        rest = np.zeros((s.n_joints, 3))
        for j in range(1, s.n_joints):
            rest[j] = rest[s.parents[j]] + s.offsets[j]
        ends = np.array([rest[j] + e for j, e in s.end_sites.items()])
        y = np.concatenate([rest[:, 1], ends[:, 1]])
        # joint-centre height of the T-pose (ball of foot/toe tip to head top): 1.51-1.59 m
        assert 1.45 < (y.max() - y.min()) * asf.units_to_metres < 1.9, stem
        low = _metres(m, asf)[..., 1].min(axis=1)        # lowest joint per frame, metres
        assert -0.06 < low.min() and low.max() < 0.15, stem
        assert np.percentile(low, 95) - np.percentile(low, 5) < 0.1, stem


@realdata
def test_cmu_bone_lengths_constant(cmu):
    for stem, (m, asf) in cmu.items():
        p = m.global_positions()
        s = m.skeleton
        for j in range(1, s.n_joints):
            parent = s.parents[j]
            length = 0.0 if parent == 0 else asf.bone(s.joint_names[parent]).length
            d = np.linalg.norm(p[:, j] - p[:, parent], axis=1)
            np.testing.assert_allclose(d, length, atol=1e-9, err_msg=f"{stem} {s.joint_names[j]}")


@realdata
def test_cmu_walk_alternates_and_progresses(cmu):
    for stem, min_switches in (("07_05", 4), ("09_06", 2)):
        m, asf = cmu[stem]
        p = _metres(m, asf)
        root = p[:, 0, [0, 2]]
        travel = root[-1] - root[0]
        path_len = np.linalg.norm(np.diff(root, axis=0), axis=1).sum()
        assert np.linalg.norm(travel) > 2.0, stem                   # metres along the floor
        assert np.linalg.norm(travel) / path_len > 0.95, stem      # one straight direction
        forward = travel / np.linalg.norm(travel)
        n = m.joint_names
        lead = (p[:, n.index("lfoot"), [0, 2]] - p[:, n.index("rfoot"), [0, 2]]) @ forward
        switches = np.count_nonzero(np.diff(np.sign(lead[np.abs(lead) > 0.1])))
        assert switches >= min_switches, (stem, switches)
        assert lead.max() > 0.3 and lead.min() < -0.3, stem        # each foot well ahead in turn


@realdata
def test_cmu_knee_hinge_matches_dof(cmu):
    # ltibia: axis 0 0 20, dof rx. With the local rotation C M C^-1 the knee turns about
    # C x = (cos 20, sin 20, 0), perpendicular to thigh and shin, so their angle is |rx|.
    for stem, (m, _asf) in cmu.items():
        p = m.global_positions()
        n = m.joint_names
        for side in "lr":
            thigh = p[:, n.index(f"{side}tibia")] - p[:, n.index(f"{side}femur")]
            shin = p[:, n.index(f"{side}foot")] - p[:, n.index(f"{side}tibia")]
            cos = np.sum(thigh * shin, axis=1) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(shin, axis=1)
            angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            rx = _amc_column(CMU / f"{stem}.amc", f"{side}tibia")[:, 0]
            np.testing.assert_allclose(angle, np.abs(rx), atol=1e-5, err_msg=f"{stem} {side} knee")


@functools.cache
def _amc_rows(path: Path) -> tuple[dict[str, list[float]], ...]:
    """Each frame's values per bone, read line by line (the test's own reference parser)."""
    frames: list[dict[str, list[float]]] = []
    for line in path.read_text().splitlines():
        toks = line.split()
        if not toks or toks[0][0] in "#:":
            continue
        if toks[0].isdigit() and len(toks) == 1:
            frames.append({})
        else:
            frames[-1][toks[0]] = [float(v) for v in toks[1:]]
    return tuple(frames)


def _amc_column(path: Path, bone: str) -> np.ndarray:
    """A bone's AMC values ``(F, n_dof)`` from :func:`_amc_rows`."""
    return np.array([f[bone] for f in _amc_rows(path)])


@realdata
def test_cmu_no_flips(cmu):
    for stem, (m, asf) in cmu.items():
        # The conversion adds no jump of its own: between consecutive frames a joint turns at
        # most by the sum of its dof changes (conjugation by C keeps angles).
        labels = [tuple(t.lower() for t in asf.root_order)] + [b.dof for b in asf.joint_bones[1:]]
        for j, name in enumerate(m.joint_names):
            rot = [k for k, d in enumerate(labels[j]) if d[0] == "r"]
            if not rot:
                continue
            raw = _amc_column(CMU / f"{stem}.amc", name)[:, rot]
            bound = np.abs(np.diff(raw, axis=0)).sum(axis=1)
            q = Rotation.from_quat(m.rotations[:, j])
            step = np.degrees((q[1:].inv() * q[:-1]).magnitude())
            assert np.all(step <= bound + 1e-6), (stem, name)
    for stem in ("07_05", "09_06"):
        # and the body (hands, fingers, toes aside) turns less than 25 deg per 1/120 s
        m, _ = cmu[stem]
        body = [j for j, n in enumerate(m.joint_names) if not any(e in n for e in EXTREMITIES)]
        g = m.global_rotations()[:, body]
        a = Rotation.from_quat(g[1:].reshape(-1, 4))
        b = Rotation.from_quat(g[:-1].reshape(-1, 4))
        assert np.degrees((a.inv() * b).magnitude()).max() < 25, stem


@realdata
def test_cmu_matches_reference_fk(cmu):
    """Positions against a per-frame FK written the ASF way: bone-local frames chained by
    C_parent^-1 C_bone M_bone, each bone's vector in its own local frame (C^-1 direction)."""
    for stem, (m, asf) in cmu.items():
        p = m.global_positions()
        frames = np.linspace(0, m.n_frames - 1, 6).astype(int)
        bones = {b.name: b for b in asf.bones}
        parent = {c: par for par, cs in asf.hierarchy.items() for c in cs}
        root_rows = _amc_rows(CMU / f"{stem}.amc")
        for f in frames:
            values = root_rows[f]
            frame_rot: dict[str, np.ndarray] = {}
            start: dict[str, np.ndarray] = {}
            end: dict[str, np.ndarray] = {}
            c_root = _fixed(asf.root_axis, asf.root_orientation_deg)
            t = np.array([values["root"][asf.root_order.index(a)] for a in ("TX", "TY", "TZ")])
            m_root = np.eye(3)
            for k, tok in enumerate(asf.root_order):
                if tok[0] == "R":
                    m_root = _axis(tok[1], values["root"][k]) @ m_root
            frame_rot["root"], end["root"] = c_root @ m_root, asf.root_position + t
            c_of = {"root": c_root}
            for name in m.joint_names[1:]:
                b = bones[name]
                c = _fixed(b.axis_order, b.axis_deg)
                c_of[name] = c
                mm = np.eye(3)
                for k, d in enumerate(b.dof):
                    mm = _axis(d[1].upper(), values[name][k]) @ mm
                par = parent[name]
                frame_rot[name] = frame_rot[par] @ c_of[par].T @ c @ mm
                start[name] = end[par]
                end[name] = start[name] + frame_rot[name] @ (c.T @ (b.direction * b.length))
            for j, name in enumerate(m.joint_names):
                expect = end["root"] if name == "root" else start[name]
                np.testing.assert_allclose(p[f, j], expect, atol=1e-9, err_msg=f"{stem} frame {f} {name}")


def _fixed(order: str, xyz_deg) -> np.ndarray:
    out = np.eye(3)
    for a in order:
        out = _axis(a, xyz_deg["XYZ".index(a)]) @ out
    return out


def _axis(a: str, deg: float) -> np.ndarray:
    return Rotation.from_rotvec(np.radians(deg) * np.eye(3)["XYZ".index(a.upper())]).as_matrix()


@realdata
@pytest.mark.parametrize("stem", CMU_CLIPS)
def test_cmu_bvh_round_trip(tmp_path, cmu, stem):
    m, _ = cmu[stem]
    out = tmp_path / f"{stem}.bvh"
    wb.save_bvh(m, out)
    back = wb.load_motion(out)
    assert back.joint_names == m.joint_names and back.n_frames == m.n_frames and back.fps == 120.0
    assert set(back.skeleton.end_sites) == set(m.skeleton.end_sites)
    np.testing.assert_allclose(back.global_positions(), m.global_positions(), atol=1e-6, rtol=0)
    ends, ends_back = _end_site_positions(m), _end_site_positions(back)
    for j in ends:
        np.testing.assert_allclose(ends_back[j], ends[j], atol=1e-6, rtol=0)


@realdata
@pytest.mark.parametrize("stem", CMU_CLIPS)
def test_regular_reader_on_cmu(stem):
    data = (CMU / f"{stem}.amc").read_bytes()
    asf = read_asf(CMU / f"{stem.split('_')[0]}.asf")
    regular = asfamc._parse_amc_regular(data, asf)
    assert regular is not None
    _same_values(regular, asfamc._parse_amc_lines(data, asf, stem))
