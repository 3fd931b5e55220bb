"""workbench.fetch: verified copies from a mirror and verified downloads (no internet)."""
from __future__ import annotations

import argparse
import errno
import functools
import hashlib
import http.server
import os
import shutil
import threading
from pathlib import Path

import pytest

import workbench.database.fetch as fetch_mod
from workbench.core.body import ROLES
from workbench.database.fetch import LICENCES_FILE, STATE_FILE, Status, add_fetch_arguments, fetch, main_fetch
from workbench.errors import FetchError
from workbench.io.manifest import load_manifest, parse_manifest

REPO = Path(__file__).resolve().parents[2]
MANIFEST = REPO / "data_manifest.yaml"
ASFAMC = ["cmu_asfamc/07.asf", "cmu_asfamc/07_05.amc", "cmu_asfamc/09.asf",
          "cmu_asfamc/09_06.amc", "cmu_asfamc/135.asf", "cmu_asfamc/135_06.amc",
          "cmu_asfamc/LICENSE-cmu_asfamc_usc.txt"]


def _tree(root: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every file under root -> (size, mtime_ns, sha256), to prove a run changed nothing."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[p.relative_to(root).as_posix()] = (st.st_size, st.st_mtime_ns,
                                                   hashlib.sha256(p.read_bytes()).digest())
    return out


def _no_stray_files(dest: Path, expected: set[str]) -> None:
    found = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
    assert found == expected | {STATE_FILE, LICENCES_FILE}
    assert not (dest / fetch_mod.STAGING_DIR).exists()


# ---------------------------------------------------------------------- from the mirror

@pytest.mark.realdata
def test_fetch_one_source_from_the_mirror_then_a_second_run_does_nothing(mocap_dir, tmp_path,
                                                                         monkeypatch):
    manifest = load_manifest(MANIFEST)
    dest = tmp_path / "data"
    report = fetch(manifest, dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    assert report.ok
    assert [r.path for r in report.results] == ASFAMC
    assert report.counts() == {Status.FETCHED: 7}
    for rel in ASFAMC:
        assert (dest / rel).read_bytes() == (mocap_dir / rel).read_bytes()
    _no_stray_files(dest, set(ASFAMC))
    licences = (dest / LICENCES_FILE).read_text(encoding="utf-8")
    assert "## cmu_asfamc:" in licences and "bandai" not in licences
    assert "- Motion files here: 3" in licences
    assert "`cmu_asfamc/LICENSE-cmu_asfamc_usc.txt`\n" in licences

    before = _tree(dest)

    def no_hashing(path):
        raise AssertionError(f"second run hashed {path}")

    monkeypatch.setattr(fetch_mod, "sha256_file", no_hashing)
    again = fetch(manifest, dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    assert again.counts() == {Status.PRESENT: 7} and again.ok
    assert _tree(dest) == before
    assert again.summary_line() == f"fetch into {dest} from {mocap_dir}: 7 already present"


@pytest.mark.realdata
def test_a_replaced_file_at_dest_is_detected_and_refetched(mocap_dir, tmp_path):
    manifest = load_manifest(MANIFEST)
    dest = tmp_path / "data"
    fetch(manifest, dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    victim = dest / "cmu_asfamc/09.asf"
    size = victim.stat().st_size
    victim.unlink()  # never write in place: the dest file may be a hard link into the mirror
    victim.write_bytes(b"x" * size)  # same size, new mtime: the cache must not trust it
    report = fetch(manifest, dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    assert {r.path: r.status for r in report.results if r.status is not Status.PRESENT} == {
        "cmu_asfamc/09.asf": Status.FETCHED}
    assert victim.read_bytes() == (mocap_dir / "cmu_asfamc/09.asf").read_bytes()


@pytest.mark.realdata
def test_corrupted_and_missing_mirror_files_are_reported_and_leave_nothing(mocap_dir, tmp_path,
                                                                           capsys):
    manifest = load_manifest(MANIFEST)
    mirror = tmp_path / "mirror"
    (mirror / "cmu_asfamc").mkdir(parents=True)
    for rel in ASFAMC:
        shutil.copyfile(mocap_dir / rel, mirror / rel)
    corrupt = mirror / "cmu_asfamc/09_06.amc"
    data = bytearray(corrupt.read_bytes())
    data[1000:1004] = bytes(b ^ 0xFF for b in data[1000:1004])  # same size, other bytes
    corrupt.write_bytes(bytes(data))
    (mirror / "cmu_asfamc/135.asf").unlink()
    dest = tmp_path / "data"

    report = fetch(manifest, dest, from_dir=mirror, source="cmu_asfamc", progress=False)
    status = {r.path: r.status for r in report.results}
    assert status == {**{p: Status.FETCHED for p in ASFAMC},
                      "cmu_asfamc/09_06.amc": Status.MISMATCH,
                      "cmu_asfamc/135.asf": Status.MISSING}
    assert not report.ok
    assert [r.path for r in report.failures] == ["cmu_asfamc/09_06.amc", "cmu_asfamc/135.asf"]
    detail = {r.path: r.detail for r in report.results}
    assert detail["cmu_asfamc/09_06.amc"].startswith(f"{corrupt} has sha256 ")
    assert detail["cmu_asfamc/135.asf"] == f"not in the mirror: {mirror / 'cmu_asfamc/135.asf'}"
    good = set(ASFAMC) - {"cmu_asfamc/09_06.amc", "cmu_asfamc/135.asf"}
    _no_stray_files(dest, good)
    assert report.summary_line() == (
        f"fetch into {dest} from {mirror}: 5 fetched, 1 checksum mismatch, 1 missing -- FAILED "
        "checksum mismatch: cmu_asfamc/09_06.amc; missing: cmu_asfamc/135.asf")

    # the CLI entry point: exit status 1 and the same single summary line
    args = add_fetch_arguments(argparse.ArgumentParser()).parse_args(
        ["--from", str(mirror), "--dest", str(dest), "--source", "cmu_asfamc", "--quiet",
         "--manifest", str(MANIFEST)])
    capsys.readouterr()
    assert main_fetch(args) == 1
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].endswith("missing: cmu_asfamc/135.asf")
    assert "5 already present" in out[0]


@pytest.mark.realdata
def test_copies_when_hard_links_fail(mocap_dir, tmp_path, monkeypatch):
    def no_link(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    monkeypatch.setattr(fetch_mod.os, "link", no_link)
    manifest = load_manifest(MANIFEST)
    dest = tmp_path / "data"
    report = fetch(manifest, dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    assert report.counts() == {Status.FETCHED: 7}
    for rel in ASFAMC:
        assert (dest / rel).stat().st_nlink == 1  # a copy, not a link
        assert (dest / rel).read_bytes() == (mocap_dir / rel).read_bytes()
    _no_stray_files(dest, set(ASFAMC))


@pytest.mark.realdata
def test_installs_across_filesystems_by_copying_through_a_temp(mocap_dir, tmp_path, monkeypatch):
    """The rename from DEST/.partial fails with EXDEV when a source folder at the destination
    is another mount: the file is copied beside its target, fsynced and renamed there."""
    def cross_device(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    monkeypatch.setattr(fetch_mod, "durable_replace", cross_device)
    dest = tmp_path / "data"
    report = fetch(load_manifest(MANIFEST), dest, from_dir=mocap_dir, source="cmu_asfamc", progress=False)
    assert report.counts() == {Status.FETCHED: 7}
    for rel in ASFAMC:
        assert (dest / rel).read_bytes() == (mocap_dir / rel).read_bytes()
    _no_stray_files(dest, set(ASFAMC))


def test_default_destination_is_data_mocap_of_the_checkout(monkeypatch):
    monkeypatch.delenv("WORKBENCH_DATA", raising=False)
    checkout = Path(__file__).resolve().parents[2]
    assert fetch_mod.default_data_dir() == checkout / "data" / "mocap"
    monkeypatch.setenv("WORKBENCH_DATA", "/somewhere/else")
    assert fetch_mod.default_data_dir() == Path("/somewhere/else")


def test_usage_errors(tmp_path):
    files = {"src/a.bvh": b"a", "src/LICENCE.txt": b"t"}
    manifest = parse_manifest(_synthetic_manifest(files, "http://127.0.0.1:9"))
    with pytest.raises(FetchError, match="unknown source 'nope' \\(known: src\\)"):
        fetch(manifest, tmp_path / "d", source="nope", progress=False)
    with pytest.raises(FetchError, match="mirror folder not found"):
        fetch(manifest, tmp_path / "d", from_dir=tmp_path / "absent", progress=False)
    args = argparse.Namespace(from_dir=None, dest=tmp_path / "d", source=None, quiet=True,
                              manifest=tmp_path / "absent.yaml")
    assert main_fetch(args) == 2


# ------------------------------------------------------------ downloads from 127.0.0.1

def _synthetic_manifest(files: dict[str, bytes], base_url: str, *, hashes=None, no_url=()) -> dict:
    hashes = hashes or {}
    roles = {role: None for role in ROLES}
    roles["root"] = "Hips"
    entries = []
    for path, data in sorted(files.items()):
        fmt = "licence" if path.endswith(".txt") else "bvh"
        entries.append({
            "path": path, "source": "src", "format": fmt,
            "url": None if path in no_url else f"{base_url}/{path}",
            "sha256": hashes.get(path, hashlib.sha256(data).hexdigest()), "size": len(data),
            "licence": "CC0"})
    return {"manifest_version": 1, "files": entries, "sources": {"src": {
        "title": "synthetic", "repository": "owner/repo", "commit": "1" * 40,
        "licence": "CC0", "licence_files": ["LICENCE.txt"], "licence_summary": "no rights reserved",
        "skeleton": "toy", "up_axis": "y", "unit": 0.01, "fps_override": None, "rest_fix": None,
        "roles": roles}}}


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # keep the test output clean
        pass


@pytest.fixture
def http_root(tmp_path, monkeypatch):
    """(served folder, base URL) of a threaded HTTP server on 127.0.0.1."""
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    root = tmp_path / "served"
    root.mkdir()
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_QuietHandler, directory=str(root)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield root, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def test_download_verifies_each_file_and_reports_each_problem(http_root, tmp_path):
    root, base = http_root
    files = {f"src/clip_{i}.bvh": os.urandom(5000 + i) for i in range(5)}
    files["src/LICENCE.txt"] = b"no rights reserved\n"
    for path, data in files.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_bytes(data)
    # clip_1 is served with other bytes than the manifest's hash; clip_2 is not served at all
    (root / "src/clip_1.bvh").write_bytes(b"y" * len(files["src/clip_1.bvh"]))
    (root / "src/clip_2.bvh").unlink()
    manifest = parse_manifest(_synthetic_manifest(files, base, no_url={"src/LICENCE.txt"}))
    dest = tmp_path / "data"

    report = fetch(manifest, dest, progress=False)
    status = {r.path: r.status for r in report.results}
    assert status == {"src/LICENCE.txt": Status.SKIPPED, "src/clip_0.bvh": Status.FETCHED,
                      "src/clip_1.bvh": Status.MISMATCH, "src/clip_2.bvh": Status.ERROR,
                      "src/clip_3.bvh": Status.FETCHED, "src/clip_4.bvh": Status.FETCHED}
    detail = {r.path: r.detail for r in report.results}
    assert "404" in detail["src/clip_2.bvh"] and base in detail["src/clip_2.bvh"]
    assert "hash" in detail["src/clip_1.bvh"].lower()
    assert detail["src/LICENCE.txt"].endswith("use --from DIR")
    for path in ("src/clip_0.bvh", "src/clip_3.bvh", "src/clip_4.bvh"):
        assert (dest / path).read_bytes() == files[path]
    _no_stray_files(dest, {"src/clip_0.bvh", "src/clip_3.bvh", "src/clip_4.bvh"})
    licences = (dest / LICENCES_FILE).read_text(encoding="utf-8")
    assert "- Licence file: `src/LICENCE.txt` (not here: it is kept only in the mirror" in licences
    assert not report.ok

    # serve the right bytes: only the two failed files are fetched again
    (root / "src/clip_1.bvh").write_bytes(files["src/clip_1.bvh"])
    (root / "src/clip_2.bvh").write_bytes(files["src/clip_2.bvh"])
    again = fetch(manifest, dest, progress=False)
    assert {r.path: r.status for r in again.results} == {
        "src/LICENCE.txt": Status.SKIPPED, "src/clip_0.bvh": Status.PRESENT,
        "src/clip_1.bvh": Status.FETCHED, "src/clip_2.bvh": Status.FETCHED,
        "src/clip_3.bvh": Status.PRESENT, "src/clip_4.bvh": Status.PRESENT}
    assert again.ok
    before = _tree(dest)
    third = fetch(manifest, dest, progress=False)
    assert third.counts() == {Status.PRESENT: 5, Status.SKIPPED: 1}
    assert _tree(dest) == before


def test_download_error_when_the_server_is_gone(tmp_path):
    files = {"src/clip.bvh": b"abc", "src/LICENCE.txt": b"t"}
    manifest = parse_manifest(_synthetic_manifest(files, "http://127.0.0.1:9",
                                                  no_url={"src/LICENCE.txt"}))  # discard port
    report = fetch(manifest, tmp_path / "data", progress=False)
    skipped, result = report.results
    assert skipped.status is Status.SKIPPED
    assert result.status is Status.ERROR and result.detail.startswith("http://127.0.0.1:9/src/clip.bvh: ")
    assert not (tmp_path / "data" / "src" / "clip.bvh").exists()
    assert not (tmp_path / "data" / fetch_mod.STAGING_DIR).exists()


def test_licence_summary_is_printed_before_fetching(http_root, tmp_path, capsys):
    root, base = http_root
    files = {"src/clip.bvh": b"motion", "src/LICENCE.txt": b"terms"}
    for path, data in files.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_bytes(data)
    manifest = parse_manifest(_synthetic_manifest(files, base))
    report = fetch(manifest, tmp_path / "data", progress=True)
    out = capsys.readouterr().out.splitlines()
    assert out[:3] == ["Licences of the data being fetched:", "  src: CC0", "      no rights reserved"]
    assert out[-1] == report.summary_line() and report.counts() == {Status.FETCHED: 2}
    assert (tmp_path / "data/src/LICENCE.txt").read_bytes() == b"terms"
