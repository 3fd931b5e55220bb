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


def drawn_vertices(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) world positions and (V, 3) colours of a mesh's vertices (its own transform applied)."""
    attrs = mesh.geometry.attributes
    local = np.asarray(attrs["position"].array, float) * np.asarray(mesh.scale)
    world = Rotation.from_quat(mesh.quaternion).apply(local) + np.asarray(mesh.position)
    return world, np.asarray(attrs["color"].array, float)
