"""Hit lists out of the workbench: CSV of a hits table, BVH excerpts of its hits (a small
synthetic motion behind a stand-in database, then the corpus: a Bandai BVH clip and a CMU
ASF/AMC clip), atomic writes and errors naming the hit."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import workbench as wb
from workbench.database.export import export_hits, export_hits_bvh, hit_file_name
from workbench.errors import MissingPathError, OutOfRangeError, TableError, UnknownNameError
from workbench.io.bvh import parse_bvh

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 3 0
\t\t}
\t}
}
MOTION
Frames: 6
Frame Time: 0.04
0 90 0 0 0 0 0 0 0
1 90 0 10 0 0 0 5 0
2 90 0 20 0 0 0 10 0
3 90 0 30 0 0 0 15 0
4 90 0 40 0 0 0 20 0
5 90 0 50 0 0 0 25 0
"""


class StandInDatabase:
    """What export_hits_bvh asks of a database: clip(id)["frames"] and motion(id)."""

    def __init__(self) -> None:
        self.motions = {"src/one": parse_bvh(SMALL, path="one.bvh")}
        self.reads = 0

    def clip(self, clip_id: str) -> pd.Series:
        if clip_id not in self.motions:
            raise UnknownNameError(f"no clip {clip_id!r} in the stand-in")
        return pd.Series({"frames": self.motions[clip_id].n_frames})

    def motion(self, clip_id: str):
        self.reads += 1
        return self.motions[clip_id]


def _hits(rows: list[tuple[str, int, int]]) -> pd.DataFrame:
    return pd.DataFrame({"clip_id": [r[0] for r in rows], "action_class": "walk", "start_frame": [r[1] for r in rows],
                         "end_frame": [r[2] for r in rows], "score": [0.25, math.inf, 0.5][:len(rows)]})


def test_csv_has_a_header_and_every_row(tmp_path: Path) -> None:
    hits = _hits([("src/one", 1, 3), ("src/one", 0, 5)])
    hits["style"] = pd.array(["happy", None], dtype="string")
    out = export_hits(hits, tmp_path / "hits.csv")
    lines = out.read_text().splitlines()
    assert lines[0] == "clip_id,action_class,start_frame,end_frame,score,style"
    assert lines[1:] == ["src/one,walk,1,3,0.25,happy", "src/one,walk,0,5,inf,"]
    back = pd.read_csv(out)
    assert back["start_frame"].tolist() == [1, 0] and back["score"].tolist() == [0.25, math.inf]
    assert wb.export_hits is export_hits
    assert [p.name for p in tmp_path.iterdir()] == ["hits.csv"]          # no temp file left


def test_csv_errors(tmp_path: Path) -> None:
    with pytest.raises(MissingPathError, match="does not exist"):
        export_hits(_hits([("src/one", 1, 3)]), tmp_path / "nowhere" / "hits.csv")
    with pytest.raises(MissingPathError, match="is a folder"):
        export_hits(_hits([("src/one", 1, 3)]), tmp_path)
    with pytest.raises(wb.WrongTypeError, match="DataFrame"):
        export_hits([("src/one", 1, 3)], tmp_path / "h.csv")  # type: ignore[arg-type]


def test_csv_write_is_atomic(tmp_path: Path, monkeypatch) -> None:
    """A failure while the rows are written leaves the old file as it was and no temp file."""
    target = tmp_path / "hits.csv"
    target.write_text("old\n")

    def broken(self, f, index=True):
        f.write("clip_id,start")
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_csv", broken)
    with pytest.raises(OSError, match="disk full"):
        export_hits(_hits([("src/one", 1, 3)]), target)
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["hits.csv"]


def test_bvh_excerpts_are_the_native_frames(tmp_path: Path) -> None:
    db = StandInDatabase()
    paths = export_hits_bvh(_hits([("src/one", 1, 3), ("src/one", 0, 5), ("src/one", 4, 4)]), tmp_path / "out", db)
    assert [p.name for p in paths] == ["0000_src__one_1-3.bvh", "0001_src__one_0-5.bvh", "0002_src__one_4-4.bvh"]
    assert db.reads == 1                                  # one read per clip
    source = db.motions["src/one"]
    for path, (s, e) in zip(paths, [(1, 3), (0, 5), (4, 4)]):
        m = wb.load_motion(path)
        assert m.n_frames == e - s + 1 and m.fps == source.fps and m.skeleton.joint_names == ("Hips", "Chest")
        np.testing.assert_allclose(m.global_positions(), source.global_positions()[s:e + 1], atol=1e-6)
    assert hit_file_name(12, "cmu asf/07:05", 3, 9) == "0012_cmu_asf__07_05_3-9.bvh"


@pytest.mark.parametrize("rows, error, message", [
    ([("src/one", 1, 3), ("src/two", 0, 1)], UnknownNameError, r"hit 1 \(clip 'src/two'\): no clip"),
    ([("src/one", 2, 6)], OutOfRangeError, r"hit 0 \(clip 'src/one'\): frames 2..6 outside the clip's 0..5"),
    ([("src/one", 3, 2)], OutOfRangeError, r"hit 0 \(clip 'src/one'\): frames 3..2"),
    ([("src/one", 1.5, 3)], TableError, r"hit 0 \(clip 'src/one'\): frames 1.5..3.0 are not whole numbers"),
])
def test_bvh_errors_name_the_hit_before_anything_is_written(tmp_path: Path, rows, error, message) -> None:
    with pytest.raises(error, match=message):
        export_hits_bvh(_hits(rows), tmp_path / "out", StandInDatabase())
    assert not (tmp_path / "out").exists()


def test_bvh_folder_errors(tmp_path: Path) -> None:
    with pytest.raises(TableError, match=r"lacks column\(s\) \['end_frame'\]"):
        export_hits_bvh(_hits([("src/one", 1, 3)]).drop(columns="end_frame"), tmp_path, StandInDatabase())
    with pytest.raises(MissingPathError, match="does not exist"):
        export_hits_bvh(_hits([("src/one", 1, 3)]), tmp_path / "a" / "b", StandInDatabase())
    (tmp_path / "file").write_text("")
    with pytest.raises(MissingPathError, match="is a file"):
        export_hits_bvh(_hits([("src/one", 1, 3)]), tmp_path / "file", StandInDatabase())


@pytest.mark.realdata
def test_corpus_hits_as_bvh_and_csv(corpus_db, tmp_path: Path) -> None:
    """A ranked walk search's best hits, a Bandai BVH clip and a CMU ASF/AMC clip, as BVH."""
    q = corpus_db.query_from_clip("bandai_ds1/dataset-1_walk_normal_001", "legs", 3, 51)
    hits = corpus_db.search(q, rank="dtw", exclude_clip=True, max_hits=2)
    amc = corpus_db.search(q, exclude_clip=True)
    amc = amc[amc["clip_id"].str.startswith("cmu_asfamc/")].head(1)
    assert len(amc) == 1
    table = pd.concat([hits, amc], ignore_index=True)
    paths = corpus_db.export_hits_bvh(table, tmp_path / "bvh")
    assert len(paths) == 3
    for path, hit in zip(paths, table.itertuples()):
        m = wb.load_motion(path)
        source = corpus_db.motion(hit.clip_id)
        assert m.n_frames == hit.end_frame - hit.start_frame + 1 and m.fps == source.fps
        # float32-stored rotations written with 12 digits: positions within a micrometre of the source's
        scale = np.abs(source.global_positions()).max()
        np.testing.assert_allclose(m.global_positions(), source.global_positions()[hit.start_frame:hit.end_frame + 1],
                                   atol=1e-6 * scale)
    back = pd.read_csv(export_hits(table, tmp_path / "hits.csv"))
    assert back.columns.tolist() == table.columns.tolist()
    assert back["clip_id"].tolist() == table["clip_id"].tolist()
    np.testing.assert_allclose(back["score"].to_numpy()[:2], table["score"].to_numpy()[:2])
