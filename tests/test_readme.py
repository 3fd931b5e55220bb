"""The README's examples run: every python block marked ``<!-- runnable: ... -->`` is run in
a fresh interpreter against the corpus database (``$WORKBENCH_DB``, as a notebook would find
it), and checked for what the README says it shows."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MARKED_BLOCK = re.compile(r"<!-- runnable:[^>]*-->\s*\n```python\n(.*?)\n```", re.S)

# Appended to the feature example: what its text promises.
FEATURE_EXAMPLE_CHECKS = """
import json as _json
assert "my_legs" in wb.feature_sets() and len(hits) > 0 and len(hits_60) > 0
reopened = wb.open_database(db.root)
_fresh = reopened.search(reopened.query_from_clip(walk, "my_legs", 3, 51), exclude_clip=True)
print(_json.dumps({
    "columns": list(hits.columns),
    "n_segments": n_segments, "n_segments_60": n_segments_60,
    "reopened_segments": len(reopened.segments("my_legs")),
    "same_hits_as_reopened": hits_60.reset_index(drop=True).equals(_fresh.reset_index(drop=True)),
}))
"""


def readme_blocks() -> list[str]:
    return MARKED_BLOCK.findall((REPO / "README.md").read_text())


def test_the_readme_marks_its_feature_example_runnable():
    blocks = readme_blocks()
    assert len(blocks) >= 1
    assert any("register_feature_set" in b and "functools.partial" in b for b in blocks)


@pytest.mark.realdata
def test_readme_feature_example_runs_against_the_corpus(corpus_build, tmp_path):
    db_dir, _ = corpus_build
    (example,) = [b for b in readme_blocks() if "register_feature_set" in b]
    script = tmp_path / "example.py"
    script.write_text(example + "\n" + textwrap.dedent(FEATURE_EXAMPLE_CHECKS))
    env = {**os.environ, "WORKBENCH_DB": str(db_dir),
           "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    facts = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"clip_id", "action_class", "start_frame", "end_frame"} <= set(facts["columns"])
    # the redefinition took effect without reopening: other segments than before, the same
    # ones (and hits) a freshly opened database computes for the new definition
    assert facts["n_segments"] != facts["n_segments_60"]
    assert facts["reopened_segments"] == facts["n_segments_60"]
    assert facts["same_hits_as_reopened"]
    assert list(tmp_path.iterdir()) == [script]          # the example writes nothing
