"""What the player shows, by meaning: left is blue where the camera sees the figure's left,
the root is drawn where the clip's root is at the slider's frame, each clip shows itself.

Everything is projected here with a plain pinhole model of the player's own camera
(position, orientation, vertical field of view, aspect; three.js cameras look down their
local -Z): the expected screen side comes from the *input* joint positions, the observed one
from the mesh vertices the browser would draw. A player that mirrors, shifts or swaps what
it draws disagrees with its own camera's view of the input. Exact pixels are not checked.
"""
from __future__ import annotations

import numpy as np
import pytest
from _projection import drawn_vertices, project
from browser.synthetic import WALKER_JOINTS, FakeMotion, facing_figure

from workbench.viz import play

LEFT = [i for i, n in enumerate(WALKER_JOINTS) if n.startswith("Left")]
RIGHT = [i for i, n in enumerate(WALKER_JOINTS) if n.startswith("Right")]
ROOT = WALKER_JOINTS.index("Hips")
SLOW = 0.45      # m/s: 0.9 m in 2 s, less than TRAVEL_MIN_M, so the camera stays in front


def blue_and_red(player, c: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Screen positions of clip ``c``'s blue (left) and red (right) joint and bone vertices."""
    p, col = drawn_vertices(player, c)
    blue = (col[:, 2] - col[:, 0] > 0.3)
    red = (col[:, 0] - col[:, 2] > 0.3)
    return project(player, p[blue]), project(player, p[red])


@pytest.mark.parametrize("heading, left_on_screen", [(0.0, "right"), (180.0, "left")])
def test_left_side_is_blue_where_the_camera_sees_the_figures_left(heading, left_on_screen):
    walk = facing_figure(60, 30.0, heading, speed=SLOW)
    player = play(FakeMotion(walk, fps=30.0))
    # a figure covering less than TRAVEL_MIN_M: the camera is in front of the scene (+Z side)
    assert player.camera.position[2] > player.target[2]
    # expected, from the input: facing the camera its left is on the viewer's right (as a
    # person facing you), with its back to the camera on the left
    for frame in (0, 17, 45):
        player.slider.value = frame
        left_x = project(player, walk[frame, LEFT])[:, 0].mean()
        right_x = project(player, walk[frame, RIGHT])[:, 0].mean()
        assert (left_x > right_x) == (left_on_screen == "right")
        blue, red = blue_and_red(player)
        assert len(blue) > 5 and len(red) > 5
        # drawn: blue where the left joints project, red where the right ones do
        assert abs(blue[:, 0].mean() - left_x) < 0.25 * abs(left_x - right_x)
        assert abs(red[:, 0].mean() - right_x) < 0.25 * abs(left_x - right_x)


def test_the_root_is_drawn_at_the_clips_root_at_the_slider_frame():
    walk = facing_figure(60, 30.0, speed=SLOW)
    player = play(FakeMotion(walk, fps=30.0))
    k = list(player.drawn_joints[0]).index(ROOT)
    seen = []
    for frame in (0, 10, 30, 59):
        player.slider.value = frame
        p, _ = drawn_vertices(player)
        centre = p[k]
        np.testing.assert_allclose(centre, walk[frame, ROOT] + player.offsets[0], atol=2e-3)
        seen.append(project(player, centre[None])[0])
    # walking 0.45 m/s towards the camera: the root comes down the screen, frame after frame
    ys = [s[1] for s in seen]
    assert ys == sorted(ys) and ys[-1] - ys[0] > 20


def test_each_clip_shows_its_own_motion_in_argument_order():
    slow = facing_figure(60, 30.0, speed=SLOW)
    fast = facing_figure(240, 120.0, heading_deg=180.0, speed=SLOW)   # a different clip: walking away, 120 fps
    player = play(FakeMotion(slow, fps=30.0, source="a.bvh"), FakeMotion(fast, fps=120.0, source="b.bvh"))
    for i in (0, 60, 239):
        player.slider.value = i
        frames = {0: min(i // 4, 59), 1: i}                  # 30 fps clip: the latest frame at i / 120 s
        for c, clip in ((0, slow), (1, fast)):
            p, _ = drawn_vertices(player, c)
            centres = p[:len(player.drawn_joints[c])]
            shift = centres - clip[frames[c], player.drawn_joints[c]]
            # this clip's pose at its own frame, moved sideways as a whole (the layout)
            np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=2e-3)
            assert abs(shift[0, 1]) < 2e-3 and abs(shift[0, 2]) < 2e-3
    # first clip on the left of the screen, second on the right
    xs = [project(player, drawn_vertices(player, c)[0])[:, 0].mean() for c in (0, 1)]
    assert xs[0] < xs[1]
    # and the back-turned second clip has its left (blue) on the left, the first on the right
    for c, blue_right in ((0, True), (1, False)):
        blue, red = blue_and_red(player, c)
        assert (blue[:, 0].mean() > red[:, 0].mean()) == blue_right
