"""Drive JupyterLab 4 in headless Chromium (Playwright, sync API) the way a person would.

Typical use in a test under ``tests/browser/`` (fixtures from ``tests/browser/conftest.py``)::

    from .lab import notebook_canvas_screenshots, changed_pixels

    def test_my_notebook(jupyter_server, lab_page, tmp_path):
        first, second = notebook_canvas_screenshots(
            lab_page, jupyter_server, "repo/notebooks/01_database.ipynb", save_dir=tmp_path)
        assert changed_pixels(first, second) > 500

Paths given to ``open_notebook`` are relative to the server's root; the repository is linked
into the root as ``repo/``.
"""
from __future__ import annotations

import contextlib
import io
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
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from PIL import Image, ImageChops

if TYPE_CHECKING:  # playwright is optional at import time; the fixtures skip without it
    from playwright.sync_api import Locator, Page

CANVAS = ".jp-OutputArea-output canvas"
SLIDER = ".widget-slider"
KERNEL_IDLE = ".jp-Notebook-ExecutionIndicator[data-status='idle']"
RUN_MENU = "li.lm-MenuBar-item:has-text('Run')"
RUN_ALL = "li.lm-Menu-item[data-command='runmenu:run-all']"
DIALOG = ".jp-Dialog"
DIALOG_ACCEPT = ".jp-Dialog-button.jp-mod-accept"
ERROR_OUTPUT = ".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']"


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


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log_tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


@contextlib.contextmanager
def lab_server(base: Path, repo: Path) -> Iterator[JupyterServer]:
    """A private JupyterLab server (the ``jupyter_server`` fixture's; also used by
    ``benchmarks/_browser.py``): this interpreter's JupyterLab on a free port of 127.0.0.1,
    HOME and every Jupyter/IPython/matplotlib config dir under ``base``, serving
    ``base/"root"`` with ``repo`` linked in as ``root/"repo"`` and on the kernels'
    PYTHONPATH; no news, update checks or autosave. Stopped by its own PID on exit (after
    shutting down its kernels through the REST API)."""
    home, root = base / "home", base / "root"
    home.mkdir()
    root.mkdir()
    (root / "repo").symlink_to(repo, target_is_directory=True)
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
        "PYTHONPATH": os.pathsep.join(filter(None, [str(repo), os.environ.get("PYTHONPATH")])),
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


class NotebookError(AssertionError):
    """A notebook cell raised, or the page did not reach the expected state in time."""


def open_notebook(page: Page, server: Any, relpath: str, timeout_s: float = 90.0) -> None:
    """Open ``relpath`` (relative to the server root) in JupyterLab and wait for an idle kernel.

    ``server`` is the ``jupyter_server`` fixture value (``url``, ``token``); ``&reset`` drops
    any saved workspace so only this notebook is open.
    """
    deadline = time.monotonic() + timeout_s
    page.goto(f"{server.url}/lab/tree/{relpath}?token={server.token}&reset", timeout=timeout_s * 1000)
    page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=timeout_s * 1000)
    while True:
        # A notebook without kernelspec metadata asks for a kernel: take the default (python3).
        dialog = page.query_selector(DIALOG)
        if dialog is not None:
            text = dialog.inner_text()
            if "kernel" not in text.lower():
                raise NotebookError(f"unexpected dialog: {text!r}")
            page.click(f"{DIALOG} {DIALOG_ACCEPT}")
        elif _kernel_idle(server, relpath) and page.query_selector(KERNEL_IDLE):
            return
        if time.monotonic() > deadline:
            raise NotebookError(f"kernel of {relpath} not idle after {timeout_s:.0f} s")
        page.wait_for_timeout(250)


def _kernel_idle(server: Any, relpath: str) -> bool:
    """Whether the server has a session for ``relpath`` whose kernel is idle."""
    sessions = server.api("/api/sessions")
    return any(
        s.get("path") == relpath and (s.get("kernel") or {}).get("execution_state") == "idle"
        for s in sessions
    )


def _code_cell_prompts(page: Page) -> list[str]:
    return page.eval_on_selector_all(
        ".jp-Notebook .jp-CodeCell .jp-InputArea-prompt", "els => els.map(e => e.textContent.trim())"
    )


def run_all(page: Page, timeout_s: float = 180.0) -> None:
    """Run every cell (Run menu -> Run All Cells) and wait until all code cells have run.

    A click made before the kernel is idle does nothing, so wait for idle and retry until
    the first code cell shows ``[*]`` or an execution count. Raises ``NotebookError`` with the
    error text as soon as a cell shows a traceback.
    """
    deadline = time.monotonic() + timeout_s
    started = False
    while not started:
        if time.monotonic() > deadline:
            raise NotebookError("Run All never started (kernel not idle?)")
        page.wait_for_selector(KERNEL_IDLE, timeout=max(1.0, deadline - time.monotonic()) * 1000)
        page.click(RUN_MENU)
        page.click(RUN_ALL, timeout=10_000)
        for _ in range(20):
            prompts = _code_cell_prompts(page)
            if prompts and prompts[0] not in ("[ ]:", ""):
                started = True
                break
            page.wait_for_timeout(250)
    # Done when every code cell shows an execution count (not "[ ]" or "[*]") and the kernel
    # is idle. A cell that raises stops the run (later cells stay "[ ]"): report it at once.
    while True:
        errors = _cell_errors(page)
        if errors:
            raise NotebookError("a cell raised:\n" + "\n---\n".join(errors))
        prompts = _code_cell_prompts(page)
        if prompts and all(p not in ("[ ]:", "[*]:", "") for p in prompts):
            if page.query_selector(KERNEL_IDLE):
                return
        if time.monotonic() > deadline:
            raise NotebookError(f"Run All did not finish in {timeout_s:.0f} s; prompts {prompts}")
        page.wait_for_timeout(250)


def _cell_errors(page: Page) -> list[str]:
    """Texts of traceback outputs on the page."""
    return [
        text for text in page.eval_on_selector_all(ERROR_OUTPUT, "els => els.map(e => e.innerText)")
        if "Traceback" in text or "Error" in text
    ]


def canvas(page: Page, index: int = 0) -> Locator:
    """The ``index``-th output canvas (pythreejs renderer) on the page."""
    return page.locator(CANVAS).nth(index)


def screenshot_canvas(page: Page, index: int = 0) -> Image.Image:
    """RGB screenshot of the ``index``-th output canvas."""
    png = canvas(page, index).screenshot(animations="disabled")
    return Image.open(io.BytesIO(png)).convert("RGB")


def distinct_colors(image: Image.Image) -> int:
    """Number of distinct RGB colours (1 for a blank canvas)."""
    return len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0))


def changed_pixels(a: Image.Image, b: Image.Image, threshold: int = 40) -> int:
    """Pixels whose largest channel difference between ``a`` and ``b`` exceeds ``threshold``."""
    diff = np.asarray(ImageChops.difference(a.convert("RGB"), b.convert("RGB")))
    return int((diff.max(axis=-1) > threshold).sum())


def wait_for_canvas(page: Page, index: int = 0, timeout_s: float = 60.0, min_colors: int = 20) -> Locator:
    """Wait until the ``index``-th canvas is visible and drawn (at least ``min_colors`` colours)."""
    deadline = time.monotonic() + timeout_s
    loc = canvas(page, index)
    loc.wait_for(state="visible", timeout=timeout_s * 1000)
    loc.scroll_into_view_if_needed()
    while distinct_colors(screenshot_canvas(page, index)) < min_colors:
        if time.monotonic() > deadline:
            raise NotebookError(f"canvas {index} still blank after {timeout_s:.0f} s")
        page.wait_for_timeout(250)
    return loc


def wait_for_canvas_change(
    page: Page, before: Image.Image, index: int = 0, min_changed: int = 200, timeout_s: float = 20.0
) -> Image.Image:
    """Screenshot the canvas until it differs from ``before`` in ``min_changed`` pixels, then
    once more after a short settle (several kernel messages make one frame)."""
    deadline = time.monotonic() + timeout_s
    while True:
        page.wait_for_timeout(200)
        after = screenshot_canvas(page, index)
        if changed_pixels(before, after) >= min_changed:
            break
        if time.monotonic() > deadline:
            raise NotebookError(f"canvas {index} did not change within {timeout_s:.0f} s")
    page.wait_for_timeout(500)
    return screenshot_canvas(page, index)


def wait_for_canvas_still(page: Page, index: int = 0, max_changed: int = 0, timeout_s: float = 20.0) -> Image.Image:
    """Screenshot the canvas until two shots 300 ms apart differ in at most ``max_changed``
    pixels (the kernel's last draw has arrived), and return the later one."""
    deadline = time.monotonic() + timeout_s
    shot = screenshot_canvas(page, index)
    while True:
        page.wait_for_timeout(300)
        later = screenshot_canvas(page, index)
        if changed_pixels(shot, later) <= max_changed:
            return later
        if time.monotonic() > deadline:
            raise NotebookError(f"canvas {index} still changing after {timeout_s:.0f} s")
        shot = later


def slider(page: Page, index: int = 0) -> Locator:
    """The ``index``-th ipywidgets slider on the page."""
    return page.locator(SLIDER).nth(index)


def slider_value(page: Page, index: int = 0) -> int:
    """Current value of the ``index``-th slider, read from its handle's ``aria-valuenow``."""
    return int(float(slider(page, index).locator(".noUi-handle").get_attribute("aria-valuenow")))


def slider_max(page: Page, index: int = 0) -> int:
    """Maximum of the ``index``-th slider (``aria-valuemax`` of its handle)."""
    return int(float(slider(page, index).locator(".noUi-handle").get_attribute("aria-valuemax")))


def move_slider(page: Page, value: int, index: int = 0) -> None:
    """Set the ``index``-th slider to ``value`` by typing into its editable readout + Enter."""
    readout = slider(page, index).locator(".widget-readout")
    readout.click()
    page.keyboard.press("Control+A")
    page.keyboard.type(str(value))
    page.keyboard.press("Enter")
    _wait_for_slider(page, value, index)


def press_slider_key(page: Page, key: str, times: int = 1, index: int = 0) -> int:
    """Focus the ``index``-th slider's handle and press ``key`` (ArrowRight, PageUp, End, ...)
    ``times`` times; returns the new slider value."""
    handle = slider(page, index).locator(".noUi-handle")
    handle.focus()
    for _ in range(times):
        handle.press(key)
    page.wait_for_timeout(100)
    return slider_value(page, index)


def _wait_for_slider(page: Page, value: int, index: int, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while slider_value(page, index) != value:
        if time.monotonic() > deadline:
            raise NotebookError(f"slider {index} is at {slider_value(page, index)}, not {value}")
        page.wait_for_timeout(100)


def notebook_canvas_screenshots(
    page: Page,
    server: Any,
    relpath: str,
    frames: tuple[int, int | None] = (0, None),
    canvas_index: int = 0,
    slider_index: int = 0,
    save_dir: Path | None = None,
) -> tuple[Image.Image, Image.Image]:
    """Open a notebook, run all, and screenshot one 3D canvas at two slider positions.

    frames: slider values of the two shots; ``None`` for the second means half the slider's
    range. The second shot waits until the canvas has changed (``NotebookError`` if it never
    does). With ``save_dir`` the shots are written there as ``<stem>_frame<N>.png``.
    Returns ``(first, second)`` RGB images.
    """
    open_notebook(page, server, relpath)
    run_all(page)
    wait_for_canvas(page, canvas_index)
    first_frame, second_frame = frames
    if second_frame is None:
        second_frame = slider_max(page, slider_index) // 2
    if slider_value(page, slider_index) != first_frame:
        before = screenshot_canvas(page, canvas_index)
        move_slider(page, first_frame, slider_index)
        wait_for_canvas_change(page, before, canvas_index)
    page.wait_for_timeout(300)
    first = screenshot_canvas(page, canvas_index)
    move_slider(page, second_frame, slider_index)
    second = wait_for_canvas_change(page, first, canvas_index)
    if save_dir is not None:
        stem = Path(relpath).stem
        first.save(Path(save_dir) / f"{stem}_frame{first_frame}.png")
        second.save(Path(save_dir) / f"{stem}_frame{second_frame}.png")
    return first, second
