"""workbench.viz.plots on synthetic data, rendered with the Agg backend (PNGs in tmp)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from workbench.features.registry import compute_features  # noqa: E402
from workbench.features.synthetic import synthetic_walk  # noqa: E402
from workbench.retrieval.segments import segments_from_clips  # noqa: E402
from workbench.viz.plots import BONE_CHAINS, plot_feature_matrix, plot_hits, plot_segmentation  # noqa: E402


def _png(fig, path) -> None:
    fig.savefig(path, dpi=60)
    assert path.stat().st_size > 1000


def test_feature_matrix_is_one_image_of_the_values(tmp_path) -> None:
    values = compute_features(synthetic_walk(90), 30.0, "legs")
    fig = plot_feature_matrix(values, ["F1", "F2"], 30.0, start_frame=30)
    ax = fig.axes[0]
    assert len(ax.images) == 1
    image = ax.images[0]
    assert np.asarray(image.get_array()).tolist() == values.T.tolist()
    assert image.get_extent() == [1.0, 4.0, 1.5, -0.5]          # seconds 30/30 .. 120/30, rows top-down
    assert [t.get_text() for t in ax.get_yticklabels()] == ["F1", "F2"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "0 (no / behind / backward)",
        "1 (yes / in front / forward)",
    ]
    _png(fig, tmp_path / "features.png")


def test_feature_matrix_ternary_and_errors(tmp_path) -> None:
    values = compute_features(synthetic_walk(60), 30.0, "legs_motion")
    fig = plot_feature_matrix(values, ["right", "left"], 30.0)
    assert len(fig.axes[0].get_legend().get_texts()) == len(np.unique(values))
    _png(fig, tmp_path / "ternary.png")
    with pytest.raises(ValueError, match="expected shape"):
        plot_feature_matrix(values, ["only one"], 30.0)
    with pytest.raises(ValueError, match="0, 1 or 2"):
        plot_feature_matrix(values + 3, ["a", "b"], 30.0)


def test_feature_matrix_with_quantities_draws_each_quantity_and_its_thresholds(tmp_path) -> None:
    from workbench.features import feature_quantities

    pos = synthetic_walk(90)
    values = compute_features(pos, 30.0, "legs_motion")
    q = feature_quantities(pos, 30.0, "legs_motion")
    names = list(q.values.columns)
    fig = plot_feature_matrix(values, names, 30.0, start_frame=30, quantities=q)
    assert len(fig.axes) == 1 + len(names)
    image = fig.axes[0].images[0]
    assert np.asarray(image.get_array()).tolist() == values.T.tolist()      # the default picture on top
    for ax, name in zip(fig.axes[1:], names):
        curve, *levels = ax.get_lines()
        assert np.array_equal(curve.get_ydata(), q.values[name].to_numpy())
        assert curve.get_xdata()[0] == pytest.approx(30.5 / 30)            # frame centres in seconds
        on, off = q.thresholds.loc[name, ["on", "off"]]
        assert sorted(line.get_ydata()[0] for line in levels) == sorted([on, off, -on, -off])   # ternary
    _png(fig, tmp_path / "quantities.png")
    legs = feature_quantities(pos, 30.0, "legs")
    fig = plot_feature_matrix(compute_features(pos, 30.0, "legs"), ["F1", "F2"], 30.0, quantities=legs)
    assert [line.get_ydata()[0] for line in fig.axes[1].get_lines()[1:]] == [0.1, 0.0]
    with pytest.raises(ValueError, match="new figure"):
        plot_feature_matrix(values, names, 30.0, quantities=q, ax=fig.axes[0])


def _segments() -> pd.DataFrame:
    a = compute_features(synthetic_walk(120), 30.0, "legs")
    b = compute_features(synthetic_walk(90, stride_hz=0.8), 30.0, "legs")
    return segments_from_clips(["walk_a", "walk_b"], "legs", [a, b], [2, 2], ["F1", "F2"], 30.0, [30.0, 60.0])


def test_segmentation_draws_one_block_per_segment(tmp_path) -> None:
    seg = _segments()
    fig = plot_segmentation(seg)
    ax = fig.axes[0]
    blocks = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(blocks) == len(seg)
    first = blocks[0]
    assert (first.get_x(), first.get_width()) == pytest.approx((0.0, 3 / 30))
    # wide blocks carry their vector; the 1-frame (1,1) transitions of walk_b are too narrow
    labels = [t.get_text() for t in ax.texts]
    assert set(labels) == {"(1,0)", "(0,1)"}
    assert [t.get_text() for t in ax.get_yticklabels()] == ["walk_a", "walk_b"]
    assert ax.get_title() == "segments of legs: vectors (F1, F2)"
    # equal vectors share a colour
    colours = {tuple(p.get_facecolor()) for p, v in zip(blocks, seg["code"]) if v == 2}
    assert len(colours) == 1
    _png(fig, tmp_path / "segments.png")
    one = plot_segmentation(seg, max_clips=1)
    assert len(one.axes[0].patches) == int((seg["clip_id"] == "walk_a").sum())
    with pytest.raises(ValueError, match="missing feature columns"):
        plot_segmentation(seg, feature_names=["F7"])


class _StubDatabase:
    """What plot_hits needs of a MotionDatabase: clip rows, canonical positions, the rate."""

    analysis_fps = 30.0

    def __init__(self) -> None:
        self._pos = {"walk_a": synthetic_walk(120), "walk_b": synthetic_walk(60, heading_deg=90.0)}
        self._fps = {"walk_a": 30.0, "walk_b": 60.0}

    def clip(self, clip_id: str) -> pd.Series:
        return pd.Series({"clip_id": clip_id, "fps": self._fps[clip_id], "frames": 120})

    def canonical(self, clip_id: str) -> np.ndarray:
        return self._pos[clip_id]


def test_hits_strip_has_one_axes_per_hit_and_chains_per_pose(tmp_path) -> None:
    hits = pd.DataFrame({"clip_id": ["walk_a", "walk_b", "walk_a"], "action_class": ["walk", "walk", np.nan],
                         "start_frame": [0, 10, 60], "end_frame": [59, 119, 119]})
    fig = plot_hits(_StubDatabase(), hits, n=2, poses=4)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        assert len(ax.lines) == 4 * len(BONE_CHAINS)
    assert fig.axes[0].get_title(loc="left") == "walk_a  [walk]  frames 0-59"
    assert fig.axes[1].get_title(loc="left") == "walk_b  [walk]  frames 10-119"
    # the side view: a walk facing +X draws as far along its strip as one facing +Z
    widths = [np.ptp(np.concatenate([ln.get_xdata() for ln in ax.lines])) for ax in fig.axes]
    assert widths[1] == pytest.approx(widths[0], rel=0.15)
    # poses sit 0.9 m apart: the trunk line of pose i starts at x = 0.9 i (root-relative)
    trunks = [ln for ln in fig.axes[0].lines][:: len(BONE_CHAINS)]
    assert [round(float(t.get_xdata()[0]), 6) for t in trunks] == pytest.approx([0.0, 0.9, 1.8, 2.7])
    _png(fig, tmp_path / "hits.png")
    third = plot_hits(_StubDatabase(), hits, n=8, poses=2)
    assert len(third.axes) == 3 and third.axes[2].get_title(loc="left") == "walk_a  frames 60-119"


def test_hits_strip_of_nothing(tmp_path) -> None:
    fig = plot_hits(_StubDatabase(), pd.DataFrame(columns=["clip_id", "start_frame", "end_frame"]))
    assert [t.get_text() for t in fig.axes[0].texts] == ["no hits"]
    with pytest.raises(ValueError, match="missing column"):
        plot_hits(_StubDatabase(), pd.DataFrame({"clip_id": ["walk_a"]}))
