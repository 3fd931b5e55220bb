"""Batched feature evaluation (many clips stacked, ``clip_starts``) equals clip-by-clip evaluation.

Exact expected values on small synthetic inputs for the per-clip primitives (hysteresis
restart, velocity windows, medians, body units, the registry's fallback), then a
hypothesis property: for every feature set, random clips of 1..200 frames -- differently
sized, placed and oriented bodies, NaN joints, collapsed arms -- give bit-identical
(int8-equal) results batched and clip by clip.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import workbench.features as wf
from workbench.core.body import ROLE_INDEX, ROLES
from workbench.features import registry as registry_module
from workbench.features.clips import check_clip_starts, clip_medians, edge_frames
from workbench.features.context import PoseContext, centred_velocity
from workbench.features.synthetic import T_POSE, synthetic_walk
from workbench.retrieval.tables import compute_clip_features

FPS = 30.0


def t_pose(n_frames: int = 1, scale: float = 1.0) -> np.ndarray:
    """(n_frames, len(ROLES), 3) float64 T-pose facing +Z (humerus 0.30 m at scale 1)."""
    one = np.array([T_POSE[r] for r in ROLES], dtype=np.float64) * scale
    return np.repeat(one[None], n_frames, axis=0)


def starts_of(lengths) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)


# --------------------------------------------------------------------------------------
# clip layout
# --------------------------------------------------------------------------------------
def test_check_clip_starts_accepts_and_rejects():
    assert check_clip_starts(None, 5).tolist() == [0]
    assert check_clip_starts(None, 0).tolist() == []
    assert check_clip_starts([0, 2, 4], 5).tolist() == [0, 2, 4]
    assert check_clip_starts(np.zeros(0, np.int64), 0).tolist() == []
    with pytest.raises(ValueError, match="start at row 0"):
        check_clip_starts([1, 3], 5)
    with pytest.raises(ValueError, match=r"clip_starts\[2\] = 2 follows 2"):
        check_clip_starts([0, 2, 2], 5)
    with pytest.raises(ValueError, match="beyond the 5 frames"):
        check_clip_starts([0, 5], 5)
    with pytest.raises(ValueError, match="integer"):
        check_clip_starts([0.0, 2.0], 5)
    with pytest.raises(ValueError, match="1-D"):
        check_clip_starts([[0, 2]], 5)
    with pytest.raises(ValueError, match="0 frames"):
        check_clip_starts([0], 0)


def test_compute_features_rejects_bad_clip_starts():
    with pytest.raises(ValueError, match="strictly"):
        wf.compute_features(t_pose(4), FPS, "table1", clip_starts=[0, 3, 1])
    assert wf.compute_features(np.zeros((0, len(ROLES), 3)), FPS, "catalogue", clip_starts=[]).shape == (0, 43)


def test_clip_medians_ignore_nan_and_average_even_counts():
    v = np.array([1.0, 3.0, 2.0, 4.0, np.nan, 6.0, 8.0, np.nan, 5.0, 7.0], dtype=np.float32)
    # clips: [1, 3, 2] -> 2; [4, nan, 6, 8] -> 6; [nan] -> nan; [5, 7] -> 6
    out = clip_medians(v, np.array([0, 3, 7, 8]))
    assert out.dtype == np.float64
    assert out[[0, 1, 3]].tolist() == [2.0, 6.0, 6.0] and np.isnan(out[2])
    signed = np.array([-1.0, -3.0, 2.0, 0.5], dtype=np.float64)      # general (rank) path
    assert clip_medians(signed, np.array([0, 3])).tolist() == [-1.0, 0.5]
    assert clip_medians(signed.astype(np.float32), np.array([0, 2])).tolist() == [-2.0, 1.25]


def test_edge_frames_lists_frames_near_clip_ends():
    # clips of 6, 1 and 3 frames, h = 2: 0, 1, 4, 5 | 6 | 7, 8, 9
    assert sorted(set(edge_frames(np.array([0, 6, 7]), 10, 2).tolist())) == [0, 1, 4, 5, 6, 7, 8, 9]


# --------------------------------------------------------------------------------------
# hysteresis restarts at every clip
# --------------------------------------------------------------------------------------
def test_hysteresis_restarts_each_clip():
    x = np.array([5.0, 3.0, 3.0, 2.5, 3.0, 0.0, 3.0])
    assert wf.hysteresis(x, 4.0, 2.0).tolist() == [1, 1, 1, 1, 1, 0, 0]
    # second clip starts inside the band below the midpoint 3 -> off; third decides off
    assert wf.hysteresis(x, 4.0, 2.0, clip_starts=[0, 3, 5]).tolist() == [1, 1, 1, 0, 0, 0, 0]
    assert wf.hysteresis(x, 4.0, 2.0, initial=1, clip_starts=[0, 3, 5]).tolist() == [1, 1, 1, 1, 1, 0, 0]
    assert wf.hysteresis(x, 4.0, 2.0, initial=np.array([0, 1, 0]), clip_starts=[0, 3, 5]).tolist() == \
        [1, 1, 1, 1, 1, 0, 0]
    with pytest.raises(ValueError, match="one 0/1 per clip"):
        wf.hysteresis(x, 4.0, 2.0, initial=np.array([0, 1]), clip_starts=[0, 3, 5])


def test_hysteresis_thresholds_per_clip():
    x = np.array([0.5, 0.5, 0.5, 0.5])
    # clip 0: on 0.4 -> 1; clip 1: on 0.6 / off 0.3, 0.5 above the midpoint 0.45 -> 1;
    # clip 2: off 0.6 -> 0
    assert wf.hysteresis(x, np.array([0.4, 0.6, 0.8]), np.array([0.2, 0.3, 0.6]), clip_starts=[0, 1, 2]).tolist() \
        == [1, 1, 0, 0]
    # mixed orientation per clip: clip 1 switches ON at small values (on < off)
    y = np.array([3.0, 5.0, 0.5, 2.5])
    assert wf.hysteresis(y, np.array([4.0, 1.0]), np.array([2.0, 3.0]), clip_starts=[0, 2]).tolist() == [1, 1, 1, 1]
    assert wf.hysteresis(y[2:], 1.0, 3.0).tolist() == [1, 1]
    # NaN thresholds (a clip without a body unit) never decide: all off
    assert wf.hysteresis(y, np.array([4.0, np.nan]), np.array([2.0, np.nan]), clip_starts=[0, 2]).tolist() == \
        [1, 1, 0, 0]
    with pytest.raises(ValueError, match=r"one per clip \(2,\)"):
        wf.hysteresis(y, np.array([4.0, 1.0, 2.0]), 0.0, clip_starts=[0, 2])


def test_ternary_hysteresis_per_clip():
    x = np.array([2.0, 1.5, 1.5, -2.0, -1.5])
    assert wf.ternary_hysteresis(x, 1.8, 1.3).tolist() == [1, 1, 1, 0, 0]
    assert wf.ternary_hysteresis(x, 1.8, 1.3, clip_starts=[0, 2]).tolist() == [1, 1, 2, 0, 0]
    with pytest.raises(ValueError, match="for clip 1"):
        wf.ternary_hysteresis(x, np.array([1.8, 0.0]), np.array([1.3, 0.0]), clip_starts=[0, 2])


# --------------------------------------------------------------------------------------
# velocity windows and body units per clip
# --------------------------------------------------------------------------------------
def test_centred_velocity_windows_stop_at_clip_boundaries():
    # clip 0: x = t (1 m per frame), clip 1 jumps to 100 and runs at 2 m per frame,
    # clip 2 has one frame, clip 3 two frames 3 m apart
    x = np.concatenate([np.arange(6.0), 100.0 + 2.0 * np.arange(5.0), [7.0], [0.0, 3.0]])
    v = centred_velocity(x, FPS, 5, clip_starts=[0, 6, 11, 12])
    assert v.tolist() == [30.0] * 6 + [60.0] * 5 + [0.0] + [90.0, 90.0]
    assert centred_velocity(x, FPS, 5)[5] != 30.0            # one clip: the window crosses the jump
    assert centred_velocity(x[None].repeat(3, 0), FPS, 5, clip_starts=[0, 6, 11, 12]).tolist() == [v.tolist()] * 3


def test_body_units_per_clip():
    pos = np.concatenate([t_pose(3), t_pose(2, scale=1.5)])
    assert wf.humerus_length(pos, clip_starts=[0, 3]) == pytest.approx([0.30, 0.45])
    assert wf.hip_width(pos, clip_starts=[0, 3]) == pytest.approx([0.20, 0.30])
    assert wf.humerus_length(pos) == pytest.approx(0.30)          # one clip: the median over 5 frames
    ctx = PoseContext(pos, FPS, clip_starts=[0, 3])
    assert ctx.n_clips == 2 and ctx.clip_lengths.tolist() == [3, 2]
    assert ctx.humerus_lengths == pytest.approx([0.30, 0.45])
    assert ctx.unit("shoulder_width") == pytest.approx([0.40, 0.60])
    assert ctx.humerus_length == pytest.approx([0.30] * 3 + [0.45] * 2)   # per frame
    single = PoseContext(pos[3:], FPS)
    assert isinstance(single.unit("humerus_length"), float) and single.humerus_length == pytest.approx(0.45)
    with pytest.raises(ValueError, match="unknown body unit"):
        ctx.unit("arm_span")


def test_feature_thresholds_use_each_clips_unit():
    # the right ankle 0.04 m in front of the left leg's plane: 0.13 hl of a T-pose body
    # (F1 on at 0.1 hl), 0.044 hl of one three times as big (in the band, below its midpoint)
    small, big = t_pose(1), t_pose(1, scale=3.0)
    small[:, ROLE_INDEX["r_ankle"], 2] = 0.04
    big[:, ROLE_INDEX["r_ankle"], 2] = 0.04
    pos = np.concatenate([small, big, small])
    assert wf.F1(pos, FPS, clip_starts=[0, 1, 2]).tolist() == [1, 0, 1]
    assert wf.F1(pos, FPS).tolist() == [1, 1, 1]          # one clip: median unit 0.30 m for all


# --------------------------------------------------------------------------------------
# registry: batched features and the clip-by-clip fallback
# --------------------------------------------------------------------------------------
@pytest.fixture
def registry(monkeypatch):
    reg = registry_module.DEFAULT_REGISTRY.copy()
    monkeypatch.setattr(registry_module, "DEFAULT_REGISTRY", reg)
    return reg


def test_features_without_clip_starts_run_clip_by_clip(registry):
    head = ROLE_INDEX["head"]

    def head_above_clip_mean(pos, fps, *, ctx=None):
        assert ctx is not None and ctx.n_frames == len(pos)
        y = pos[:, head, 1]
        return (y > y.mean()).astype(np.int8)

    calls = []

    def head_high(pos, fps, *, clip_starts=None):
        calls.append(None if clip_starts is None else list(clip_starts))
        return (pos[:, head, 1] > 12.0).astype(np.int8)

    wf.register_feature("head_above_clip_mean", head_above_clip_mean, joints=("head",))
    wf.register_feature("head_high", head_high, joints=("head",))
    assert not wf.feature("head_above_clip_mean").batched and wf.feature("head_high").batched
    fs = wf.register_feature_set("heads", ["head_above_clip_mean", "head_high", "F3"])
    pos = t_pose(5)
    pos[:, head, 1] = [1.0, 2.0, 3.0, 10.0, 20.0]
    # per clip the means are 2 and 15; over all five frames 7.2 would give [0, 0, 0, 1, 1]
    out = wf.compute_features(pos, FPS, fs, clip_starts=[0, 3])
    assert out.tolist() == [[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 1, 0]]
    assert calls == [[0, 3]]                                      # the batched one: called once
    assert wf.compute_features(pos, FPS, fs).tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 1, 0]]
    assert calls[-1] is None


def test_context_must_describe_the_same_clips():
    pos = t_pose(4)
    ctx = PoseContext(pos, FPS, clip_starts=[0, 2])
    assert wf.F3(pos, FPS, ctx=ctx).tolist() == [0, 0, 0, 0]
    with pytest.raises(ValueError, match="other rows than clip_starts"):
        wf.F3(pos, FPS, clip_starts=[0, 1], ctx=ctx)


# --------------------------------------------------------------------------------------
# property: batched == clip by clip, every feature set
# --------------------------------------------------------------------------------------
def clip_specs(collapse_one_in: int) -> st.SearchStrategy[dict]:
    """Parameters of one random clip; about one clip in ``collapse_one_in`` has collapsed arms."""
    return st.fixed_dictionaries({
        "frames": st.one_of(st.sampled_from([1, 2]), st.integers(min_value=1, max_value=200),
                            st.integers(min_value=3, max_value=200)),
        "seed": st.integers(min_value=0, max_value=2**31 - 1),
        "speed": st.floats(min_value=0.0, max_value=3.0),
        "stride_hz": st.floats(min_value=0.5, max_value=1.5),
        "turn": st.floats(min_value=-90.0, max_value=90.0),
        "heading": st.floats(min_value=-180.0, max_value=180.0),
        "scale": st.floats(min_value=0.6, max_value=1.4),
        "shift": st.tuples(*[st.floats(min_value=-20.0, max_value=20.0)] * 3),
        "tilt": st.floats(min_value=-100.0, max_value=100.0),
        "wiggle": st.floats(min_value=0.0, max_value=0.6),
        "nan_frames": st.sampled_from([0, 0, 0, 1, 2]),
        "collapsed_arms": st.integers(min_value=1, max_value=collapse_one_in).map(lambda k: k == 1),
    })


WIGGLED = ("l_elbow", "l_wrist", "r_elbow", "r_wrist", "l_knee", "l_ankle", "r_knee", "r_ankle")


def make_clip(spec: dict) -> np.ndarray:
    """(frames, len(ROLES), 3) float64: a noisy walk whose elbows, wrists, knees and ankles
    swing about at random (so arm and leg features switch), resized, tilted, moved;
    optionally with NaN joints and zero-length upper arms (a zero humerus length:
    degenerate thresholds)."""
    n = spec["frames"]
    pos = synthetic_walk(n, FPS, speed=spec["speed"], stride_hz=spec["stride_hz"], heading_deg=spec["heading"],
                         turn_deg_per_s=spec["turn"], noise_m=0.01, seed=spec["seed"], dtype=np.float64)
    rng = np.random.default_rng(spec["seed"])
    t = np.arange(n)[:, None] / FPS
    for role in WIGGLED:                              # loop over a few joints
        freq, phase = rng.uniform(0.2, 2.0, 3), rng.uniform(0.0, 2 * np.pi, 3)
        pos[:, ROLE_INDEX[role]] += spec["wiggle"] * np.sin(2 * np.pi * freq * t + phase)
    # tilting about X brings the spine towards horizontal and hands above the neck
    tilt = Rotation.from_euler("x", spec["tilt"] * rng.random(), degrees=True)
    pos = tilt.apply(pos.reshape(-1, 3)).reshape(pos.shape) * spec["scale"] + np.asarray(spec["shift"])
    for _ in range(spec["nan_frames"]):
        pos[rng.integers(n), rng.integers(len(ROLES)), rng.integers(3)] = np.nan
    if spec["collapsed_arms"]:
        for side in "lr":
            pos[:, ROLE_INDEX[f"{side}_elbow"]] = pos[:, ROLE_INDEX[f"{side}_shoulder"]]
    return pos


def outcome(compute):
    """The int8 result, or the error type: a clip that makes a feature raise (a NaN or
    zero body unit under a ternary threshold) must raise batched too."""
    try:
        return compute()
    except ValueError as exc:
        return type(exc)


def assert_same(batched, per_clip, what: str) -> None:
    if isinstance(per_clip, type):
        assert batched is per_clip, what
    else:
        assert not isinstance(batched, type), what
        assert batched.dtype == per_clip.dtype == np.int8, what
        assert np.array_equal(batched, per_clip), what


@pytest.mark.parametrize("name", wf.feature_sets())
@settings(max_examples=40, deadline=None)
@given(clips=st.lists(clip_specs(collapse_one_in=25), min_size=1, max_size=6), float32=st.booleans())
@example(clips=[dict(frames=n, seed=n, speed=1.3, stride_hz=0.9, turn=20.0, heading=30.0, scale=1.0,
                     shift=(0.0, 0.0, 0.0), tilt=0.0, wiggle=0.3, nan_frames=0, collapsed_arms=False)
                for n in (1, 2, 200, 1, 2)],
         float32=True)
def test_batched_equals_clip_by_clip(name, clips, float32):
    parts = [make_clip(c) for c in clips]
    if float32:
        parts = [p.astype(np.float32) for p in parts]
    lengths = [len(p) for p in parts]
    pos = np.concatenate(parts)
    starts = starts_of(lengths)
    per_clip = outcome(lambda: np.concatenate([wf.compute_features(p, FPS, name) for p in parts]))
    batched = outcome(lambda: wf.compute_features(pos, FPS, name, clip_starts=starts))
    assert_same(batched, per_clip, f"{name}, clips of {lengths} frames")


@settings(max_examples=10, deadline=None)
@given(clips=st.lists(clip_specs(collapse_one_in=3), min_size=2, max_size=5))
def test_every_catalogue_function_batched_equals_clip_by_clip(clips):
    parts = [make_clip(c).astype(np.float32) for c in clips]
    pos = np.concatenate(parts)
    starts = starts_of([len(p) for p in parts])
    for fname in wf.feature_set("catalogue").features:       # each function with its own context
        fn = getattr(wf, fname)
        per_clip = outcome(lambda: np.concatenate([fn(p, FPS) for p in parts]))  # noqa: B023 - called within this iteration
        assert_same(outcome(lambda: fn(pos, FPS, clip_starts=starts)), per_clip, fname)  # noqa: B023 - called within this iteration


def test_compute_clip_features_batches_scattered_clips():
    # clips out of order and with gaps in the canonical array, batches of a few clips
    walks = [synthetic_walk(n, FPS, speed=0.4 * k, seed=k, noise_m=0.005) for k, n in enumerate([50, 1, 2, 120, 7])]
    canonical = np.concatenate(walks + [np.zeros((9, len(ROLES), 3), np.float32)])
    offsets = starts_of([len(w) for w in walks])
    order = np.array([3, 0, 4, 1, 2])
    names = wf.feature_set("catalogue").features
    expected = np.concatenate([wf.compute_features(walks[k], FPS, "catalogue") for k in order])
    for batch_frames in (1, 60, 10_000):
        got = compute_clip_features(canonical, offsets[order], np.array([len(walks[k]) for k in order]), FPS, names,
                                    batch_frames=batch_frames)
        assert np.array_equal(got, expected), batch_frames
    # into given rows of a larger table, with a skipped empty clip
    out = np.full((200, len(names)), -1, np.int8)
    compute_clip_features(canonical, np.array([0, 50, 0]), np.array([50, 0, 7]), FPS, names,
                          out=out, out_rows=np.array([100, 0, 10]), batch_frames=10_000)
    assert np.array_equal(out[100:150], expected[120:170])
    assert np.array_equal(out[10:17], wf.compute_features(walks[0][:7], FPS, "catalogue"))
    assert (out[:10] == -1).all() and (out[17:100] == -1).all() and (out[150:] == -1).all()
