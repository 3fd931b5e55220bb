"""A build's time by stage (``BuildReport.stage_seconds``): each step's time lands in its stage.

The oracle is a known delay: each case slows one step of the build by a sleep per call and
checks that the sleep shows in that step's stage, and in no other stage."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
from _mocap import linked_subset, manifest, motion_paths

import workbench.database.build as build_module
import workbench.database.files as files_module
import workbench.database.partition as partition_module
from workbench.database.build import BUILD_STAGES, build_database

pytestmark = pytest.mark.realdata

N_FILES = 4


def _data(tmp_path: Path) -> Path:
    """A data folder of symlinks to four BVH files of the shared corpus."""
    return linked_subset(tmp_path / "data", motion_paths("bandai_ds1")[:2] + motion_paths("hachaj_karate")[:2])


# The builds get the manifest already read (_mocap.manifest): reading it (~0.2 s) would
# otherwise dominate the plan stage of these four-file builds.


def _slowed(fn, seconds: float):
    def slow(*args, **kwargs):
        time.sleep(seconds)
        return fn(*args, **kwargs)
    return slow


def _check_shape(report) -> None:
    stages = report.stage_seconds
    assert list(stages) == list(BUILD_STAGES)
    assert all(v >= 0.0 for v in stages.values()), stages
    # in this process the stages are parts of the build's time (rounded to 1 ms each)
    assert sum(stages.values()) <= report.seconds + 0.005 * len(stages), (stages, report.seconds)


# (module, attribute, stage it belongs to, calls in a build of N_FILES files in one partition)
SLOWED_STEPS = {
    "plan": (build_module, "_find_manifest", 1),
    "read": (files_module, "load_motion", N_FILES),
    "cache": (files_module, "sha256_file", N_FILES),
    "tables": (partition_module, "partition_tables", 1),
    "merge": (partition_module.PartitionMerger, "add", 1),
}


@pytest.mark.parametrize("stage", list(SLOWED_STEPS))
def test_a_slow_step_shows_in_its_stage_only(stage, tmp_path, monkeypatch) -> None:
    owner, name, calls = SLOWED_STEPS[stage]
    per_call = 0.3 / calls                       # 0.3 s in all, far above a stage of these 4 files
    monkeypatch.setattr(owner, name, _slowed(getattr(owner, name), per_call))
    report = build_database(_data(tmp_path), tmp_path / "db", manifest(), progress=False)
    assert len(report.built) == N_FILES and report.partitions == 1 and not report.skipped
    _check_shape(report)
    stages = report.stage_seconds
    assert stages[stage] >= 0.3 - 0.002, stages
    others = {k: v for k, v in stages.items() if k != stage}
    assert max(others.values()) < 0.25, f"the delay of {name} landed outside {stage!r}: {stages}"


def test_an_unchanged_rebuild_reads_nothing(tmp_path) -> None:
    data = _data(tmp_path)
    cold = build_database(data, tmp_path / "db", manifest(), progress=False)
    _check_shape(cold)
    assert cold.stage_seconds["read"] > 0.0 and cold.stage_seconds["tables"] > 0.0
    again = build_database(data, tmp_path / "db", manifest(), progress=False)
    _check_shape(again)
    assert again.built == [] and len(again.reused) == N_FILES
    assert again.stage_seconds["read"] == 0.0          # every file came from the cache
    assert again.stage_seconds["cache"] > 0.0          # which costs each file its hash and entry
