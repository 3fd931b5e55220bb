"""The rating widget: one assembly at a time in the 3D player, O / X, skip, undo, progress.

Everything it does goes through a :class:`workbench.eval.rating.RaterSession` (the marks,
the order, the resume, the durable file); the widget only shows the session's current
assembly (``wb.play``; with ``sources=True`` its base and donor beside it) and forwards
clicks. Keyboard shortcuts: ipywidgets has no key events, so a small text box takes
``o`` (natural), ``x`` (not), ``s`` (skip), ``u`` (undo) -- click into it and type; each
key acts at once and the box clears. The rater sees "assembly k of N" and the player,
never the clips' names (labels are "assembly", "base", "donor").
"""
from __future__ import annotations

from typing import Any

import ipywidgets as widgets

from ..eval.rating import RaterSession


class RaterWidget(widgets.VBox):
    """An ipywidgets box rating ``session``'s assemblies (display it, or let it be the cell's value).

    Args:
        session: the rater's session.
        sources: show the base and donor beside the assembly (same player, one timeline).
        player: False draws no 3D player (for scripts driving the widget without a browser).
    """

    def __init__(self, session: RaterSession, sources: bool = False, player: bool = True):
        self.session, self.show_sources, self.show_player = session, sources, player
        self.heading = widgets.HTML()
        self.stage = widgets.Box(layout=widgets.Layout(min_height="40px"))
        self.o_button = widgets.Button(description="O natural", button_style="success", tooltip="key o")
        self.x_button = widgets.Button(description="X not natural", button_style="danger", tooltip="key x")
        self.skip_button = widgets.Button(description="skip", tooltip="key s")
        self.undo_button = widgets.Button(description="undo last", tooltip="key u")
        self.key_box = widgets.Text(value="", placeholder="keys: o x s u", continuous_update=True,
                                 layout=widgets.Layout(width="120px"))
        self.progress_bar = widgets.IntProgress(min=0, max=max(session.total, 1), value=session.marked,
                                            description="marked")
        self.status_label = widgets.Label()
        self.o_button.on_click(lambda _: self._do(lambda: self.session.mark("O")))
        self.x_button.on_click(lambda _: self._do(lambda: self.session.mark("X")))
        self.skip_button.on_click(lambda _: self._do(self.session.skip))
        self.undo_button.on_click(lambda _: self._do(self.session.undo))
        self.key_box.observe(self._on_keys, names="value")
        buttons = widgets.HBox([self.o_button, self.x_button, self.skip_button, self.undo_button, self.key_box])
        super().__init__([self.heading, self.stage, buttons, widgets.HBox([self.progress_bar, self.status_label])])
        self._shown: str | None = None
        self.refresh()

    def _do(self, action: Any) -> None:
        if self.session.done and action != self.session.undo:
            self.status_label.value = "all marked"
            return
        rec = action()
        self.status_label.value = "" if rec is None else f"saved: {rec['mark']}"
        self.refresh()

    def _on_keys(self, change: dict[str, Any]) -> None:
        text = str(change["new"])
        if not text:
            return
        self.key_box.value = ""               # clear first: the next key is a new change
        for k in text.lower():
            if k in "oxsu":
                rec = self.session.key(k)
                self.status_label.value = "" if rec is None else f"saved: {rec['mark']}"
        self.refresh()

    def refresh(self) -> None:
        """Show the session's current assembly and progress."""
        s = self.session
        self.progress_bar.max, self.progress_bar.value = max(s.total, 1), s.marked
        self.progress_bar.description = f"{s.marked}/{s.total}"
        done = s.done
        for b in (self.o_button, self.x_button, self.skip_button):
            b.disabled = done
        self.undo_button.disabled = not s.can_undo
        if done:
            self.heading.value = f"<b>{s.study}</b> · rater {s.rater}: all {s.total} assemblies marked, thank you."
            self.stage.children = ()
            self._shown = None
            return
        self.heading.value = f"<b>{s.study}</b> · rater {s.rater}: assembly {s.position} of {s.total}"
        current = s.current
        if current != self._shown:
            self._shown = current
            self.stage.children = (self._player(),) if self.show_player else ()

    def _player(self) -> Any:
        from . import player as _player  # wb.play, looked up at call time (being rewritten)

        m = self.session.motion()
        if self.show_sources:
            base, donor = self.session.sources() or (None, None)
            return _player.play(m, base, donor, labels=["assembly", "base", "donor"])
        return _player.play(m, labels=["assembly"])


def rate(session: RaterSession, sources: bool = False) -> RaterWidget:
    """The rating widget of ``session`` (see :class:`RaterWidget`)."""
    return RaterWidget(session, sources=sources)
