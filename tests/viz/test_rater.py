"""The rating widget without a browser: it shows the session's current assembly in the
player (blind: labels only), its buttons and key box act through the session, progress."""
from __future__ import annotations

from _study_synthetic import SyntheticAssemblies

from workbench.eval.rating import RaterSession, final_marks
from workbench.viz.player import Player
from workbench.viz.rater import RaterWidget


def test_buttons_keys_progress_and_blind_player(tmp_path):
    src = SyntheticAssemblies(5)
    path = tmp_path / "r.jsonl"
    s = RaterSession(src, path, "a")
    w = RaterWidget(s, sources=True)
    (player,) = w.stage.children
    assert isinstance(player, Player) and player.labels == ["assembly", "base", "donor"]
    assert "hidden" not in w.heading.value and "assembly 1 of 5" in w.heading.value
    first = s.current
    w.o_button.click()
    assert final_marks(path).set_index("assembly_id").at[first, "mark"] == "O"
    assert w.progress_bar.value == 1 and w.progress_bar.description == "1/5"
    second = s.current
    w.key_box.value = "x"
    assert w.key_box.value == "" and final_marks(path).set_index("assembly_id").at[second, "mark"] == "X"
    w.key_box.value = "u"                                     # undo through the key box
    assert s.current == second and s.marked == 1
    w.skip_button.click()
    assert s.current != second
    w.undo_button.click()
    assert s.current == second
    for _ in range(4):
        w.x_button.click()
    assert s.done and w.o_button.disabled and w.stage.children == ()
    assert "all 5 assemblies marked" in w.heading.value
    assert sorted(final_marks(path)["mark"]) == ["O", "X", "X", "X", "X"]
