"""Partitioned builds: the pieces merge into the generation a single pass makes; Dask builds
the same database as an in-process build; a failed task costs one file, with its reason."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _mocap import MOCAP, REPO, linked_subset, motion_paths

from workbench.database import open_database
from workbench.database.build import BUILD_STAGES, build_database
from workbench.errors import TableError
from workbench.features.registry import DEFAULT_REGISTRY
from workbench.retrieval.index import InvertedIndex
from workbench.retrieval.segments import encode_vectors
from workbench.retrieval.tables import build_retrieval_tables

INDEX_ARRAYS = ("clip_ids", "clip_offsets", "seg_code", "list_codes", "list_offsets", "list_positions")


def _same_index(a: InvertedIndex, b: InvertedIndex) -> None:
    assert (a.feature_set, a.feature_names) == (b.feature_set, b.feature_names)
    for name in INDEX_ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _sets(db) -> list[str]:
    return list(json.loads((db.generation / "retrieval.json").read_text())["sets"])


def _assert_same_database(a, b) -> None:
    """Same clips table, canonical positions, segments and indexes of every set."""
    pd.testing.assert_frame_equal(a.clips, b.clips)
    np.testing.assert_array_equal(np.asarray(a.canonical_all), np.asarray(b.canonical_all))
    assert _sets(a) == _sets(b)
    for s in _sets(a):
        pd.testing.assert_frame_equal(a.segments(s), b.segments(s), obj=f"segments {s}")
        _same_index(a.index(s), b.index(s))


def _subset(tmp_path: Path, paths: list[str]) -> Path:
    """``tmp_path/data``: symlinks to ``paths`` of the shared corpus (:func:`_mocap.linked_subset`)."""
    return linked_subset(tmp_path / "data", paths)


# ------------------------------------------------------------------------------ index pieces
def _random_segments(rng: np.random.Generator, clips: list[str], card: list[int]) -> pd.DataFrame:
    rows = []
    for c in clips:
        for k in range(int(rng.integers(0, 6))):          # some clips have no segment
            vec = [int(rng.integers(0, v)) for v in card]
            rows.append({"clip_id": c, "seg_no": k, **{f"f{j}": x for j, x in enumerate(vec)}})
    seg = pd.DataFrame(rows, columns=["clip_id", "seg_no"] + [f"f{j}" for j in range(len(card))])
    seg["code"] = encode_vectors(seg[[f"f{j}" for j in range(len(card))]].to_numpy(), card)
    return seg


def test_concatenated_pieces_equal_the_index_of_all_segments() -> None:
    rng = np.random.default_rng(3)
    card = [2, 3, 2]
    clips = [f"c{i:03d}" for i in range(40)]
    seg = _random_segments(rng, clips, card)
    whole = InvertedIndex.from_segments(seg, card, "s", ["f0", "f1", "f2"], clip_ids=sorted(clips))
    shuffled = list(rng.permutation(clips))                       # pieces in another clip order
    parts = [shuffled[:7], shuffled[7:8], shuffled[8:30], shuffled[30:]]
    pieces = [InvertedIndex.from_segments(seg[seg["clip_id"].isin(p)], card, "s", ["f0", "f1", "f2"], clip_ids=p)
              for p in parts]
    _same_index(InvertedIndex.concatenate(pieces, clip_ids=sorted(clips)), whole)
    # without clip_ids: the pieces' order, as from_segments in that order
    in_order = InvertedIndex.from_segments(seg, card, "s", ["f0", "f1", "f2"], clip_ids=shuffled)
    _same_index(InvertedIndex.concatenate(pieces), in_order)


def test_concatenate_refuses_pieces_of_other_sets_or_a_wrong_clip_order() -> None:
    rng = np.random.default_rng(4)
    seg = _random_segments(rng, ["a", "b"], [2, 2])
    a = InvertedIndex.from_segments(seg[seg["clip_id"] == "a"], [2, 2], "s", ["f0", "f1"], clip_ids=["a"])
    b = InvertedIndex.from_segments(seg[seg["clip_id"] == "b"], [2, 2], "t", ["f0", "f1"], clip_ids=["b"])
    with pytest.raises(TableError, match="feature set"):
        InvertedIndex.concatenate([a, b])
    b2 = InvertedIndex.from_segments(seg[seg["clip_id"] == "b"], [2, 2], "s", ["f0", "f1"], clip_ids=["b"])
    with pytest.raises(TableError, match="clip_ids"):
        InvertedIndex.concatenate([a, b2], clip_ids=["a", "x"])


# ------------------------------------------------------------------------------ real data
@pytest.mark.realdata
def test_merged_generation_equals_one_pass_over_all_clips(corpus_db, tmp_path) -> None:
    """The corpus build (several partitions, merged) against build_retrieval_tables over
    every clip at once, as builds made it before partitions."""
    report = corpus_db.build_report()
    assert report["partitions"] >= 4, report["partitions"]
    one_pass = tmp_path / "gen"
    build_retrieval_tables(one_pass, corpus_db.clips, np.asarray(corpus_db.canonical_all), corpus_db.analysis_fps,
                           cache_dir=None)
    for s in _sets(corpus_db):
        pd.testing.assert_frame_equal(corpus_db.segments(s), pd.read_parquet(one_pass / "segments" / f"{s}.parquet"),
                                      obj=f"segments {s}")
        _same_index(corpus_db.index(s), InvertedIndex.load(one_pass / "index" / f"{s}.npz"))
    merged = json.loads((corpus_db.generation / "retrieval.json").read_text())
    single = json.loads((one_pass / "retrieval.json").read_text())
    assert merged["frames"] == single["frames"] == corpus_db.canonical_all.shape[0]
    counts = {k: v["segments"] for k, v in single["sets"].items()}
    assert {k: v["segments"] for k, v in merged["sets"].items()} == counts


@pytest.mark.realdata
def test_local_cluster_build_equals_in_process_build(corpus_db, corpus_build, tmp_path) -> None:
    """The acceptance test: the shared corpus built on a LocalCluster of 2 workers has exactly
    the clips, segments and hits of the in-process build."""
    db_dir = tmp_path / "db"
    report = build_database(MOCAP, db_dir, progress=False, scheduler="local:2")
    assert report.scheduler == "local:2" and report.partitions == corpus_build[1].partitions >= 4
    assert report.skipped == corpus_build[1].skipped and report.clips == corpus_build[1].clips == 609
    # the tasks' stage times come back from the workers (summed there, so not bounded by seconds)
    assert list(report.stage_seconds) == list(BUILD_STAGES) and min(report.stage_seconds.values()) >= 0
    assert report.stage_seconds["read"] > 0 and report.stage_seconds["tables"] > 0
    dask_db = open_database(db_dir)
    _assert_same_database(corpus_db, dask_db)
    walk = corpus_db.query_from_clip("bandai_ds1/dataset-1_walk_normal_001", "legs", 3, 51)
    punch = corpus_db.query_from_clip("bandai_ds1/dataset-1_punch_normal_001", "arms")
    for q, expected in ((walk, 568), (punch, None)):
        ours, theirs = corpus_db.search(q), dask_db.search(q)
        pd.testing.assert_frame_equal(ours, theirs)
        others = dask_db.search(q, exclude_clip=True)          # the thesis's count leaves out the query's clip
        assert expected is None or len(others) == expected
        ranked_ours, ranked_theirs = corpus_db.search(q, rank="dtw"), dask_db.search(q, rank="dtw")
        pd.testing.assert_frame_equal(ranked_ours, ranked_theirs)


@pytest.mark.realdata
def test_partition_size_does_not_change_the_database(tmp_path) -> None:
    files = motion_paths("bandai_ds1")[:10] + motion_paths("cmu_bfa_m21")[:4] + motion_paths("cmu_asfamc")
    data = _subset(tmp_path, files + [p for p in _asf_paths()])
    one = build_database(data, tmp_path / "one", progress=False, partition_bytes=2**40)
    each = build_database(data, tmp_path / "each", progress=False, partition_bytes=1)
    assert one.partitions == 1 and each.partitions == len(files)
    assert one.skipped == each.skipped == [] and one.clips == each.clips == len(files)
    _assert_same_database(open_database(tmp_path / "one"), open_database(tmp_path / "each"))


def _asf_paths() -> list[str]:
    return sorted(str(p.relative_to(MOCAP)) for p in (MOCAP / "cmu_asfamc").rglob("*.asf"))


@pytest.mark.realdata
def test_unchanged_rebuild_reuses_every_feature_column_and_prunes_old_ones(tmp_path) -> None:
    files = motion_paths("bandai_ds1")[:12]
    data = _subset(tmp_path, files)
    db_dir = tmp_path / "db"
    first = build_database(data, db_dir, progress=False, partition_bytes=300_000)
    assert first.partitions >= 3
    again = build_database(data, db_dir, progress=False, partition_bytes=300_000)
    info = json.loads((open_database(db_dir).generation / "retrieval.json").read_text())
    assert info["feature_columns_computed"] == 0 and info["feature_columns_reused"] > 0
    assert sorted(again.feature_caches) == sorted(first.feature_caches)
    (data / files[0]).unlink()                  # the first partition changes, the others do not
    third = build_database(data, db_dir, progress=False, partition_bytes=300_000)
    folders = {p.name for p in (db_dir / "cache" / "features").iterdir()}
    # the live generation's folders and the previous one's, nothing older
    assert folders == set(third.feature_caches) | set(again.feature_caches)
    assert set(first.feature_caches) - set(third.feature_caches)


@pytest.mark.realdata
def test_unchanged_partitions_take_their_tables_from_the_live_generation(tmp_path) -> None:
    """An in-process rebuild whose every partition has the key the live generation recorded
    (same clips, cache keys, feature-set definitions and segmenting code) links that
    generation's tables; once one partition differs, every partition's tables are computed
    again and equal a fresh build's, wherever in the corpus the change is."""
    files = motion_paths("bandai_ds1")[:12]
    data = _subset(tmp_path, files)
    db_dir = tmp_path / "db"
    build = {"progress": False, "partition_bytes": 300_000}
    assert build_database(data, db_dir, **build).partitions >= 3
    first = open_database(db_dir)
    build_database(data, db_dir, **build)
    again = open_database(db_dir)
    info = json.loads((again.generation / "retrieval.json").read_text())
    assert info["tables_from"] == first.generation.name and info["feature_columns_computed"] == 0
    _assert_same_database(first, again)
    for victim in (files[-1], files[0]):       # the last partition changes, then the first
        (data / victim).unlink()
        build_database(data, db_dir, **build)
        fresh = tmp_path / f"fresh-{victim.replace('/', '_')}"
        build_database(data, fresh, **build)
        changed = open_database(db_dir)
        assert "tables_from" not in json.loads((changed.generation / "retrieval.json").read_text())
        _assert_same_database(changed, open_database(fresh))


def _poisoned_registry(poison_frames: int, kill: bool):
    """The default features plus one that fails on clips of ``poison_frames`` analysis frames:
    raises, or (``kill``) ends its process as a crashing extension would."""
    registry = DEFAULT_REGISTRY.copy()

    def fragile(pos, fps):
        if pos.shape[0] == poison_frames:
            if kill:
                os._exit(13)
            raise ValueError(f"fragile feature: cannot handle {poison_frames} frames")
        return np.zeros(pos.shape[0], dtype=np.int8)

    registry.register_feature("fragile", fragile, joints=("root",))
    registry.register_feature_set("fragile_set", ["fragile"])
    return registry


def _poison(corpus_db, files: list[str]) -> tuple[str, int]:
    """A file of ``files`` whose analysis frame count no other of them has."""
    clips = corpus_db.clips.set_index("path").loc[files]
    counts = clips["analysis_frames"].value_counts()
    unique = clips[clips["analysis_frames"].map(counts) == 1]
    return str(unique.index[len(unique) // 2]), int(unique["analysis_frames"].iloc[len(unique) // 2])


@pytest.mark.realdata
def test_a_task_that_raises_skips_one_file_in_process(corpus_db, tmp_path) -> None:
    files = motion_paths("bandai_ds1")[:12]
    poison, frames = _poison(corpus_db, files)
    data = _subset(tmp_path, files)
    report = build_database(data, tmp_path / "db", progress=False, partition_bytes=300_000,
                            registry=_poisoned_registry(frames, kill=False))
    assert report.partitions >= 3
    assert [s["file"] for s in report.skipped] == [poison]
    assert "build task failed" in report.skipped[0]["reason"] and f"{frames} frames" in report.skipped[0]["reason"]
    db = open_database(tmp_path / "db")
    assert sorted(db.clips["path"]) == sorted(set(files) - {poison})
    assert "fragile_set" in _sets(db)


@pytest.mark.realdata
def test_a_worker_that_dies_skips_one_file_on_dask(corpus_db, tmp_path) -> None:
    import dask
    import distributed

    files = motion_paths("bandai_ds1")[:12]
    poison, frames = _poison(corpus_db, files)
    data = _subset(tmp_path, files)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                     silence_logs=50) as cluster, distributed.Client(cluster) as client:
        report = build_database(data, tmp_path / "db", progress=False, partition_bytes=300_000,
                                scheduler=client, registry=_poisoned_registry(frames, kill=True))
    assert [s["file"] for s in report.skipped] == [poison]
    assert "build task failed" in report.skipped[0]["reason"] and "KilledWorker" in report.skipped[0]["reason"]
    assert sorted(open_database(tmp_path / "db").clips["path"]) == sorted(set(files) - {poison})


@pytest.mark.realdata
def test_cli_build_on_a_local_cluster(tmp_path) -> None:
    data = _subset(tmp_path, motion_paths("bandai_ds1")[:6])
    cmd = [sys.executable, "-m", "workbench.cli", "build", "--data", str(data), "--db", str(tmp_path / "db"),
           "--quiet", "--scheduler", "local:2"]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "built 6 clips" in out.stdout and "on local:2" in out.stdout
    bad = subprocess.run(cmd[:-1] + ["local:two"], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert bad.returncode == 1
    assert bad.stderr.strip().count("\n") == 0 and "local:N" in bad.stderr
    assert open_database(tmp_path / "db").clips.shape[0] == 6      # the failed build left it as it was
