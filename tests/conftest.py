"""Shared test fixtures: where the real data is, and a database built once per session."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "mocap"


def pytest_collection_modifyitems(config, items):
    # In CI the shared corpus must be there: a missing folder fails instead of skipping.
    if MOCAP.is_dir() or os.environ.get("CI"):
        return
    skip = pytest.mark.skip(reason=f"real data not found at {MOCAP}")
    for item in items:
        if "realdata" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """The shared corpus (../shared/mocap beside the repo)."""
    if not MOCAP.is_dir():
        pytest.fail(f"real data not found at {MOCAP}")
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
