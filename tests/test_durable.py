"""Durable writes with injected faults: what a crash, a Ctrl-C or a power cut would leave.

``os.fsync`` and ``os.replace`` are wrapped (monkeypatched) to record, in order, which file
or folder was synced, how many bytes the file held then, and which rename happened; the
expectations are the module's contract (``workbench.durable``): the data is flushed and the
temp file fsynced before it is renamed onto the final name, the folder fsynced after the
rename, and an exception at any point leaves the old bytes under the final name and no temp
file beside it.
"""
from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import pytest

from workbench.durable import atomic_open, atomic_write_bytes, fsync_dir, sha256_file

OLD = b"old bytes, complete\n"
NEW = b"new bytes " * 1000


@pytest.fixture
def events(monkeypatch) -> list[tuple]:
    """Ordered record of fsync and replace calls: ("fsync", "file" | "dir", inode, size) and
    ("replace", src, dst)."""
    log: list[tuple] = []
    real_fsync, real_replace, real_rename = os.fsync, os.replace, os.rename

    def fsync(fd):
        st = os.fstat(fd)
        log.append(("fsync", "dir" if stat.S_ISDIR(st.st_mode) else "file", st.st_ino, st.st_size))
        return real_fsync(fd)

    def replace(src, dst, *a, **k):
        log.append(("replace", Path(src), Path(dst)))
        return real_replace(src, dst, *a, **k)

    def rename(src, dst, *a, **k):
        log.append(("replace", Path(src), Path(dst)))
        return real_rename(src, dst, *a, **k)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(os, "rename", rename)
    return log


def _leftovers(folder: Path, keep: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != keep)


def test_file_is_fsynced_full_before_the_rename_and_the_folder_after(tmp_path, events):
    target = tmp_path / "table.parquet"
    target.write_bytes(OLD)
    with atomic_open(target) as f:
        f.write(NEW)
    assert target.read_bytes() == NEW and _leftovers(tmp_path, target.name) == []
    renames = [i for i, e in enumerate(events) if e[0] == "replace"]
    assert len(renames) == 1, events
    _, src, dst = events[renames[0]]
    assert dst == target and src != target and src.parent == target.parent     # temp beside it
    file_inode, folder_inode = target.stat().st_ino, tmp_path.stat().st_ino
    # the file that ended up under the final name was fsynced before the rename, holding all its bytes
    before = [e for e in events[: renames[0]] if e[:3] == ("fsync", "file", file_inode)]
    assert before and before[-1][3] == len(NEW), events
    # its folder was fsynced after the rename (the rename itself survives a power cut)
    assert any(e[:3] == ("fsync", "dir", folder_inode) for e in events[renames[0] + 1:]), events


def test_atomic_write_bytes_and_text_mode_follow_the_same_order(tmp_path, events):
    target = tmp_path / "report.json"
    atomic_write_bytes(target, NEW)
    assert target.read_bytes() == NEW
    kinds = [(e[0], e[1] if e[0] == "fsync" else None) for e in events]
    assert kinds.index(("fsync", "file")) < kinds.index(("replace", None)) < kinds.index(("fsync", "dir"))
    events.clear()
    with atomic_open(tmp_path / "notes.txt", "w", encoding="utf-8") as f:
        f.write("grüße\n")
    assert (tmp_path / "notes.txt").read_text(encoding="utf-8") == "grüße\n"
    kinds = [(e[0], e[1] if e[0] == "fsync" else None) for e in events]
    assert kinds.index(("fsync", "file")) < kinds.index(("replace", None)) < kinds.index(("fsync", "dir"))


def test_not_durable_still_replaces_atomically_without_fsync(tmp_path, events):
    target = tmp_path / "cache.bin"
    target.write_bytes(OLD)
    with atomic_open(target, durable=False) as f:
        f.write(NEW)
        assert target.read_bytes() == OLD          # readers still see the old file
    assert target.read_bytes() == NEW
    assert [e[0] for e in events] == ["replace"]


@pytest.mark.parametrize("fault", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_an_exception_mid_write_leaves_the_old_bytes(tmp_path, events, fault):
    target = tmp_path / "segments.parquet"
    target.write_bytes(OLD)
    with pytest.raises(type(fault)):
        with atomic_open(target) as f:
            f.write(NEW[:5000])
            f.flush()
            # half written: the final name still holds the complete old file
            assert target.read_bytes() == OLD
            raise fault
    assert target.read_bytes() == OLD
    assert _leftovers(tmp_path, target.name) == []                # no temp file left behind
    assert not any(e[0] == "replace" for e in events)


def test_a_new_file_is_absent_until_complete(tmp_path):
    target = tmp_path / "new.bin"
    with pytest.raises(RuntimeError):
        with atomic_open(target) as f:
            f.write(NEW)
            assert not target.exists()
            raise RuntimeError("crash")
    assert list(tmp_path.iterdir()) == []


def test_a_failing_fsync_leaves_the_old_bytes(tmp_path, monkeypatch):
    target = tmp_path / "index.npz"
    target.write_bytes(OLD)

    def broken_fsync(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="Input/output error"):
        with atomic_open(target) as f:
            f.write(NEW)
    assert target.read_bytes() == OLD and _leftovers(tmp_path, target.name) == []


def test_fsync_dir_syncs_that_folder(tmp_path, events):
    sub = tmp_path / "gen"
    sub.mkdir()
    fsync_dir(sub)
    assert events == [("fsync", "dir", sub.stat().st_ino, events[0][3])]
    fsync_dir(tmp_path / "no such folder")                       # no-op, no error
    assert len(events) == 1


def test_sha256_file_matches_hashlib(tmp_path):
    data = os.urandom(3 * (1 << 20) + 17)                        # more than one 1 MiB block
    path = tmp_path / "blob"
    path.write_bytes(data)
    assert sha256_file(path) == hashlib.sha256(data).hexdigest()
    (tmp_path / "empty").write_bytes(b"")
    assert sha256_file(tmp_path / "empty") == hashlib.sha256(b"").hexdigest()
