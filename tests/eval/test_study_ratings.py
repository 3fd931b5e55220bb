"""Rater sessions and the durable ratings log: order per rater, blind serving, O / X / skip /
undo, resume, a torn last line, no doubled mark, a study definition saved and loaded, and a
rater killed (SIGKILL) half-way through 30 assemblies who restarts and finishes."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _study_synthetic import SyntheticAssemblies, scripted_mark

from workbench import durable
from workbench.errors import StudyError
from workbench.eval.rating import RaterSession, RatingsLog, StudyDefinition, final_marks, rater_order
from workbench.eval.study import study_tables

REPO = Path(__file__).resolve().parents[2]
TESTS = REPO / "tests"

CHILD = """
import sys, time
from _study_synthetic import SyntheticAssemblies, scripted_mark
from workbench.eval.rating import RaterSession
from workbench.viz.rater import RaterWidget

ratings, rater, pause = sys.argv[1], sys.argv[2], float(sys.argv[3])
session = RaterSession(SyntheticAssemblies(30, study="kill-test"), ratings, rater)
widget = RaterWidget(session)
print("start", session.current, session.marked, flush=True)
k = 0
while not session.done:
    mark = scripted_mark(session.current, rater)
    if k % 2:   # every other mark through the keyboard box, the others through the buttons
        widget.key_box.value = mark.lower()
    else:
        (widget.o_button if mark == "O" else widget.x_button).click()
    k += 1
    print("marked", session.marked, flush=True)
    time.sleep(pause)
print("done", session.marked, flush=True)
"""


def _child(ratings: Path, rater: str, pause: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-c", CHILD, str(ratings), rater, str(pause)], cwd=TESTS,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _expected_counts(n: int, rater: str) -> dict[tuple[str, str], tuple[int, int]]:
    """(table, query) -> (accepted, rated) of the scripted rater, from the ids alone."""
    out: dict[tuple[str, str], list[int]] = {}
    for i in range(n):
        key = ("punch", "P1") if i % 2 == 0 else ("walk", "W1")
        acc = 1 if scripted_mark(f"{key[1]}-{i:04d}", rater) == "O" else 0
        a, r = out.setdefault(key, [0, 0])
        out[key] = [a + acc, r + 1]
    return {k: (v[0], v[1]) for k, v in out.items()}


def test_a_rater_killed_half_way_restarts_and_ends_with_exactly_30_marks(tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    proc = _child(ratings, "a", 0.15)
    try:
        deadline = time.monotonic() + 240
        while not ratings.exists() or ratings.read_bytes().count(b"\n") < 12:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the child did not start marking"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        out, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, err
    first = final_marks(ratings)
    assert 12 <= len(first) < 30, "not killed half-way"
    # what a kill in the middle of a write leaves: a record without its newline
    with open(ratings, "ab") as f:
        f.write(b'{"study":"kill-test","rater":"a","assembly_id":"P1-00')
    assert len(final_marks(ratings)) == len(first)           # the torn line is no mark

    proc = _child(ratings, "a", 0.0)
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    lines = out.splitlines()
    assert lines[0].split()[2] == str(len(first))             # resumed with what was saved
    assert lines[-1] == "done 30"
    # the first assembly served after the restart is the next in the rater's order
    order = SyntheticAssemblies(30).table["assembly_id"].to_numpy()[rater_order(30, 7, "a")]
    assert lines[0].split()[1] == order[len(first)]

    records = RatingsLog(ratings).records()
    marks = final_marks(ratings)
    assert len(records) == 30 and len(marks) == 30            # exactly 30 marks, none doubled
    assert marks["assembly_id"].is_unique and set(marks["assembly_id"]) == set(order)
    assert all(m == scripted_mark(a, "a") for a, m in zip(marks["assembly_id"], marks["mark"]))
    assert not ratings.read_bytes().count(b"kill-test\",\"rater\":\"a\",\"assembly_id\":\"P1-00\n")
    tables = {t.name: t for t in study_tables(marks)}
    for (table, query), (acc, rated) in _expected_counts(30, "a").items():
        assert int(tables[table].accepted.at["a", query]) == acc
        assert int(tables[table].rated.at["a", query]) == rated

    cli = subprocess.run([sys.executable, "-m", "workbench.cli", "study", "tables", str(ratings), "--json"],
                         capture_output=True, text=True, cwd=REPO, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert cli.returncode == 0, cli.stderr
    got = json.loads(cli.stdout.strip().splitlines()[-1])
    assert {(t["table"], q): (t["accepted"][q]["a"], t["rated"][q]["a"]) for t in got["tables"]
            for q in t["queries"]} == _expected_counts(30, "a")


def test_order_is_random_per_rater_stable_and_serving_is_blind(tmp_path):
    src = SyntheticAssemblies(30)
    a = RaterSession(src, tmp_path / "r.jsonl", "a")
    b = RaterSession(src, tmp_path / "r.jsonl", "b")
    assert sorted(a.order) == sorted(b.order) == sorted(src.table["assembly_id"])
    assert a.order != b.order and a.order != list(src.table["assembly_id"])
    assert RaterSession(src, tmp_path / "r.jsonl", "a").order == a.order          # stable
    assert RaterSession(SyntheticAssemblies(30, seed=8), tmp_path / "x.jsonl", "a").order != a.order
    # the session hands out the motion, not the pair: no clip name reaches the rater
    assert not any(hasattr(a, n) for n in ("base_clip", "donor_clip"))
    assert a.motion().source == "hidden.bvh"


def test_mark_skip_undo_and_resume(tmp_path):
    src = SyntheticAssemblies(6)
    path = tmp_path / "r.jsonl"
    s = RaterSession(src, path, "a")
    first, second, third = s.order[:3]
    assert s.current == first
    s.mark("o")
    assert s.current == second
    s.skip()
    assert s.current == third
    s.mark("X")
    assert s.undo()["assembly_id"] == third and s.current == third    # undo the X
    assert s.undo()["assembly_id"] == second and s.current == second  # undo the skip
    s.skip()
    for _ in range(4):
        s.mark("O")
    assert s.current == second and s.marked == 5                      # skipped ones come back last
    resumed = RaterSession(src, path, "a")
    assert resumed.current == second and resumed.marked == 5
    resumed.mark("X")
    assert resumed.done and resumed.current is None
    with pytest.raises(StudyError, match="every assembly"):
        resumed.mark("O")
    marks = final_marks(path)
    assert len(marks) == 6 and marks.set_index("assembly_id").at[second, "mark"] == "X"
    assert marks.set_index("assembly_id").at[third, "mark"] == "O"
    kinds = [r["mark"] for r in RatingsLog(path).records()]
    assert kinds.count("undo") == 2 and len(kinds) == 11                # the file is a log
    with pytest.raises(StudyError, match="'O' or 'X'"):
        RaterSession(src, path, "b").mark("maybe")


def test_torn_last_line_is_ignored_and_cut_before_the_next_append(tmp_path):
    src = SyntheticAssemblies(4)
    path = tmp_path / "r.jsonl"
    s = RaterSession(src, path, "a")
    s.mark("O")
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"study":"synthetic","rater":"a","assembly_id":"W1-0001","mark":"O"')
    assert len(final_marks(path)) == 1
    s2 = RaterSession(src, path, "a")
    assert s2.marked == 1
    s2.mark("X")
    data = path.read_bytes()
    assert data.startswith(whole) and data.count(b"\n") == 2 and data.endswith(b"\n")
    assert len(RatingsLog(path).records()) == 2
    # a broken line that is not the last is an error naming the file and the line
    path.write_bytes(whole + b"not json\n" + whole)
    with pytest.raises(StudyError, match=r"r\.jsonl, line 2: not a ratings record"):
        RatingsLog(path).records()


def test_a_mark_given_twice_counts_once(tmp_path):
    path = tmp_path / "r.jsonl"
    log = RatingsLog(path)
    for mark in ("O", "O", "X"):           # e.g. two kernels on one rater
        log.append("s", "a", "P1-0000", mark, "punch", "P1")
    marks = final_marks(path)
    assert len(marks) == 1 and marks["mark"].tolist() == ["X"]


def test_each_mark_is_fsynced_before_the_call_returns(tmp_path, monkeypatch):
    synced: list[int] = []
    real = os.fsync

    def record(fd: int) -> None:
        synced.append(os.fstat(fd).st_size)
        real(fd)

    monkeypatch.setattr(os, "fsync", record)
    s = RaterSession(SyntheticAssemblies(4), tmp_path / "r.jsonl", "a")
    s.mark("O")
    size = (tmp_path / "r.jsonl").stat().st_size
    assert size in synced                 # the file was fsynced holding the whole record
    s.mark("X")
    assert (tmp_path / "r.jsonl").stat().st_size in synced


def test_cut_torn_tail(tmp_path):
    p = tmp_path / "log"
    assert durable.cut_torn_tail(p) == 0
    p.write_bytes(b"a\nb\ntorn")
    assert durable.cut_torn_tail(p) == 4 and p.read_bytes() == b"a\nb\n"
    p.write_bytes(b"no newline at all")
    assert durable.cut_torn_tail(p) == 17 and p.read_bytes() == b""
    with pytest.raises(durable.TableError):
        durable.append_line(p, "two\nlines")


def test_study_definition_round_trips_and_names_bad_fields(tmp_path):
    d = StudyDefinition("demo", [{"clip": "bandai_ds1/dataset-1_punch_normal_002", "frames": [40, 120],
                                  "figure": "arms", "name": "P1", "table": "punch"}, {"example": "walk"}],
                        pairs=0.25, seed=3, raters=["ann", "bob"])
    assert d.query_names() == ["P1", "walk"] and d.table_names() == ["punch", "walk"]
    for suffix in ("json", "yaml"):
        back = StudyDefinition.load(d.save(tmp_path / f"study.{suffix}"))
        assert back == d
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**d.to_dict(), "pairs": 0}))
    with pytest.raises(StudyError, match=r"bad\.json: field 'pairs'"):
        StudyDefinition.load(bad)
    bad.write_text(json.dumps({**d.to_dict(), "queries": [{"clip": "x", "frames": [5, 1], "figure": "arms"}]}))
    with pytest.raises(StudyError, match=r"bad\.json: queries\[0\]\.frames"):
        StudyDefinition.load(bad)
    bad.write_text(json.dumps({"name": "x"}))
    with pytest.raises(StudyError, match="field 'queries' is missing"):
        StudyDefinition.load(bad)
