"""workbench.database on the real corpus: the clips table, motions and canonical positions,
incremental rebuilds, broken files, and builds killed half-way.

The whole shared corpus (``../shared/mocap`` beside the repo) is built once per session into a
temporary folder (``corpus_build``); the other tests copy small subsets of it into their own
temporary folders (never into the repo), with a manifest restricted to those files written
beside them when a test changes file bytes.
"""
from __future__ import annotations

import copy
import csv
import functools
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from _mocap import MOCAP

import workbench as wb
from workbench.core.body import ANALYSIS_FPS, ROLE_INDEX, ROLES
from workbench.core.motion import resample_times
from workbench.database import open_database, store
from workbench.database.build import build_database
from workbench.database.store import ENTRY_SUFFIX
from workbench.errors import BuildError, DatabaseError

REPO = Path(__file__).resolve().parents[2]
MANIFEST = REPO / "data_manifest.yaml"

pytestmark = pytest.mark.realdata

CLIP_COLUMNS = ["clip_id", "source", "path", "action_class", "content", "style", "side", "subject",
                "fps", "frames", "duration_s", "joints", "skeleton", "licence"]
LABELS = ["source", "action_class", "content", "style", "side", "subject"]
# capture rates: karate files say "Frame Time: 0" (100 fps per the dataset), AMC carries none
SOURCE_FPS = {"hachaj_karate": 100.0, "cmu_style_walks": 120.0, "bandai_ds1": 30.0,
              "cmu_bfa_m21": 60.0, "cmu_asfamc": 120.0}
# one standing (walking or on-guard) clip per source
STANDING = {
    "bandai_ds1": "bandai_ds1/dataset-1_walk_normal_001",
    "cmu_asfamc": "cmu_asfamc/07_05",
    "cmu_bfa_m21": "cmu_bfa_m21/content_walk",
    "cmu_style_walks": "cmu_style_walks/neutral_1_EDIT_LOOP",
    "hachaj_karate": "hachaj_karate/sr1_age_uke_left_00",
}
# The child build reads each new file 50 ms slower than it would: a build of the corpus is
# fast enough that a signal sent after its first files could otherwise land after its last.
CHILD_CLI = ("import signal, sys, time; signal.signal(signal.SIGINT, signal.default_int_handler); "
             "import workbench.database.files as d; read = d._read_and_cache; "
             "d._read_and_cache = lambda *a, **k: (time.sleep(0.05), read(*a, **k))[1]; "
             "from workbench.cli import main; sys.exit(main(sys.argv[1:]))")


# ------------------------------------------------------------------------------ helpers

def _csv_motion_rows() -> pd.DataFrame:
    with open(MOCAP / "clips.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["format"] in ("bvh", "amc")]
    return pd.DataFrame(rows).set_index("path").sort_index()


def _corpus_files() -> list[str]:
    return sorted(_csv_motion_rows().index)


@functools.lru_cache(maxsize=1)
def _manifest_data() -> dict:
    with open(MANIFEST, encoding="utf-8") as f:
        return yaml.load(f, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy_corpus(data: Path, rels: list[str]) -> None:
    """Copy ``rels`` (and the ASF skeleton of any AMC among them) from the corpus into ``data``."""
    wanted = set(rels)
    for rel in rels:
        if rel.endswith(".amc"):
            wanted.add(f"{rel.split('/')[0]}/{Path(rel).stem.split('_')[0]}.asf")
    for rel in sorted(wanted):
        (data / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(MOCAP / rel, data / rel)


def _write_manifest(data: Path, rels: list[str], sources: dict | None = None,
                    files: dict | None = None) -> None:
    """``data/data_manifest.yaml``: the project's manifest restricted to motion files ``rels``
    (ASF and licence entries kept), each with the sha256 and size of the file now in ``data``;
    ``sources`` updates source fields, e.g. ``{"cmu_bfa_m21": {"fps_override": 30.0}}``, and
    ``files`` file entries' fields, e.g. ``{"a/b.bvh": {"style": "x"}}``."""
    raw = copy.deepcopy(_manifest_data())
    keep = set(rels)
    kept = []
    for entry in raw["files"]:
        if entry["format"] in ("bvh", "amc") and entry["path"] not in keep:
            continue
        if entry["format"] != "licence" and (data / entry["path"]).is_file():
            entry["sha256"] = _sha256(data / entry["path"])
            entry["size"] = (data / entry["path"]).stat().st_size
        entry.update((files or {}).get(entry["path"], {}))
        kept.append(entry)
    raw["files"] = kept
    for name, fields in (sources or {}).items():
        raw["sources"][name].update(fields)
    (data / "data_manifest.yaml").write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")


def _edit_first_frame_value(path: Path, new_value: str) -> None:
    """Replace the first value of the first frame line of a BVH file (the bytes change, the
    file stays valid)."""
    lines = path.read_bytes().split(b"\n")
    i = next(k for k, line in enumerate(lines) if line.strip().startswith(b"Frame Time")) + 1
    values = lines[i].split()
    values[0] = new_value.encode()
    lines[i] = b" ".join(values)
    path.write_bytes(b"\n".join(lines))


def _figure_size(positions: np.ndarray, parents: np.ndarray) -> float:
    """Largest extent of the first frame's non-root joints (file units)."""
    return float(np.ptp(positions[0, parents >= 0], axis=0).max())


def _cache_keys(db_dir: Path) -> set[str]:
    return {p.stem for p in (db_dir / "cache").glob(f"*{ENTRY_SUFFIX}")}


def _assert_same_database(db_dir: Path, clips: pd.DataFrame, canonical: np.ndarray) -> None:
    """``db_dir`` opens to exactly ``clips`` and ``canonical`` and every motion loads."""
    db = open_database(db_dir)
    pd.testing.assert_frame_equal(db.clips, clips)
    np.testing.assert_array_equal(db.canonical_all, canonical)
    for cid, frames, joints in zip(clips["clip_id"], clips["frames"], clips["joints"]):
        m = db.motion(cid)
        assert (m.n_frames, m.n_joints) == (frames, joints)
        assert np.isfinite(m.global_positions()).all()


# ---------------------------------------------------------------------- the whole corpus

# corpus_build / corpus_db: session fixtures in conftest.py (one build per test session)


def test_corpus_builds_609_clips_none_skipped(corpus_build, corpus_db):
    _, report = corpus_build
    clips = corpus_db.clips
    assert report.clips == len(clips) == 609
    assert report.skipped == [] and report.missing == []
    assert clips["path"].str.endswith(".bvh").sum() == 606
    assert clips["path"].str.endswith(".amc").sum() == 3
    assert sorted(clips["path"]) == _corpus_files()
    assert clips["clip_id"].is_unique
    assert (clips["clip_id"] + "." + clips["path"].str.rsplit(".", n=1).str[1] == clips["path"]).all()
    # identical files are parsed once: the later copy of each pair is "reused"
    first_of: dict[str, str] = {}
    expected_reused = []
    for rel in _corpus_files():
        sha = _sha256(MOCAP / rel)
        if sha in first_of:
            expected_reused.append(rel.rsplit(".", 1)[0])
        first_of.setdefault(sha, rel)
    assert len(expected_reused) == 2
    assert report.reused == expected_reused
    assert sorted(report.built + report.reused) == sorted(clips["clip_id"])
    assert report.analysis_frames == int(clips["analysis_frames"].sum()) == corpus_db.canonical_all.shape[0]
    assert corpus_db.build_report()["clips"] == 609


def test_clips_table_columns_and_dtypes(corpus_db):
    clips = corpus_db.clips
    assert list(clips.columns[:len(CLIP_COLUMNS)]) == CLIP_COLUMNS
    assert {"sha256", "analysis_frames", "analysis_start", "has_body"} <= set(clips.columns)
    for col in ("fps", "duration_s"):
        assert clips[col].dtype == np.float64, col
    for col in ("frames", "joints", "analysis_frames", "analysis_start"):
        assert clips[col].dtype == np.int64, col
    assert clips["has_body"].dtype == bool and clips["has_body"].all()
    for col in ("clip_id", "source", "path", "action_class", "content", "style", "side", "subject",
                "skeleton", "licence", "sha256"):
        assert pd.api.types.is_string_dtype(clips[col]), col
    np.testing.assert_allclose(clips["duration_s"], clips["frames"] / clips["fps"], rtol=1e-12)
    starts = np.concatenate([[0], np.cumsum(clips["analysis_frames"])[:-1]])
    np.testing.assert_array_equal(clips["analysis_start"], starts)


def test_labels_equal_clips_csv_for_every_file(corpus_db):
    expected = _csv_motion_rows()
    ours = corpus_db.clips.set_index("path").sort_index()
    assert list(ours.index) == list(expected.index)
    for col in LABELS:
        want = expected[col].replace("", np.nan)
        if col in ("action_class", "style", "side"):      # one spelling per word: lower case
            want = want.str.lower()
        got = ours[col]
        differ = ~((got == want) | (got.isna() & want.isna()))
        assert not differ.any(), f"{col}: {list(ours.index[differ])[:5]}"
    assert (ours["licence"] == expected["license"]).all()
    bvh = expected["format"] == "bvh"
    np.testing.assert_array_equal(ours.loc[bvh, "frames"], expected.loc[bvh, "frames"].astype(int))
    np.testing.assert_array_equal(ours.loc[bvh, "joints"], expected.loc[bvh, "joints"].astype(int))


def test_no_label_is_spelt_two_ways(corpus_db):
    """"Sad" (CMU BFA) and "sad" (Bandai) are one style: a filter on the clips table finds both."""
    clips = corpus_db.clips
    for col in ("action_class", "content", "style", "side", "subject"):
        values = pd.Series(clips[col].dropna().unique())
        spellings = values.groupby(values.str.lower()).nunique()
        assert (spellings == 1).all(), f"{col}: {list(spellings[spellings > 1].index)}"
    assert (clips["style"].dropna() == clips["style"].dropna().str.lower()).all()
    csv_styles = _csv_motion_rows()["style"]
    for word in ("sad", "zombie", "happy", "childish", "depressed", "sneaky"):
        in_csv = csv_styles.str.lower() == word
        assert in_csv.sum() > (csv_styles == word).sum() > 0, word     # both spellings in the sources
        assert (clips["style"] == word).sum() == in_csv.sum(), word


def test_frame_rate_of_each_source(corpus_db):
    by_source = corpus_db.clips.groupby("source")["fps"].agg(lambda s: sorted(s.unique()))
    assert by_source.to_dict() == {name: [fps] for name, fps in SOURCE_FPS.items()}


@pytest.mark.parametrize("source", sorted(STANDING))
def test_motion_matches_the_original_file(corpus_db, mocap_dir, source):
    clip_id = STANDING[source]
    row = corpus_db.clip(clip_id)
    motion = corpus_db.motion(clip_id)
    original = wb.load_motion(mocap_dir / row["path"], fps=SOURCE_FPS[source])
    assert motion.source == row["path"]
    assert motion.fps == SOURCE_FPS[source]
    assert motion.joint_names == original.joint_names
    np.testing.assert_array_equal(motion.parents, original.parents)
    got, want = motion.global_positions(), original.global_positions()
    assert got.shape == want.shape == (row["frames"], row["joints"], 3)
    size = _figure_size(want, original.parents)
    assert 1e-5 * size > 1e-4       # a real figure, not a point
    assert np.abs(got - want).max() <= 1e-5 * size


@pytest.mark.parametrize("source", sorted(STANDING))
def test_canonical_positions_are_y_up_metres(corpus_db, source):
    clip_id = STANDING[source]
    row = corpus_db.clip(clip_id)
    canon = corpus_db.canonical(clip_id)
    expected_frames = len(resample_times(int(row["frames"]), float(row["fps"]), ANALYSIS_FPS))
    assert canon.shape == (expected_frames, len(ROLES), 3) and canon.dtype == np.float32
    assert row["analysis_frames"] == expected_frames
    p = canon.astype(np.float64)
    head = p[:, ROLE_INDEX["head"]]
    ankles = p[:, [ROLE_INDEX["l_ankle"], ROLE_INDEX["r_ankle"]]]
    height = head[:, 1] - ankles[:, :, 1].min(axis=1)
    assert 1.2 <= height.mean() <= 1.9
    up = (head - ankles.mean(axis=1)).mean(axis=0)
    assert up[1] / np.linalg.norm(up) > 0.95        # the body's long axis is +Y
    assert p[:, ROLE_INDEX["root"], 1].mean() > ankles[:, :, 1].mean()


def test_identical_files_share_a_cache_entry_but_keep_their_names(corpus_db):
    clips = corpus_db.clips
    dup = clips[clips["sha256"].duplicated(keep=False)].sort_values("clip_id")
    assert len(dup) == 4
    for _, pair in dup.groupby("sha256"):
        a, b = pair["clip_id"]
        assert corpus_db.motion(a).source == pair["path"].iloc[0]
        assert corpus_db.motion(b).source == pair["path"].iloc[1]
        np.testing.assert_array_equal(corpus_db.canonical(a), corpus_db.canonical(b))


def test_unknown_clip_names_close_matches(corpus_db):
    with pytest.raises(KeyError, match=r"no clip 'cmu_asfamc/07_5'.*did you mean cmu_asfamc/07_05"):
        corpus_db.motion("cmu_asfamc/07_5")


def test_open_database_errors(tmp_path):
    with pytest.raises(DatabaseError, match="no database here"):
        open_database(tmp_path / "nothing")
    (tmp_path / "CURRENT").write_text("../elsewhere")
    with pytest.raises(DatabaseError, match="does not name a generation"):
        open_database(tmp_path)
    (tmp_path / "CURRENT").write_text("gen-000004")
    with pytest.raises(DatabaseError, match="gen-000004: generation named by CURRENT is missing"):
        open_database(tmp_path)


# ------------------------------------------------------------------- incremental rebuild

def test_second_build_reads_no_file(corpus_build, mocap_dir):
    db_dir, first = corpus_build
    before = open_database(db_dir)
    report = build_database(mocap_dir, db_dir, progress=False)
    assert report.built == [] and report.skipped == []
    assert sorted(report.reused) == sorted(before.clips["clip_id"])
    assert int(report.generation[4:]) == int(before.generation.name[4:]) + 1
    after = open_database(db_dir)
    pd.testing.assert_frame_equal(after.clips, before.clips)
    np.testing.assert_array_equal(after.canonical_all, before.canonical_all)
    # the live generation and the one it replaced are kept, nothing else
    assert sorted(p.name for p in db_dir.glob("gen-*")) == [before.generation.name, report.generation]


SUBSET = ["bandai_ds1/dataset-1_walk_normal_001.bvh", "cmu_asfamc/07_05.amc",
          "cmu_bfa_m21/content_walk.bvh", "cmu_style_walks/neutral_1_EDIT_LOOP.bvh",
          "hachaj_karate/sr1_age_uke_left_00.bvh", "hachaj_karate/sr1_age_uke_left_01.bvh"]
SUBSET_IDS = [r.rsplit(".", 1)[0] for r in SUBSET]


@pytest.fixture()
def subset(tmp_path):
    """(data folder with a copy of SUBSET and its own manifest, db folder) after one build."""
    data, db_dir = tmp_path / "data", tmp_path / "db"
    _copy_corpus(data, SUBSET)
    _write_manifest(data, SUBSET)
    report = build_database(data, db_dir, progress=False)
    assert report.built == SUBSET_IDS and report.skipped == [] and report.missing == []
    return data, db_dir


def test_changed_bytes_reread_exactly_that_file(subset):
    data, db_dir = subset
    before = open_database(db_dir)
    changed = "cmu_bfa_m21/content_walk.bvh"
    old_motion = before.motion("cmu_bfa_m21/content_walk")
    _edit_first_frame_value(data / changed, "123.5")
    os.utime(data / "cmu_style_walks/neutral_1_EDIT_LOOP.bvh")     # new mtime, same bytes
    _write_manifest(data, SUBSET)
    report = build_database(data, db_dir, progress=False)
    assert report.built == ["cmu_bfa_m21/content_walk"]
    assert report.reused == [c for c in SUBSET_IDS if c != "cmu_bfa_m21/content_walk"]
    assert report.skipped == []
    after = open_database(db_dir)
    new_motion = after.motion("cmu_bfa_m21/content_walk")
    assert new_motion.translations[0, 0, 0] == np.float32(123.5)
    np.testing.assert_array_equal(new_motion.translations[1:], old_motion.translations[1:])
    unchanged = after.clips["clip_id"] != "cmu_bfa_m21/content_walk"
    pd.testing.assert_frame_equal(after.clips[unchanged].drop(columns="analysis_start"),
                                  before.clips[unchanged].drop(columns="analysis_start"))


def test_torn_or_corrupt_cache_entries_are_parsed_again_not_trusted(subset):
    """Cache entries are not fsynced (a cache, not the database), so a power cut can leave
    one torn or zero-filled: such an entry fails its length, magic or crc check, its file is
    parsed again, and the database is the same as before. ``motion()`` of a damaged entry
    says so instead of returning garbage."""
    data, db_dir = subset
    before = open_database(db_dir)
    clips, canonical = before.clips.copy(), np.array(before.canonical_all)
    key = dict(zip(clips["clip_id"], clips["cache_key"]))
    torn, flipped, zeroed = SUBSET_IDS[:3]
    entry = {cid: db_dir / "cache" / f"{key[cid]}{ENTRY_SUFFIX}" for cid in (torn, flipped, zeroed)}
    whole = entry[torn].read_bytes()
    entry[torn].write_bytes(whole[: len(whole) - 100])
    damaged = bytearray(entry[flipped].read_bytes())
    damaged[len(damaged) * 3 // 4] ^= 0x10          # one bit inside the arrays
    entry[flipped].write_bytes(bytes(damaged))
    entry[zeroed].write_bytes(bytes(entry[zeroed].stat().st_size))
    for cid in (torn, flipped, zeroed):
        with pytest.raises(DatabaseError, match="torn or corrupt"):
            before.motion(cid)
    report = build_database(data, db_dir, progress=False)
    assert report.built == [torn, flipped, zeroed] and report.skipped == []
    assert report.reused == SUBSET_IDS[3:]
    _assert_same_database(db_dir, clips, canonical)


def _as_npz_entry(entry: Path) -> Path:
    """Rewrite an entry in the layout builds used before ``.entry`` files (an ``.npz`` of
    skeleton and meta JSON, euler, pos_joints, translations, canonical), removing it."""
    header, arrays = store._read_entry(entry)
    fields = {"skeleton": np.array(json.dumps(header["skeleton"])), "meta": np.array(json.dumps(header["meta"])),
              **arrays}
    legacy = entry.with_suffix(".npz")
    np.savez(legacy, **fields)
    entry.unlink()
    return legacy


def test_npz_entries_of_an_earlier_build_are_read_not_parsed_again(subset):
    data, db_dir = subset
    before = open_database(db_dir)
    clips, canonical = before.clips.copy(), np.array(before.canonical_all)
    old = {cid: before.motion(cid) for cid in SUBSET_IDS}
    for path in sorted((db_dir / "cache").glob(f"*{ENTRY_SUFFIX}")):
        _as_npz_entry(path)
    assert not list((db_dir / "cache").glob(f"*{ENTRY_SUFFIX}"))
    for cid in SUBSET_IDS:      # the live generation opens its motions from them
        np.testing.assert_array_equal(before.motion(cid).global_positions(), old[cid].global_positions())
    report = build_database(data, db_dir, progress=False)
    assert report.built == [] and report.reused == SUBSET_IDS
    _assert_same_database(db_dir, clips, canonical)
    # a file that changed is written in the new layout; its old entry goes with its generation
    changed = "cmu_bfa_m21/content_walk"
    _edit_first_frame_value(data / f"{changed}.bvh", "123.5")
    _write_manifest(data, SUBSET)
    assert build_database(data, db_dir, progress=False).built == [changed]
    build_database(data, db_dir, progress=False)        # the generation using the old entry is pruned
    new_key = open_database(db_dir).clip(changed)["cache_key"]
    assert (db_dir / "cache" / f"{new_key}{ENTRY_SUFFIX}").exists()
    assert not (db_dir / "cache" / f"{clips.set_index('clip_id').loc[changed, 'cache_key']}.npz").exists()


def test_changed_asf_rereads_its_amc(subset):
    data, db_dir = subset
    asf = data / "cmu_asfamc/07.asf"
    asf.write_bytes(b"# a comment line changes the bytes, not the skeleton\n" + asf.read_bytes())
    _write_manifest(data, SUBSET)
    report = build_database(data, db_dir, progress=False)
    assert report.built == ["cmu_asfamc/07_05"]
    assert len(report.reused) == len(SUBSET) - 1


def test_changed_frame_rate_override_rereads_that_source(subset):
    data, db_dir = subset
    _write_manifest(data, SUBSET, sources={"cmu_bfa_m21": {"fps_override": 30.0}})
    report = build_database(data, db_dir, progress=False)
    assert report.built == ["cmu_bfa_m21/content_walk"]
    db = open_database(db_dir)
    row = db.clip("cmu_bfa_m21/content_walk")
    assert row["fps"] == 30.0 and db.motion("cmu_bfa_m21/content_walk").fps == 30.0
    assert row["analysis_frames"] == row["frames"]          # 30 fps is the analysis rate


def test_labels_follow_the_manifest_without_rereading(subset):
    data, db_dir = subset
    _write_manifest(data, SUBSET, files={"hachaj_karate/sr1_age_uke_left_00.bvh": {"style": "relabelled"}})
    report = build_database(data, db_dir, progress=False)
    assert report.built == [] and report.reused == SUBSET_IDS
    assert open_database(db_dir).clip("hachaj_karate/sr1_age_uke_left_00")["style"] == "relabelled"


# ------------------------------------------------------------------------ broken files

def test_broken_files_are_skipped_with_their_reason(tmp_path, mocap_dir):
    data, db_dir = tmp_path / "data", tmp_path / "db"
    good = ["bandai_ds1/dataset-1_walk_normal_001.bvh", "hachaj_karate/sr1_age_uke_left_00.bvh"]
    _copy_corpus(data, good)
    walk = (mocap_dir / "cmu_bfa_m21/content_walk.bvh").read_bytes()
    bfa = data / "cmu_bfa_m21"
    bfa.mkdir()
    (bfa / "broken_truncated.bvh").write_bytes(walk[: len(walk) // 2])
    (bfa / "broken_empty.bvh").write_bytes(b"")
    (bfa / "broken_junk.bvh").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 4)
    shutil.copyfile(mocap_dir / "cmu_bfa_m21/content_walk.bvh", bfa / "broken_nan.bvh")
    _edit_first_frame_value(bfa / "broken_nan.bvh", "nan")
    # a listed file whose bytes changed (still a valid BVH) must not be used
    shutil.copyfile(mocap_dir / "cmu_bfa_m21/content_kick.bvh", bfa / "content_kick.bvh")
    _edit_first_frame_value(bfa / "content_kick.bvh", "1.5")
    amc = data / "cmu_asfamc"
    amc.mkdir()
    shutil.copyfile(mocap_dir / "cmu_asfamc/07_05.amc", amc / "lonely_01.amc")   # unlisted, no lonely.asf
    shutil.copyfile(mocap_dir / "cmu_asfamc/09_06.amc", amc / "09_06.amc")       # listed, its 09.asf absent
    # a readable file whose skeleton has no size: every OFFSET zero (features would divide by 0)
    text = (mocap_dir / "cmu_bfa_m21/content_walk.bvh").read_text()
    (bfa / "broken_pointlike.bvh").write_text(re.sub(r"OFFSET [^\n]*", "OFFSET 0 0 0", text))

    report = build_database(data, db_dir, progress=False)

    reasons = {s["file"]: s["reason"] for s in report.skipped}
    assert len(report.skipped) == len(reasons) == 8
    expected = {
        "cmu_bfa_m21/broken_truncated.bvh":
            r"broken_truncated\.bvh:\d+: frame \d+ has \d+ values, the hierarchy defines 66",
        "cmu_bfa_m21/broken_empty.bvh": r"broken_empty\.bvh: empty file",
        "cmu_bfa_m21/broken_junk.bvh": r"broken_junk\.bvh(:\d+)?: binary data",
        "cmu_bfa_m21/broken_nan.bvh": r"broken_nan\.bvh:\d+: frame 0, value 1: 'nan' is not finite",
        "cmu_bfa_m21/content_kick.bvh":
            r"^cmu_bfa_m21/content_kick\.bvh: sha256 [0-9a-f]{12}\.\.\. differs from the manifest's",
        "cmu_asfamc/lonely_01.amc": r"lonely_01\.amc: no skeleton file lonely\.asf beside the AMC",
        "cmu_asfamc/09_06.amc":
            r"^cmu_asfamc/09_06\.amc: its skeleton cmu_asfamc/09\.asf \(from the manifest\) is not in the data folder",
        "cmu_bfa_m21/broken_pointlike.bvh":
            r"^cmu_bfa_m21/broken_pointlike\.bvh: cannot compute features: humerus is 0 cm",
    }
    assert set(reasons) == set(expected)
    for file, pattern in expected.items():
        assert re.search(pattern, reasons[file]), (file, reasons[file])
    assert report.built == [g.rsplit(".", 1)[0] for g in good]
    db = open_database(db_dir)
    assert list(db.clips["path"]) == good
    present = {p.relative_to(data).as_posix() for p in data.rglob("*") if p.suffix in (".bvh", ".amc")}
    listed = {e["path"] for e in _manifest_data()["files"] if e["format"] in ("bvh", "amc")}
    assert report.missing == sorted(listed - present) and len(report.missing) == 609 - 4


def test_a_changed_asf_skeleton_skips_its_amc(tmp_path):
    data = tmp_path / "data"
    _copy_corpus(data, ["cmu_asfamc/07_05.amc", "cmu_style_walks/neutral_1_EDIT_LOOP.bvh"])
    asf = data / "cmu_asfamc/07.asf"
    asf.write_bytes(asf.read_bytes() + b"\n")
    report = build_database(data, tmp_path / "db", progress=False)
    assert [s["file"] for s in report.skipped] == ["cmu_asfamc/07_05.amc"]
    assert re.search(
        r"its skeleton cmu_asfamc/07\.asf has sha256 [0-9a-f]{12}\.\.\., which differs from the manifest's",
        report.skipped[0]["reason"],
    )
    assert report.built == ["cmu_style_walks/neutral_1_EDIT_LOOP"]


def test_nothing_readable_keeps_the_previous_generation(subset, tmp_path):
    data, db_dir = subset
    before = open_database(db_dir)
    bad = tmp_path / "bad"
    (bad / "cmu_bfa_m21").mkdir(parents=True)
    (bad / "cmu_bfa_m21/a.bvh").write_bytes(b"")
    (bad / "cmu_bfa_m21/b.bvh").write_bytes(b"HIERARCHY\n")
    with pytest.raises(
        BuildError, match=r"none of the 2 motion files .* could be read \(first: .*a\.bvh: empty file\)"
    ) as exc:
        build_database(bad, db_dir, progress=False)
    assert [s["file"] for s in exc.value.report.skipped] == ["cmu_bfa_m21/a.bvh", "cmu_bfa_m21/b.bvh"]
    (bad / "cmu_bfa_m21/a.bvh").unlink()
    (bad / "cmu_bfa_m21/b.bvh").unlink()
    with pytest.raises(FileNotFoundError, match="holds no motion files"):
        build_database(bad, db_dir, progress=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        build_database(tmp_path / "nowhere", db_dir, progress=False)
    _assert_same_database(db_dir, before.clips, np.asarray(before.canonical_all))
    assert open_database(db_dir).generation == before.generation


# ---------------------------------------------------------------- builds killed half-way

def _start_build(data: Path, db_dir: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-c", CHILD_CLI, "build", "--data", str(data), "--db", str(db_dir),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=REPO)


def _wait_until_reading(proc: subprocess.Popen, db_dir: Path, n_before: int, timeout: float = 120.0) -> None:
    """Return once the build has written 5 new cache entries (it is reading files)."""
    deadline = time.monotonic() + timeout
    while len(_cache_keys(db_dir)) < n_before + 5:
        assert proc.poll() is None, f"build ended before it could be interrupted: {proc.communicate()}"
        assert time.monotonic() < deadline, "build did not start reading files"
        time.sleep(0.01)
    assert proc.poll() is None, "build ended before it could be interrupted"


@pytest.fixture()
def kill_setup(tmp_path):
    """A 'big' data folder (every 4th corpus file) and a db holding a generation of its first 20."""
    files = _corpus_files()[::4]
    small, big, db_dir = tmp_path / "small", tmp_path / "big", tmp_path / "db"
    _copy_corpus(big, files)
    _copy_corpus(small, files[:20])
    build_database(small, db_dir, progress=False)
    return big, db_dir, files


def test_killed_and_interrupted_builds_leave_the_previous_generation(kill_setup):
    big, db_dir, files = kill_setup
    previous = open_database(db_dir)
    clips, canonical = previous.clips.copy(), np.array(previous.canonical_all)
    assert len(clips) == 20

    # SIGKILL while it reads files; meanwhile a second build into the same folder is refused
    proc = _start_build(big, db_dir)
    try:
        _wait_until_reading(proc, db_dir, len(_cache_keys(db_dir)))
        with pytest.raises(DatabaseError, match=r"another build \(pid \d+\) is writing this database"):
            build_database(big, db_dir, progress=False)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    _assert_same_database(db_dir, clips, canonical)

    # Ctrl-C: KeyboardInterrupt, the CLI says so and exits 130
    proc = _start_build(big, db_dir)
    try:
        _wait_until_reading(proc, db_dir, len(_cache_keys(db_dir)))
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert err.decode().strip().splitlines() == ["workbench: interrupted (the previous database is intact)"]
    _assert_same_database(db_dir, clips, canonical)

    # what a build killed while writing would leave: a half generation, a cache temp file
    half = db_dir / ".gen-000009.tmp4242"
    half.mkdir()
    (half / "clips.parquet").write_bytes(b"half")
    (db_dir / "cache" / ".0123abc.npz.tmp4242").write_bytes(b"half")
    cached = _cache_keys(db_dir)

    report = build_database(big, db_dir, progress=False)
    db = open_database(db_dir)
    assert report.skipped == [] and len(db.clips) == len(files)
    assert sorted(db.clips["path"]) == files
    # entries the interrupted builds wrote are reused: each file was parsed at most once
    from_cache = db.clips["cache_key"].isin(cached)
    assert sorted(report.reused) == sorted(db.clips.loc[from_cache, "clip_id"])
    assert from_cache.sum() > 20
    assert not list(db_dir.glob(".gen-*")) and not list((db_dir / "cache").glob(".*"))
    assert sorted(p.name for p in db_dir.glob("gen-*")) == [previous.generation.name, report.generation]
    assert _cache_keys(db_dir) == set(db.clips["cache_key"]) | set(clips["cache_key"])
