"""Write the notebooks from their cell sources here (so they diff cleanly and stay short).

Run: python tools/make_notebooks.py  (outputs are not stored; the tests execute them).
"""
from __future__ import annotations

from pathlib import Path

import nbformat as nbf

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def md(text: str):
    return nbf.v4.new_markdown_cell(text.strip())


def code(text: str):
    return nbf.v4.new_code_cell(text.strip())


DATABASE = [
    md("""
# 01 · The motion database

Open (or build, the first time) the database of every motion file in `data_manifest.yaml`,
look at the clips table, compare its classes with the thesis's Table 2, and play a walk and a
punch. `make lab` builds the database before JupyterLab starts, so this opens in a second.
"""),
    code("""
import ipywidgets as widgets
import workbench as wb
from workbench.database import CLIP_COLUMNS
from workbench.notebook import notebook_database

db = notebook_database()
db
"""),
    md("## The clips table\nOne row per clip. Pick a class and a style to filter it."),
    code("""
classes = ["(all)"] + sorted(db.clips["action_class"].dropna().unique())
styles = ["(all)"] + sorted(db.clips["style"].dropna().unique())

@widgets.interact(action_class=classes, style=styles)
def show_clips(action_class="walk", style="(all)"):
    rows = db.clips
    if action_class != "(all)":
        rows = rows[rows["action_class"] == action_class]
    if style != "(all)":
        rows = rows[rows["style"] == style]
    print(f"{len(rows)} clips")
    return rows[CLIP_COLUMNS].head(20)
"""),
    md("## Classes, beside the thesis's Table 2\nThe thesis's database (section 4.1) against this one."),
    code("db.class_table()"),
    code("""
report = db.build_report()
print(f"last build: {len(report['built'])} read, {len(report['reused'])} unchanged, "
      f"{len(report['skipped'])} skipped in {report['seconds']} s")
"""),
    md("## A walk and a punch\nPlay, pause, or drag the slider; both clips share one timeline."),
    code("""
walk = "bandai_ds1/dataset-1_walk_normal_001"
punch = "bandai_ds1/dataset-1_punch_normal_001"
player = wb.play(db.motion(walk), db.motion(punch), unit_scale=0.01, labels=["walk", "punch"])
player
"""),
]


def write(name: str, cells: list) -> None:
    nb = nbf.v4.new_notebook()
    nb.cells = cells
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbf.write(nb, NOTEBOOKS / name)


if __name__ == "__main__":
    NOTEBOOKS.mkdir(exist_ok=True)
    write("01_database.ipynb", DATABASE)
