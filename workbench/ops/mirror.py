"""Left/right mirroring of a motion: a pure ``Motion -> Motion`` operation."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.motion import Motion

_MIRROR_TOKENS = (("Left", "Right"), ("left", "right"), ("_L", "_R"), ("_l", "_r"), ("L_", "R_"))


def mirror_pairs(names: Sequence[str]) -> list[tuple[str, str]]:
    """Pairs of joint names that differ exactly by a left/right token.

    A name pairs with another only when replacing one whole token (``Left``/``Right``,
    ``_L``/``_R``, ``L_``/``R_``, or a leading ``l``/``r`` as in CMU's ``lhumerus``) gives a
    name the skeleton has; nothing is matched by substring search of role words.
    """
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


def mirror(motion: Motion, pairs: Sequence[tuple[str, str]] | None = None, axis: str = "x") -> Motion:
    """Left/right mirror of ``motion`` across the plane normal to ``axis`` (file axes).

    Parameters
    ----------
    motion : the motion to mirror (not changed).
    pairs : joint names that swap; default :func:`mirror_pairs` of the joint names.
    axis : ``"x"``, ``"y"`` or ``"z"``, the normal of the mirror plane in file axes.

    Returns
    -------
    A new :class:`~workbench.core.motion.Motion` on the same skeleton and frame rate. Offsets
    are assumed symmetric, as in every skeleton in the shared corpus.
    """
    names = motion.joint_names
    swap = np.arange(motion.n_joints)
    for a, b in (pairs if pairs is not None else mirror_pairs(names)):
        ia, ib = names.index(a), names.index(b)
        swap[ia], swap[ib] = ib, ia
    k = "xyz".index(axis.lower())
    rot = motion.rotations[:, swap].copy()
    trans = motion.translations[:, swap].copy()
    # Reflecting across the plane normal to axis k: negate that translation component and
    # the two rotation-axis components orthogonal to k (a reflected rotation keeps the
    # component along the normal, flips the others).
    trans[..., k] *= -1
    for c in range(3):
        if c != k:
            rot[..., c] *= -1
    # Keep the skeleton's own offsets (symmetric), but with joints that have no position
    # channels the translation is the offset, which must stay that joint's own.
    fixed = ~np.array([motion.skeleton.has_position(j) for j in range(motion.n_joints)])
    trans[:, fixed] = motion.skeleton.offsets[fixed]
    return Motion(motion.skeleton, rot, trans, motion.fps, motion.source)
