"""Static matplotlib figures for retrieval: feature matrices, segmentations, hit lists.

Each function draws into a new figure (or into ``ax`` when given) and returns the
:class:`matplotlib.figure.Figure`; nothing is shown or saved here (in Jupyter the returned
figure displays itself; elsewhere call ``fig.savefig``).

- :func:`plot_feature_matrix` -- thesis Fig. 14: per-frame features as a binary/ternary image,
  optionally with the continuous quantity behind each feature and its on/off thresholds;
- :func:`plot_segmentation` -- thesis Fig. 15: segment blocks, labelled with their vectors;
- :func:`plot_hits` -- a hit list: per hit a strip of stick-figure poses (side view);
- :func:`plot_frame_strips` -- thesis Figs. 25-27: chosen frames of motions as strips;
- :func:`plot_query_vs_hit` -- thesis Fig. 23: a query and a retrieved hit side by side;
- :func:`plot_counts_by_class` -- hits per class, most first;
- :func:`plot_precision_recall` -- clip-level precision-recall curves of ranked lists.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from ..core.body import ROLE_INDEX
from ..core.geometry import mean_facing_direction, native_to_analysis
from ..errors import DisplayError, TableError
from ..retrieval.index import counts_by_class

__all__ = ["BONE_CHAINS", "plot_counts_by_class", "plot_feature_matrix", "plot_frame_strips", "plot_hits",
           "plot_precision_recall", "plot_query_vs_hit", "plot_segmentation"]

# value -> colour: 0 white, 1 black (thesis Fig. 14), 2 grey ("still" of the ternary form)
_VALUE_COLOURS = ["white", "black", "0.6"]
_VALUE_LABELS = {0: "0 (no / behind / backward)", 1: "1 (yes / in front / forward)", 2: "2 (still)"}

#: Polylines of the stick figure over canonical roles: trunk, arms, legs.
BONE_CHAINS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("trunk", ("root", "spine", "chest", "neck", "head")),
    ("left", ("neck", "l_shoulder", "l_elbow", "l_wrist")),
    ("right", ("neck", "r_shoulder", "r_elbow", "r_wrist")),
    ("left", ("root", "l_hip", "l_knee", "l_ankle", "l_toes")),
    ("right", ("root", "r_hip", "r_knee", "r_ankle", "r_toes")),
)
_SIDE_COLOURS = {"trunk": "0.15", "left": "tab:blue", "right": "tab:red"}
_VECTOR_COLUMNS_EXCLUDED = frozenset({
    "clip_id", "feature_set", "seg_no", "start_frame", "end_frame", "start_frame_native",
    "end_frame_native", "code", "first_seg", "last_seg",
})


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        fig = ax.get_figure(root=True)
        assert isinstance(fig, Figure)
        return fig, ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def plot_feature_matrix(
    values: np.ndarray,
    feature_names: Sequence[str],
    fps: float = 30.0,
    *,
    start_frame: int = 0,
    ax: Axes | None = None,
    title: str | None = None,
    quantities: Any = None,
) -> Figure:
    """Features over time as an image (thesis Fig. 14): one row per feature, one column per frame.

    Parameters
    ----------
    values : (F, n) int feature matrix, values 0, 1 (and 2 for ternary features).
    feature_names : (n,) row labels.
    fps : frame rate of ``values``; the x axis is time in seconds.
    start_frame : frame number of the first row of ``values`` (for excerpts).
    ax : axes to draw into (default: a new figure).
    quantities : optional :class:`workbench.features.FeatureQuantities` of the same frames
        (``db.feature_quantities(clip, set)``, ``feature_quantities(pos, fps, set)``): below
        the image, one axes per feature with its quantity over time (one line, at frame
        centres) and its thresholds as horizontal lines (on dashed red, off dotted blue;
        ternary features also at -on, -off). Needs ``ax=None``.

    Returns the figure; without ``quantities`` its axes hold one image, with them the first
    axes holds the image and axes ``1 + j`` feature ``j``'s quantity.
    """
    if quantities is not None:
        if ax is not None:
            raise DisplayError("plot_feature_matrix: quantities need a new figure (ax=None)")
        return _plot_with_quantities(values, feature_names, fps, start_frame, title, quantities)
    vals = np.asarray(values)
    names = [str(n) for n in feature_names]
    if vals.ndim != 2 or vals.shape[1] != len(names):
        raise TableError(
            f"values: expected shape (frames, {len(names)}) for {len(names)} feature names, got {vals.shape}"
        )
    if vals.size and (vals.min() < 0 or vals.max() > 2):
        raise TableError(
            f"values: expected 0, 1 or 2 (boolean or ternary features), found {int(vals.min())}..{int(vals.max())}"
        )
    if not fps > 0:
        raise DisplayError(f"fps = {fps}: must be > 0")
    fig, ax = _new_axes(ax, (9.0, 0.9 + 0.32 * len(names)))
    t0 = start_frame / fps
    t1 = (start_frame + vals.shape[0]) / fps
    cmap = ListedColormap(_VALUE_COLOURS)
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)
    ax.imshow(vals.T, aspect="auto", interpolation="nearest", cmap=cmap, norm=norm,
              extent=(t0, t1, len(names) - 0.5, -0.5))
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("time (s)")
    # thin separators between feature rows
    for y in np.arange(len(names) - 1) + 0.5:
        ax.axhline(y, color="0.8", lw=0.5)
    present = sorted(int(v) for v in np.unique(vals)) if vals.size else []
    ax.legend(handles=[Patch(facecolor=_VALUE_COLOURS[v], edgecolor="0.3", label=_VALUE_LABELS[v]) for v in present],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    ax.set_title(title if title is not None else f"features over {vals.shape[0]} frames at {fps:g} fps")
    return fig


def _plot_with_quantities(values: np.ndarray, feature_names: Sequence[str], fps: float, start_frame: int,
                          title: str | None, quantities: Any) -> Figure:
    names = [str(n) for n in feature_names]
    q, thresholds = quantities.values, quantities.thresholds
    missing = [n for n in names if n not in q.columns]
    if missing:
        raise DisplayError(f"quantities: no column for feature(s) {missing}")
    n_frames = np.asarray(values).shape[0]
    if len(q) != n_frames:
        raise DisplayError(f"quantities: {len(q)} frames, but values has {n_frames}")
    fig = Figure(figsize=(9.0, 1.2 + 0.32 * len(names) + 1.1 * len(names)), layout="constrained")
    axes = fig.subplots(len(names) + 1, 1, sharex=True,
                        height_ratios=[0.6 + 0.32 * len(names)] + [1.1] * len(names))
    plot_feature_matrix(values, names, fps, start_frame=start_frame, ax=axes[0], title=title)
    t = (start_frame + np.arange(n_frames) + 0.5) / fps
    for ax, name in zip(axes[1:], names):                  # one axes per feature
        row = thresholds.loc[name]
        ax.plot(t, q[name].to_numpy(np.float64), color="0.15", lw=1.0)
        if pd.isna(row["relation"]):
            ax.text(0.5, 0.5, "no quantity", ha="center", va="center", transform=ax.transAxes, color="0.4")
        else:
            on, off = float(row["on"]), float(row["off"])
            levels = [(on, "tab:red", "--"), (off, "tab:blue", ":")]
            if row["switches_on"] == "ternary":
                levels += [(-on, "tab:red", "--"), (-off, "tab:blue", ":")]
            for y, colour, style in levels:
                ax.axhline(y, color=colour, ls=style, lw=0.9)
        unit = "" if pd.isna(row["unit"]) else row["unit"]
        ax.set_ylabel(f"{name}\n{unit}", rotation=0, ha="right", va="center", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    return fig


def _vector_columns(segments: pd.DataFrame, feature_names: Sequence[str] | None) -> list[str]:
    if feature_names is not None:
        cols = [str(c) for c in feature_names]
        missing = [c for c in cols if c not in segments.columns]
        if missing:
            raise TableError(f"segments: missing feature columns {missing}")
        return cols
    cols = [c for c in segments.columns if c not in _VECTOR_COLUMNS_EXCLUDED]
    if not cols:
        raise TableError("segments: no feature columns (expected one int column per feature)")
    return cols


def plot_segmentation(
    segments: pd.DataFrame,
    feature_names: Sequence[str] | None = None,
    fps: float = 30.0,
    *,
    max_clips: int = 8,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Segments as blocks along time, labelled with their feature vectors (thesis Fig. 15).

    Parameters
    ----------
    segments : a segments table (``db.segments(set)`` rows, or one clip's rows); columns
        clip_id, start_frame, end_frame (analysis frames, inclusive), code and the vector.
    feature_names : the vector columns (default: every column that is not a fixed one).
    fps : frame rate of start_frame/end_frame; the x axis is time in seconds.
    max_clips : draw the first ``max_clips`` clips, one row each, in table order.

    Returns the figure; one rectangle patch per segment drawn, blocks of equal vectors share
    a colour, and blocks wide enough carry their vector as text, e.g. ``(1,0)``.
    """
    for col in ("clip_id", "start_frame", "end_frame"):
        if col not in segments.columns:
            raise TableError(f"segments: missing column {col!r}")
    if not fps > 0:
        raise DisplayError(f"fps = {fps}: must be > 0")
    cols = _vector_columns(segments, feature_names)
    clip_order = list(pd.unique(segments["clip_id"].astype(str)))[:max(int(max_clips), 1)]
    seg = segments[segments["clip_id"].astype(str).isin(clip_order)]
    fig, ax = _new_axes(ax, (10.0, 0.9 + 0.55 * max(len(clip_order), 1)))
    if seg.empty:
        ax.text(0.5, 0.5, "no segments", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    row = pd.Index(clip_order).get_indexer(seg["clip_id"].astype(str))
    start = seg["start_frame"].to_numpy(np.float64) / fps
    end = (seg["end_frame"].to_numpy(np.float64) + 1.0) / fps
    vecs = seg[cols].to_numpy(np.int64)
    # colour by distinct vector, in order of first appearance (stable across rows)
    _, first, inverse = np.unique(vecs, axis=0, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))[inverse.reshape(-1)]
    palette = [c for c in ("#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69",
                           "#fccde5", "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f")]
    span = float(end.max() - start.min()) or 1.0
    for r, a, b, k, v in zip(row, start, end, rank, vecs):   # one patch per segment
        ax.add_patch(Rectangle((a, r - 0.4), b - a, 0.8, facecolor=palette[int(k) % len(palette)],
                               edgecolor="0.2", linewidth=0.6))
        if (b - a) / span > 0.035:
            ax.text(0.5 * (a + b), r, "(" + ",".join(str(int(x)) for x in v) + ")", ha="center", va="center",
                    fontsize="x-small" if len(v) > 3 else "small")
    ax.set_xlim(float(start.min()), float(end.max()))
    ax.set_ylim(len(clip_order) - 0.5, -0.5)
    ax.set_yticks(range(len(clip_order)), [c.split("/")[-1] for c in clip_order], fontsize="small")
    ax.set_xlabel("time (s)")
    name = str(seg["feature_set"].iloc[0]) if "feature_set" in seg.columns else ""
    ax.set_title(title if title is not None else
                 f"segments{' of ' + name if name else ''}: vectors ({', '.join(cols)})")
    return fig


def _side_view(pose: np.ndarray, forward: tuple[float, float], origin: np.ndarray, floor: float) -> np.ndarray:
    """(R, 3) canonical pose -> (R, 2) side view: (distance along ``forward``, height above ``floor``)."""
    rel = pose - origin
    return np.stack([rel[:, 0] * forward[0] + rel[:, 2] * forward[1], pose[:, 1] - floor], axis=1)


def plot_hits(
    db: Any,
    hits: pd.DataFrame,
    n: int = 8,
    poses: int = 5,
    *,
    spacing_m: float = 0.9,
    title: str | None = None,
) -> Figure:
    """The first ``n`` hits as strips of ``poses`` stick figures, seen from the side.

    Parameters
    ----------
    db : a :class:`workbench.database.MotionDatabase` (anything with ``clip(id)`` giving
        fps, ``canonical(id)`` and ``analysis_fps``).
    hits : hits table (clip_id, start_frame, end_frame NATIVE inclusive; action_class
        optional) -- ``db.search`` or ``workbench.evaluate.dtw_search`` output.
    n : number of hits (rows) drawn.
    poses : stick figures per hit, evenly spaced in time from the first to the last frame.
    spacing_m : horizontal distance between consecutive figures of a strip, metres.

    Each figure is drawn in the hit's own side view: horizontal = along the body's mean
    facing direction over the hit (relative to the pose's root), vertical = height above
    the hit's lowest point; left limbs blue, right red. Returns the figure: one axes per hit,
    ``len(BONE_CHAINS)`` lines per pose.
    """
    for col in ("clip_id", "start_frame", "end_frame"):
        if col not in hits.columns:
            raise TableError(f"hits: missing column {col!r}")
    if poses < 1 or n < 1:
        raise DisplayError(f"n = {n}, poses = {poses}: both must be >= 1")
    shown = hits.head(int(n))
    # about 0.8 inch per metre: five 1.8 m figures 0.9 m apart fill a 5.5 inch strip
    fig = Figure(figsize=(max(5.5, 0.8 * poses * spacing_m + 1.6), 1.75 * max(len(shown), 1)), layout="constrained")
    if shown.empty:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no hits", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    axes = fig.subplots(len(shown), 1, squeeze=False)[:, 0]
    chains = [(side, np.array([ROLE_INDEX[r] for r in roles])) for side, roles in BONE_CHAINS]
    afps = float(db.analysis_fps)
    for ax, hit in zip(axes, shown.to_dict("records")):   # loop over the (few) hits drawn
        clip_id = str(hit["clip_id"])
        row = db.clip(clip_id)
        pos = np.asarray(db.canonical(clip_id), dtype=np.float64)
        a, b = native_to_analysis(int(hit["start_frame"]), int(hit["end_frame"]), float(row["fps"]), afps, pos.shape[0])
        frames = np.unique(np.round(np.linspace(a, b, poses)).astype(np.int64))
        frames = np.resize(frames, poses) if frames.size < poses else frames     # very short hits repeat frames
        excerpt = pos[a:b + 1]
        forward = mean_facing_direction(excerpt)
        floor = float(excerpt[:, :, 1].min())
        for i, f in enumerate(frames):
            xy = _side_view(pos[f], forward, pos[f, ROLE_INDEX["root"]], floor)
            xy[:, 0] += i * spacing_m
            for side, idx in chains:
                ax.plot(xy[idx, 0], xy[idx, 1], color=_SIDE_COLOURS[side], lw=1.6, solid_capstyle="round")
            ax.text(i * spacing_m, -0.12, f"{f / afps:.2f}s", ha="center", va="top", fontsize="x-small", color="0.4")
        label = f"{clip_id}"
        if pd.notna(hit.get("action_class")):
            label += f"  [{hit['action_class']}]"
        label += f"  frames {int(hit['start_frame'])}-{int(hit['end_frame'])}"
        ax.set_title(label, fontsize="small", loc="left")
        ax.set_aspect("equal")
        ax.set_xlim(-0.6 * spacing_m, (poses - 0.4) * spacing_m)
        ax.set_ylim(-0.3, max(2.0, float(excerpt[:, :, 1].max() - floor) + 0.1))
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    return fig


def plot_frame_strips(
    motions: Sequence[Any],
    frames: Sequence[int] | Sequence[Sequence[int]] | None = None,
    *,
    body_maps: Sequence[Any] | None = None,
    labels: Sequence[str] | None = None,
    n_strip: int = 6,
    colors: Sequence[str | None] | None = None,
) -> Figure:
    """Frame strips (thesis Figs. 23-27): one row per motion, one front-view panel per frame.

    motions: Motion objects (or anything :func:`workbench.viz.play` takes). frames: native
    frames to show, one list for every row or one list per row; default ``n_strip`` evenly
    spaced frames of each. body_maps: one :class:`~workbench.core.body.BodyMap` (or None:
    inferred as the player does) per motion -- its up axis and unit put every figure in
    Y-up metres, its roles colour arms, legs and trunk (:data:`workbench.viz.player.COLORS`).
    labels: row titles. colors: one colour per row instead of the body-part colours (None
    entries keep them). Each pose is drawn with its root at x = 0 (X right, Y up, metres);
    panels share their axes, so sizes compare across rows.
    """
    from .player import COLORS, body_parts, infer_display_body_map

    n_rows = len(motions)
    if n_rows == 0:
        raise DisplayError("plot_frame_strips(): no motions")
    maps = list(body_maps) if body_maps is not None else [None] * n_rows
    if frames is None:
        rows = [np.linspace(0, len(m.global_positions()) - 1, n_strip).round().astype(int).tolist() for m in motions]
    elif len(frames) and np.ndim(frames[0]) == 0:
        rows = [[int(f) for f in frames]] * n_rows  # type: ignore[arg-type]
    else:
        rows = [[int(f) for f in r] for r in frames]  # type: ignore[union-attr]
    if len(rows) != n_rows or len(maps) != n_rows:
        raise DisplayError(f"plot_frame_strips(): {n_rows} motions but {len(rows)} frame lists, {len(maps)} body maps")
    n_cols = max(len(r) for r in rows)
    fig = Figure(figsize=(1.9 * n_cols, 3.2 * n_rows))
    axes = np.asarray(fig.subplots(n_rows, n_cols, sharex=True, sharey=True, squeeze=False))
    for r, (m, row, bm) in enumerate(zip(motions, rows, maps)):
        pos_all = np.asarray(m.global_positions(), dtype=np.float64)
        names = list(getattr(m, "joint_names", None) or [])
        parents = np.asarray(m.parents)
        if bm is None:
            bm = infer_display_body_map(m, pos_all, parents, names or None)
        for f in row:
            if not 0 <= f < len(pos_all):
                raise DisplayError(f"plot_frame_strips(): frame {f} outside row {r}'s frames 0..{len(pos_all) - 1}")
        pos = bm.to_y_up_metres(pos_all[row]) if bm is not None else pos_all[row]
        roles = None
        if bm is not None:
            idx = bm.joint_indices(names or [f"j{j}" for j in range(len(parents))])
            roles = {k: int(idx[ROLE_INDEX[k]]) for k in ("head", "l_shoulder", "r_shoulder", "l_hip", "r_hip")}
            root = int(idx[ROLE_INDEX["root"]])
        else:
            root = 0
        parts = body_parts(parents, roles, names or None)
        row_colour = colors[r] if colors is not None else None
        for k, f in enumerate(row):
            ax = axes[r, k]
            p = pos[k] - [pos[k, root, 0], 0.0, pos[k, root, 2]]
            for j, par in enumerate(parents):
                if par >= 0:
                    ax.plot(p[[par, j], 0], p[[par, j], 1], color=row_colour or COLORS[parts[j]], lw=1.6,
                            solid_capstyle="round")
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_title(f"frame {f}", fontsize=8)
        for k in range(len(row), n_cols):
            axes[r, k].axis("off")
        if labels is not None:
            axes[r, 0].set_ylabel(labels[r], fontsize=9)
    fig.tight_layout()
    return fig


def plot_query_vs_hit(db: Any, hit: Any, query: Any, *, query_frames: tuple[int, int] | None = None,
                      n_strip: int = 6) -> Figure:
    """Thesis Fig. 23: the query (top) and a retrieved hit (bottom) side by side as frame
    strips, ``n_strip`` frames each at the same fractions of their lengths (both from their
    first frame: the hit's ``start_frame``). Arguments as :func:`workbench.viz.player.play_hit`."""
    from .player import hit_excerpt, query_excerpt

    clip_id, s, e = hit_excerpt(db, hit)
    q_motion, q_label = query_excerpt(db, query, query_frames)
    h_motion = db.motion(clip_id).slice(s, e + 1)
    fractions = np.linspace(0.0, 1.0, n_strip)
    rows = [(fractions * (m.n_frames - 1)).round().astype(int).tolist() for m in (q_motion, h_motion)]
    return plot_frame_strips([q_motion, h_motion], rows,
                             labels=[q_label, f"hit {clip_id.split('/')[-1]} {s}..{e}"])


def _count(n: int, noun: str) -> str:
    """``"1 hit"``, ``"4 hits"``: a count with its noun for a plot's labels."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def plot_counts_by_class(hits: pd.DataFrame, *, ax: Axes | None = None, title: str | None = None) -> Figure:
    """Hits per action class as horizontal bars, the class with most hits on top (the
    order of :func:`workbench.retrieval.index.counts_by_class`, not the alphabet); each bar
    says hits and distinct clips.

    hits : a hits table (clip_id, action_class).
    """
    counts = counts_by_class(hits)
    fig, ax = _new_axes(ax, (6.0, 0.35 * max(len(counts), 1) + 1.0))
    y = np.arange(len(counts))[::-1]                        # most hits at the top
    ax.barh(y, counts["hits"].to_numpy(), color="tab:blue")
    for yy, n_hits, n_clips in zip(y, counts["hits"], counts["clips"]):
        ax.text(n_hits, yy, f" {_count(n_hits, 'hit')}, {_count(n_clips, 'clip')}", va="center", fontsize=8)
    ax.set_yticks(y, counts["action_class"].astype(str).tolist())
    ax.set_xlabel("hits")
    ax.set_xlim(0, 1.35 * max(int(counts["hits"].max()) if len(counts) else 1, 1))
    ax.set_title(title or f"{len(hits)} hits by class")
    return fig


def plot_precision_recall(curves: dict[str, pd.DataFrame], *, ax: Axes | None = None,
                          title: str | None = None) -> Figure:
    """Clip-level precision against recall down each ranked list, one line per query.

    curves : query name -> :func:`workbench.eval.quality.precision_recall_curve` table
        (columns precision, recall).
    """
    fig, ax = _new_axes(ax, (8.0, 4.5))
    for name, curve in curves.items():
        if len(curve):
            ax.plot(curve["recall"].to_numpy(), curve["precision"].to_numpy(), marker=".", markersize=3,
                    label=f"{name} ({_count(len(curve), 'clip')})")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("recall (relevant clips found)")
    ax.set_ylabel("precision (relevant / clips so far)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))   # beside: the curves fill the box
    ax.set_title(title or "precision-recall, clip level")
    return fig
