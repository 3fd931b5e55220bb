"""data_manifest.yaml: generation from the shared mirror, validation, role checks."""
from __future__ import annotations

import copy
import csv
import hashlib
import importlib.util
import sys
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from workbench.core.body import ROLES
from workbench.errors import ManifestError
from workbench.io.manifest import check_roles_against, load_manifest, parse_manifest

REPO = Path(__file__).resolve().parents[2]
MANIFEST = REPO / "data_manifest.yaml"


def _tool():
    spec = importlib.util.spec_from_file_location("make_manifest", REPO / "tools" / "make_manifest.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_manifest"] = module  # dataclasses look their module up while building
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------ synthetic manifests

SHA_A = "a" * 64
SHA_B = "b" * 64


def _roles() -> dict[str, str | None]:
    names = {"root": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head"}
    for side, prefix in (("l", "Left"), ("r", "Right")):
        names.update({f"{side}_shoulder": f"{prefix}Arm", f"{side}_elbow": f"{prefix}ForeArm",
                      f"{side}_wrist": f"{prefix}Hand", f"{side}_hip": f"{prefix}UpLeg",
                      f"{side}_knee": f"{prefix}Leg", f"{side}_ankle": f"{prefix}Foot",
                      f"{side}_toes": None})
    return {role: names[role] for role in ROLES}


def _file(path: str, sha: str = SHA_A, fmt: str = "bvh", **extra) -> dict:
    entry = {"path": path, "source": "src", "format": fmt, "url": f"https://example.org/{path}",
             "sha256": sha, "size": 10, "licence": "CC0", "action_class": "walk",
             "content": "walk", "style": None, "side": None, "subject": "s1", "note": None,
             "asf": None, "unit": None}
    entry.update(extra)
    return entry


def _good() -> dict:
    return {
        "manifest_version": 1,
        "sources": {"src": {
            "title": "a test source", "repository": "owner/repo", "commit": "0" * 40,
            "homepage": "https://example.org", "licence": "CC0", "licence_files": ["LICENSE"],
            "licence_summary": "public domain", "skeleton": "test21", "up_axis": "y",
            "unit": 0.01, "fps_override": None, "rest_fix": None, "roles": _roles(),
        }},
        "files": [
            _file("src/LICENSE", fmt="licence", url=None, action_class=None, content=None,
                  subject=None),
            _file("src/a.bvh"),
            _file("src/b.bvh", SHA_B, unit=0.0254),
            _file("src/s.asf", fmt="asf"),
            _file("src/s_01.amc", fmt="amc", asf="src/s.asf"),
        ],
    }


def _error(data: dict) -> ManifestError:
    with pytest.raises(ManifestError) as info:
        parse_manifest(data, "test.yaml")
    return info.value


def test_good_synthetic_manifest_parses_into_frozen_entries():
    m = parse_manifest(_good(), "test.yaml")
    assert [f.path for f in m.files] == ["src/LICENSE", "src/a.bvh", "src/b.bvh", "src/s.asf",
                                         "src/s_01.amc"]
    assert [f.path for f in m.motion_files()] == ["src/a.bvh", "src/b.bvh", "src/s_01.amc"]
    a, b = m.entry("src/a.bvh"), m.entry("src/b.bvh")
    assert m.unit_for(a) == 0.01 and m.unit_for(b) == 0.0254
    assert m.fps_for(a, 60.0) == 60.0
    assert m.entry("src/s_01.amc").asf == "src/s.asf"
    assert a.labels == {"action_class": "walk", "content": "walk", "style": None, "side": None,
                        "subject": "s1"}
    assert tuple(m.sources["src"].roles) == ROLES
    with pytest.raises(AttributeError):
        a.sha256 = SHA_B  # frozen


def test_unknown_key_names_entry_and_field():
    data = _good()
    data["files"][1]["colour"] = "red"
    err = _error(data)
    assert isinstance(err, ValueError)
    assert str(err).startswith("test.yaml: files[1] 'src/a.bvh': colour: unknown key")
    assert (err.entry, err.field) == ("files[1] 'src/a.bvh'", "colour")

    data = _good()
    data["sources"]["src"]["upaxis"] = "y"
    assert str(_error(data)).startswith("test.yaml: source 'src': upaxis: unknown key")

    data = _good()
    data["extra"] = 1
    assert str(_error(data)).startswith("test.yaml: extra: unknown key")


def test_missing_or_malformed_sha256():
    data = _good()
    del data["files"][2]["sha256"]
    err = _error(data)
    assert str(err) == "test.yaml: files[2] 'src/b.bvh': sha256: missing required field"

    for bad in ("abc", "A" * 64, "g" * 64, None, 12):
        data = _good()
        data["files"][1]["sha256"] = bad
        err = _error(data)
        assert (err.entry, err.field) == ("files[1] 'src/a.bvh'", "sha256")
        assert "64 lowercase hex digits" in err.reason


def test_missing_required_fields_are_named():
    for key in ("size", "licence", "url", "format", "source"):
        data = _good()
        del data["files"][1][key]
        err = _error(data)
        assert (err.field, err.reason) == (key, "missing required field"), key
    data = _good()
    del data["sources"]["src"]["unit"]
    err = _error(data)
    assert (err.entry, err.field, err.reason) == ("source 'src'", "unit", "missing required field")


def test_malformed_fields():
    cases = [
        (("files", 1, "size"), -1, "size"),
        (("files", 1, "size"), "10", "size"),
        (("files", 1, "format"), "fbx", "format"),
        (("files", 1, "url"), None, "url"),  # only licence files may lack a URL
        (("files", 1, "url"), "ftp://x", "url"),
        (("files", 1, "path"), "src/../../etc/passwd", "path"),
        (("files", 1, "path"), "/src/a.bvh", "path"),
        (("files", 1, "path"), "other/a.bvh", "path"),
        (("files", 1, "source"), "nope", "source"),
        (("files", 1, "unit"), 0, "unit"),
        (("files", 4, "asf"), None, "asf"),
        (("files", 4, "asf"), "src/a.bvh", "asf"),
        (("files", 1, "asf"), "src/s.asf", "asf"),
        (("sources", "src", "up_axis"), "x", "up_axis"),
        (("sources", "src", "commit"), "abc", "commit"),
        (("sources", "src", "fps_override"), -30, "fps_override"),
        (("sources", "src", "licence_files"), ["../x"], "licence_files"),
        (("sources", "src", "licence_files"), ["MISSING.txt"], "licence_files"),
        (("sources", "src", "rest_fix"), {"euler_order": "XXY", "angles_deg": [0, 0, 0]},
         "rest_fix.euler_order"),
        (("sources", "src", "rest_fix"), {"euler_order": "XYZ", "angles_deg": [0, 0]},
         "rest_fix.angles_deg"),
        (("sources", "src", "rest_fix"), {"euler_order": "XYZ", "angles": [0, 0, 0]},
         "rest_fix.angles"),
    ]
    for (section, key, field), value, expected_field in cases:
        data = _good()
        data[section][key][field] = value
        err = _error(data)
        assert err.field == expected_field, (section, key, field, value, str(err))


def test_bad_role_names_are_rejected():
    data = _good()
    data["sources"]["src"]["roles"]["l_foot"] = "LeftFoot"
    err = _error(data)
    assert str(err).startswith("test.yaml: source 'src': roles.l_foot: not a canonical role")

    data = _good()
    del data["sources"]["src"]["roles"]["r_knee"]
    err = _error(data)
    assert (err.field, err.reason) == ("roles.r_knee", "missing (map it to null if the skeleton lacks it)")

    data = _good()
    data["sources"]["src"]["roles"]["root"] = None
    assert _error(data).field == "roles.root"


def test_role_to_a_missing_joint_names_file_source_and_role():
    spec = parse_manifest(_good()).sources["src"]
    joints = ["Hips", "Spine", "Chest", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand",
              "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot",
              "RightUpLeg", "RightLeg", "RightFoot"]
    index = check_roles_against(joints, spec, file="clip.bvh")
    assert list(index) == list(ROLES)
    assert index["root"] == 0 and index["r_ankle"] == 16 and index["l_toes"] is None
    broken = [j for j in joints if j != "LeftLeg"]
    with pytest.raises(ManifestError) as info:
        check_roles_against(broken, spec, file="clip.bvh")
    assert str(info.value).startswith(
        "clip.bvh: source 'src': roles.l_knee: joint 'LeftLeg' is not in this skeleton")


def test_duplicate_paths_are_rejected():
    data = _good()
    data["files"].append(copy.deepcopy(data["files"][1]))
    err = _error(data)
    assert str(err) == "test.yaml: files[5] 'src/a.bvh': path: duplicate path (also files[1])"


def test_load_manifest_reports_yaml_errors_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("manifest_version: 1\nsources: [\n", encoding="utf-8")
    with pytest.raises(ManifestError, match=r"bad.yaml: line \d+: not valid YAML"):
        load_manifest(bad)
    with pytest.raises(ManifestError, match="nothere.yaml: cannot read"):
        load_manifest(tmp_path / "nothere.yaml")
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(_good()), encoding="utf-8")
    assert len(load_manifest(good).files) == 5


def test_rest_fix_is_a_change_of_rest_frame_that_keeps_positions():
    """The RestFix semantics documented in the manifest, on a random 4-joint chain."""
    rng = np.random.default_rng(7)
    parents = [-1, 0, 1, 1]
    offsets = rng.normal(size=(4, 3))
    local = Rotation.from_quat(rng.normal(size=(4, 4)))
    root_pos = rng.normal(size=3)
    q = Rotation.from_euler("XYZ", [-90.0, 0.0, 0.0], degrees=True)

    def positions(offs, rots):
        glob_r, glob_p = [None] * 4, np.zeros((4, 3))
        for j, p in enumerate(parents):
            if p < 0:
                glob_r[j], glob_p[j] = rots[j], root_pos
            else:
                glob_r[j] = glob_r[p] * rots[j]
                glob_p[j] = glob_p[p] + glob_r[p].apply(offs[j])
        return glob_p

    fixed_offsets = q.apply(offsets)
    fixed = [local[0] * q.inv()] + [q * local[j] * q.inv() for j in range(1, 4)]
    np.testing.assert_allclose(positions(fixed_offsets, fixed), positions(offsets, local),
                               atol=1e-12)
    np.testing.assert_allclose(q.apply([0.0, 0.0, 1.0]), [0.0, 1.0, 0.0], atol=1e-15)  # Z-up -> Y-up


# ---------------------------------------------------------------------- the real data

def test_tool_roles_are_the_body_roles():
    assert _tool().ROLES == ROLES


@pytest.mark.realdata
def test_generation_is_deterministic_and_the_committed_manifest_is_current(mocap_dir, tmp_path):
    tool = _tool()
    first, second = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert tool.main(["--mocap", str(mocap_dir), "--out", str(first)]) == 0
    assert tool.main(["--mocap", str(mocap_dir), "--out", str(second)]) == 0
    assert first.read_bytes() == second.read_bytes()
    assert first.read_text(encoding="utf-8") == MANIFEST.read_text(encoding="utf-8"), \
        "data_manifest.yaml is stale: rerun tools/make_manifest.py"
    assert MANIFEST.read_text(encoding="utf-8").startswith(
        "# data_manifest.yaml -- GENERATED, do not edit by hand.\n"
        "# Generated by tools/make_manifest.py")


def _csv_rows(mocap_dir: Path) -> list[dict[str, str]]:
    with (mocap_dir / "clips.csv").open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.realdata
def test_manifest_lists_every_file_of_clips_csv(mocap_dir):
    m = load_manifest(MANIFEST)
    rows = _csv_rows(mocap_dir)
    assert sorted(m.sources) == ["bandai_ds1", "cmu_asfamc", "cmu_bfa_m21", "cmu_style_walks",
                                 "hachaj_karate"]
    formats = [f.format for f in m.files]
    assert (formats.count("bvh"), formats.count("amc"), formats.count("asf")) == (606, 3, 3)
    assert len(m.motion_files()) == 609
    assert {r["path"] for r in rows} == {f.path for f in m.files if f.format != "licence"}
    assert [f.path for f in m.files] == sorted(f.path for f in m.files)
    for row in rows:
        entry = m.entry(row["path"])
        assert entry.source == row["source"] and entry.format == row["format"]
        assert entry.licence == row["license"]
        for label in ("action_class", "content", "style", "side", "subject", "note"):
            assert getattr(entry, label) == (row[label] or None), (row["path"], label)
        assert entry.url == ("https://raw.githubusercontent.com/" + row["source_repo"] + "/"
                             + row["source_commit"] + "/" + quote(row["source_path"]))
    assert m.entry("hachaj_karate/sr1_age_uke_left_00.bvh").url.endswith(
        "/data/ShoriunRiu%201/age_uke_left/sample0.bvh")
    assert m.entry("cmu_asfamc/135_06.amc").asf == "cmu_asfamc/135.asf"
    for spec in m.sources.values():
        for rel in spec.licence_paths():
            assert m.entry(rel).format == "licence" and (mocap_dir / rel).is_file()
    # every file of every source folder is listed, except label configs and foot-contact notes
    on_disk = {p.relative_to(mocap_dir).as_posix() for p in mocap_dir.rglob("*")
               if p.is_file() and p.name != "clips.csv"}
    unlisted = sorted(on_disk - {f.path for f in m.files})
    assert all(p.startswith("bandai_ds1/cfg/") or p.endswith(".ann") for p in unlisted), unlisted


@pytest.mark.realdata
def test_sizes_and_a_sample_of_sha256_match_the_mirror(mocap_dir):
    m = load_manifest(MANIFEST)
    for entry in m.files:
        assert (mocap_dir / entry.path).stat().st_size == entry.size, entry.path
    sample = [f for i, f in enumerate(m.files) if i % 41 == 0 or f.format in ("asf", "licence")]
    assert len(sample) >= 20
    for entry in sample:
        digest = hashlib.sha256((mocap_dir / entry.path).read_bytes()).hexdigest()
        assert digest == entry.sha256, entry.path


@pytest.mark.realdata
def test_body_model_decisions(mocap_dir):
    m = load_manifest(MANIFEST)
    s = m.sources
    assert {n: (x.up_axis, x.unit, x.fps_override) for n, x in s.items()} == {
        "bandai_ds1": ("y", 0.01, None),
        "cmu_style_walks": ("y", 0.01, None),
        "cmu_bfa_m21": ("y", 0.01, None),
        "hachaj_karate": ("y", 0.01, 100.0),
        "cmu_asfamc": ("y", 0.0254 / 0.45, 120.0),
    }
    styles = [f for f in m.files_of("cmu_bfa_m21") if f.path.startswith("cmu_bfa_m21/style_")]
    assert len(styles) == 8 and all(m.unit_for(f) == 0.0254 / 0.45 for f in styles)
    assert m.unit_for(m.entry("cmu_bfa_m21/content_walk.bvh")) == 0.01
    karate = s["hachaj_karate"]
    assert karate.roles["l_toes"] is None and karate.roles["r_toes"] is None
    np.testing.assert_allclose(karate.rest_fix.rotation().apply([0.0, 0.0, 1.0]), [0, 1, 0], atol=1e-12)
    assert [x.rest_fix for n, x in sorted(s.items()) if n != "hachaj_karate"] == [None] * 4
    assert s["bandai_ds1"].roles["l_shoulder"] == "UpperArm_L"
    assert s["cmu_asfamc"].roles["l_knee"] == "ltibia"


def _joint_names(path: Path) -> list[str]:
    """ROOT/JOINT names of a BVH, or 'root' + bonedata names of an ASF (a tiny local parse)."""
    names = []
    if path.suffix == ".asf":
        names.append("root")
        in_bones = False
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            tokens = line.split()
            if tokens and tokens[0].startswith(":"):
                in_bones = tokens[0] == ":bonedata"
            elif in_bones and len(tokens) == 2 and tokens[0] == "name":
                names.append(tokens[1])
        return names
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        tokens = line.split()
        if tokens and tokens[0] == "MOTION":
            break
        if len(tokens) == 2 and tokens[0] in ("ROOT", "JOINT"):
            names.append(tokens[1])
    return names


@pytest.mark.realdata
def test_roles_exist_in_every_real_file(mocap_dir):
    m = load_manifest(MANIFEST)
    cache: dict[str, list[str]] = {}
    checked = 0
    for entry in m.motion_files():
        skeleton_file = entry.asf if entry.format == "amc" else entry.path
        if skeleton_file not in cache:
            cache[skeleton_file] = _joint_names(mocap_dir / skeleton_file)
        names = cache[skeleton_file]
        index = check_roles_against(names, m.sources[entry.source], file=entry.path)
        mapped = [i for i in index.values() if i is not None]
        assert len(mapped) == len(set(mapped)), entry.path  # no joint plays two roles
        assert names[index["root"]] == m.sources[entry.source].roles["root"]
        checked += 1
    assert checked == 609


def test_thesis_table_2_is_shipped_with_the_package():
    """workbench/data/thesis_motion_classes.csv is Table 2 of the thesis (226 motions)."""
    path = REPO / "workbench" / "data" / "thesis_motion_classes.csv"
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [(r["class"], int(r["motions"])) for r in csv.DictReader(fh)]
    assert rows == [("punch", 40), ("kick", 25), ("walk", 10), ("run", 10), ("jump", 18),
                    ("shadowbox", 40), ("defense", 6), ("reach", 7), ("dodge", 7), ("push", 16),
                    ("be_hit", 18), ("pull", 7), ("combination", 22)]
    assert sum(n for _, n in rows) == 226  # "Motion Number 226" (thesis 4.1)
