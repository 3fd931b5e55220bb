"""A plain pinhole projection of the player's camera, independent of three.js (for tests).

three.js cameras look down their local -Z with local +Y up; ``fov`` is the vertical field of
view in degrees and ``aspect`` width / height. Pixels: x to the right, y down, origin at the
canvas's top left corner.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def project(player, points: np.ndarray, width: int = 640, height: int = 400) -> np.ndarray:
    """(N, 2) pixel coordinates (x right, y down) of world points (N, 3) through the player's camera."""
    cam = player.camera
    rot = Rotation.from_quat(cam.quaternion).as_matrix()
    local = (np.asarray(points, float) - np.asarray(cam.position)) @ rot      # world -> camera axes
    assert (local[:, 2] < 0).all(), "points behind the camera"
    tan_v = np.tan(np.radians(cam.fov) / 2)
    ndc_x = local[:, 0] / -local[:, 2] / (tan_v * cam.aspect)
    ndc_y = local[:, 1] / -local[:, 2] / tan_v
    return np.stack([(ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height], axis=1)


def drawn_vertices(player, c: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world positions and (N, 3) RGB colours (0..1) of what the player draws for
    clip ``c`` at the slider's frame: each joint sphere's centre and each bone's midpoint,
    placed from the three.js tracks as the browser's mixer would (a bone hangs under its
    parent joint: centre = parent + R(q) (0, length / 2, 0))."""
    values = player.track_values(c, player.slider.value)
    parents = player._clips[c].parents
    points, colours = [], []
    for obj in player.joint_objects[c]:
        points.append(values[f"{obj.name}.position"])
        colours.append(_rgb(obj.material.color))
    for b, j in enumerate(player.bone_children[c]):
        bone = player.bone_objects[c][b]
        scale = values.get(f"c{c}b{j}.scale", np.asarray(bone.scale))
        base = values[f"c{c}j{parents[j]}.position"]
        turn = Rotation.from_quat(values[f"c{c}b{j}.quaternion"])
        points.append(base + turn.apply([0.0, 0.5 * float(scale[1]), 0.0]))
        colours.append(_rgb(bone.material.color))
    return np.asarray(points, float), np.asarray(colours, float)


def _rgb(color: str) -> tuple[float, float, float]:
    return tuple(int(color[k:k + 2], 16) / 255 for k in (1, 3, 5))
