"""Key-frame sequences: the thesis's animation generator (section 3, Figs. 11 and 12) as data.

A :class:`KeyframeSequence` is a skeleton, a few key frames (frame numbers), one pose per key
(local joint rotations and the root position) and a motion length; :meth:`~KeyframeSequence.
to_motion` interpolates the key poses into a full :class:`~workbench.core.motion.Motion`,
which is what a query is made from (``wb.query_from_motion(seq.to_motion(), "arms")``).

Pure and immutable: every edit returns a new sequence (the editor keeps an undo stack of
them), and nothing here draws or opens a database except :meth:`KeyframeSequence.standing`,
which reads one clip.

Interpolation (``interpolation=``)
----------------------------------
``"slerp"``
    Per joint, spherical linear interpolation between the neighbouring keys' rotations
    (shortest arc), ``R_k · exp(s · log(R_k⁻¹ R_{k+1}))``, and linear interpolation of
    translations; the logs are taken once per key interval (scipy), the per-frame products
    in numpy over all frames and joints at once.
``"spline"``
    C1 through the key rotations and translations. On key interval ``k`` (times ``t_k``,
    ``t_{k+1}``, ``Δ = t_{k+1} - t_k``, ``s = (t - t_k) / Δ``) a joint's rotation is
    ``R_k · exp(h(s))`` with ``h`` the cubic Hermite curve in rotation-vector space from ``0``
    to ``d_k = log(R_k⁻¹ R_{k+1})`` whose end slopes give body angular velocities ``ω_k`` and
    ``ω_{k+1}``: ``h'(0) = Δ ω_k``, ``h'(1) = Δ J_r⁻¹(d_k) ω_{k+1}`` (``J_r`` the right
    Jacobian of SO(3); the same per-interval form as scipy's ``RotationSpline``). The key
    angular velocities are the Bessel (non-uniform Catmull-Rom) averages of the neighbouring
    intervals' ``d / Δ`` and zero at the first and last key, so the motion is C1 also where
    it starts and stops holding. Tangents are local, so the whole curve is a handful of
    array operations over all intervals and joints at once (scipy's ``RotationSpline``
    solves a global system per joint, and its free ends would break C1 into the holds).
    Translations: scipy ``CubicSpline`` with clamped (zero-slope) ends, one call for all
    joints.

Both methods hold the first key's pose before it and the last key's after it, and hit
every key pose exactly (bit for bit) at its frame.

JSON (``"format": "workbench.keyframes/1"``)
-------------------------------------------
The skeleton (joint names, parents, offsets, channels, and for reading their rotation
orders and position flags, end sites), the key frames, rotations, root positions, the other
joints' local translations, the motion length, fps, interpolation, name and body map. Floats
are written by ``json`` with ``repr``, so a save/load round trip gives bit-identical arrays.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from ..core import kinematics
from ..core.body import BodyMap
from ..core.motion import Motion
from ..core.roles import ROLES
from ..core.skeleton import Skeleton
from ..durable import atomic_write_text
from ..errors import BodyMapError, MotionError, MotionFileError, OutOfRangeError, UnknownNameError, WrongTypeError

__all__ = ["FORMAT", "INTERPOLATIONS", "KeyframeSequence", "example_queries", "standard_skeleton"]

#: The ``"format"`` field of a key-frame JSON file.
FORMAT = "workbench.keyframes/1"
#: The interpolation methods (module doc).
INTERPOLATIONS = ("slerp", "spline")

# A key quaternion further than this from unit length is a caller's mistake, not rounding.
_UNIT_TOLERANCE = 1e-6
# Below this rotation angle (rad) J_r⁻¹'s second-order coefficient is taken from its series.
_SMALL_ANGLE = 1e-4
_SIDE_WORDS = {"left": "l", "right": "r"}


def _role_name(text: str) -> str:
    """``"right elbow"`` / ``"Right_Elbow"`` / ``"r_elbow"`` -> ``"r_elbow"`` (a :data:`ROLES`
    spelling; not checked here)."""
    words = text.strip().lower().replace("-", " ").replace("_", " ").split()
    if words and words[0] in _SIDE_WORDS:
        words[0] = _SIDE_WORDS[words[0]]
    return "_".join(words)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class KeyframeSequence:
    """Key poses on a skeleton and the motion they interpolate to (module doc).

    Attributes:
        skeleton: any rig (:class:`~workbench.core.skeleton.Skeleton`).
        key_frames: int64 ``(K,)``, strictly increasing, ``0 <= f < n_frames``.
        rotations: float64 ``(K, J, 4)`` local joint rotations per key, quaternions
            ``(x, y, z, w)`` (unit length within 1e-6; kept as given).
        root_positions: float64 ``(K, 3)`` local translation of the root joint per key,
            skeleton's file units.
        n_frames: motion length in frames (>= 1).
        fps: frames per second of the motion.
        interpolation: ``"slerp"`` or ``"spline"``.
        name: what the sequence is called (the example queries: ``"punch"``, ``"walk"``).
        body_map: canonical roles of the rig; inferred when None
            (:func:`workbench.retrieval.query.infer_body_map` on the first key pose), and
            left None when the rig's roles cannot be inferred (editing by role then raises).
        root_joint: index of the joint whose translation :attr:`root_positions` holds;
            default the body map's ``root`` when it has position channels, else the first
            joint with position channels, else joint 0.
        joint_translations: float64 ``(K, J, 3)`` local translation of every joint per key
            (file units); default the skeleton's offsets. Its root-joint rows always equal
            :attr:`root_positions`. Copied poses keep their clip's values here (some files'
            position channels differ from the OFFSET in the last digits).
    """

    skeleton: Skeleton
    key_frames: np.ndarray
    rotations: np.ndarray
    root_positions: np.ndarray
    n_frames: int
    fps: float = 30.0
    interpolation: str = "slerp"
    name: str = ""
    body_map: BodyMap | None = None
    root_joint: int | None = None
    joint_translations: np.ndarray | None = None

    def __post_init__(self) -> None:
        sk = self.skeleton
        if not isinstance(sk, Skeleton):
            raise WrongTypeError(f"skeleton must be a workbench Skeleton, got {type(sk).__name__}")
        n_frames = int(self.n_frames)
        if n_frames != self.n_frames or n_frames < 1:
            raise MotionError(f"n_frames must be a whole number >= 1, got {self.n_frames!r}")
        frames = np.asarray(self.key_frames)
        if frames.ndim != 1 or len(frames) == 0:
            raise MotionError(f"key_frames must be a non-empty 1-D sequence of frame numbers, got shape {frames.shape}")
        if not np.issubdtype(frames.dtype, np.integer):
            if not np.all(np.isfinite(frames)) or not np.all(frames == np.round(frames)):
                raise MotionError(f"key_frames must be whole frame numbers, got {frames.tolist()}")
        frames = frames.astype(np.int64)
        if np.any(np.diff(frames) <= 0):
            raise MotionError(f"key_frames must be strictly increasing, got {frames.tolist()}")
        if frames[0] < 0 or frames[-1] >= n_frames:
            raise OutOfRangeError(f"key_frames {frames.tolist()} must lie in 0 .. {n_frames - 1} "
                                  f"(n_frames = {n_frames})")
        k, j = len(frames), sk.n_joints
        rot = np.array(self.rotations, dtype=np.float64)
        if rot.shape != (k, j, 4):
            raise MotionError(f"rotations must be (keys, joints, 4) = ({k}, {j}, 4), got {rot.shape}")
        norms = np.linalg.norm(rot, axis=-1)
        if not np.all(np.isfinite(rot)) or np.any(np.abs(norms - 1.0) > _UNIT_TOLERANCE):
            bad = np.argwhere(~(np.abs(norms - 1.0) <= _UNIT_TOLERANCE))[0]
            raise MotionError(f"rotations[{bad[0]}, {bad[1]}] (joint {sk.joint_names[bad[1]]!r}) is not a unit "
                              f"quaternion (norm {norms[bad[0], bad[1]]!r})")
        root_pos = np.array(self.root_positions, dtype=np.float64)
        if root_pos.shape != (k, 3) or not np.all(np.isfinite(root_pos)):
            raise MotionError(f"root_positions must be finite (keys, 3) = ({k}, 3), got {root_pos.shape}")
        if self.interpolation not in INTERPOLATIONS:
            raise MotionError(f"interpolation must be one of {list(INTERPOLATIONS)}, got {self.interpolation!r}")
        fps = float(self.fps)
        if not (math.isfinite(fps) and fps > 0):
            raise MotionError(f"fps must be a positive number, got {self.fps!r}")
        body_map = self.body_map
        if body_map is None:
            body_map = _infer_body_map(sk, rot[0], root_pos[0], self._translations_or_offsets(k))
        root = self.root_joint
        if root is None:
            root = _default_root_joint(sk, body_map)
        root = int(root)
        if not 0 <= root < j:
            raise OutOfRangeError(f"root_joint {root} is not a joint index (0 .. {j - 1})")
        trans = np.array(self._translations_or_offsets(k), dtype=np.float64)
        if trans.shape != (k, j, 3) or not np.all(np.isfinite(trans)):
            raise MotionError(f"joint_translations must be finite (keys, joints, 3) = ({k}, {j}, 3), "
                              f"got {trans.shape}")
        trans[:, root] = root_pos
        for name, value in (("key_frames", frames), ("rotations", rot), ("root_positions", root_pos),
                            ("joint_translations", trans)):
            object.__setattr__(self, name, _frozen(value))
        object.__setattr__(self, "n_frames", n_frames)
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "body_map", body_map)
        object.__setattr__(self, "root_joint", root)

    def _translations_or_offsets(self, n_keys: int) -> np.ndarray:
        if self.joint_translations is None:
            return np.broadcast_to(self.skeleton.offsets, (n_keys,) + self.skeleton.offsets.shape)
        return np.asarray(self.joint_translations, dtype=np.float64)

    def __repr__(self) -> str:
        name = f"{self.name!r}, " if self.name else ""
        return (f"KeyframeSequence({name}{len(self.key_frames)} keys at {self.key_frames.tolist()}, "
                f"{self.n_frames} frames at {self.fps:g} fps, {self.interpolation}, "
                f"{self.skeleton.n_joints} joints)")

    @property
    def n_keys(self) -> int:
        return len(self.key_frames)

    @property
    def _translations(self) -> np.ndarray:
        assert self.joint_translations is not None          # __post_init__ fills it
        return self.joint_translations

    @property
    def _root(self) -> int:
        assert self.root_joint is not None                  # __post_init__ fills it
        return self.root_joint

    # --- construction --------------------------------------------------------------------
    @classmethod
    def from_pose(cls, motion: Motion, frame: int, *, n_frames: int = 120, key_frames: Sequence[int] = (0,),
                  name: str = "", fps: float = 30.0, interpolation: str = "slerp",
                  body_map: BodyMap | None = None) -> KeyframeSequence:
        """A sequence whose every key is a copy of ``motion``'s pose at ``frame`` (rotations,
        root position and every joint's local translation).

        ``body_map`` defaults to the one inferred from the whole motion
        (:func:`workbench.retrieval.query.infer_body_map`), else as the constructor does.
        """
        if not isinstance(motion, Motion):
            raise WrongTypeError(f"motion must be a workbench Motion, got {type(motion).__name__}")
        f = _motion_frame(motion, frame)
        if body_map is None:
            body_map = _infer_motion_body_map(motion)
        keys = np.asarray(key_frames, dtype=np.int64).reshape(-1)
        k = len(keys)
        root = _default_root_joint(motion.skeleton, body_map)
        trans = np.repeat(motion.translations[f][None], k, axis=0)
        return cls(motion.skeleton, keys, np.repeat(motion.rotations[f][None], k, axis=0), trans[:, root].copy(),
                   n_frames, fps=fps, interpolation=interpolation, name=name, body_map=body_map, root_joint=root,
                   joint_translations=trans)

    @classmethod
    def standing(cls, db: Any, clip_id: str | None = None, *, n_frames: int = 120) -> KeyframeSequence:
        """One key at frame 0: the first frame of ``clip_id`` of the database ``db``, by
        default of its first clip (in clip-table order, with a body) of class ``"stand"``,
        else ``"walk"``, else its first clip with a body."""
        if clip_id is None:
            clips = db.clips
            if "has_body" in clips.columns:
                clips = clips[clips["has_body"].astype(bool)]
            if len(clips) == 0:
                raise UnknownNameError(f"database {db.root}: no clip with a body to take a standing pose from")
            chosen = None
            for cls_name in ("stand", "walk"):
                of_class = clips[clips["action_class"] == cls_name]
                if len(of_class):
                    chosen = of_class.iloc[0]
                    break
            clip_id = str((chosen if chosen is not None else clips.iloc[0])["clip_id"])
        motion = db.motion(clip_id)
        return cls.from_pose(motion, 0, n_frames=n_frames, name=f"standing ({clip_id})")

    # --- reading -------------------------------------------------------------------------
    def key_index(self, frame: int) -> int:
        """Index ``k`` of the key at ``frame`` (OutOfRangeError naming the key frames if none)."""
        hit = np.flatnonzero(self.key_frames == int(frame))
        if len(hit) == 0:
            raise OutOfRangeError(f"frame {frame} is not a key frame; the key frames are {self.key_frames.tolist()}")
        return int(hit[0])

    def joint_index(self, joint: int | str) -> int:
        """Index of ``joint``: an index, an exact rig joint name, or a canonical role
        (``"right_elbow"``, ``"right elbow"``, ``"r_elbow"``) through :attr:`body_map`.

        The rig's own names are tried first, exactly; roles go through the body map only
        (no substring matching, no fall-back to a neighbouring role). UnknownNameError
        names the joints and roles there are.
        """
        sk = self.skeleton
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
            j = int(joint)
            if not 0 <= j < sk.n_joints:
                raise OutOfRangeError(f"joint index {j} is out of range 0 .. {sk.n_joints - 1}")
            return j
        if not isinstance(joint, str):
            raise WrongTypeError(f"joint must be an index, a joint name or a role, got {type(joint).__name__}")
        if joint in sk.joint_names:
            return sk.joint_names.index(joint)
        role = _role_name(joint)
        if role not in ROLES:
            raise UnknownNameError(f"{joint!r} is neither a joint of this rig nor a canonical role; joints are "
                                   f"{list(sk.joint_names)}, roles {list(ROLES)} (also written 'right elbow')")
        if self.body_map is None:
            raise BodyMapError(f"role {joint!r}: this rig has no body map (its roles could not be inferred); "
                               f"pass body_map= or name the joint ({list(sk.joint_names)})")
        name = self.body_map.roles.get(role)
        if not name:
            raise UnknownNameError(f"role {joint!r}: the rig's body map {self.body_map.name!r} maps no joint to "
                                   f"{role!r}; mapped roles are {[r for r in ROLES if self.body_map.roles.get(r)]}")
        if name not in sk.joint_names:
            raise UnknownNameError(f"role {joint!r}: body map {self.body_map.name!r} names joint {name!r}, "
                                   f"which the rig does not have")
        return sk.joint_names.index(name)

    def role_joints(self) -> dict[str, int]:
        """Canonical role -> joint index, for the roles :attr:`body_map` maps on this rig
        (:data:`~workbench.core.roles.ROLES` order; empty without a body map)."""
        if self.body_map is None:
            return {}
        names = self.skeleton.joint_names
        return {r: names.index(j) for r in ROLES if (j := self.body_map.roles.get(r)) and j in names}

    def joint_order(self, joint: int | str) -> str:
        """The joint's own Euler order (its BVH rotation channels, e.g. ``"ZXY"``)."""
        return self.skeleton.rotation_order(self.joint_index(joint))

    def joint_euler(self, frame: int, joint: int | str, order: str | None = None) -> np.ndarray:
        """Local rotation of ``joint`` at ``frame`` as Euler angles ``(3,)`` in degrees, in
        ``order`` (scipy notation; default the joint's own BVH order, :meth:`joint_order`).

        At a key frame the key's rotation; elsewhere the interpolated one.
        """
        j = self.joint_index(joint)
        order = self.skeleton.rotation_order(j) if order is None else _check_order(order)
        return kinematics.quaternions_to_euler(self.pose_at(frame)[0][j], order)

    def root_position(self, frame: int) -> np.ndarray:
        """Root joint's local translation ``(3,)`` at ``frame`` (file units; key or interpolated)."""
        return self.pose_at(frame)[1][self._root].copy()

    def pose_at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations ``(J, 4)`` and translations ``(J, 3)`` at one frame of the motion."""
        f = int(frame)
        if not 0 <= f < self.n_frames:
            raise OutOfRangeError(f"frame {frame} is outside the motion (0 .. {self.n_frames - 1})")
        rot, trans = self._sample(np.array([f]))
        return rot[0], trans[0]

    # --- editing (each returns a new sequence) -----------------------------------------
    def _replace(self, **changes: Any) -> KeyframeSequence:
        return dataclasses.replace(self, **changes)

    def with_joint_euler(self, frame: int, joint: int | str, angles_deg: Sequence[float] | np.ndarray,
                         order: str | None = None) -> KeyframeSequence:
        """Set ``joint``'s local rotation at key ``frame`` from Euler angles ``(3,)`` in
        degrees (``order`` as :meth:`joint_euler`)."""
        k = self.key_index(frame)
        j = self.joint_index(joint)
        order = self.skeleton.rotation_order(j) if order is None else _check_order(order)
        angles = np.asarray(angles_deg, dtype=np.float64)
        if angles.shape != (3,) or not np.all(np.isfinite(angles)):
            raise MotionError(f"angles_deg must be three finite angles in degrees, got {np.asarray(angles_deg)!r}")
        rot = self.rotations.copy()
        rot[k, j] = kinematics.euler_to_quaternions(angles, order)
        return self._replace(rotations=rot)

    def with_root_position(self, frame: int, xyz: Sequence[float] | np.ndarray) -> KeyframeSequence:
        """Set the root position ``(3,)`` (file units) at key ``frame``."""
        k = self.key_index(frame)
        p = np.asarray(xyz, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise MotionError(f"xyz must be three finite numbers, got {np.asarray(xyz)!r}")
        root = self.root_positions.copy()
        root[k] = p
        return self._replace(root_positions=root, joint_translations=self._translations)

    def with_key(self, frame: int, copy_from: int | None = None) -> KeyframeSequence:
        """Add a key at ``frame``: the pose the motion has there now, or a copy of the key at
        frame ``copy_from`` (a key frame number, like every ``frame`` argument here)."""
        f = int(frame)
        if not 0 <= f < self.n_frames:
            raise OutOfRangeError(f"frame {frame} is outside the motion (0 .. {self.n_frames - 1}); "
                                  f"lengthen it first (with_length)")
        if f in self.key_frames:
            raise MotionError(f"frame {frame} is already a key frame; key frames are {self.key_frames.tolist()}")
        if copy_from is None:
            rot, trans = self.pose_at(f)
        else:
            src = self.key_index(copy_from)
            rot, trans = self.rotations[src], self._translations[src]
        at = int(np.searchsorted(self.key_frames, f))
        return self._replace(
            key_frames=np.insert(self.key_frames, at, f),
            rotations=np.insert(self.rotations, at, rot, axis=0),
            root_positions=np.insert(self.root_positions, at, trans[self._root], axis=0),
            joint_translations=np.insert(self._translations, at, trans, axis=0))

    def without_key(self, frame: int) -> KeyframeSequence:
        """Remove the key at ``frame`` (a sequence keeps at least one key)."""
        k = self.key_index(frame)
        if self.n_keys == 1:
            raise MotionError(f"frame {frame} holds the only key; a key-frame sequence needs at least one")
        return self._replace(key_frames=np.delete(self.key_frames, k), rotations=np.delete(self.rotations, k, 0),
                             root_positions=np.delete(self.root_positions, k, 0),
                             joint_translations=np.delete(self._translations, k, 0))

    def moved_key(self, frame: int, to: int) -> KeyframeSequence:
        """Move the key at ``frame`` to frame ``to`` (keys are kept in time order; ``to`` must
        be inside the motion and not another key's frame)."""
        k = self.key_index(frame)
        t = int(to)
        if not 0 <= t < self.n_frames:
            raise OutOfRangeError(f"cannot move key {frame} to frame {to}: outside the motion "
                                  f"(0 .. {self.n_frames - 1})")
        if t != int(frame) and t in self.key_frames:
            raise MotionError(f"cannot move key {frame} to frame {to}: frame {to} is already a key frame")
        frames = self.key_frames.copy()
        frames[k] = t
        order = np.argsort(frames, kind="stable")
        return self._replace(key_frames=frames[order], rotations=self.rotations[order],
                             root_positions=self.root_positions[order],
                             joint_translations=self._translations[order])

    def with_pose_from(self, frame: int, motion: Motion, motion_frame: int) -> KeyframeSequence:
        """Copy ``motion``'s pose at ``motion_frame`` (rotations, root position, every joint's
        local translation) into the key at ``frame``; ``motion`` must be on the same rig
        (joint names and parents)."""
        k = self.key_index(frame)
        if not isinstance(motion, Motion):
            raise WrongTypeError(f"motion must be a workbench Motion, got {type(motion).__name__}")
        sk = motion.skeleton
        if sk.joint_names != self.skeleton.joint_names or not np.array_equal(sk.parents, self.skeleton.parents):
            raise MotionError(f"cannot copy a pose from another rig: the motion's joints {list(sk.joint_names)} "
                              f"are not the sequence's {list(self.skeleton.joint_names)}")
        f = _motion_frame(motion, motion_frame)
        rot, root, trans = self.rotations.copy(), self.root_positions.copy(), self._translations.copy()
        rot[k] = motion.rotations[f]
        trans[k] = motion.translations[f]
        root[k] = motion.translations[f, self._root]
        return self._replace(rotations=rot, root_positions=root, joint_translations=trans)

    def with_length(self, n_frames: int) -> KeyframeSequence:
        """The motion ``n_frames`` long; keys at or after the new end are dropped (at least one
        key must stay)."""
        n = int(n_frames)
        if n != n_frames or n < 1:
            raise MotionError(f"n_frames must be a whole number >= 1, got {n_frames!r}")
        keep = self.key_frames < n
        if not keep.any():
            raise MotionError(f"a length of {n} frames would drop every key (the first is at frame "
                              f"{int(self.key_frames[0])}); a key-frame sequence needs at least one")
        return self._replace(n_frames=n, key_frames=self.key_frames[keep], rotations=self.rotations[keep],
                             root_positions=self.root_positions[keep],
                             joint_translations=self._translations[keep])

    def with_interpolation(self, method: str) -> KeyframeSequence:
        """The same keys interpolated by ``method`` (``"slerp"`` or ``"spline"``)."""
        return self._replace(interpolation=method)

    # --- output --------------------------------------------------------------------------
    def to_motion(self) -> Motion:
        """The interpolated motion: ``n_frames`` frames at :attr:`fps`, every key pose exactly
        at its frame, the first key's pose before it and the last key's after it."""
        rot, trans = self._sample(np.arange(self.n_frames))
        return Motion(self.skeleton, rot, trans, self.fps)

    def _sample(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations ``(n, J, 4)`` and translations ``(n, J, 3)`` at integer ``frames`` ``(n,)``."""
        keys = self.key_frames
        if self.n_keys == 1:
            rot = np.repeat(self.rotations[:1], len(frames), axis=0)
            trans = np.repeat(self._translations[:1], len(frames), axis=0)
        elif self.interpolation == "slerp":
            # fractional key position of every frame: k + alpha on key interval k
            k = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, len(keys) - 2)
            alpha = np.clip((frames - keys[k]) / (keys[k + 1] - keys[k]), 0.0, 1.0)[:, None, None]
            d = _key_steps(self.rotations)                         # (K-1, J, 3), per interval once
            rot = _quat_multiply(self.rotations[k], _quat_exp(alpha * d[k]))
            trans = self._translations[k] * (1.0 - alpha) + self._translations[k + 1] * alpha
        else:
            rot, trans = _spline(keys.astype(np.float64), self.rotations, self._translations, frames)
        # the key poses themselves, verbatim (no round trip through a rotation product), at
        # the keys and in the holds before the first and after the last
        at = np.clip(np.searchsorted(keys, frames), 0, len(keys) - 1)
        verbatim = (keys[at] == frames) | (frames < keys[0]) | (frames > keys[-1])
        at = np.where(frames > keys[-1], len(keys) - 1, at)
        rot[verbatim] = self.rotations[at[verbatim]]
        trans[verbatim] = self._translations[at[verbatim]]
        return rot, trans

    def to_dict(self) -> dict[str, Any]:
        """The JSON document :meth:`save` writes (plain lists, ints and floats)."""
        sk = self.skeleton
        bm = self.body_map
        return {
            "format": FORMAT,
            "name": self.name,
            "n_frames": self.n_frames,
            "fps": self.fps,
            "interpolation": self.interpolation,
            "skeleton": {
                "joint_names": list(sk.joint_names),
                "parents": sk.parents.tolist(),
                "offsets": sk.offsets.tolist(),
                "channels": [list(c) for c in sk.channels],
                "rotation_orders": list(sk.rotation_orders),
                "has_position": [sk.has_position(j) for j in range(sk.n_joints)],
                "end_sites": {sk.joint_names[j]: np.asarray(v, dtype=np.float64).tolist()
                              for j, v in sorted(sk.end_sites.items())},
            },
            "root_joint": sk.joint_names[self._root],
            "body_map": None if bm is None else {
                "name": bm.name, "up": bm.up, "unit_to_metres": bm.unit_to_metres,
                "roles": {r: bm.roles.get(r) for r in ROLES},
                "rest_fix_euler_deg": None if bm.rest_fix_euler_deg is None
                else [bm.rest_fix_euler_deg[0], list(bm.rest_fix_euler_deg[1])],
            },
            "key_frames": self.key_frames.tolist(),
            "rotations": self.rotations.tolist(),
            "root_positions": self.root_positions.tolist(),
            "joint_translations": self._translations.tolist(),
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text (floats by ``repr``: exact; one key per line)."""
        doc = self.to_dict()
        lines = [f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False)}" for k, v in doc.items()]
        return "{\n" + ",\n".join(lines) + "\n}\n"

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the sequence as JSON to ``path`` (durably: temp file, fsync, rename)."""
        atomic_write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> KeyframeSequence:
        """Read a sequence :meth:`save` wrote. MotionFileError naming the file (and line, for
        broken JSON) and the field when the file is not a valid key-frame document."""
        text = Path(path).read_text(encoding="utf-8")
        return cls.from_json(text, path=str(path))

    @classmethod
    def from_json(cls, text: str, path: str | None = None) -> KeyframeSequence:
        """A sequence from JSON text (``path`` only names the file in errors)."""
        where = path or "<keyframes json>"
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise MotionFileError(where, e.lineno, f"not valid JSON: {e.msg} (column {e.colno})") from None
        return _from_dict(doc, where)


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------
def _check_order(order: str) -> str:
    if not isinstance(order, str) or len(order) != 3 or not (set(order) <= set("XYZ") or set(order) <= set("xyz")):
        raise MotionError(f"order must be three axes in scipy notation, e.g. 'ZXY' (intrinsic) or 'zxy' "
                          f"(extrinsic), got {order!r}")
    return order


def _motion_frame(motion: Motion, frame: int) -> int:
    f = int(frame)
    if not 0 <= f < motion.n_frames:
        raise OutOfRangeError(f"frame {frame} is outside the motion (0 .. {motion.n_frames - 1})")
    return f


def _infer_motion_body_map(motion: Motion) -> BodyMap | None:
    from ..retrieval.query import infer_body_map

    try:
        return infer_body_map(motion)
    except BodyMapError:
        return None


def _infer_body_map(skeleton: Skeleton, rotations: np.ndarray, root_position: np.ndarray,
                    translations: np.ndarray) -> BodyMap | None:
    """The body map inferred from the first key pose, else from the rest pose (no rotations;
    a key pose need not stand, e.g. a rig being posed from scratch), else None."""
    trans = np.array(translations[0], dtype=np.float64)
    root = _default_root_joint(skeleton, None)
    trans[root] = root_position
    found = _infer_motion_body_map(Motion(skeleton, rotations[None], trans[None], 30.0))
    if found is None:
        identity = np.zeros((1, skeleton.n_joints, 4))
        identity[..., 3] = 1.0
        found = _infer_motion_body_map(Motion(skeleton, identity, skeleton.offsets[None], 30.0))
    return found


def _default_root_joint(skeleton: Skeleton, body_map: BodyMap | None) -> int:
    """The joint whose translation is "the root position" (see the class attributes)."""
    if body_map is not None:
        name = body_map.roles.get("root")
        if name in skeleton.joint_names:
            j = skeleton.joint_names.index(name)
            if skeleton.has_position(j):
                return j
    with_position = [j for j in range(skeleton.n_joints) if skeleton.has_position(j)]
    return with_position[0] if with_position else 0


def _key_steps(rotations: np.ndarray) -> np.ndarray:
    """``log(R_k⁻¹ R_{k+1})`` of consecutive keys ``(K, J, 4)``: rotation vectors ``(K-1, J, 3)``,
    shortest arc (angle <= pi)."""
    n_keys, n_joints = rotations.shape[:2]
    r0 = Rotation.from_quat(rotations[:-1].reshape(-1, 4))
    r1 = Rotation.from_quat(rotations[1:].reshape(-1, 4))
    return (r0.inv() * r1).as_rotvec().reshape(n_keys - 1, n_joints, 3)


# Per-frame quaternion algebra in plain numpy: scipy's Rotation products cost ~2.5 us per
# rotation (scipy 1.17), i.e. 7 ms for the 2,640 joint-frames of a 120-frame, 22-joint query,
# the editor's redraw budget; these fused array expressions take ~0.1 ms.
def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a · b`` of quaternions ``(..., 4)`` (x, y, z, w)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` of rotation vectors ``(..., 3)`` (radians):
    ``(sin(θ/2) n, cos(θ/2))``, with sin(θ/2)/θ from its series near zero."""
    theta = np.linalg.norm(rotvec, axis=-1)
    small = theta < _SMALL_ANGLE
    half_sinc = np.where(small, 0.5 - theta ** 2 / 48.0, np.sin(0.5 * theta) / np.where(small, 1.0, theta))
    return np.concatenate([rotvec * half_sinc[..., None], np.cos(0.5 * theta)[..., None]], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _inverse_right_jacobian_times(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``J_r⁻¹(φ) v`` for rotation vectors ``φ`` and vectors ``v`` ``(..., 3)``:
    ``v + ½ φ×v + (1/θ² − (1 + cos θ) / (2 θ sin θ)) φ×(φ×v)``, ``θ = |φ| < π``."""
    theta = np.linalg.norm(phi, axis=-1)
    small = theta < _SMALL_ANGLE
    t = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0 + theta ** 2 / 720.0,
                    1.0 / t ** 2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    pv = _cross(phi, v)
    return v + 0.5 * pv + coef[..., None] * _cross(phi, pv)


def _spline(times: np.ndarray, rotations: np.ndarray, translations: np.ndarray,
            frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The C1 spline of the module doc at ``frames`` ``(n,)``: rotations ``(n, J, 4)``,
    translations ``(n, J, 3)``; keys at ``times`` ``(K,)``, K >= 2."""
    n_keys, n_joints = rotations.shape[:2]
    d = _key_steps(rotations)                                              # log(R_k⁻¹ R_{k+1})
    dt = np.diff(times)                                                    # (K-1,)
    rate = d / dt[:, None, None]
    omega = np.zeros((n_keys, n_joints, 3))                                # zero at both ends
    if n_keys > 2:
        w_prev, w_next = dt[1:, None, None], dt[:-1, None, None]           # Bessel weights
        omega[1:-1] = (w_prev * rate[:-1] + w_next * rate[1:]) / (w_prev + w_next)
    t = np.asarray(frames, dtype=np.float64)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, n_keys - 2)
    s = np.clip((t - times[k]) / dt[k], 0.0, 1.0)[:, None, None]
    # Hermite end slopes per key interval (K-1, J, 3), once; then gathered per frame
    m0 = omega[:-1] * dt[:, None, None]
    m1 = _inverse_right_jacobian_times(d, omega[1:]) * dt[:, None, None]
    s2, s3 = s * s, s * s * s
    h = (s3 - 2 * s2 + s) * m0[k] + (3 * s2 - 2 * s3) * d[k] + (s3 - s2) * m1[k]
    rot = _quat_multiply(rotations[k], _quat_exp(h))
    spline = CubicSpline(times, translations.reshape(n_keys, -1), bc_type="clamped", axis=0)
    trans = spline(np.clip(t, times[0], times[-1])).reshape(len(t), n_joints, 3)
    return rot, trans


# ----------------------------------------------------------------------------------------
# JSON
# ----------------------------------------------------------------------------------------
def _field(doc: Mapping[str, Any], key: str, where: str, prefix: str = "") -> Any:
    if not isinstance(doc, Mapping) or key not in doc:
        raise MotionFileError(where, None, f"field {prefix + key!r} is missing")
    return doc[key]


def _float_array(value: Any, shape: tuple[int | None, ...], field: str, where: str) -> np.ndarray:
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MotionFileError(where, None, f"field {field!r} must have shape {want}: a regular array of "
                              f"numbers") from None
    if a.ndim != len(shape) or any(w is not None and got != w for got, w in zip(a.shape, shape)):
        raise MotionFileError(where, None, f"field {field!r} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MotionFileError(where, None, f"field {field!r} holds a non-finite number")
    return a


def _from_dict(doc: Any, where: str) -> KeyframeSequence:
    if not isinstance(doc, Mapping):
        raise MotionFileError(where, None, f"a key-frame file holds a JSON object, not {type(doc).__name__}")
    fmt = _field(doc, "format", where)
    if fmt != FORMAT:
        raise MotionFileError(where, None, f"field 'format' is {fmt!r}; this reader reads {FORMAT!r}")
    skd = _field(doc, "skeleton", where)
    names = _field(skd, "joint_names", where, "skeleton.")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or not names:
        raise MotionFileError(where, None, "field 'skeleton.joint_names' must be a non-empty list of strings")
    n_joints = len(names)
    parents = _field(skd, "parents", where, "skeleton.")
    if not isinstance(parents, list) or len(parents) != n_joints or not all(
            isinstance(p, int) and not isinstance(p, bool) for p in parents):
        raise MotionFileError(where, None, f"field 'skeleton.parents' must be {n_joints} integers")
    offsets = _float_array(_field(skd, "offsets", where, "skeleton."), (n_joints, 3), "skeleton.offsets", where)
    channels = _field(skd, "channels", where, "skeleton.")
    if not isinstance(channels, list) or len(channels) != n_joints or not all(
            isinstance(c, list) and all(isinstance(x, str) for x in c) for c in channels):
        raise MotionFileError(where, None, f"field 'skeleton.channels' must be {n_joints} lists of channel names")
    end_sites_doc = skd.get("end_sites", {})
    if not isinstance(end_sites_doc, Mapping) or not all(n in names for n in end_sites_doc):
        raise MotionFileError(where, None, "field 'skeleton.end_sites' must map joint names to offsets")
    end_sites = {names.index(n): _float_array(v, (3,), f"skeleton.end_sites.{n}", where)
                 for n, v in end_sites_doc.items()}
    try:
        skeleton = Skeleton(tuple(names), np.array(parents, dtype=np.int64), offsets,
                            tuple(tuple(c) for c in channels), end_sites)
    except MotionError as e:
        raise MotionFileError(where, None, f"field 'skeleton': {e}") from None
    for key, derived in (("rotation_orders", list(skeleton.rotation_orders)),
                         ("has_position", [skeleton.has_position(j) for j in range(n_joints)])):
        if key in skd and skd[key] != derived:
            raise MotionFileError(where, None, f"field 'skeleton.{key}' {skd[key]} disagrees with "
                                  f"'skeleton.channels' (which give {derived})")
    frames = _field(doc, "key_frames", where)
    if not isinstance(frames, list) or not frames or not all(
            isinstance(f, int) and not isinstance(f, bool) for f in frames):
        raise MotionFileError(where, None, "field 'key_frames' must be a non-empty list of integers")
    k = len(frames)
    rotations = _float_array(_field(doc, "rotations", where), (k, n_joints, 4), "rotations", where)
    root_positions = _float_array(_field(doc, "root_positions", where), (k, 3), "root_positions", where)
    translations = None
    if "joint_translations" in doc:
        translations = _float_array(doc["joint_translations"], (k, n_joints, 3), "joint_translations", where)
    n_frames = _field(doc, "n_frames", where)
    if not isinstance(n_frames, int) or isinstance(n_frames, bool):
        raise MotionFileError(where, None, f"field 'n_frames' must be an integer, got {n_frames!r}")
    fps = _field(doc, "fps", where)
    if not isinstance(fps, (int, float)) or isinstance(fps, bool):
        raise MotionFileError(where, None, f"field 'fps' must be a number, got {fps!r}")
    root_joint = None
    if doc.get("root_joint") is not None:
        if doc["root_joint"] not in names:
            raise MotionFileError(where, None, f"field 'root_joint' {doc['root_joint']!r} is not a joint of the "
                                  f"skeleton")
        root_joint = names.index(doc["root_joint"])
    body_map = None
    bmd = doc.get("body_map")
    if bmd is not None:
        try:
            rest = bmd.get("rest_fix_euler_deg")
            body_map = BodyMap(roles=dict(_field(bmd, "roles", where, "body_map.")),
                               up=str(bmd.get("up", "y")), unit_to_metres=float(bmd.get("unit_to_metres", 0.01)),
                               rest_fix_euler_deg=None if rest is None else (str(rest[0]), tuple(rest[1])),
                               name=str(bmd.get("name", "")))
        except (BodyMapError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise MotionFileError(where, None, f"field 'body_map': {e}") from None
        missing = [j for j in body_map.roles.values() if j and j not in names]
        if missing:
            raise MotionFileError(where, None, f"field 'body_map.roles' names joints the skeleton lacks: {missing}")
    try:
        return KeyframeSequence(skeleton, np.array(frames, dtype=np.int64), rotations, root_positions, n_frames,
                                fps=float(fps), interpolation=str(_field(doc, "interpolation", where)),
                                name=str(doc.get("name", "")), body_map=body_map, root_joint=root_joint,
                                joint_translations=translations)
    except (MotionError, OutOfRangeError) as e:
        raise MotionFileError(where, None, str(e)) from None


# ----------------------------------------------------------------------------------------
# the standard humanoid and the thesis's example queries
# ----------------------------------------------------------------------------------------
#: Body height of :func:`standard_skeleton`, metres.
STANDARD_HEIGHT_M = 1.75

# Segment lengths as fractions of body height H, after D. A. Winter, "Biomechanics and Motor
# Control of Human Movement" (4th ed., Wiley 2009), Fig. 4.1 (after Drillis & Contini 1966):
# shoulder height 0.818 H, shoulder width 0.259 H, upper arm 0.186 H, forearm 0.146 H,
# hand 0.108 H, hip (greater trochanter) height 0.530 H, thigh 0.245 H, leg 0.246 H,
# ankle height 0.039 H, foot length 0.152 H, chin 0.870 H, top of head 1.000 H.
# Choices of ours: hip joint centres 0.096 H apart (half Winter's hip width 0.191 H, which is
# measured across the trochanters), the pelvis joint 0.03 H above them, the toe joint 0.71
# of the foot length ahead of the ankle, three spine joints splitting pelvis-to-neck.
_H = STANDARD_HEIGHT_M
_W = {"shoulder_h": 0.818, "shoulder_w": 0.259, "upper_arm": 0.186, "forearm": 0.146, "hand": 0.108,
      "hip_h": 0.530, "hip_w": 0.191, "thigh": 0.245, "leg": 0.246, "ankle_h": 0.039, "foot": 0.152,
      "chin": 0.870, "top": 1.000}


def standard_skeleton() -> Skeleton:
    """A standard humanoid, 1.75 m, metres, Y-up, facing +Z with its left at +X, standing
    with the arms hanging (rest pose = zero rotations).

    Joint names follow the SMPL convention (``Pelvis``, ``L_Hip``, ``R_Elbow``, ...; one of
    :data:`workbench.core.rigs.CONVENTIONS`, and no manifest source's, so the body map is
    inferred from the names and the unit, metres, from the femur). Bone lengths are
    anthropometric fractions of body height after Winter (source comment above
    :data:`STANDARD_HEIGHT_M`). Channels: six on ``Pelvis`` (position, then ZXY rotation),
    ZXY rotation on every other joint, as the Bandai files are laid out.
    """
    w = {k: v * _H for k, v in _W.items()}
    pelvis_y = w["hip_h"] + 0.03 * _H
    spine_top = w["shoulder_h"] - 0.01 * _H            # neck base just above the clavicles' root
    spine_step = (spine_top - pelvis_y) / 4.0
    clav_x = 0.02 * _H
    joints: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("Pelvis", None, (0.0, pelvis_y, 0.0)),
        ("Spine1", "Pelvis", (0.0, spine_step, -0.005 * _H)),
        ("Spine2", "Spine1", (0.0, spine_step, 0.0)),
        ("Spine3", "Spine2", (0.0, spine_step, 0.005 * _H)),
        ("Neck", "Spine3", (0.0, spine_step, 0.0)),
        ("Head", "Neck", (0.0, w["chin"] - spine_top, 0.01 * _H)),
    ]
    for side, sx in (("L", 1.0), ("R", -1.0)):
        joints += [
            (f"{side}_Collar", "Spine3", (sx * clav_x, w["shoulder_h"] - (pelvis_y + 3 * spine_step) - 0.005 * _H,
                                          0.0)),
            (f"{side}_Shoulder", f"{side}_Collar", (sx * (w["shoulder_w"] / 2 - clav_x), 0.005 * _H, 0.0)),
            (f"{side}_Elbow", f"{side}_Shoulder", (0.0, -w["upper_arm"], 0.0)),
            (f"{side}_Wrist", f"{side}_Elbow", (0.0, -w["forearm"], 0.0)),
        ]
    for side, sx in (("L", 1.0), ("R", -1.0)):
        joints += [
            (f"{side}_Hip", "Pelvis", (sx * w["hip_w"] / 4, -0.03 * _H, 0.0)),
            (f"{side}_Knee", f"{side}_Hip", (0.0, -w["thigh"], 0.0)),
            (f"{side}_Ankle", f"{side}_Knee", (0.0, -w["leg"], 0.0)),
            (f"{side}_Foot", f"{side}_Ankle", (0.0, -0.7 * w["ankle_h"], 0.71 * w["foot"])),
        ]
    names = [n for n, _, _ in joints]
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in joints], dtype=np.int64)
    offsets = np.array([o for _, _, o in joints], dtype=np.float64)
    rot = ("Zrotation", "Xrotation", "Yrotation")
    channels = tuple(("Xposition", "Yposition", "Zposition", *rot) if p < 0 else rot for p in parents)
    end_sites = {names.index("Head"): np.array([0.0, w["top"] - w["chin"], 0.0])}
    for side in ("L", "R"):
        end_sites[names.index(f"{side}_Wrist")] = np.array([0.0, -w["hand"], 0.0])
        end_sites[names.index(f"{side}_Foot")] = np.array([0.0, 0.0, 0.29 * w["foot"]])
    return Skeleton(tuple(names), parents, offsets, channels, end_sites)


#: Names of the shipped example queries (JSON files in ``workbench/data/queries/``).
EXAMPLE_QUERIES = ("punch", "walk")


def example_queries() -> dict[str, KeyframeSequence]:
    """The thesis's example queries, as shipped with the package: ``"punch"`` (Fig. 21, five
    key poses) and ``"walk"`` (Fig. 22, four key poses) on :func:`standard_skeleton`.

    Authored by role with Euler angles (``tools/make_example_queries.py`` writes the JSON
    files); search them with ``"arms"`` and ``"legs"``.
    """
    folder = resources.files("workbench.data").joinpath("queries")
    out = {}
    for name in EXAMPLE_QUERIES:
        entry = folder.joinpath(f"{name}.json")
        out[name] = KeyframeSequence.from_json(entry.read_text(encoding="utf-8"),
                                               path=f"workbench/data/queries/{name}.json")
    return out
