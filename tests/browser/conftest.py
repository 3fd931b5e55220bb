"""Fixtures for browser tests: a private JupyterLab server and a headless Chromium page.

- ``jupyter_server`` (session): ``JupyterServer(url, token, root)``. JupyterLab from this
  interpreter's environment, on a free port of 127.0.0.1, with HOME and every Jupyter/IPython/
  matplotlib config dir in a temporary folder. ``root`` is a temporary folder that the server
  serves; the repository is linked into it as ``root/"repo"``, so repository notebooks open
  as ``"repo/notebooks/NAME.ipynb"`` (their kernels then run in the real notebooks folder) and
  tests write scratch notebooks straight into ``root``. Kernels get the repository on
  PYTHONPATH. JupyterLab's news/update toasts and autosave are off (a run must not rewrite a
  repository notebook). Stopped at the end by its own PID (after shutting down its kernels
  through the REST API; ``server.api(path)`` returns JSON from it).
- ``chromium_context`` (session): a Playwright persistent Chromium context
  (``/usr/bin/chromium``, headless, fresh user-data dir).
- ``lab_page`` (function): a new page in that context, closed afterwards; console errors are
  collected in ``page.console_errors`` (list of str).

When /usr/bin/chromium or the playwright package is missing, tests here fail under ``CI``
(naming what is missing) and are skipped with that reason otherwise.
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from _mocap import require

from .lab import JupyterServer, lab_server

# WORKBENCH_CHROMIUM overrides the path (e.g. to check that a missing browser fails under CI).
CHROMIUM = Path(os.environ.get("WORKBENCH_CHROMIUM") or "/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REPO = Path(__file__).resolve().parents[2]


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in Path(item.fspath).parents:
            item.add_marker(pytest.mark.browser)


def _browser_missing() -> str | None:
    """What the browser tests lack, or None."""
    if not CHROMIUM.exists():
        return f"{CHROMIUM} not found (apt-get install -y chromium, or make browser)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "python package 'playwright' not installed (pip install playwright)"
    return None


def _require_browser() -> None:
    require(_browser_missing(), "browser tests cannot run: ")


@pytest.fixture(scope="session")
def jupyter_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JupyterServer]:
    _require_browser()
    with lab_server(tmp_path_factory.mktemp("jupyter"), REPO) as server:
        yield server


@pytest.fixture(scope="session")
def chromium_context(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    _require_browser()
    from playwright.sync_api import sync_playwright

    user_data = tmp_path_factory.mktemp("chromium-profile")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(user_data),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_FLAGS,
            viewport={"width": 1280, "height": 1000},
        )
        try:
            yield context
        finally:
            context.close()


@pytest.fixture
def lab_page(chromium_context: Any) -> Iterator[Any]:
    page = chromium_context.new_page()
    page.set_default_timeout(60_000)
    page.console_errors = []
    page.on("console", lambda msg: page.console_errors.append(msg.text) if msg.type == "error" else None)
    try:
        yield page
    finally:
        page.close()
