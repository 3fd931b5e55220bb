"""The ``workbench`` command end to end: data fetch, build --report, info, show, export, help,
and one-line errors.

Commands run as subprocesses of the installed console script (``workbench`` beside the
interpreter; ``python -m workbench.cli`` when the package is not installed), on a small data
folder in a temporary directory: the ``cmu_asfamc`` source fetched from ``../shared/mocap``,
two BVH files copied beside it and one empty BVH.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import workbench as wb
from workbench.cli import main

REPO = Path(__file__).resolve().parents[1]
_SCRIPT = Path(sys.executable).with_name("workbench")
WORKBENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "workbench.cli"]

ASFAMC = ["cmu_asfamc/07.asf", "cmu_asfamc/07_05.amc", "cmu_asfamc/09.asf", "cmu_asfamc/09_06.amc",
          "cmu_asfamc/135.asf", "cmu_asfamc/135_06.amc", "cmu_asfamc/LICENSE-cmu_asfamc_usc.txt"]
COPIED = ["cmu_style_walks/neutral_1_EDIT_LOOP.bvh", "hachaj_karate/sr1_age_uke_left_00.bvh"]
CLIPS = ["cmu_asfamc/07_05", "cmu_asfamc/09_06", "cmu_asfamc/135_06",
         "cmu_style_walks/neutral_1_EDIT_LOOP", "hachaj_karate/sr1_age_uke_left_00"]
MOTION_FILES_IN_MANIFEST = 609


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([*WORKBENCH, *args], capture_output=True, text=True, env=env, cwd=cwd or REPO,
                          timeout=300)


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {p.relative_to(root).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("workbench: error: ")
    assert "Traceback" not in proc.stdout + proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, mocap_dir):
    """(data folder, db folder, build subprocess, report path) after fetch + build."""
    root = tmp_path_factory.mktemp("cli")
    data, db_dir = root / "data", root / "db"
    fetched = run("data", "fetch", "--from", str(mocap_dir), "--dest", str(data), "--source", "cmu_asfamc",
                  "--quiet")
    assert fetched.returncode == 0, fetched.stderr
    for rel in COPIED:
        (data / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(mocap_dir / rel, data / rel)
    (data / "cmu_bfa_m21").mkdir()
    (data / "cmu_bfa_m21" / "broken_empty.bvh").write_bytes(b"")
    report = root / "out" / "report.json"
    built = run("build", "--data", str(data), "--db", str(db_dir), "--report", str(report))
    assert built.returncode == 0, built.stderr
    return data, db_dir, built, report


# --------------------------------------------------------------------------------- help

@pytest.mark.parametrize("argv", [[], ["data"], ["data", "fetch"], ["build"], ["info"], ["show"], ["export"]],
                         ids=lambda a: " ".join(a) or "workbench")
def test_help_of_every_command(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: workbench" + "".join(f" {a}" for a in argv))


def test_help_of_the_installed_command():
    proc = run("--help")
    assert proc.returncode == 0 and proc.stderr == ""
    for command in ("data", "build", "info", "show", "export"):
        assert re.search(rf"^\s+{command}\s", proc.stdout, re.M), command


def test_version_prints_the_package_version():
    proc = run("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"workbench {wb.__version__}\n"
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", wb.__version__)


def test_usage_error_exits_2():
    proc = run("frobnicate")
    assert proc.returncode == 2
    assert "invalid choice: 'frobnicate'" in proc.stderr


# --------------------------------------------------------------------------- data fetch

@pytest.mark.realdata
def test_fetch_one_source_then_a_second_run_does_nothing(tmp_path, mocap_dir):
    dest = tmp_path / "data"
    first = run("data", "fetch", "--from", str(mocap_dir), "--dest", str(dest), "--source", "cmu_asfamc")
    assert first.returncode == 0, first.stderr
    assert first.stdout.splitlines()[-1] == f"fetch into {dest} from {mocap_dir}: 7 fetched"
    for rel in ASFAMC:
        assert (dest / rel).read_bytes() == (mocap_dir / rel).read_bytes()
    before = _tree(dest)
    second = run("data", "fetch", "--from", str(mocap_dir), "--dest", str(dest), "--source", "cmu_asfamc")
    assert second.returncode == 0, second.stderr
    assert second.stdout.splitlines()[-1] == f"fetch into {dest} from {mocap_dir}: 7 already present"
    assert _tree(dest) == before


# -------------------------------------------------------------------------------- build

@pytest.mark.realdata
def test_build_prints_and_writes_its_report(workspace):
    data, _, built, report_path = workspace
    report = json.loads(report_path.read_text())
    assert {"built", "skipped", "seconds"} <= set(report)
    assert report["built"] == CLIPS and report["reused"] == []
    assert [s["file"] for s in report["skipped"]] == ["cmu_bfa_m21/broken_empty.bvh"]
    assert report["skipped"][0]["reason"].endswith("broken_empty.bvh: empty file")
    assert isinstance(report["seconds"], float) and report["seconds"] > 0
    assert len(report["missing"]) == MOTION_FILES_IN_MANIFEST - 5
    lines = built.stdout.splitlines()
    assert lines[0].startswith(
        "built 5 clips (5 read, 0 unchanged), 1 skipped, 604 listed files not in the data folder"
    )
    assert lines[1].startswith("  skipped cmu_bfa_m21/broken_empty.bvh: ") and lines[1].endswith("empty file")
    assert list(report["stage_seconds"]) == ["plan", "read", "cache", "tables", "merge"]
    stages = ", ".join(f"{name} {seconds:.2f} s" for name, seconds in report["stage_seconds"].items())
    assert lines[-2] == f"  time by stage: {stages}"
    assert lines[-1] == f"report: {report_path}"


@pytest.mark.realdata
def test_second_build_reads_nothing(workspace, tmp_path):
    data, db_dir, _, _ = workspace
    proc = run("build", "--data", str(data), "--db", str(db_dir), "--report", str(tmp_path / "r.json"))
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["built"] == [] and report["reused"] == CLIPS
    assert proc.stdout.startswith("built 5 clips (0 read, 5 unchanged), 1 skipped")


# --------------------------------------------------------------------------------- info

@pytest.mark.realdata
def test_info_prints_the_class_table_beside_the_thesis(workspace):
    _, db_dir, _, _ = workspace
    proc = run("info", "--db", str(db_dir))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "5 clips" in out and "3 sources" in out
    table = out.split("classes: this database beside the thesis's Table 2")[1]
    assert re.search(r"^class\s*$", table, re.M) or re.search(r"clips\s+thesis_table2", table)
    # this database's clips, then the thesis's Table 2 count (workbench/data/thesis_motion_classes.csv)
    expected = {"punch": (0, 40), "shadowbox": (0, 40), "kick": (0, 25), "walk": (2, 10), "run": (1, 10),
                "jump": (0, 18), "defense": (1, 6), "combination": (1, 22), "be_hit": (0, 18), "push": (0, 16)}
    for cls, (ours, thesis) in expected.items():
        assert re.search(rf"^{cls}\s+{ours}\s+{thesis}\s*$", table, re.M), cls
    thesis_table = wb.open_database(db_dir).class_table()
    assert len(re.findall(r"^\w+\s+\d+\s+\d+\s*$", table, re.M)) == len(thesis_table)


# --------------------------------------------------------------------------------- show

@pytest.mark.realdata
def test_show_prints_header_facts(workspace, mocap_dir):
    _, db_dir, _, _ = workspace
    proc = run("show", "--db", str(db_dir), "cmu_asfamc/07_05")
    assert proc.returncode == 0, proc.stderr
    original = wb.load_motion(mocap_dir / "cmu_asfamc/07_05.amc")
    lines = proc.stdout.splitlines()
    facts = dict(re.match(r"(\w+)\s+(.*)$", line).groups() for line in lines if not line.startswith(" "))
    assert facts["clip_id"] == "cmu_asfamc/07_05"
    assert facts["source"] == "cmu_asfamc"
    assert facts["path"] == "cmu_asfamc/07_05.amc"
    assert facts["action_class"] == "walk"
    assert facts["style"] == "-" and facts["side"] == "-"
    assert facts["subject"] == "CMU subject 07"
    n = original.n_frames
    assert facts["frames"] == f"{n} at 120 fps ({n / 120:.2f} s)"
    assert facts["joints"] == f"{original.n_joints}, {original.skeleton.n_channels} channels"
    joint_lines = [line for line in lines if line.startswith(" ")]
    assert len(joint_lines) == original.n_joints
    assert re.match(r"^\s+0 root\s+parent -\s+Xposition Yposition Zposition", joint_lines[0])


# ------------------------------------------------------------------------------- export

@pytest.mark.realdata
@pytest.mark.parametrize("clip_id", CLIPS)
def test_export_writes_a_bvh_that_reads_back(workspace, tmp_path, clip_id):
    _, db_dir, _, _ = workspace
    out = tmp_path / "clip.bvh"
    proc = run("export", "--db", str(db_dir), clip_id, str(out))
    assert proc.returncode == 0, proc.stderr
    stored = wb.open_database(db_dir).motion(clip_id)
    back = wb.load_motion(out)                 # no fps override: the export carries its rate
    assert (back.n_frames, back.n_joints, back.fps) == (stored.n_frames, stored.n_joints, stored.fps)
    assert back.joint_names == stored.joint_names
    a, b = back.global_positions(), stored.global_positions()
    assert np.abs(a - b).max() <= 1e-5 * np.ptp(b[0], axis=0).max()
    assert proc.stdout.strip() == (f"wrote {out}: {stored.n_frames} frames, {stored.n_joints} joints "
                                   f"at {stored.fps:g} fps")


# ------------------------------------------------------------------------------- errors

@pytest.mark.realdata
def test_errors_are_one_line_without_traceback(workspace, tmp_path):
    data, db_dir, _, _ = workspace
    missing_db = tmp_path / "no_db"
    line = _one_error_line(run("info", "--db", str(missing_db)))
    assert line == f"workbench: error: {missing_db}: no database here (no CURRENT file); run `workbench build`"
    line = _one_error_line(run("show", "--db", str(db_dir), "cmu_asfamc/07_5"))
    assert line.startswith(f"workbench: error: no clip 'cmu_asfamc/07_5' in {db_dir}; did you mean cmu_asfamc/07_05")
    line = _one_error_line(run("export", "--db", str(db_dir), "nope/clip", str(tmp_path / "x.bvh")))
    assert line.startswith("workbench: error: no clip 'nope/clip' in ")
    assert not (tmp_path / "x.bvh").exists()
    line = _one_error_line(run("export", "--db", str(missing_db), "cmu_asfamc/07_05", str(tmp_path / "x.bvh")))
    assert "no database here" in line
    no_folder = tmp_path / "no_such_folder"
    line = _one_error_line(run("export", "--db", str(db_dir), "cmu_asfamc/07_05", str(no_folder / "walk.bvh")))
    assert line == (f"workbench: error: folder {no_folder} does not exist (cannot write walk.bvh into it); "
                    "create it first or choose another path")
    assert not no_folder.exists()
    no_data = tmp_path / "no_data"
    line = _one_error_line(run("build", "--data", str(no_data), "--db", str(tmp_path / "db")))
    assert line == f"workbench: error: data folder {no_data} does not exist (run `workbench data fetch` first)"
    (tmp_path / "empty").mkdir()
    line = _one_error_line(run("build", "--data", str(tmp_path / "empty"), "--db", str(tmp_path / "db")))
    assert line == f"workbench: error: data folder {tmp_path / 'empty'} holds no motion files (.bvh, .amc)"
    assert not (tmp_path / "db" / "CURRENT").exists()
    line = _one_error_line(run("data", "fetch", "--from", str(no_data), "--dest", str(tmp_path / "d")))
    assert line == f"workbench: error: mirror folder not found: {no_data}"
    line = _one_error_line(run("data", "fetch", "--from", str(data), "--dest", str(tmp_path / "d"),
                               "--source", "nosuch", "--quiet"))
    assert line.startswith("workbench: error: unknown source 'nosuch' (known: bandai_ds1, ")


@pytest.mark.realdata
def test_fetch_of_a_changed_mirror_file_fails_in_one_line(tmp_path, mocap_dir):
    mirror = tmp_path / "mirror"
    shutil.copytree(mocap_dir / "cmu_asfamc", mirror / "cmu_asfamc")
    with open(mirror / "cmu_asfamc" / "07.asf", "ab") as f:
        f.write(b"\n")
    dest = tmp_path / "data"
    proc = run("data", "fetch", "--from", str(mirror), "--dest", str(dest), "--source", "cmu_asfamc", "--quiet")
    line = _one_error_line(proc)
    assert re.fullmatch(r"workbench: error: 1 file\(s\) not fetched, first cmu_asfamc/07\.asf: checksum mismatch "
                        r"\(.*07\.asf has \d+ bytes, the manifest says \d+\)", line), line
    assert "6 fetched, 1 checksum mismatch" in proc.stdout
    assert not (dest / "cmu_asfamc" / "07.asf").exists() and (dest / "cmu_asfamc" / "07_05.amc").is_file()
