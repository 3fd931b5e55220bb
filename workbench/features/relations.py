"""The geometric relations behind the relational features: one continuous quantity each.

After Müller, Röder and Clausen (2005), "Efficient content-based retrieval of motion capture
data", SIGGRAPH 2005, section 3: every feature of the catalogue compares one quantity of a
few joints -- a signed distance from a plane, an offset along an axis, an angle, a height,
a velocity -- against two thresholds. A :class:`Relation` computes that quantity on a
:class:`~.context.PoseContext` from an ordered tuple of roles, in SI units (metres, m/s)
or, for angles, as the cosine (the features compare cosines, which needs no arccos); the
catalogue turns it into body units or degrees for display (:mod:`.quantities`).

Relation kinds and their roles (all vectors in metres, Y-up):

========================  ====================  =========================================================
kind                      roles                 quantity
========================  ====================  =========================================================
``plane_distance``        a, b, c, p            signed distance of p from the plane through a, b, c, positive
                                                on the side the body faces (m)
``axis_offset``           p, o, a, b            (p - o) . unit(b - a)  (m)
``height``                p, q                  world height of p above q (m)
``floor_height``          p                     height of p above the frame's lowest body point (m)
``floor_clearance``       a, b, c, d            height of the lowest of a, b, c, d above that lowest
                                                height's median over the clip (its floor level) (m)
``forward_offset``        p, o                  (p - o) . facing direction, horizontal (m, + in front)
``angle``                 a, b, c, d            angle between b - a and d - c (cosine; degrees)
``inclination``           a, b                  angle between b - a and world up (cosine; degrees)
``forward_velocity``      p                     velocity of p relative to the root along the facing
                                                direction, over a centred window (m/s)
``speed``                 p                     speed of p over a centred window (m/s)
``distance_rate``         a, b                  rate of change of |b - a| over a centred window (m/s)
``approach_rate``         a, b                  minus ``distance_rate`` (m/s, positive = approaching)
========================  ====================  =========================================================

``floor_clearance`` needs no floor height in the data: it takes each clip's own floor level
as the median, over the clip's frames, of the lowest of its roles (the feet), so any motion
that keeps a foot on the floor most of the time reads about 0 on the floor and its height
while airborne (a run's flight phase, a jump). A clip that spends most of its frames in the
air has no floor level of its own and reads too low.

Mirroring the roles (l_* <-> r_*) of a relation gives the relation of the mirrored body:
every kind is built from differences, dot products, norms and the facing direction, all of
which map consistently under x -> -x with left and right swapped.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..core.body import ROLES
from ..core.geometry import body_unit_medians
from .context import PoseContext, centred_velocity

__all__ = ["FACING_ROLES", "RELATIONS", "Relation"]

#: Roles the facing direction reads (:attr:`PoseContext.forward`).
FACING_ROLES: tuple[str, ...] = ("l_shoulder", "r_shoulder", "l_hip", "r_hip")


@dataclass(frozen=True)
class Relation:
    """One kind of geometric relation.

    kind : its name (the keys of :data:`RELATIONS`).
    n_roles : how many roles it takes, in the order of the module table.
    measure : "length" (metres; thresholds in a body unit), "rate" (m/s; body units per
        second) or "angle" (returns the cosine; thresholds in degrees).
    reads : roles it reads beyond its own: the facing roles, the root, or every role.
    windowed : takes a centred velocity window (frames).
    template : the quantity in words, ``{0}``, ``{1}``, ... standing for the roles.
    compute : ``compute(ctx, roles, window) -> (F,)`` in the context's dtype.
    """

    kind: str
    n_roles: int
    measure: str
    reads: tuple[str, ...]
    windowed: bool
    template: str
    compute: Callable[[PoseContext, tuple[str, ...], int], np.ndarray]

    def describe(self, roles: tuple[str, ...]) -> str:
        """The quantity in words for these roles."""
        return self.template.format(*roles)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Per-frame dot product of (3, F) rows -> (F,)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _plane_distance(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    a, b, c, point = roles
    u = ctx.rel(b, a)
    v = ctx.rel(c, a)
    w = ctx.rel(point, a)
    # normal = u x v, written out: np.cross on (3, F) rows costs several times more.
    nx = u[1] * v[2] - u[2] * v[1]
    ny = u[2] * v[0] - u[0] * v[2]
    nz = u[0] * v[1] - u[1] * v[0]
    fx, fz = ctx.forward
    with np.errstate(invalid="ignore", divide="ignore"):
        orient = np.sign(nx * fx + nz * fz)
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        return (nx * w[0] + ny * w[1] + nz * w[2]) * orient / norm


def _axis_offset(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    point, origin, a, b = roles
    return _dot(ctx.rel(point, origin), ctx.axis(b, a))


def _height(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    point, reference = roles
    return ctx.p(point)[1] - ctx.p(reference)[1]


def _floor_height(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    return ctx.p(roles[0])[1] - ctx.lowest_y


def _floor_clearance(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    ys = [ctx.p(r)[1] for r in roles]
    low = ys[0]
    for y in ys[1:]:
        low = np.minimum(low, y)
    # the clip's floor level: the median of the lowest role's height over the clip (NaN
    # ignored), computed per clip so that stacked clips equal clips alone
    floor = ctx.per_frame(body_unit_medians(low, ctx.clip_starts)).astype(low.dtype)
    return low - floor


def _forward_offset(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    point, origin = roles
    d = ctx.rel(point, origin)
    fx, fz = ctx.forward
    return d[0] * fx + d[2] * fz


def _cos_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cosine of the angle between (3, F) vectors -> (F,); NaN where one is zero."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _dot(u, v) / np.sqrt(_dot(u, u) * _dot(v, v))


def _angle(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    a, b, c, d = roles
    return _cos_between(ctx.rel(b, a), ctx.rel(d, c))


def _inclination(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    v = ctx.rel(roles[1], roles[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        return v[1] / np.sqrt(_dot(v, v))


def _forward_velocity(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    return ctx.forward_velocity(roles[0], window)


def _speed(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    return ctx.speed(roles[0], window)


def _distance_rate(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    d = ctx.rel(roles[1], roles[0])
    return centred_velocity(np.sqrt(_dot(d, d)), ctx.fps, window, ctx.clip_starts)


def _approach_rate(ctx: PoseContext, roles: tuple[str, ...], window: int) -> np.ndarray:
    return -_distance_rate(ctx, roles, window)


_ROOT_AND_FACING = ("root",) + FACING_ROLES

#: Every relation kind by name.
RELATIONS: dict[str, Relation] = {r.kind: r for r in (
    Relation("plane_distance", 4, "length", FACING_ROLES, False,
             "signed distance of {3} from the plane through {0}, {1}, {2} (+ in front)", _plane_distance),
    Relation("axis_offset", 4, "length", (), False, "offset of {0} from {1} along {2} -> {3}", _axis_offset),
    Relation("height", 2, "length", (), False, "height of {0} above {1}", _height),
    Relation("floor_height", 1, "length", ROLES, False, "height of {0} above the lowest body point", _floor_height),
    Relation("floor_clearance", 4, "length", (), False,
             "height of the lowest of {0}, {1}, {2}, {3} above its median over the clip", _floor_clearance),
    Relation("forward_offset", 2, "length", FACING_ROLES, False,
             "offset of {0} from {1} along the facing direction (+ in front)", _forward_offset),
    Relation("angle", 4, "angle", (), False, "angle between {0} -> {1} and {2} -> {3}", _angle),
    Relation("inclination", 2, "angle", (), False, "angle between {0} -> {1} and world up", _inclination),
    Relation("forward_velocity", 1, "rate", _ROOT_AND_FACING, True,
             "velocity of {0} relative to the root along the facing direction", _forward_velocity),
    Relation("speed", 1, "rate", (), True, "speed of {0}", _speed),
    Relation("distance_rate", 2, "rate", (), True, "rate of change of the distance {0} - {1}", _distance_rate),
    Relation("approach_rate", 2, "rate", (), True, "rate at which {0} and {1} approach", _approach_rate),
)}
