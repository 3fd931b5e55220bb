"""workbench.durable: the one place that fsyncs and renames. Atomic writes, batch fsyncs of
files and trees, durable renames, a missing destination folder named in the error, and a
scan that no other module fsyncs or renames on its own."""
from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

import workbench as wb
from workbench import durable

PACKAGE = Path(wb.__file__).resolve().parent


@pytest.fixture()
def fsynced(monkeypatch) -> list[str]:
    """Paths fsynced through os.fsync, in order (the real fsync still runs)."""
    seen: list[str] = []
    real = os.fsync

    def record(fd: int) -> None:
        seen.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", record)
    return seen


def test_atomic_write_text_replaces_the_file_and_syncs_file_then_folder(tmp_path, fsynced):
    target = tmp_path / "a.json"
    target.write_text("old")
    durable.atomic_write_text(target, "new\r\nline é")
    assert target.read_bytes() == "new\r\nline é".encode()          # newlines as given
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    temp = str(durable.temp_name(target))
    assert fsynced == [temp, str(tmp_path)]                         # the temp before its rename


def test_atomic_open_with_a_temp_dir_keeps_the_temp_there(tmp_path, fsynced):
    staging = tmp_path / ".partial"
    staging.mkdir()
    target = tmp_path / "state.json"
    with durable.atomic_open(target, "w", temp_dir=staging) as f:
        f.write("x")
        assert [p.name for p in staging.iterdir()] == [f".state.json.tmp{os.getpid()}"]
        assert not target.exists()
    assert target.read_text() == "x" and list(staging.iterdir()) == []
    assert set(fsynced[1:]) == {str(tmp_path), str(staging)}


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with durable.atomic_open(target) as f:
            f.write(b"half")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a.bin"]


@pytest.mark.parametrize("write", [
    lambda p: durable.atomic_write_bytes(p, b"x"),
    lambda p: durable.atomic_write_text(p, "x"),
    lambda p: wb.save_bvh(_tiny_motion(), p),
], ids=["bytes", "text", "save_bvh"])
def test_a_missing_folder_is_named_not_the_temp_file(tmp_path, write):
    folder = tmp_path / "exports" / "today"
    with pytest.raises(wb.MissingPathError) as info:
        write(folder / "walk.bvh")
    assert str(info.value) == (f"folder {folder} does not exist (cannot write walk.bvh into it); "
                               "create it first or choose another path")
    assert ".tmp" not in str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    assert list(tmp_path.iterdir()) == []


def test_fsync_files_syncs_each_file_then_each_folder_once(tmp_path, fsynced):
    (tmp_path / "a").mkdir()
    files = [tmp_path / "a" / "1", tmp_path / "a" / "2", tmp_path / "3"]
    for p in files:
        p.write_bytes(b"x")
    durable.fsync_files(files)
    assert fsynced[:3] == [str(p) for p in files]
    assert sorted(fsynced[3:]) == sorted([str(tmp_path), str(tmp_path / "a")])


def test_fsync_tree_syncs_everything_children_before_their_folder(tmp_path, fsynced):
    root = tmp_path / "gen"
    (root / "segments").mkdir(parents=True)
    for rel in ("clips.parquet", "segments/legs.parquet", "segments/arms.parquet"):
        (root / rel).write_bytes(b"x")
    durable.fsync_tree(root)
    expected = {str(root), str(root / "segments"), str(root / "clips.parquet"),
                str(root / "segments" / "legs.parquet"), str(root / "segments" / "arms.parquet")}
    assert set(fsynced) == expected and len(fsynced) == len(expected)
    order = {p: i for i, p in enumerate(fsynced)}
    for p in expected - {str(root)}:
        assert order[p] < order[str(Path(p).parent)], p


def test_durable_replace_syncs_both_folders(tmp_path, fsynced):
    (tmp_path / "staging").mkdir()
    src, dst = tmp_path / "staging" / "f.part", tmp_path / "f"
    src.write_bytes(b"x")
    durable.durable_replace(src, dst)
    assert dst.read_bytes() == b"x" and not src.exists()
    assert fsynced == [str(tmp_path), str(tmp_path / "staging")]


def _os_calls(path: Path, names: set[str]) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and isinstance(node.func.value, ast.Name) and node.func.value.id in ("os", "shutil")
                and node.func.attr in names):
            found.append((node.lineno, f"{node.func.value.id}.{node.func.attr}"))
    return sorted(found)


@pytest.mark.parametrize("path", sorted(p for p in PACKAGE.rglob("*.py") if p.name != "durable.py"),
                         ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_only_durable_fsyncs_and_renames(path):
    assert _os_calls(path, {"fsync", "fdatasync", "replace", "rename", "move"}) == []


def test_the_scan_sees_fsync_and_replace(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import os\nos.fsync(3)\nx = 'a'.replace('a', 'b')\nos.replace('a', 'b')\n")
    assert _os_calls(src, {"fsync", "replace"}) == [(2, "os.fsync"), (4, "os.replace")]


def _tiny_motion() -> wb.Motion:
    import numpy as np

    sk = wb.Skeleton(joint_names=["hips"], parents=np.array([-1]), offsets=np.zeros((1, 3)),
                     channels=[("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")])
    return wb.Motion.from_euler(sk, np.zeros((2, 1, 3)), np.zeros((2, 1, 3)), fps=30.0)
