"""Shared test fixtures: where the real data is, and a database built once per session."""
from __future__ import annotations

from pathlib import Path

import pytest
from _mocap import MOCAP, REPO, missing_data, require


def require_data() -> None:
    """Every file data_manifest.yaml lists must be in MOCAP: in CI a missing file or source
    folder fails, naming what is missing; elsewhere the test skips with that reason."""
    require(missing_data())


def pytest_runtest_setup(item):
    if "realdata" in item.keywords:
        require_data()


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """The shared corpus (../shared/mocap beside the repo, or ``$WORKBENCH_MOCAP``)."""
    require_data()
    return MOCAP


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO


@pytest.fixture(scope="session")
def corpus_build(tmp_path_factory, mocap_dir):
    """(db folder, BuildReport) of the whole shared corpus, built once per session."""
    from workbench.database.build import build_database

    db_dir = tmp_path_factory.mktemp("corpus") / "db"
    return db_dir, build_database(mocap_dir, db_dir, progress=False)


@pytest.fixture(scope="session")
def corpus_db(corpus_build):
    """The opened database of the whole shared corpus."""
    from workbench.database import open_database

    return open_database(corpus_build[0])
