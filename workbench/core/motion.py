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

import builtins

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import MotionError, WrongTypeError
from . import kinematics
from .skeleton import Skeleton


def _check_motion_arrays(skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray) -> None:
    n_joints = skeleton.n_joints
    if rotations.ndim != 3 or rotations.shape[1:] != (n_joints, 4):
        raise MotionError(f"rotations must be (frames, {n_joints}, 4), got {rotations.shape}")
    if translations.shape != rotations.shape[:2] + (3,):
        raise MotionError(f"translations must be (frames, {n_joints}, 3), got {translations.shape}")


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
            raise MotionError(f"fps must be a positive number, got {fps!r}")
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
    ) -> Motion:
        """A motion from Euler angles in degrees ``(F, J, 3)``, each joint in its own
        ``skeleton.rotation_order(j)`` (as BVH channels are).

        The angles are kept as read: quaternions are derived on first use of
        :attr:`rotations`, and FK and BVH writing use the angles directly, so reading a file
        costs no rotation conversion at all.
        """
        euler = np.asarray(euler_deg, dtype=np.float64)
        translations = np.asarray(translations, dtype=np.float64)
        if euler.ndim != 3 or euler.shape[1:] != (skeleton.n_joints, 3):
            raise MotionError(f"euler angles must be (frames, {skeleton.n_joints}, 3), got {euler.shape}")
        if translations.shape != euler.shape:
            raise MotionError(f"translations must be {euler.shape}, got {translations.shape}")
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
    def copy(self) -> Motion:
        return self._with_frames(slice(None), self.fps)

    def _with_frames(self, frames: slice | np.ndarray, fps: float) -> Motion:
        """A new motion with the given frames of every array (copied), in whichever form it has."""
        new = Motion.__new__(Motion)
        rot = None if self._rotations is None else self._rotations[frames].copy()
        eul = None if self._euler is None else self._euler[frames].copy()
        new._init(self.skeleton, rot, eul, self.translations[frames].copy(), fps, self.source)
        return new

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> Motion:
        """Frames ``start:stop:step`` as a new motion (the frame rate divides by ``step``)."""
        sl = slice(start, stop, step)
        step_ = sl.indices(self.n_frames)[2]
        if step_ <= 0:
            raise MotionError("only forward slices are supported")
        return self._with_frames(sl, self.fps / step_)

    def __getitem__(self, item: builtins.slice) -> Motion:
        if not isinstance(item, builtins.slice):
            raise WrongTypeError("index a Motion with a frame slice, e.g. m[10:50]")
        return self.slice(item.start, item.stop, item.step)

    def resample(self, fps: float) -> Motion:
        """The same motion at another frame rate: slerp for rotations, linear translations.

        The first frame stays; frames are placed every ``1 / fps`` s up to the last sample.
        """
        if not (np.isfinite(fps) and fps > 0):
            raise MotionError(f"fps must be a positive number, got {fps!r}")
        times = resample_times(self.n_frames, self.fps, fps)
        rot, trans = kinematics.interpolate_frames(self.rotations, self.translations, times * self.fps)
        return Motion(self.skeleton, rot, trans, fps, self.source)


def resample_times(n_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Sample times in seconds ``(F',)`` for resampling ``n_frames`` at ``fps_in`` to ``fps_out``."""
    if n_frames <= 1:
        return np.zeros(max(n_frames, 0))
    last = (n_frames - 1) / fps_in
    count = int(np.floor(last * fps_out + 1e-9)) + 1
    return np.arange(count) / fps_out
