"""``workbench search`` end to end on the corpus database (conftest.corpus_build): a clip
excerpt or a BVH file as the query, --rank / --top / --one-per-clip / --overlaps, the printed
table, --csv / --json / --bvh, and one-line errors naming the bad input."""
from __future__ import annotations

import json
import re

import pandas as pd
import pytest
from test_cli import _one_error_line, run

from workbench.cli import main

pytestmark = pytest.mark.realdata

WALK = "bandai_ds1/dataset-1_walk_normal_001"
PUNCH = "bandai_ds1/dataset-1_punch_normal_002"


@pytest.fixture(scope="module")
def db_dir(corpus_build):
    return str(corpus_build[0])


def test_help(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["search", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: workbench search")
    for option in ("--frames", "--features", "--rank", "--top", "--one-per-clip", "--csv", "--json", "--db"):
        assert option in out


def test_clip_excerpt_prints_every_hit(db_dir, corpus_db, capsys) -> None:
    assert main(["search", "--db", db_dir, WALK, "--frames", "3:51"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"568 hits in 182 clips: {WALK} frames 3..51, set 'legs'"
    assert lines[1].split() == ["clip_id", "action_class", "style", "start_frame", "end_frame", "duration_s"]
    assert len(lines) == 2 + 568
    expected = corpus_db.search(corpus_db.query_from_clip(WALK, "legs", 3, 51), exclude_clip=True)
    first = lines[2].split()
    assert first[0] == expected["clip_id"].iloc[0] and first[-3:-1] == [str(expected["start_frame"].iloc[0]),
                                                                      str(expected["end_frame"].iloc[0])]


def test_ranked_top_json_and_csv(db_dir, corpus_db, capsys, tmp_path) -> None:
    csv = tmp_path / "hits.csv"
    assert main(["search", "--db", db_dir, PUNCH, "--frames", "40:120", "--features", "arms", "--rank", "--top", "10",
                 "--csv", str(csv), "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("10 hits (first 10) in ") and "ranked by DTW score" in out[0]
    assert out[1].split()[-1] == "score"
    payload = json.loads(out[-1])
    expected = corpus_db.search(corpus_db.query_from_clip(PUNCH, "arms", 40, 120), rank="dtw", exclude_clip=True,
                                max_hits=10)
    assert payload["n_hits"] == 10 and payload["ranked"] and payload["feature_set"] == "arms"
    assert [h["clip_id"] for h in payload["hits"]] == expected["clip_id"].tolist()
    assert [h["score"] for h in payload["hits"]] == pytest.approx(expected["score"].tolist())
    assert out[-2] == f"csv: {csv}"
    back = pd.read_csv(csv)
    assert back.columns.tolist() == expected.columns.tolist()
    assert back["start_frame"].tolist() == expected["start_frame"].tolist()


def test_one_per_clip_and_merge(db_dir, capsys) -> None:
    assert main(["search", "--db", db_dir, WALK, "--frames", "3:51", "--rank", "--one-per-clip", "--json"]) == 0
    hits = json.loads(capsys.readouterr().out.splitlines()[-1])["hits"]
    assert len(hits) == 182 == len({h["clip_id"] for h in hits})
    assert main(["search", "--db", db_dir, WALK, "--frames", "3:51", "--overlaps", "merge", "--json"]) == 0
    merged = json.loads(capsys.readouterr().out.splitlines()[-1])["hits"]
    assert sum(h["n_merged"] for h in merged) == 568 and len(merged) < 568


def test_bvh_file_query_and_bvh_excerpts(db_dir, mocap_dir, capsys, tmp_path) -> None:
    path = mocap_dir / f"{WALK}.bvh"
    assert main(["search", "--db", db_dir, str(path), "--frames", "3:51", "--rank", "--top", "3",
                 "--bvh", str(tmp_path / "out")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"3 hits (first 3) in 1 clips: {path} frames 3..51 (of 195), set 'legs'")
    assert all(line.split()[0] == WALK for line in lines[2:5])      # a file is no clip: its own clip is found
    assert lines[-1] == f"bvh: 3 excerpts in {tmp_path / 'out'}"
    assert len(list((tmp_path / "out").glob("*.bvh"))) == 3
    assert main(["search", "--db", db_dir, str(path), "--top", "1"]) == 0
    assert capsys.readouterr().out.startswith(f"1 hits (first 1) in 1 clips: {path} (195 frames), set 'legs'")


@pytest.mark.parametrize("args, message", [
    (["bandai_ds1/dataset-1_walk_normal_01", "--frames", "3:51"],
     "no clip 'bandai_ds1/dataset-1_walk_normal_01' in .*did you mean bandai_ds1/dataset-1_walk_normal_001"),
    ([WALK, "--frames", "3:5100"], f"clip '{WALK}': frames 3..5100 outside its native frames 0..194"),
    (["nowhere/missing.bvh"], "query file nowhere/missing.bvh does not exist"),
    ([f"MOCAP/{WALK}.bvh", "--frames", "100:999"],
     f"query file .*{WALK}.bvh: frames 100..999 outside its native frames 0..194"),
    ([WALK, "--features", "leggs"], "unknown feature set 'leggs'"),
])
def test_bad_input_is_one_line_naming_it(db_dir, mocap_dir, capsys, args, message) -> None:
    args = [a.replace("MOCAP", str(mocap_dir)) for a in args]
    assert main(["search", "--db", db_dir, *args]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("workbench: error: ")
    assert re.search(message, err[0]), err[0]


def test_bad_frames_are_a_usage_error(db_dir) -> None:
    proc = run("search", "--db", db_dir, WALK, "--frames", "3-51")
    assert proc.returncode == 2
    assert "argument --frames: invalid frames '3-51': expected A:B" in proc.stderr
    line = _one_error_line(run("search", "--db", db_dir, "nowhere/x.bvh"))
    assert "query file nowhere/x.bvh does not exist" in line
