#!/usr/bin/env python3
"""Write the example key-frame queries shipped with the package (``workbench/data/queries/``).

Usage (from the repository root)::

    .venv/bin/python tools/make_example_queries.py            # writes punch.json, walk.json
    .venv/bin/python tools/make_example_queries.py --check    # exit 1 if the shipped files differ

The thesis's Fig. 21 (a punch, five key poses) and Fig. 22 (a walk, four key poses) were made
with its key-frame generator: key frames on a skeleton, each joint's orientation set with
three sliders. The same is done here in code: the poses are authored, not copied from any
motion file, on :func:`workbench.ops.keyframes.standard_skeleton` (1.75 m, Winter's segment
proportions), joint by canonical role, Euler angles in degrees in each joint's own order
(``ZXY``: the three numbers are the Z, X and Y angles). Signs on this skeleton (Y up, facing
+Z, left at +X, arms and legs hanging in the rest pose):

* X negative swings an arm or thigh forward (shoulder / hip flexion) and bends an elbow
  forward; X positive bends a knee (the shin swings back) and swings a thigh back;
* Z positive lifts the left arm sideways (the right arm: Z negative);
* Y positive turns the trunk to the left (the right shoulder comes forward).

Both queries retrieve what they show from the shared corpus (tests/ops/test_example_queries.py):
the punch with ``"arms"`` (F3, F4: elbows bent), the walk with ``"legs"`` (F1, F2: feet in front).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from workbench.ops.keyframes import KeyframeSequence, standard_skeleton  # noqa: E402

OUT = REPO / "workbench" / "data" / "queries"

Pose = Mapping[str, tuple[float, float, float]]      # role -> (Z, X, Y) degrees

# --- the punch (Fig. 21): guard, right jab, guard, right jab, guard ------------------------
# A boxer's guard: upper arms 45 deg forward and slightly in, elbows bent 120-125 deg (hands
# in front of the chin; F3 and F4 on, i.e. at most 110 deg between upper arm and forearm).
GUARD: Pose = {
    "r_shoulder": (10.0, -45.0, 0.0), "r_elbow": (0.0, -120.0, 0.0),
    "l_shoulder": (-10.0, -45.0, 0.0), "l_elbow": (0.0, -125.0, 0.0),
    "r_hip": (0.0, -5.0, 0.0), "r_knee": (0.0, 10.0, 0.0),
    "l_hip": (0.0, -5.0, 0.0), "l_knee": (0.0, 10.0, 0.0),
}
# The right jab: the right arm straight out at shoulder height (elbow 10 deg short of straight,
# F3 off), the trunk turned 12 deg to bring the right shoulder forward; the left hand stays up.
RIGHT_JAB: Pose = {
    **GUARD,
    "r_shoulder": (5.0, -88.0, 0.0), "r_elbow": (0.0, -10.0, 0.0),
    "chest": (0.0, 0.0, 12.0),
}
PUNCH_KEYS = ((0, GUARD), (18, RIGHT_JAB), (36, GUARD), (54, RIGHT_JAB), (72, GUARD))
PUNCH_FRAMES = 120

# --- the walk (Fig. 22): four heel strikes, left, right, left, right -----------------------
# At a heel strike the front thigh is 25 deg forward with the knee nearly straight, the rear
# thigh 12 deg back with the knee bent 15 deg for push-off; the arms swing against the legs.
STEP_M = 0.70                # step length: root advance per step (about 0.4 x body height)


def heel_strike(front: str) -> Pose:
    back = "r" if front == "l" else "l"
    return {
        f"{front}_hip": (0.0, -25.0, 0.0), f"{front}_knee": (0.0, 3.0, 0.0), f"{front}_ankle": (0.0, -5.0, 0.0),
        f"{back}_hip": (0.0, 12.0, 0.0), f"{back}_knee": (0.0, 15.0, 0.0), f"{back}_ankle": (0.0, 10.0, 0.0),
        # the arm on the front leg's side swings back, the other forward
        f"{front}_shoulder": (0.0, 15.0, 0.0), f"{front}_elbow": (0.0, -15.0, 0.0),
        f"{back}_shoulder": (0.0, -18.0, 0.0), f"{back}_elbow": (0.0, -25.0, 0.0),
    }


WALK_KEYS = ((0, heel_strike("l")), (16, heel_strike("r")), (32, heel_strike("l")), (48, heel_strike("r")))
WALK_FRAMES = 60


def _pose_sequence(name: str, keys, n_frames: int, step_m: float = 0.0) -> KeyframeSequence:
    """Identity rotations at every key, then each key's pose set role by role."""
    sk = standard_skeleton()
    frames = [f for f, _ in keys]
    rot = np.zeros((len(frames), sk.n_joints, 4))
    rot[..., 3] = 1.0
    seq = KeyframeSequence(sk, np.array(frames), rot, np.tile(sk.offsets[0], (len(frames), 1)), n_frames,
                           fps=30.0, interpolation="slerp", name=name)
    for frame, pose in keys:
        for role, angles in pose.items():
            seq = seq.with_joint_euler(frame, role, angles)
    return _on_the_floor(seq, step_m)


def _on_the_floor(seq: KeyframeSequence, step_m: float) -> KeyframeSequence:
    """Root height per key so that the lower ankle stands where it does at rest (no floating,
    no sinking), and ``step_m`` of forward (+Z) travel per key."""
    motion = seq.to_motion()
    ankles = [seq.joint_index("l_ankle"), seq.joint_index("r_ankle")]
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (1, seq.skeleton.n_joints, 1))
    rest = KeyframeSequence(seq.skeleton, np.array([0]), identity, seq.root_positions[:1], 1)
    rest_ankle_y = rest.to_motion().global_positions()[0, ankles, 1].min()
    pos = motion.global_positions()[seq.key_frames][:, ankles, 1].min(axis=1)
    for k, frame in enumerate(seq.key_frames):
        root = seq.root_positions[k].copy()
        root[1] += rest_ankle_y - pos[k]
        root[2] += k * step_m
        seq = seq.with_root_position(int(frame), root)
    return seq


def build() -> dict[str, KeyframeSequence]:
    """The example queries, from the authored poses above."""
    return {"punch": _pose_sequence("punch", PUNCH_KEYS, PUNCH_FRAMES),
            "walk": _pose_sequence("walk", WALK_KEYS, WALK_FRAMES, step_m=STEP_M)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help=f"folder to write into (default {OUT})")
    parser.add_argument("--check", action="store_true", help="only compare with the files there; exit 1 if stale")
    args = parser.parse_args(argv)
    stale = []
    for name, seq in build().items():
        path = args.out / f"{name}.json"
        if args.check:
            if not path.exists() or path.read_text(encoding="utf-8") != seq.to_json():
                stale.append(str(path))
        else:
            args.out.mkdir(parents=True, exist_ok=True)
            seq.save(path)
            print(f"wrote {path}: {seq}")
    if stale:
        print("stale: " + ", ".join(stale) + "; rerun tools/make_example_queries.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
