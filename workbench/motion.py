"""Skeleton and Motion: the one motion model every reader fills and every stage consumes.

Conventions used throughout the package:

* joints are in file order (depth-first), ``parents[j] < j`` and ``-1`` marks a root;
* local rotations are unit quaternions, **scalar-last** ``(x, y, z, w)`` as in
  :class:`scipy.spatial.transform.Rotation`;
* a joint's local translation is its position channels where it has them (they *replace*
  its OFFSET, as MotionBuilder writes and Blender reads BVH) and its OFFSET otherwise;
* all lengths are in the file's own units; :mod:`workbench.body` normalises to metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from . import kinematics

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
            raise ValueError("joint_names, parents, offsets and channels must have one entry per joint")
        if len(set(self.joint_names)) != n:
            raise ValueError("joint names must be unique")
        if np.any(parents >= np.arange(n)) or np.any(parents < -1):
            raise ValueError("parents[j] must be -1 (a root) or an earlier joint's index")
        valid = set(POSITION_CHANNELS) | set(ROTATION_CHANNELS)
        for name, chans in zip(self.joint_names, self.channels):
            bad = [c for c in chans if c not in valid]
            if bad or len(set(chans)) != len(chans):
                raise ValueError(f"joint {name!r}: channels {list(chans)} must be distinct names from "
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
            raise KeyError(f"no joint named {name!r}; joints are {list(self.joint_names)}") from None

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


def _check_motion_arrays(skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray) -> None:
    n_joints = skeleton.n_joints
    if rotations.ndim != 3 or rotations.shape[1:] != (n_joints, 4):
        raise ValueError(f"rotations must be (frames, {n_joints}, 4), got {rotations.shape}")
    if translations.shape != rotations.shape[:2] + (3,):
        raise ValueError(f"translations must be (frames, {n_joints}, 3), got {translations.shape}")


class Motion:
    """A skeleton plus per-frame local rotations and translations at a frame rate.

    Attributes:
        skeleton: the :class:`Skeleton`.
        rotations: float64 ``(F, J, 4)`` local rotations, quaternions ``(x, y, z, w)``.
        translations: float64 ``(F, J, 3)`` local translation of each joint from its parent,
            file units (position channels where present, else the OFFSET on every frame).
        fps: frames per second.
        source: the path the motion was read from, if any.
    """

    __slots__ = ("skeleton", "_rotations", "_euler", "translations", "fps", "source")

    def __init__(
        self,
        skeleton: Skeleton,
        rotations: np.ndarray,
        translations: np.ndarray,
        fps: float,
        source: str | None = None,
    ) -> None:
        rotations = np.asarray(rotations, dtype=np.float64)
        translations = np.asarray(translations, dtype=np.float64)
        _check_motion_arrays(skeleton, rotations, translations)
        self._init(skeleton, rotations, None, translations, fps, source)

    def _init(self, skeleton, rotations, euler, translations, fps, source) -> None:
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.skeleton = skeleton
        self._rotations = rotations
        self._euler = euler
        self.translations = translations
        self.fps = float(fps)
        self.source = source

    @classmethod
    def from_euler(
        cls,
        skeleton: Skeleton,
        euler_deg: np.ndarray,
        translations: np.ndarray,
        fps: float,
        source: str | None = None,
    ) -> "Motion":
        """A motion from Euler angles in degrees ``(F, J, 3)``, each joint in its own
        ``skeleton.rotation_order(j)`` (as BVH channels are).

        The angles are kept as read: quaternions are derived on first use of
        :attr:`rotations`, and FK and BVH writing use the angles directly, so reading a file
        costs no rotation conversion at all.
        """
        euler = np.asarray(euler_deg, dtype=np.float64)
        translations = np.asarray(translations, dtype=np.float64)
        if euler.ndim != 3 or euler.shape[1:] != (skeleton.n_joints, 3):
            raise ValueError(f"euler angles must be (frames, {skeleton.n_joints}, 3), got {euler.shape}")
        if translations.shape != euler.shape:
            raise ValueError(f"translations must be {euler.shape}, got {translations.shape}")
        self = cls.__new__(cls)
        self._init(skeleton, None, euler, translations, fps, source)
        return self

    @property
    def rotations(self) -> np.ndarray:
        """Local rotations, float64 ``(F, J, 4)`` quaternions, scalar-last ``(x, y, z, w)``."""
        if self._rotations is None:
            self._rotations = kinematics.euler_to_quaternions_by_joint(self._euler, self.skeleton.rotation_orders)
        return self._rotations

    @rotations.setter
    def rotations(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=np.float64)
        _check_motion_arrays(self.skeleton, value, self.translations)
        self._rotations = value
        self._euler = None

    # --- facts -------------------------------------------------------------------------
    @property
    def joint_names(self) -> list[str]:
        return list(self.skeleton.joint_names)

    @property
    def parents(self) -> np.ndarray:
        return self.skeleton.parents

    @property
    def n_frames(self) -> int:
        return int(self.translations.shape[0])

    @property
    def n_joints(self) -> int:
        return self.skeleton.n_joints

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def __repr__(self) -> str:
        src = f", source={self.source!r}" if self.source else ""
        return f"Motion({self.n_frames} frames x {self.n_joints} joints at {self.fps:g} fps{src})"

    def __len__(self) -> int:
        return self.n_frames

    # --- kinematics --------------------------------------------------------------------
    def local_matrices(self) -> np.ndarray:
        """Local rotation matrices, float64 ``(F, J, 3, 3)``."""
        if self._euler is not None:
            return kinematics.euler_to_matrices_by_joint(self._euler, self.skeleton.rotation_orders)
        return kinematics.quaternions_to_matrices(self.rotations)

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotation matrices ``(F, J, 3, 3)`` and positions ``(F, J, 3)`` (file units)."""
        return kinematics.forward_kinematics(self.local_matrices(), self.translations, self.parents)

    def global_positions(self) -> np.ndarray:
        """Global joint positions, float64 ``(F, J, 3)``, file units and axes."""
        if self._euler is not None:
            return kinematics.forward_kinematics_positions_euler(
                self._euler, self.skeleton.rotation_orders, self.translations, self.parents)
        return kinematics.forward_kinematics_positions(self.rotations, self.translations, self.parents)

    def global_rotations(self) -> np.ndarray:
        """Global joint rotations as quaternions ``(F, J, 4)``, scalar-last ``(x, y, z, w)``."""
        glob_r, _ = self.global_transforms()
        shape = glob_r.shape[:2]
        return Rotation.from_matrix(glob_r.reshape(-1, 3, 3)).as_quat().reshape(shape + (4,))

    def euler_angles(self, joint: int | str | None = None) -> np.ndarray:
        """Local rotations as Euler angles in degrees, in each joint's own file order.

        Returns ``(F, J, 3)`` (or ``(F, 3)`` for one joint); angle ``k`` belongs to axis
        ``skeleton.rotation_order(j)[k]``.
        """
        joints = range(self.n_joints) if joint is None else [self._joint_index(joint)]
        if self._euler is not None:
            out = self._euler[:, list(joints)].copy()
            return out[:, 0] if joint is not None else out
        out = np.empty((self.n_frames, len(joints), 3))
        for k, j in enumerate(joints):
            out[:, k] = kinematics.quaternions_to_euler(self.rotations[:, j], self.skeleton.rotation_order(j))
        return out[:, 0] if joint is not None else out

    def _joint_index(self, joint: int | str) -> int:
        return self.skeleton.index(joint) if isinstance(joint, str) else int(joint)

    # --- editing (each returns a new Motion) --------------------------------------------
    def copy(self) -> "Motion":
        return self._with_frames(slice(None), self.fps)

    def _with_frames(self, frames: slice | np.ndarray, fps: float) -> "Motion":
        """A new motion with the given frames of every array (copied), in whichever form it has."""
        new = Motion.__new__(Motion)
        rot = None if self._rotations is None else self._rotations[frames].copy()
        eul = None if self._euler is None else self._euler[frames].copy()
        new._init(self.skeleton, rot, eul, self.translations[frames].copy(), fps, self.source)
        return new

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> "Motion":
        """Frames ``start:stop:step`` as a new motion (the frame rate divides by ``step``)."""
        sl = slice(start, stop, step)
        step_ = sl.indices(self.n_frames)[2]
        if step_ <= 0:
            raise ValueError("only forward slices are supported")
        return self._with_frames(sl, self.fps / step_)

    def __getitem__(self, item: slice) -> "Motion":
        if not isinstance(item, slice):
            raise TypeError("index a Motion with a frame slice, e.g. m[10:50]")
        return self.slice(item.start, item.stop, item.step)

    def resample(self, fps: float) -> "Motion":
        """The same motion at another frame rate: slerp for rotations, linear translations.

        The first frame stays; frames are placed every ``1 / fps`` s up to the last sample.
        """
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        times = resample_times(self.n_frames, self.fps, fps)
        rot, trans = kinematics.interpolate_frames(self.rotations, self.translations, times * self.fps)
        return Motion(self.skeleton, rot, trans, fps, self.source)

    def mirrored(self, pairs: Sequence[tuple[str, str]] | None = None, axis: str = "x") -> "Motion":
        """Left/right mirror across the plane normal to ``axis`` (file axes).

        ``pairs`` names the joints that swap; by default joints whose names differ only by a
        left/right token (``Left``/``Right``, ``_L``/``_R``, leading ``l``/``r``) are paired.
        Offsets are assumed symmetric, as in every skeleton in the shared corpus.
        """
        names = self.joint_names
        swap = np.arange(self.n_joints)
        for a, b in (pairs if pairs is not None else mirror_pairs(names)):
            ia, ib = names.index(a), names.index(b)
            swap[ia], swap[ib] = ib, ia
        k = "xyz".index(axis.lower())
        rot = self.rotations[:, swap].copy()
        trans = self.translations[:, swap].copy()
        # Reflecting across the plane normal to axis k: negate that translation component and
        # the two rotation-axis components orthogonal to k (a reflected rotation keeps the
        # component along the normal, flips the others).
        trans[..., k] *= -1
        for c in range(3):
            if c != k:
                rot[..., c] *= -1
        # Keep the skeleton's own offsets (symmetric), but with joints that have no position
        # channels the translation is the offset, which must stay that joint's own.
        fixed = ~np.array([self.skeleton.has_position(j) for j in range(self.n_joints)])
        trans[:, fixed] = self.skeleton.offsets[fixed]
        return Motion(self.skeleton, rot, trans, self.fps, self.source)


def resample_times(n_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Sample times in seconds ``(F',)`` for resampling ``n_frames`` at ``fps_in`` to ``fps_out``."""
    if n_frames <= 1:
        return np.zeros(max(n_frames, 0))
    last = (n_frames - 1) / fps_in
    count = int(np.floor(last * fps_out + 1e-9)) + 1
    return np.arange(count) / fps_out


_MIRROR_TOKENS = (("Left", "Right"), ("left", "right"), ("_L", "_R"), ("_l", "_r"), ("L_", "R_"))


def mirror_pairs(names: Sequence[str]) -> list[tuple[str, str]]:
    """Pairs of joint names that differ exactly by a left/right token."""
    present = set(names)
    pairs = []
    for name in names:
        for left, right in _MIRROR_TOKENS:
            if left in name:
                other = name.replace(left, right)
                if other in present and other != name:
                    pairs.append((name, other))
                    break
        else:
            if len(name) > 1 and name[0] == "l" and ("r" + name[1:]) in present:
                pairs.append((name, "r" + name[1:]))
    return pairs
