"""Replay of the thesis's Tables 3 and 4, Wilson intervals, half-up flags, sample-size
readings, new-study tables, the automatic rater's rule and Cohen's kappa.

Expected values come from the seed CSV read here with the csv module and from formulas
written out in the tests (their own rounding, Wilson and kappa code), never from
workbench.eval.study.
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from collections import defaultdict
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.data import thesis_acceptance_counts
from workbench.eval import study

REPO = Path(__file__).resolve().parents[2]
SEED = REPO.parent / "shared" / "seed" / "acceptance_tables.csv"
PACKAGED = REPO / "workbench" / "data" / "thesis_tables.csv"


def _seed_rows() -> list[dict[str, str]]:
    path = SEED if SEED.exists() else PACKAGED
    with open(path, newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def _independent_flags() -> tuple[list[str], dict[str, Decimal]]:
    """Queries whose printed average differs from (sum accepted / sum rated) in percent,
    rounded half up with decimal; and each table's availability (mean of the averages)."""
    by_query: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    for r in _seed_rows():
        by_query[(r["table"], r["query"])].append(r)
    flagged, avail = [], defaultdict(list)
    for (table, query), rows in by_query.items():
        ratio = sum(Decimal(r["accepted"]) / Decimal(r["rated"]) for r in rows) / len(rows) * 100
        avail[table].append(ratio)
        if ratio.quantize(Decimal(1), rounding=ROUND_HALF_UP) != Decimal(rows[0]["printed_average_percent"]):
            flagged.append(query)
    return flagged, {t: sum(v) / len(v) for t, v in avail.items()}


def test_packaged_counts_are_the_seed_csv():
    rows = _seed_rows()
    df = thesis_acceptance_counts()
    assert len(df) == len(rows) == 8 * 4 + 16 * 4
    assert df.astype(str).to_dict(orient="records") == rows
    assert "section 4.2" in PACKAGED.read_text().splitlines()[0]


def test_replay_reproduces_every_count_and_the_printed_values():
    rows = _seed_rows()
    tables = study.replay()
    assert [t.name for t in tables] == ["Table 3: punch style motions", "Table 4: walk style motions"]
    by_table = {"3": tables[0], "4": tables[1]}
    for r in rows:
        t = by_table[r["table"]]
        assert int(t.accepted.at[r["subject"], r["query"]]) == int(r["accepted"])
        assert int(t.rated.at[r["subject"], r["query"]]) == int(r["rated"])
        assert t.printed_average[r["query"]] == int(r["printed_average_percent"])
        assert t.printed_availability == int(r["printed_availability_percent"])
    assert tables[0].queries == [f"P{i}" for i in range(1, 9)]
    assert tables[1].queries == [f"W{i}" for i in range(1, 17)]
    assert tables[0].raters == ["S1", "S2", "S3", "S4"]
    text = tables[0].to_text()
    # recomputed beside printed: P1 is 274/324 = 84.57 %, printed 84 %, flagged
    assert "84.57%" in text and "84%!" in text and "Subject 1" in text and "62/81" in text


def test_flagged_list_and_availability_computed_independently():
    flagged, avail = _independent_flags()
    tables = study.replay()
    assert [q for t in tables for q in t.flagged()] == flagged
    assert flagged == ["P1", "P3", "P6", "W1", "W3", "W14"]       # what the CSV gives (checked by hand)
    for t, key in zip(tables, ("3", "4")):
        assert t.availability_percent() == pytest.approx(float(avail[key]), abs=1e-12)
        assert not t.availability_flagged()                      # 78.40 -> 78, 60.97 -> 61


def test_round_half_up_is_decimal_not_bankers():
    for value, want in ((82.5, 83), (83.5, 84), (0.5, 1), (2.5, 3), (84.4999, 84), (-2.5, -3)):
        assert study.round_half_up(value) == want
    assert round(82.5) == 82          # Python's round is banker's: the reason for the helper


def test_wilson_against_the_hand_formula():
    z = 1.959963984540054
    for k, n in ((62, 81), (0, 10), (10, 10), (413, 672), (1, 3)):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        lo, hi = study.wilson_interval(k, n)
        assert float(lo) == pytest.approx(centre - half, abs=1e-12)
        assert float(hi) == pytest.approx(centre + half, abs=1e-12)
    # a textbook value: 62 of 81 gives about [0.662, 0.844]
    lo, hi = study.wilson_interval(62, 81)
    assert round(float(lo), 3) == 0.662 and round(float(hi), 3) == 0.844


def test_sample_size_readings_fit_n_equals_retrieved():
    df = study.sample_size_readings()
    fits = df[df["fits"]]
    assert set(fits["reading"]) == {"1/10 of the n retrieved clips as bases, each with all n (n²)"}
    assert sorted(fits["n"]) == [81, 168]
    n2 = df[df["formula"] == "rated = n²"].set_index("table")["n"]
    assert n2["Table 3"] == 9 and n2["Table 4"] == pytest.approx(math.sqrt(168), abs=1e-3)
    nn1 = df[df["formula"] == "rated = n(n-1)"]
    assert not nn1["whole"].any()                                 # 81 and 168 are no n(n-1)
    assert "Reading that fits every table" in study.sample_size_text()


def test_cli_replay_json(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "workbench.cli", "study", "replay", "--json"], cwd=REPO,
                          capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    flagged, avail = _independent_flags()
    assert out["flagged"] == flagged
    assert out["availability"] == {k: pytest.approx(float(v), abs=1e-9) for k, v in avail.items()}
    assert "Table 3: punch style motions" in proc.stdout and "W16" in proc.stdout


def _hand_kappa(a: list[str], b: list[str]) -> float:
    n = len(a)
    po = sum(x == y for x, y in zip(a, b)) / n
    pa, pb = a.count("O") / n, b.count("O") / n
    pe = pa * pb + (1 - pa) * (1 - pb)
    return (po - pe) / (1 - pe)


def test_cohen_kappa_against_a_hand_computation():
    a = list("OOOXXOOXOO")
    b = list("OOXXXOOOOX")
    # 7 agreements of 10: po = .7; O shares .7 and .6: pe = .42 + .12 = .54; kappa = .16/.46
    assert study.cohen_kappa(a, b) == pytest.approx(0.16 / 0.46, abs=1e-12)
    assert study.cohen_kappa(a, b) == pytest.approx(_hand_kappa(a, b), abs=1e-12)
    assert study.cohen_kappa(a, a) == pytest.approx(1.0)
    assert math.isnan(study.cohen_kappa(list("OOO"), list("OOO")))        # pe = 1
    marks = pd.DataFrame({"assembly_id": [f"a{i}" for i in range(10)] * 2, "rater": ["h"] * 10 + ["auto"] * 10,
                          "mark": a + b, "table": "t", "query": "q"})
    k = study.kappa_table(marks)
    assert k.to_dict(orient="records") == [{"rater": "h", "items": 10, "agreement": pytest.approx(0.7),
                                            "kappa": pytest.approx(_hand_kappa(a, b))}]


def test_study_tables_have_the_replay_form():
    rows = []
    for rater, marks in (("ann", "OOXO"), ("bob", "OXXX")):
        for i, m in enumerate(marks):
            rows.append({"rater": rater, "assembly_id": f"P1-{i}" if i < 2 else f"P2-{i}", "table": "punch",
                         "query": "P1" if i < 2 else "P2", "mark": m})
    rows.append({"rater": "ann", "assembly_id": "W1-0", "table": "walk", "query": "W1", "mark": "O"})
    punch, walk = study.study_tables(pd.DataFrame(rows))
    assert punch.name == "punch" and walk.name == "walk"
    assert punch.accepted.to_dict() == {"P1": {"ann": 2, "bob": 1}, "P2": {"ann": 1, "bob": 0}}
    assert punch.rated.to_dict() == {"P1": {"ann": 2, "bob": 2}, "P2": {"ann": 2, "bob": 2}}
    # averages: P1 (1 + 1/2) / 2 = 75 %, P2 (1/2 + 0) / 2 = 25 %; availability 50 %
    assert punch.average_percent().to_dict() == {"P1": 75.0, "P2": 25.0}
    assert punch.availability_percent() == 50.0 and walk.availability_percent() == 100.0
    text = punch.to_text()
    assert "ann" in text and "Average accepted ratio" in text and "The ratio of availability: 50.00%" in text
    with pytest.raises(study.StudyError, match="'O' or 'X'"):
        study.study_tables(pd.DataFrame(rows).assign(mark="skip"))


def _higher_percentile(values: np.ndarray, percentile: float) -> float:
    """The percentile taken as a sample value: sorted element ceil(p/100 * (n - 1))."""
    v = np.sort(np.asarray(values, dtype=float))
    return float(v[math.ceil(percentile / 100 * (v.size - 1))])


def test_automatic_rater_marks_x_when_any_metric_exceeds_the_sources_99th_percentile_per_query_and_rig():
    rng = np.random.default_rng(0)
    groups = [("P1", "r30", 100, 100.0), ("P1", "r60", 7, 400.0), ("W1", "r30", 431, 50.0)]
    src = pd.concat([pd.DataFrame({"query": q, "rig": rig, "jerk_m_s3": rng.uniform(0, scale, n),
                                   "foot_skate_m_s": rng.uniform(0, 1 + (q == "W1"), n)})
                     for q, rig, n, scale in groups], ignore_index=True)
    assert study.AUTO_PERCENTILE == 99.0 and study.AUTO_GROUPS == ("query", "rig")
    th = study.calibrate_thresholds(src, metrics=("jerk_m_s3", "foot_skate_m_s"))
    for q, rig, n, _ in groups:
        part = src[(src["query"] == q) & (src["rig"] == rig)]
        assert len(part) == n
        for c in ("jerk_m_s3", "foot_skate_m_s"):
            assert th.at[(q, rig), c] == _higher_percentile(part[c], 99)
            assert (part[c] > th.at[(q, rig), c]).mean() < 0.01          # fewer than 1 % of sources over it
    assert th.at[("P1", "r60"), "jerk_m_s3"] == src.loc[src["rig"] == "r60", "jerk_m_s3"].max()   # 7 sources

    lim = {k: th.loc[k] for k in th.index}
    res = pd.DataFrame({"assembly_id": ["a", "b", "c", "d", "e"], "table": "t",
                        "query": ["P1", "P1", "P1", "W1", "W1"], "rig": ["r30", "r30", "r60", "r30", "r30"],
                        "jerk_m_s3": [lim[("P1", "r30")]["jerk_m_s3"] - 1, lim[("P1", "r30")]["jerk_m_s3"] + 1,
                                      lim[("P1", "r30")]["jerk_m_s3"] + 1, 1.0, np.nan],
                        "foot_skate_m_s": [0.1, 0.1, 0.1, lim[("W1", "r30")]["foot_skate_m_s"] + 0.01, 0.1]})
    marks = study.automatic_marks(res, th)
    # c is over P1/r30's jerk threshold but on rig r60, whose threshold (the 60 fps max) is higher
    assert marks["mark"].tolist() == ["O", "X", "O", "X", "O"]
    assert marks["exceeded"].tolist() == ["", "jerk_m_s3", "", "foot_skate_m_s", ""]
    with pytest.raises(study.StudyError, match="rig"):
        study.automatic_marks(res.drop(columns="rig"), th)

    acc = study.source_acceptance(src, th)
    for q in ("P1", "W1"):
        part = src[src["query"] == q]
        limits = th.loc[list(zip(part["query"], part["rig"]))].to_numpy()
        ok = ~(part[["jerk_m_s3", "foot_skate_m_s"]].to_numpy() > limits).any(axis=1)
        assert acc.at[q, "sources"] == len(part) and acc.at[q, "accepted"] == ok.sum()
        assert acc.at[q, "share_accepted"] >= 1 - 2 * 0.01                 # union bound over 2 metrics

    by_query = study.calibrate_thresholds(src, metrics=("jerk_m_s3",), by="query", percentile=95)
    assert by_query.at["W1", "jerk_m_s3"] == _higher_percentile(src.loc[src["query"] == "W1", "jerk_m_s3"], 95)
    pooled = [by_query.at[q, "jerk_m_s3"] for q in res["query"]]
    expected = ["X" if j > t else "O" for j, t in zip(res["jerk_m_s3"], pooled)]      # NaN > t is False
    assert study.automatic_marks(res, by_query, by="query")["mark"].tolist() == expected
