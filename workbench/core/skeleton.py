"""Skeleton: joint hierarchy, rest offsets and per-joint channel layout.

Joints are in file order (depth-first), ``parents[j] < j`` and ``-1`` marks a root. Lengths
are in the file's own units.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import MotionError, UnknownNameError

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joint hierarchy with rest offsets and the channel layout of each joint.

    Attributes:
        joint_names: unique names, file order.
        parents: int64 ``(J,)``, ``-1`` for a root, ``parents[j] < j``.
        offsets: float64 ``(J, 3)`` rest offset of each joint from its parent, file units.
        channels: per joint, its channel names in file order (``"Xposition"``,
            ``"Zrotation"``, ...). An empty tuple means a joint with no channels.
        end_sites: joint index -> End Site offset ``(3,)``, only where the file has one.
    """

    joint_names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        n = len(self.joint_names)
        if parents.shape != (n,) or offsets.shape != (n, 3) or len(self.channels) != n:
            raise MotionError("joint_names, parents, offsets and channels must have one entry per joint")
        if len(set(self.joint_names)) != n:
            raise MotionError("joint names must be unique")
        if np.any(parents >= np.arange(n)) or np.any(parents < -1):
            raise MotionError("parents[j] must be -1 (a root) or an earlier joint's index")
        valid = set(POSITION_CHANNELS) | set(ROTATION_CHANNELS)
        for name, chans in zip(self.joint_names, self.channels):
            bad = [c for c in chans if c not in valid]
            if bad or len(set(chans)) != len(chans):
                raise MotionError(f"joint {name!r}: channels {list(chans)} must be distinct names from "
                                  f"{sorted(valid)}")
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "channels", tuple(tuple(c) for c in self.channels))
        parents.setflags(write=False)
        offsets.setflags(write=False)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        """Index of the joint called exactly ``name`` (no substring matching)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise UnknownNameError(f"no joint named {name!r}; joints are {list(self.joint_names)}") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def has_position(self, j: int) -> bool:
        return any(c in POSITION_CHANNELS for c in self.channels[j])

    def rotation_axes(self, j: int) -> str:
        """The joint's rotation channel axes in file order, e.g. ``"ZXY"`` (0 to 3 letters)."""
        return "".join(c[0] for c in self.channels[j] if c in ROTATION_CHANNELS)

    def rotation_order(self, j: int) -> str:
        """Intrinsic scipy Euler order of the joint (uppercase, file order), padded to 3 axes.

        A joint with fewer than three rotation channels is padded with the missing axes (their
        angles are zero), so ``Rotation.from_euler(order, angles)`` always applies.
        """
        axes = self.rotation_axes(j)
        if len(axes) == 3:
            return axes
        return axes + "".join(a for a in "XYZ" if a not in axes)[: 3 - len(axes)]

    @cached_property
    def rotation_orders(self) -> tuple[str, ...]:
        """:meth:`rotation_order` of every joint."""
        return tuple(self.rotation_order(j) for j in range(self.n_joints))

    @property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)
