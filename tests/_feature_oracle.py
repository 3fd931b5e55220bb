"""A slow, independent reference of every built-in relational feature, frame by frame.

Written from the documented definitions (the docstrings of ``workbench.features.catalogue``,
thesis Table 1, Müller, Röder & Clausen 2005), not from the vectorised code: one Python loop
over frames per clip, ``np.cross`` for plane normals and the facing direction, ``arccos``
for angles in degrees, medians with :func:`statistics.median`, and the two-threshold state
as an explicit loop. The default thresholds are the documented ones, written out here.

Conventions (canonical positions, Y-up, metres, roles in ``ROLES`` order):

- body units per clip: hl = median over frames of the mean of the two humerus lengths
  (shoulder joint to elbow), sw = median shoulder-to-shoulder distance, hw = median
  hip-to-hip distance;
- facing: the horizontal part of ``left x up``, ``left = (l_hip - r_hip) + (l_shoulder -
  r_shoulder)``, normalised;
- velocity: centred over ``window`` frames (5), ``(x[hi] - x[lo]) * fps / (hi - lo)`` with
  ``lo = max(t - 2, first)``, ``hi = min(t + 2, last)`` inside the clip, 0 for a one-frame clip;
- state: ON past ``on``, OFF past ``off``, unchanged in between; a clip's first undecided
  frame takes the side of the band's midpoint (angles: in degrees); NaN is undecided;
- ternary (forward motion): 1 forward, 0 backward, 2 still, as a three-state loop;
- span (``flight_phase``, ``*_arm_stretched_forward``): the state is taken on the largest
  per-frame value within ``span // 2`` frames either side, inside the clip (a loop over each
  frame's window, NaN skipped);
- floor level of ``flight_phase``: the median (:func:`statistics.median`) over the clip's
  frames of the lowest of the ankles and toes.
"""
from __future__ import annotations

import functools
import math
import statistics
from collections.abc import Callable

import numpy as np

from workbench.core.body import ROLE_INDEX

UP = np.array([0.0, 1.0, 0.0])
WINDOW = 5


class Clip:
    """One clip's frames as a list of per-frame dicts role -> (3,) float64, with its rate."""

    def __init__(self, pos: np.ndarray, fps: float):
        self.fps = float(fps)
        self.frames = [{r: np.asarray(frame[i], dtype=np.float64) for r, i in ROLE_INDEX.items()} for frame in pos]
        self.n = len(self.frames)
        self.hl = statistics.median(
            0.5 * (math.dist(f["l_shoulder"], f["l_elbow"]) + math.dist(f["r_shoulder"], f["r_elbow"]))
            for f in self.frames)
        self.sw = statistics.median(math.dist(f["l_shoulder"], f["r_shoulder"]) for f in self.frames)
        self.hw = statistics.median(math.dist(f["l_hip"], f["r_hip"]) for f in self.frames)

    def unit(self, name: str) -> float:
        return {"hl": self.hl, "sw": self.sw, "hw": self.hw, "deg": 1.0}[name]

    def velocity(self, track: list) -> list:
        """Centred velocity of a per-frame track (vectors or numbers), per second."""
        h = WINDOW // 2
        out = []
        for t in range(self.n):
            lo, hi = max(t - h, 0), min(t + h, self.n - 1)
            out.append((track[hi] - track[lo]) * self.fps / (hi - lo) if hi > lo else 0.0 * track[t])
        return out


def facing(f: dict) -> np.ndarray:
    left = (f["l_hip"] - f["r_hip"]) + (f["l_shoulder"] - f["r_shoulder"])
    forward = np.cross(left, UP)
    forward[1] = 0.0
    norm = np.linalg.norm(forward)
    return forward / norm if norm > 0 else forward


def plane_distance(f: dict, a: str, b: str, c: str, point: str) -> float:
    """Signed distance of ``point`` from the plane through a, b, c; positive where the body faces."""
    normal = np.cross(f[b] - f[a], f[c] - f[a])
    if np.dot(normal, facing(f)) < 0:
        normal = -normal
    return float(np.dot(normal, f[point] - f[a]) / np.linalg.norm(normal))


def angle(u: np.ndarray, v: np.ndarray) -> float:
    """Angle between two vectors, degrees."""
    cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(max(-1.0, min(1.0, float(cos)))))


def unit_vector(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def lowest(f: dict) -> float:
    return min(p[1] for p in f.values())


def speed(clip: Clip, role: str) -> list[float]:
    return [float(np.linalg.norm(v)) for v in clip.velocity([f[role] for f in clip.frames])]


def forward_velocity(clip: Clip, role: str) -> list[float]:
    v_role = clip.velocity([f[role] for f in clip.frames])
    v_root = clip.velocity([f["root"] for f in clip.frames])
    return [float(np.dot(a - b, facing(f))) for a, b, f in zip(v_role, v_root, clip.frames)]


def hands_distance_rate(clip: Clip) -> list[float]:
    return clip.velocity([math.dist(f["l_wrist"], f["r_wrist"]) for f in clip.frames])


def window_max(values: list[float], span: int) -> list[float]:
    """The largest non-NaN value within ``span // 2`` frames either side of each frame."""
    h = span // 2
    out = []
    for t in range(len(values)):
        window = [x for x in values[max(t - h, 0):t + h + 1] if not math.isnan(x)]
        out.append(max(window) if window else math.nan)
    return out


def flight_clearance(clip: Clip, span: int = 21) -> list[float]:
    low = [min(f[r][1] for r in ("l_ankle", "l_toes", "r_ankle", "r_toes")) for f in clip.frames]
    floor = statistics.median(low)
    return window_max([float(y - floor) for y in low], span)


def forward_reach(clip: Clip, side: str, span: int = 11) -> list[float]:
    reach = [float(np.dot(f[f"{side}_wrist"] - f[f"{side}_shoulder"], facing(f))) for f in clip.frames]
    return window_max(reach, span)


def _frames(fn: Callable[[dict], float]) -> Callable[[Clip], list[float]]:
    return lambda clip: [fn(f) for f in clip.frames]


def _other(side: str) -> str:
    return "l" if side == "r" else "r"


# name -> (quantity(clip) -> per-frame values, unit, on, off, kind); kind "high" (ON at
# >= on, OFF below off), "low" (ON at <= on, OFF above off) or "ternary".
FEATURES: dict[str, tuple[Callable[[Clip], list[float]], str, float, float, str]] = {}
for _s, _side in (("r", "right"), ("l", "left")):
    _o, _sign = _other(_s), (-1.0 if _s == "r" else 1.0)
    FEATURES[{"r": "F1", "l": "F2"}[_s]] = (
        _frames(lambda f, s=_s, o=_o: plane_distance(f, f"{o}_ankle", f"{o}_hip", "root", f"{s}_ankle")),
        "hl", 0.1, 0.0, "high")
    FEATURES[{"r": "F3", "l": "F4"}[_s]] = (
        _frames(lambda f, s=_s: angle(f[f"{s}_shoulder"] - f[f"{s}_elbow"], f[f"{s}_wrist"] - f[f"{s}_elbow"])),
        "deg", 110.0, 120.0, "low")
    FEATURES[f"{_side}_hand_forward_motion"] = (
        lambda c, s=_s: forward_velocity(c, f"{s}_wrist"), "hl", 1.8, 1.3, "ternary")
    FEATURES[f"{_side}_foot_forward_motion"] = (
        lambda c, s=_s: forward_velocity(c, f"{s}_ankle"), "hw", 3.0, 2.0, "ternary")
    FEATURES[f"{_side}_hand_in_front"] = (
        _frames(lambda f, s=_s: plane_distance(f, "neck", "l_hip", "r_hip", f"{s}_wrist")), "hl", 0.2, 0.0, "high")
    FEATURES[f"{_side}_hand_above_neck"] = (
        _frames(lambda f, s=_s: float(np.dot(f[f"{s}_wrist"] - f["neck"], unit_vector(f["neck"] - f["chest"])))),
        "hl", 0.2, 0.0, "high")
    FEATURES[f"{_side}_hand_raised"] = (
        _frames(lambda f, s=_s: float(f[f"{s}_wrist"][1] - f["head"][1])), "hl", 0.2, 0.0, "high")
    FEATURES[f"{_side}_hand_low"] = (
        _frames(lambda f, s=_s: float(f[f"{s}_wrist"][1] - lowest(f))), "hl", 1.2, 1.4, "low")
    FEATURES[f"{_side}_hand_sideways"] = (
        _frames(lambda f, s=_s, k=_sign: k * float(np.dot(f[f"{s}_wrist"] - f[f"{s}_shoulder"],
                                                          unit_vector(f["l_shoulder"] - f["r_shoulder"])))),
        "hl", 1.2, 1.0, "high")
    FEATURES[f"{_side}_hand_fast"] = (lambda c, s=_s: speed(c, f"{s}_wrist"), "hl", 2.5, 2.0, "high")
    FEATURES[f"{_side}_humerus_abducted"] = (
        _frames(lambda f, s=_s: angle(f[f"{s}_elbow"] - f[f"{s}_shoulder"], f["root"] - f["neck"])),
        "deg", 30.0, 25.0, "high")
    FEATURES[f"{_side}_knee_bent"] = (
        _frames(lambda f, s=_s: angle(f[f"{s}_hip"] - f[f"{s}_knee"], f[f"{s}_ankle"] - f[f"{s}_knee"])),
        "deg", 110.0, 120.0, "low")
    FEATURES[f"{_side}_femur_abducted"] = (
        _frames(lambda f, s=_s: angle(f[f"{s}_knee"] - f[f"{s}_hip"], f["root"] - f["neck"])),
        "deg", 50.0, 45.0, "high")
    FEATURES[f"{_side}_foot_raised"] = (
        _frames(lambda f, s=_s: float(f[f"{s}_ankle"][1] - lowest(f))), "hl", 1.2, 1.0, "high")
    FEATURES[f"{_side}_foot_sideways"] = (
        _frames(lambda f, s=_s, k=_sign: k * float(np.dot(f[f"{s}_ankle"] - f[f"{s}_hip"],
                                                          unit_vector(f["l_hip"] - f["r_hip"])))),
        "hw", 1.0, 0.75, "high")
    FEATURES[f"{_side}_foot_fast"] = (lambda c, s=_s: speed(c, f"{s}_ankle"), "hl", 2.5, 2.0, "high")
    FEATURES[f"{_side}_arm_stretched_forward"] = (functools.partial(forward_reach, side=_s), "hl", 1.3, 1.1, "high")

FEATURES["hands_apart"] = (
    _frames(lambda f: float(np.dot(f["l_wrist"] - f["r_wrist"], unit_vector(f["l_shoulder"] - f["r_shoulder"])))),
    "sw", 2.5, 2.0, "high")
FEATURES["hands_approaching"] = (lambda c: [-x for x in hands_distance_rate(c)], "hl", 1.4, 1.2, "high")
FEATURES["hands_moving_apart"] = (hands_distance_rate, "hl", 1.4, 1.2, "high")
FEATURES["feet_apart"] = (
    _frames(lambda f: float(np.dot(f["l_ankle"] - f["r_ankle"], unit_vector(f["l_hip"] - f["r_hip"])))),
    "hw", 2.1, 1.8, "high")
FEATURES["feet_crossed"] = (
    _frames(lambda f: float(np.dot(f["r_ankle"] - f["l_ankle"], unit_vector(f["l_hip"] - f["r_hip"])))),
    "hw", 0.1, 0.0, "high")
FEATURES["root_fast"] = (lambda c: speed(c, "root"), "hl", 2.3, 2.0, "high")
FEATURES["root_slow"] = (lambda c: speed(c, "root"), "hl", 0.5, 1.0, "low")
FEATURES["flight_phase"] = (flight_clearance, "hl", 0.15, 0.08, "high")
FEATURES["spine_horizontal"] = (_frames(lambda f: angle(f["neck"] - f["root"], UP)), "deg", 70.0, 60.0, "high")


def two_state(values: list[float], on: float, off: float, kind: str) -> list[int]:
    """The hysteresis state, one frame at a time."""
    out: list[int] = []
    state = None
    for x in values:
        if kind == "high":
            switch_on, switch_off, near_on = x >= on, x < off, x >= 0.5 * (on + off)
        else:
            switch_on, switch_off, near_on = x <= on, x > off, x <= 0.5 * (on + off)
        if switch_on:
            state = 1
        elif switch_off:
            state = 0
        elif state is None:                 # the clip starts inside the band (or on NaN)
            state = 1 if near_on else 0
        out.append(state)
    return out


def three_state(values: list[float], on: float, off: float) -> list[int]:
    """1 forward, 0 backward, 2 still: forward from still at >= on, kept while >= off; backward mirrored."""
    out: list[int] = []
    state = None
    for x in values:
        if state is None:
            mid = 0.5 * (on + off)
            state = 1 if x >= mid else 0 if x <= -mid else 2
        elif state == 1 and x >= off or state == 0 and x <= -off:
            pass
        elif x >= on:
            state = 1
        elif x <= -on:
            state = 0
        else:
            state = 2
        out.append(state)
    return out


def reference(name: str, pos: np.ndarray, fps: float, clip_starts=None, **thresholds: float) -> np.ndarray:
    """(F,) int8 value of feature ``name`` for canonical ``pos`` (clips stacked at ``clip_starts``)."""
    quantity, unit, on, off, kind = FEATURES[name]
    on, off = thresholds.get("on", on), thresholds.get("off", off)
    if "span" in thresholds:                  # the spanned features take their span as an argument
        quantity = functools.partial(quantity, span=thresholds["span"])
    starts = [0] if clip_starts is None else [int(s) for s in clip_starts]
    bounds = list(zip(starts, starts[1:] + [len(pos)]))
    out: list[int] = []
    for a, b in bounds:
        if b == a:
            continue
        clip = Clip(pos[a:b], fps)
        scale = clip.unit(unit)
        values = quantity(clip)
        if kind == "ternary":
            out += three_state(values, on * scale, off * scale)
        else:
            out += two_state(values, on * scale, off * scale, kind)
    return np.array(out, dtype=np.int8)


def reference_table(pos: np.ndarray, fps: float, names, clip_starts=None) -> np.ndarray:
    """(F, len(names)) int8 of :func:`reference` for every name."""
    return np.stack([reference(n, pos, fps, clip_starts) for n in names], axis=1) if len(pos) else (
        np.zeros((0, len(names)), np.int8))
