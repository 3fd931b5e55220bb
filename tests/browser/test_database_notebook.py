"""Notebook 01 in real JupyterLab + Chromium: its player shows a moving skeleton."""
from __future__ import annotations

from .lab import changed_pixels, distinct_colors, notebook_canvas_screenshots


def test_database_notebook_player_moves(jupyter_server, lab_page, tmp_path):
    first, later = notebook_canvas_screenshots(
        lab_page, jupyter_server, "repo/notebooks/01_database.ipynb", save_dir=tmp_path)
    # A drawn scene (grid + figures), not a blank canvas, and it moved between the frames.
    assert distinct_colors(first) > 3
    assert changed_pixels(first, later) > 800
    assert not lab_page.console_errors
