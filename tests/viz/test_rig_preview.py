"""workbench.viz.rig.preview_body_map on a synthetic rig, rendered with the Agg backend."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from _rig_names import NAMES, expected_roles, skeleton  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

import workbench as wb  # noqa: E402
from workbench.core.roles import ROLES  # noqa: E402


def test_preview_labels_every_role_at_its_joint(tmp_path) -> None:
    names = NAMES["reallusion"]
    skel = skeleton(names)
    fig = wb.preview_body_map(skel)
    FigureCanvasAgg(fig).draw()
    fig.savefig(tmp_path / "rig.png")
    assert len(fig.axes) == 2
    for ax in fig.axes:
        labels = {t.get_text(): t for t in ax.texts}
        assert set(labels) == set(ROLES)
    # front view: the left hip is drawn right of the right hip, both at hip height
    front = {t.get_text(): t.xy for t in fig.axes[0].texts}
    assert front["l_hip"][0] > front["r_hip"][0]
    assert front["head"][1] > front["chest"][1] > front["root"][1] > front["l_knee"][1] > front["l_ankle"][1]
    # side view: the toes ahead of the ankles
    side = {t.get_text(): t.xy for t in fig.axes[1].texts}
    assert side["l_toes"][0] > side["l_ankle"][0]
    # a given map is drawn as given
    bm = wb.BodyMap.from_mapping({r: j for r, j in expected_roles(names).items() if r != "spine"})
    assert {t.get_text() for t in wb.preview_body_map(skel, bm).axes[0].texts} == set(ROLES) - {"spine"}
