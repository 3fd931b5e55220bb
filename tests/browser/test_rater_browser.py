"""The rating widget in real JupyterLab + headless Chromium: clicking O and X (and typing o
in the key box) lands the marks in the ratings file."""
from __future__ import annotations

import inspect
import json
import time
from pathlib import Path

import nbformat

from . import synthetic
from .lab import open_notebook, run_all, wait_for_canvas

SOURCE = '''
import pandas as pd
from workbench.eval.rating import RaterSession
from workbench.viz.rater import RaterWidget

class Assemblies:
    study, seed = "browser", 3
    table = pd.DataFrame({"assembly_id": [f"P1-{i:04d}" for i in range(4)], "table": "punch", "query": "P1"})
    def motion(self, aid):
        return FakeMotion(walking_figure(30, 30.0), fps=30.0)
    def sources(self, aid):
        return self.motion(aid), self.motion(aid)

session = RaterSession(Assemblies(), RATINGS, "clicker")
RaterWidget(session)
'''


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _wait_records(path: Path, n: int, timeout_s: float = 30.0) -> list[dict]:
    deadline = time.monotonic() + timeout_s
    while len(_records(path)) < n:
        assert time.monotonic() < deadline, f"{len(_records(path))} records in {path}, want {n}"
        time.sleep(0.1)
    return _records(path)


def test_clicking_o_and_x_lands_marks_in_the_ratings_file(jupyter_server, lab_page):
    ratings = jupyter_server.root / "ratings.jsonl"
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(inspect.getsource(synthetic)),
                nbformat.v4.new_code_cell(f"RATINGS = {str(ratings)!r}\n" + SOURCE)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, jupyter_server.root / "rater.ipynb")
    open_notebook(lab_page, jupyter_server, "rater.ipynb")
    run_all(lab_page)
    wait_for_canvas(lab_page)
    lab_page.get_by_role("button", name="O natural").click()
    first = _wait_records(ratings, 1)
    lab_page.get_by_role("button", name="X not natural").click()
    second = _wait_records(ratings, 2)
    assert second[:1] == first
    box = lab_page.locator(".widget-text input[placeholder='keys: o x s u']")
    box.click()
    box.press_sequentially("o")
    records = _wait_records(ratings, 3)
    assert [r["mark"] for r in records] == ["O", "X", "O"]
    assert {r["rater"] for r in records} == {"clicker"} and len({r["assembly_id"] for r in records}) == 3
    lab_page.wait_for_selector("text=4 of 4")         # the heading moved on to the last one
