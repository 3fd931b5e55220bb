"""The key-frame editor (thesis section 3, Figs. 11 and 12) with live features and search.

``wb.editor(db)`` returns a :class:`KeyframeEditor`, an ipywidgets box:

- the control panel (Fig. 12): key-frame selector with add / delete / duplicate / move in
  time, joint selector by canonical role and by the rig's own joint name (kept in step),
  three orientation sliders (the joint's Euler angles in its own BVH order, degrees), three
  root-position sliders (file units), motion length, interpolation (slerp / spline), undo;
- the 3D view: a :class:`~workbench.viz.player.Player` of the interpolated motion, redrawn
  while a slider moves (``set_clip_positions``), the selected joint highlighted, with the
  player's own timeline slider and Play;
- live features beside it (what the thesis's generator lacks): for the current frame, each
  feature of the chosen set with its continuous quantity, its thresholds and its value
  (``F3 right elbow bent 97°, on below 110° (off above 120°): 1``), and the segment
  sequence of the whole edited motion as the query that would be sent;
- Search: retrieval of the edited motion on the database, the hits as a list of rows
  (class, clip, frames) and their class counts; choosing a row plays that hit beside the
  query (``play_hit`` of the player when it has one, else both clips in one player).

Every state change is a plain method (``select_key``, ``add_key``, ``select_joint``,
``set_joint_angles``, ``set_root_position``, ``set_length``, ``set_interpolation``,
``undo``, ``search``, ``play_hit``, ...), so a notebook drives the editor from code and the
tests run without a browser; the widgets' callbacks only call these methods. The edited
sequence is a :class:`workbench.ops.keyframes.KeyframeSequence`; every edit replaces it by
a new immutable one and pushes the old one on the undo stack (a run of slider moves on the
same control is one undo step).

Cost of a slider move: one ``to_motion()`` of the sequence and one forward kinematics pass
for the 3D view, sent first (while paused the player moves only the objects whose pose
changed, a few small messages; :meth:`Player.set_clip_positions`); then, once the slider
rests (:data:`LIVE_DEBOUNCE_S`), the canonical positions, the feature quantities and the
query of the whole motion for the live readout (~15 ms for 120 frames). The body map, the
player's scene and the widgets are built once.

For tests and benchmarks the editor exposes its kernel state as JSON in a hidden
``ipywidgets.Text`` (``editor.state``, DOM class ``wb-editor-state``): key, joint, angles,
root, frames, a digest of the motion's positions (``motion_digest``), the current frame's
feature values, the number of query segments, hits and edits, and the hit being played.
The editor box has the DOM class ``wb-editor``, its parts ``wb-editor-angle-0`` .. ``-2``,
``wb-editor-root-0`` .. ``-2``, ``wb-editor-features``, ``wb-editor-segments``,
``wb-editor-search``, ``wb-editor-hits`` and ``wb-editor-hit-view``.
"""
from __future__ import annotations

import asyncio
import html
import json
from typing import Any

import ipywidgets as widgets
import numpy as np
import pandas as pd

from ..core.body import BodyMap, canonical_positions
from ..core.motion import Motion
from ..core.roles import ROLES
from ..errors import DisplayError, OutOfRangeError, QueryError, WorkbenchError
from ..features.quantities import feature_quantities
from ..features.registry import DEFAULT_REGISTRY, FeatureRegistry
from ..ops.keyframes import KeyframeSequence, example_queries
from ..retrieval.index import counts_by_class
from ..retrieval.query import RetrievalQuery, infer_body_map, query_from_values
from . import player as player_module
from .player import Player, play

__all__ = ["KeyframeEditor", "editor", "role_label"]

#: Units of feature quantities as shown in the readout.
_UNIT_TEXT = {"deg": "°"}

#: Seconds a slider must rest before the live readout of a slider edit is recomputed (the
#: 3D view is redrawn at once); only while the kernel's event loop runs, i.e. in a notebook.
#: Long enough that the readout's HTML (three tables re-laid out in the page) reaches the
#: browser after the moved figure is drawn: in headless Chromium the figure's messages
#: arrive 50-100 ms after the slider input and the canvas changes 100-150 ms after it on
#: a loaded machine; at 0.06 s the readout arrived in the same frames and delayed them.
LIVE_DEBOUNCE_S = 0.15

#: Range of the orientation sliders, degrees.
ANGLE_RANGE = (-180.0, 180.0)


def role_label(role: str) -> str:
    """``"r_elbow"`` -> ``"right elbow"`` (how the joint selector names a canonical role)."""
    side, _, part = role.partition("_")
    return {"l": f"left {part}", "r": f"right {part}"}.get(side, role) if part else role


def _fmt_quantity(value: float, unit: str | None) -> str:
    if unit is None or not np.isfinite(value):
        return "–"
    symbol = _UNIT_TEXT.get(unit)
    return f"{value:.0f}{symbol}" if symbol else f"{value:.2f} {unit}"


def _rule_text(row: pd.Series) -> str:
    """``"on below 110° (off above 120°)"`` from a thresholds row."""
    unit = row["unit"]
    if unit is None or pd.isna(row["on"]):
        return "no quantity"
    on, off = _fmt_quantity(row["on"], unit), _fmt_quantity(row["off"], unit)
    if row["switches_on"] == "below":
        return f"on below {on} (off above {off})"
    if row["switches_on"] == "above":
        return f"on above {on} (off below {off})"
    return f"forward above {on}, backward below -{on}"


class KeyframeEditor(widgets.VBox):
    """The key-frame editor widget (module doc). Build it with :func:`editor`.

    Attributes (read-only by convention; change them through the methods):
        db: the database searched. feature_set: the set shown and searched.
        sequence: the current :class:`KeyframeSequence`; history: the undo stack (oldest first).
        key: frame number of the selected key; joint: index of the selected joint.
        motion: ``sequence.to_motion()``; body_map: its canonical roles.
        quantities: :class:`~workbench.features.FeatureQuantities` of the whole motion;
        values: ``(analysis_frames, n)`` int8 features; query: the :class:`RetrievalQuery`
        of the whole motion (None when nothing stable is left); hits: last search's table.
        player: the 3D view; hit_player: the player of the chosen hit (or None).
    """

    def __init__(
        self,
        db: Any,
        sequence: KeyframeSequence,
        feature_set: str = "arms",
        *,
        fuzzy: bool | str = "transitions",
        exclude_clip: str | None = None,
        max_hits: int | None = None,
        registry: FeatureRegistry = DEFAULT_REGISTRY,
        width: int = 460,
        height: int = 380,
    ) -> None:
        self.db = db
        self.registry = registry
        self.feature_set = registry.feature_set(feature_set).name
        self.fuzzy, self.exclude_clip, self.max_hits = fuzzy, exclude_clip, max_hits
        self.analysis_fps = float(getattr(db, "analysis_fps", 30.0))
        self.sequence = sequence
        self.history: list[KeyframeSequence] = []
        self._last_edit: tuple | None = None   # the control of the last edit (one undo step per drag)
        self._syncing = False                    # True while widgets are set from the state
        self.edits = 0
        self.hits: pd.DataFrame | None = None
        self.hit_player: Any = None
        self._hit_playing: str | None = None
        self.query: RetrievalQuery | None = None
        self._from_slider = False                # an edit from a slider: its readout may be debounced
        self._pending: asyncio.TimerHandle | None = None
        self._live_stale = True
        self._drawn_frame: int | None = None
        fs = registry.feature_set(feature_set)
        self._descriptions = [registry.feature(n).description.split(":")[0] for n in fs.features]
        self._rules: list[str] = []
        self.motion: Motion = sequence.to_motion()
        self._positions = self.motion.global_positions()     # FK once per edit
        self.body_map: BodyMap = sequence.body_map or infer_body_map(self.motion)
        self.key = int(sequence.key_frames[0])
        self.joint = self._default_joint()
        self._build_widgets(width, height)
        self._refresh(motion_changed=False)

    # -- construction -------------------------------------------------------------------
    def _default_joint(self) -> int:
        for role in ("r_elbow", "root"):
            name = self.body_map.roles.get(role)
            if name:
                return self.sequence.joint_index(name)
        return 0

    def _role_of_joint(self) -> dict[str, str]:
        """Rig joint name -> canonical role (the first role naming it)."""
        out: dict[str, str] = {}
        for role in ROLES:
            name = self.body_map.roles.get(role)
            if name and name not in out:
                out[name] = role
        return out

    def _build_widgets(self, width: int, height: int) -> None:
        names = list(self.sequence.skeleton.joint_names)
        self._roles = self._role_of_joint()
        unit = self.body_map.unit_to_metres
        root0 = self.sequence.root_position(self.key)
        narrow = widgets.Layout(width="290px")
        self.key_select = widgets.Dropdown(description="key", layout=narrow)
        self.key_target = widgets.BoundedIntText(value=0, min=0, max=10**6, description="frame",
                                                 layout=widgets.Layout(width="150px"))
        self.add_button = widgets.Button(description="add", tooltip="add a key at 'frame' (the interpolated pose)",
                                         layout=widgets.Layout(width="70px"))
        self.duplicate_button = widgets.Button(description="duplicate", tooltip="copy the selected key to 'frame'",
                                               layout=widgets.Layout(width="80px"))
        self.move_button = widgets.Button(description="move", tooltip="move the selected key to 'frame'",
                                          layout=widgets.Layout(width="70px"))
        self.delete_button = widgets.Button(description="delete", tooltip="delete the selected key",
                                            layout=widgets.Layout(width="70px"))
        self.role_select = widgets.Dropdown(
            options=[("–", "")] + [(role_label(r), r) for r in ROLES if self.body_map.roles.get(r)],
            description="role", layout=narrow)
        self.joint_select = widgets.Dropdown(options=names, description="joint", layout=narrow)
        self.angle_sliders = [
            widgets.FloatSlider(min=ANGLE_RANGE[0], max=ANGLE_RANGE[1], step=1.0, continuous_update=True,
                                readout_format=".0f", layout=narrow)
            for _ in range(3)
        ]
        span = 2.0 / unit                                  # +-2 m around the first key's root
        self.root_sliders = [
            widgets.FloatSlider(value=float(root0[k]), min=float(root0[k] - span), max=float(root0[k] + span),
                                step=0.01 / unit, continuous_update=True, description=f"root {axis}",
                                readout_format=".3g", layout=narrow)
            for k, axis in enumerate("xyz")
        ]
        self.length_input = widgets.BoundedIntText(value=self.sequence.n_frames, min=1, max=100_000,
                                                   description="frames", layout=widgets.Layout(width="150px"))
        self.interpolation = widgets.ToggleButtons(options=["slerp", "spline"], value=self.sequence.interpolation,
                                                   tooltips=["quaternion slerp between keys",
                                                             "C1 spline through the keys"],
                                                   style={"button_width": "70px"})
        self.undo_button = widgets.Button(description="undo", icon="undo", tooltip="undo the last edit",
                                          layout=widgets.Layout(width="80px"))
        self.status = widgets.HTML()
        for k, s in enumerate(self.angle_sliders):
            s.add_class(f"wb-editor-angle-{k}")
        for k, s in enumerate(self.root_sliders):
            s.add_class(f"wb-editor-root-{k}")

        self.player: Player = play(self.motion, up=self.body_map.up if self.body_map.up in ("y", "z") else "y",
                                   width=width, height=height)
        self.features_html = widgets.HTML(layout=widgets.Layout(width="330px"))
        self.features_html.add_class("wb-editor-features")
        self.segments_html = widgets.HTML(layout=widgets.Layout(width="330px"))
        self.segments_html.add_class("wb-editor-segments")
        self.search_button = widgets.Button(description="Search", icon="search", button_style="primary",
                                            tooltip=f"retrieve the edited motion ({self.feature_set})")
        self.search_button.add_class("wb-editor-search")
        self.hits_summary = widgets.HTML()
        self.hits_select = widgets.Select(options=[], rows=8, layout=widgets.Layout(width="560px"))
        self.hits_select.add_class("wb-editor-hits")
        self.hit_view = widgets.VBox()
        self.hit_view.add_class("wb-editor-hit-view")
        self.state = widgets.Text(layout=widgets.Layout(display="none"))
        self.state.add_class("wb-editor-state")

        controls = widgets.VBox([
            widgets.HTML("<b>key frames</b>"), self.key_select,
            widgets.HBox([self.key_target]),
            widgets.HBox([self.add_button, self.duplicate_button, self.move_button, self.delete_button]),
            widgets.HTML("<b>joint</b>"), self.role_select, self.joint_select, *self.angle_sliders,
            widgets.HTML("<b>root</b>"), *self.root_sliders,
            widgets.HTML("<b>motion</b>"), self.length_input, self.interpolation,
            widgets.HBox([self.undo_button]), self.status,
        ], layout=widgets.Layout(width="300px"))
        live = widgets.VBox([self.features_html, self.segments_html])
        search = widgets.VBox([widgets.HBox([self.search_button, self.hits_summary]), self.hits_select,
                               self.hit_view])
        super().__init__(children=[
            widgets.HBox([controls, self.player, live], layout=widgets.Layout(flex_flow="row wrap")),
            search, self.state,
        ])
        self.add_class("wb-editor")

        self.key_select.observe(self._on_key, names="value")
        self.role_select.observe(self._on_role, names="value")
        self.joint_select.observe(self._on_joint, names="value")
        for s in self.angle_sliders:
            s.observe(self._on_angle, names="value")
        for s in self.root_sliders:
            s.observe(self._on_root, names="value")
        self.length_input.observe(self._on_length, names="value")
        self.interpolation.observe(self._on_interpolation, names="value")
        self.player.slider.observe(self._on_frame, names="value")
        self.add_button.on_click(lambda _: self._guard(self.add_key, self.key_target.value))
        self.duplicate_button.on_click(lambda _: self._guard(self.duplicate_key, self.key_target.value))
        self.move_button.on_click(lambda _: self._guard(self.move_key, self.key_target.value))
        self.delete_button.on_click(lambda _: self._guard(self.delete_key))
        self.undo_button.on_click(lambda _: self._guard(self.undo))
        self.search_button.on_click(lambda _: self._guard(self.search))
        self.hits_select.observe(self._on_hit, names="value")

    # -- reading ------------------------------------------------------------------------
    @property
    def frame(self) -> int:
        """The timeline frame shown (the motion's frame)."""
        return int(self.player.slider.value)

    @property
    def joint_name(self) -> str:
        return self.sequence.skeleton.joint_names[self.joint]

    def joint_angles(self) -> np.ndarray:
        """``(3,)`` degrees: the selected joint's Euler angles at the selected key (own order)."""
        return np.asarray(self.sequence.joint_euler(self.key, self.joint), dtype=np.float64)

    def analysis_frame(self, frame: int | None = None) -> int:
        """Row of the analysis-rate tables (``quantities``, ``values``) showing motion frame ``frame``."""
        frame = self.frame if frame is None else int(frame)
        n = len(self.quantities.values)
        return int(min(max(round(frame * self.analysis_fps / self.motion.fps), 0), n - 1))

    def feature_table(self, frame: int | None = None) -> pd.DataFrame:
        """The live readout as a table: one row per feature of the set at motion frame
        ``frame`` (default the current one): description, quantity, unit, rule, value."""
        self._flush_live()
        a = self.analysis_frame(frame)
        th = self.quantities.thresholds
        rows = []
        for j, name in enumerate(th.index):
            q = float(self.quantities.values[name].iloc[a])
            rows.append({"feature": name, "description": self.registry.feature(name).description.split(":")[0],
                         "quantity": q, "unit": th.loc[name, "unit"], "shown": _fmt_quantity(q, th.loc[name, "unit"]),
                         "rule": _rule_text(th.loc[name]), "value": int(self.values[a, j])})
        return pd.DataFrame(rows).set_index("feature")

    # -- editing (each replaces the sequence; the old one goes on the undo stack) -----------
    def load(self, sequence: KeyframeSequence) -> None:
        """Edit another sequence (same rig); the current one goes on the undo stack."""
        if sequence.skeleton.joint_names != self.sequence.skeleton.joint_names:
            raise DisplayError("load(): the editor's 3D view is built for one rig; make a new editor "
                                 "for a sequence on another skeleton")
        self._edit(sequence, ("load",), key=int(sequence.key_frames[0]))
        self.select_key(self.key)
        self.player.reset_view()                 # another motion: frame it whole

    def select_key(self, frame: int) -> None:
        """Select key frame ``frame`` (its pose is what the sliders edit; the view goes there)."""
        self.sequence.key_index(frame)     # raises a clear error when there is no such key
        self.key = int(frame)
        self._last_edit = None
        self.player.set_frame(min(self.key, self.motion.n_frames - 1))
        self._sync_controls()

    def add_key(self, frame: int, copy_from: int | None = None) -> None:
        """Add a key at ``frame``: the interpolated pose there, or a copy of key ``copy_from``."""
        self._edit(self.sequence.with_key(int(frame), copy_from=copy_from), ("add", frame), key=int(frame))
        self.select_key(int(frame))

    def duplicate_key(self, to: int) -> None:
        """Copy the selected key's pose to a new key at frame ``to``."""
        self.add_key(int(to), copy_from=self.key)

    def delete_key(self, frame: int | None = None) -> None:
        """Delete key ``frame`` (default the selected one); at least one key stays."""
        frame = self.key if frame is None else int(frame)
        sequence = self.sequence.without_key(frame)
        keys = sequence.key_frames
        nearest = int(keys[np.argmin(np.abs(keys - frame))])
        self._edit(sequence, ("delete", frame), key=nearest if frame == self.key else self.key)
        self.select_key(self.key)

    def move_key(self, to: int) -> None:
        """Move the selected key to frame ``to``."""
        self._edit(self.sequence.moved_key(self.key, int(to)), ("move", self.key), key=int(to))
        self.select_key(int(to))

    def select_joint(self, joint: int | str) -> None:
        """Select a joint by index, rig name, or canonical role (``"right elbow"``, ``"r_elbow"``)."""
        if isinstance(joint, str) and joint.replace(" ", "_") in self.body_map.roles:
            joint = self.body_map.roles[joint.replace(" ", "_")] or joint
        elif isinstance(joint, str) and joint.startswith(("left ", "right ")):
            side, _, part = joint.partition(" ")
            joint = self.body_map.roles.get(f"{side[0]}_{part.replace(' ', '_')}") or joint
        self.joint = self.sequence.joint_index(joint)
        self._last_edit = None
        self._sync_controls()
        self.player.highlight_joint(0, self.joint)

    def set_joint_angles(self, angles_deg: Any) -> None:
        """Set the selected joint's three Euler angles (degrees, its own order) at the selected key."""
        angles = np.asarray(angles_deg, dtype=np.float64).reshape(3)
        self._edit(self.sequence.with_joint_euler(self.key, self.joint, angles), ("angles", self.key, self.joint))

    def set_angle(self, axis: int, degrees: float) -> None:
        """Set one of the selected joint's Euler angles (``axis`` 0..2 in its own order)."""
        angles = self.joint_angles()
        angles[int(axis)] = float(degrees)
        self.set_joint_angles(angles)

    def set_root_position(self, xyz: Any) -> None:
        """Set the root translation (file units) at the selected key."""
        self._edit(self.sequence.with_root_position(self.key, np.asarray(xyz, dtype=np.float64).reshape(3)),
                   ("root", self.key))

    def set_pose_from(self, motion: Motion, motion_frame: int) -> None:
        """Copy frame ``motion_frame`` of a clip (same rig) into the selected key."""
        self._edit(self.sequence.with_pose_from(self.key, motion, int(motion_frame)), ("pose", self.key))
        self.player.reset_view()                 # a copied pose may stand elsewhere: frame it whole

    def set_length(self, n_frames: int) -> None:
        """Set the motion length in frames."""
        self._edit(self.sequence.with_length(int(n_frames)), ("length",))

    def set_interpolation(self, method: str) -> None:
        """``"slerp"`` or ``"spline"``."""
        self._edit(self.sequence.with_interpolation(method), ("interpolation",))

    def undo(self) -> bool:
        """Go back to the sequence before the last edit; False when there is nothing to undo."""
        if not self.history:
            return False
        self.sequence = self.history.pop()
        self._last_edit = None
        if not np.any(self.sequence.key_frames == self.key):
            self.key = int(self.sequence.key_frames[0])
        self._sequence_changed()
        self._sync_controls()
        return True

    def _edit(self, sequence: KeyframeSequence, control: tuple, key: int | None = None) -> None:
        """Make ``sequence`` current (``key``: the key selected in it, default unchanged);
        a run of edits of one control (``control``) is one undo step."""
        if control != self._last_edit or not self.history:
            self.history.append(self.sequence)
        self._last_edit = control
        self.sequence = sequence
        if key is not None:
            self.key = int(key)
        elif not np.any(sequence.key_frames == self.key):
            self.key = int(sequence.key_frames[0])
        self.edits += 1
        self._sequence_changed()

    def _sequence_changed(self) -> None:
        self.motion = self.sequence.to_motion()
        self._positions = self.motion.global_positions()
        # the 3D view first (what the eye waits for), then the live readout
        self.player.set_clip_positions(0, self._positions)
        self._refresh(motion_changed=True)

    # -- search -------------------------------------------------------------------------
    def search(self) -> pd.DataFrame:
        """Retrieve the edited motion's query on the database; fills the hit list and
        returns the hits table (``db.search``'s columns)."""
        self._flush_live()
        if self.query is None:
            raise QueryError(f"search(): the edited motion has no stable {self.feature_set} segment to "
                                 "search for (every segment is a transition)")
        hits = self.db.search(self.query, exclude_clip=self.exclude_clip, max_hits=self.max_hits)
        self.hits = hits.reset_index(drop=True)
        counts = counts_by_class(self.hits) if len(self.hits) else None
        summary = ", ".join(f"{r.action_class} {r.hits}" for r in counts.itertuples()) if counts is not None else ""
        self.hits_summary.value = (f"<b>{len(self.hits)} hits</b> ({self.feature_set}): {html.escape(summary)}"
                                   if len(self.hits) else f"<b>no hits</b> ({self.feature_set})")
        labels = [f"{r.action_class:<10} {r.clip_id}  frames {r.start_frame}–{r.end_frame}"
                  for r in self.hits.itertuples()]
        self._syncing = True
        try:
            self.hits_select.options = [(text, i) for i, text in enumerate(labels)]
            self.hits_select.value = None
        finally:
            self._syncing = False
        self._write_state()
        return self.hits

    def play_hit(self, i: int) -> Any:
        """Play hit ``i`` of the last search beside the query motion (in ``hit_view``)."""
        if self.hits is None or not 0 <= int(i) < len(self.hits):
            raise OutOfRangeError(f"play_hit({i}): no such hit (last search: "
                                 f"{0 if self.hits is None else len(self.hits)} hits)")
        hit = self.hits.iloc[int(i)]
        # the in-browser player's play_hit when the player has one (aligned at the hit's start)
        player_play_hit = getattr(player_module, "play_hit", None)
        if player_play_hit is not None:
            viewer = player_play_hit(self.db, hit, query=self.motion)
        else:
            clip = self.db.motion(hit["clip_id"])
            excerpt = clip[int(hit["start_frame"]):int(hit["end_frame"]) + 1]
            clip_map = infer_body_map(clip)
            ups = [m.up if m.up in ("y", "z") else "y" for m in (self.body_map, clip_map)]
            viewer = play(self.motion, excerpt, up=ups,
                          unit_scale=[self.body_map.unit_to_metres, clip_map.unit_to_metres],
                          labels=["query", f"{hit['action_class']}: {str(hit['clip_id']).split('/')[-1]}"],
                          width=640, height=320)
        self.hit_player = viewer
        self._hit_playing = f"{hit['clip_id']} {hit['start_frame']}-{hit['end_frame']}"
        self.hit_view.children = (widgets.HTML(f"hit {int(i)}: {html.escape(self._hit_playing)}"), viewer)
        self._write_state()
        return viewer

    # -- redrawing ------------------------------------------------------------------------
    def _refresh(self, motion_changed: bool) -> None:
        """Recompute and redraw the live readout; edits made from the sliders while the
        kernel's event loop runs are debounced (:data:`LIVE_DEBOUNCE_S`): a drag redraws the
        figure at every step and the readout once it pauses."""
        if not motion_changed:                       # first draw
            self._live_stale = True
            self._flush_live()
            self._sync_controls()
            self.player.highlight_joint(0, self.joint)
            return
        if self._from_slider and LIVE_DEBOUNCE_S > 0:
            try:
                loop = asyncio.get_running_loop()
            except RuntimeError:
                loop = None
            if loop is not None:
                if self._pending is not None:
                    self._pending.cancel()
                self._pending = loop.call_later(LIVE_DEBOUNCE_S, self._flush_live)
                self._live_stale = True
                return
        self._live_stale = True
        self._flush_live()

    def _flush_live(self) -> None:
        """Bring the live readout up to date with the motion (no-op when it is)."""
        if self._pending is not None:
            self._pending.cancel()
            self._pending = None
        if not self._live_stale:
            return
        self._live_stale = False
        pos = canonical_positions(self.motion, self.body_map, fps=self.analysis_fps)
        self.quantities = feature_quantities(pos, self.analysis_fps, self.feature_set, registry=self.registry)
        self._quantity_array = self.quantities.values.to_numpy()
        self.values = self.registry.compute_features(pos, self.analysis_fps, self.feature_set)
        try:
            self.query = query_from_values(self.values, self.feature_set, self.fuzzy, analysis_fps=self.analysis_fps,
                                           description=f"edited {self.sequence.name or 'motion'}",
                                           registry=self.registry)
        except WorkbenchError:
            self.query = None
        self._segment_rows: list[tuple[int, int, str]] = []
        if self.query is not None and self.query.segments is not None:
            seg = self.query.segments
            names = [c for c in seg.columns if c not in ("seg_no", "start_frame", "end_frame", "frames", "code")]
            vectors = seg[names].to_numpy()
            for no, a, b, v in zip(seg["seg_no"], seg["start_frame"], seg["end_frame"], vectors):
                self._segment_rows.append((int(a), int(b), f"<td>{no}</td><td>{a}–{b}</td>"
                                                           f"<td>({', '.join(str(int(x)) for x in v)})</td>"))
            self._segment_header = (f"<div><b>query</b> ({self.feature_set}, fuzzy {self.query.fuzzy}): "
                                    f"{len(seg)} segments</div><table class='wb-segment-table' style='font-size:12px'>"
                                    f"<tr><th>seg</th><th>frames</th><th>({', '.join(names)})</th></tr>")
        self._drawn_frame = None
        self._draw_live()

    def _draw_live(self) -> None:
        """Features and segments at the current frame, and the state Text."""
        if self._live_stale:
            return                                   # drawn when the debounced refresh runs
        a = self.analysis_frame()
        if a != self._drawn_frame:
            self._drawn_frame = a
            self._draw_features(a)
            self._draw_segments(a)
        self._write_state()

    def _draw_features(self, a: int) -> None:
        th = self.quantities.thresholds
        if not self._rules:                          # the thresholds do not change with the motion
            self._rules = [_rule_text(th.iloc[j]) for j in range(len(th))]
        rows = []
        for j, name in enumerate(th.index):
            unit, value = th["unit"].iloc[j], int(self.values[a, j])
            rows.append(
                f"<tr><td><b>{html.escape(name)}</b></td><td>{html.escape(self._descriptions[j])}</td>"
                f"<td style='text-align:right'><b>{html.escape(_fmt_quantity(self._quantity_array[a, j], unit))}</b>"
                f"</td><td>{html.escape(self._rules[j])}</td>"
                f"<td style='text-align:center;background:{'#cfe8cf' if value == 1 else '#eeeeee'}'>{value}</td></tr>")
        self.features_html.value = (
            f"<div><b>{self.feature_set}</b> at frame {self.frame} "
            f"({self.frame / self.motion.fps:.2f} s)</div>"
            f"<table class='wb-feature-table' style='font-size:12px'>{''.join(rows)}</table>")

    def _draw_segments(self, a: int) -> None:
        if not self._segment_rows:
            self.segments_html.value = "<div><b>query</b>: nothing stable to search for</div>"
            return
        rows = "".join(f"<tr style='{'background:#fff2bf' if lo <= a <= hi else ''}'>{cells}</tr>"
                       for lo, hi, cells in self._segment_rows)
        self.segments_html.value = f"{self._segment_header}{rows}</table>"

    def _sync_controls(self) -> None:
        """Set every control from the state without firing edits."""
        self._syncing = True
        try:
            keys = [int(f) for f in self.sequence.key_frames]
            self.key_select.options = [(f"key {k}: frame {f}", f) for k, f in enumerate(keys)]
            self.key_select.value = self.key
            name = self.joint_name
            self.joint_select.value = name
            self.role_select.value = self._roles.get(name, "")
            order = self.sequence.skeleton.rotation_order(self.joint)
            for s, axis, angle in zip(self.angle_sliders, order, self.joint_angles()):
                s.description = f"{axis} rot"
                s.value = float(angle)
            for s, x in zip(self.root_sliders, self.sequence.root_position(self.key)):
                s.min, s.max = min(s.min, float(x)), max(s.max, float(x))
                s.value = float(x)
            self.length_input.value = int(self.sequence.n_frames)
            self.interpolation.value = self.sequence.interpolation
        finally:
            self._syncing = False
        self._write_state()

    def _write_state(self) -> None:
        a = self.analysis_frame()
        self.state.value = json.dumps({
            "key": self.key, "keys": [int(f) for f in self.sequence.key_frames], "joint": self.joint_name,
            "angles": [round(float(x), 4) for x in self.joint_angles()],
            "root": [round(float(x), 4) for x in self.sequence.root_position(self.key)],
            "n_frames": int(self.motion.n_frames), "frame": self.frame,
            "motion_digest": round(float(np.abs(self._positions).sum()), 3),
            "features": [int(v) for v in self.values[a]],
            "segments": 0 if self.query is None else len(self.query), "edits": self.edits,
            "undo_depth": len(self.history), "hits": None if self.hits is None else len(self.hits),
            "hit_playing": self._hit_playing,
        })

    # -- widget callbacks (they only call the methods above) --------------------------------
    def _guard(self, method: Any, *args: Any) -> None:
        """Run an edit from a widget; a workbench error is shown in the status line."""
        try:
            method(*args)
            self.status.value = ""
        except WorkbenchError as err:
            self.status.value = f"<span style='color:#b00020'>{html.escape(str(err))}</span>"

    def _on_key(self, change: dict) -> None:
        if not self._syncing and change["new"] is not None:
            self._guard(self.select_key, int(change["new"]))

    def _on_role(self, change: dict) -> None:
        if not self._syncing and change["new"]:
            self._guard(self.select_joint, change["new"])

    def _on_joint(self, change: dict) -> None:
        if not self._syncing and change["new"]:
            self._guard(self.select_joint, change["new"])

    def _on_angle(self, change: dict) -> None:
        if not self._syncing:
            self._slider_edit(self.set_joint_angles, [s.value for s in self.angle_sliders])

    def _on_root(self, change: dict) -> None:
        if not self._syncing:
            self._slider_edit(self.set_root_position, [s.value for s in self.root_sliders])

    def _slider_edit(self, method: Any, values: list[float]) -> None:
        self._from_slider = True
        try:
            self._guard(method, values)
        finally:
            self._from_slider = False

    def _on_length(self, change: dict) -> None:
        if not self._syncing:
            self._guard(self.set_length, int(change["new"]))

    def _on_interpolation(self, change: dict) -> None:
        if not self._syncing:
            self._guard(self.set_interpolation, change["new"])

    def _on_frame(self, change: dict) -> None:
        self._draw_live()

    def _on_hit(self, change: dict) -> None:
        if not self._syncing and change["new"] is not None:
            self._guard(self.play_hit, int(change["new"]))


def editor(
    db: Any,
    sequence: KeyframeSequence | str | None = None,
    feature_set: str = "arms",
    **kwargs: Any,
) -> KeyframeEditor:
    """The key-frame editor widget on a database (module doc).

    db: a :class:`~workbench.database.MotionDatabase` (searched; its standing pose starts a
        new sequence).
    sequence: a :class:`KeyframeSequence` to edit, the name of a shipped example query
        (``"punch"``, ``"walk"``: :func:`workbench.ops.keyframes.example_queries`), or None
        for ``KeyframeSequence.standing(db)``.
    feature_set: the set shown live and searched (``"arms"``, ``"legs"``, ...).
    kwargs: ``fuzzy`` (the query's mode, default ``"transitions"``), ``exclude_clip``,
        ``max_hits`` (of the search), ``width``, ``height`` (of the 3D view), ``registry``.
    """
    if sequence is None:
        sequence = KeyframeSequence.standing(db)
    elif isinstance(sequence, str):
        examples = example_queries()
        if sequence not in examples:
            raise DisplayError(f"editor(): no example query {sequence!r}; examples are {sorted(examples)}")
        sequence = examples[sequence]
    return KeyframeEditor(db, sequence, feature_set, **kwargs)
