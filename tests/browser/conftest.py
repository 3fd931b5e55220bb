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

import json
import os
import secrets
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import pytest
from _mocap import require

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
SERVER_START_TIMEOUT_S = 90.0


class JupyterServer(NamedTuple):
    url: str  # http://127.0.0.1:PORT (no trailing slash)
    token: str
    root: Path  # folder the server serves; the repository is linked in as root / "repo"

    def api(self, path: str, method: str = "GET") -> Any:
        """JSON from the server's REST API, e.g. ``api("/api/kernels")``."""
        request = urllib.request.Request(
            f"{self.url}{path}", method=method, headers={"Authorization": f"token {self.token}"}
        )
        with urllib.request.urlopen(request, timeout=10) as response:
            body = response.read()
        return json.loads(body) if body else None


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


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log_tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


@pytest.fixture(scope="session")
def jupyter_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JupyterServer]:
    _require_browser()
    base = tmp_path_factory.mktemp("jupyter")
    home, root = base / "home", base / "root"
    home.mkdir()
    root.mkdir()
    (root / "repo").symlink_to(REPO, target_is_directory=True)
    bin_dir = Path(sys.executable).parent
    env = {
        **os.environ,
        "HOME": str(home),
        "JUPYTER_CONFIG_DIR": str(home / "jupyter_config"),
        "JUPYTER_DATA_DIR": str(home / "jupyter_data"),
        "JUPYTER_RUNTIME_DIR": str(home / "jupyter_runtime"),
        "IPYTHONDIR": str(home / "ipython"),
        "MPLCONFIGDIR": str(home / "matplotlib"),
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])),
    }
    env.pop("JUPYTER_PATH", None)
    # No news feed or update check (no internet, and their opt-in toast covers the lower
    # right corner of the notebook, i.e. part of a canvas).
    # No autosave either: a test that runs a repository notebook must not rewrite it.
    settings = home / "jupyter_config" / "lab" / "user-settings" / "@jupyterlab"
    for plugin, values in (
        ("apputils-extension/notification", {"fetchNews": "false", "checkForUpdates": False,
                                             "doNotDisturbMode": True}),
        ("docmanager-extension/plugin", {"autosave": False}),
    ):
        path = settings / f"{plugin}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))
    port, token = _free_port(), secrets.token_hex(16)
    url = f"http://127.0.0.1:{port}"
    log_path = base / "jupyter.log"
    cmd = [
        str(bin_dir / "jupyter"), "lab", "--no-browser", "--allow-root",
        "--ip", "127.0.0.1", "--port", str(port), "--ServerApp.port_retries=0",
        f"--ServerApp.token={token}", f"--ServerApp.root_dir={root}",
        # Checkpoints of opened notebooks go to the temp folder, not .ipynb_checkpoints/ in the repo.
        f"--FileCheckpoints.root_dir={base / 'checkpoints'}",
        "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
    ]
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT)
    server = JupyterServer(url, token, root)
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"jupyter lab exited with {proc.returncode}:\n{_log_tail(log_path)}")
            try:
                server.api("/api/status")
                break
            except (urllib.error.URLError, ConnectionError, OSError):
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"jupyter lab did not answer on {url} within {SERVER_START_TIMEOUT_S:.0f} s:\n"
                        f"{_log_tail(log_path)}"
                    ) from None
                time.sleep(0.3)
        yield server
    finally:
        if proc.poll() is None:
            try:
                for kernel in server.api("/api/kernels"):
                    server.api(f"/api/kernels/{kernel['id']}", method="DELETE")
            except (urllib.error.URLError, OSError, ValueError):
                pass
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)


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
