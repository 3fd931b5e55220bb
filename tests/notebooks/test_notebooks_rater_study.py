"""Execute notebooks/05_rater_study.ipynb headless and check what it shows."""
from __future__ import annotations

import pytest
from _notebooks import assert_ran_cleanly, execute_notebook, plain_texts, printed

pytestmark = [pytest.mark.notebook, pytest.mark.realdata]


def test_rater_study_notebook_replays_and_runs_a_new_study() -> None:
    nb = execute_notebook("05_rater_study.ipynb")
    assert_ran_cleanly(nb)
    out = printed(nb)
    assert "Table 3: punch style motions" in out and "Table 4: walk style motions" in out
    assert "flagged: ['P1', 'P3', 'P6', 'W1', 'W3', 'W14']" in out
    assert "12 assemblies" in out and "24 marks" in out and "all 12 assemblies marked" in out
    assert out.count("The ratio of availability") == 2 + 2 + 2       # replay, humans, auto
    kappa = next(t for t in plain_texts(nb) if "kappa" in t)
    assert "ann" in kappa and "bob" in kappa
