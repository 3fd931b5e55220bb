"""Hit counts by class and precision-recall plots: what is drawn, read back from the axes."""
from __future__ import annotations

import numpy as np
import pandas as pd

from workbench.viz.plots import plot_counts_by_class, plot_precision_recall


def test_classes_are_drawn_most_hits_on_top():
    hits = pd.DataFrame({"clip_id": ["a", "a", "b", "c", "d", "d", "d", "e"],
                         "action_class": ["kick", "kick", "walk", "dance", "walk", "walk", "walk", "dance"]})
    fig = plot_counts_by_class(hits)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    ys = list(ax.get_yticks())
    top_to_bottom = [label for _, label in sorted(zip(ys, labels), reverse=True)]
    assert top_to_bottom == ["walk", "dance", "kick"]      # 4, 2, 2 hits: ties by name, not a-z overall
    widths = sorted((bar.get_y(), bar.get_width()) for bar in ax.patches)
    assert [w for _, w in widths][::-1] == [4, 2, 2]
    texts = [t.get_text().strip() for t in ax.texts]
    assert texts.count("4 hits, 2 clips") == 1 and texts.count("2 hits, 1 clip") == 1   # kick: 2 hits in clip a


def test_precision_recall_lines_are_the_curves():
    curve = pd.DataFrame({"recall": [0.25, 0.25, 0.5], "precision": [1.0, 0.5, 2 / 3]})
    fig = plot_precision_recall({"walk": curve, "empty": curve.iloc[:0], "one": curve.iloc[:1]})
    line, one = fig.axes[0].get_lines()
    assert one.get_label() == "one (1 clip)"
    np.testing.assert_allclose(line.get_xdata(), curve["recall"])
    np.testing.assert_allclose(line.get_ydata(), curve["precision"])
    assert line.get_label() == "walk (3 clips)"
