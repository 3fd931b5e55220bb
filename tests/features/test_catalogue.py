"""The declarative catalogue: mirrored twins, quantities against independent geometry,
the thresholds table, the feature digests of partials."""
from __future__ import annotations

import functools
import inspect

import numpy as np
import pandas as pd
import pytest

import workbench.features as wf
from workbench.core.body import ROLE_INDEX, ROLES
from workbench.core.geometry import femur_length
from workbench.features import catalogue
from workbench.features.synthetic import synthetic_walk
from workbench.retrieval.cache import feature_digest

FPS = 30.0
TWINS = [(d.name, d.mirrored().name) for d in catalogue.TABLE if d.mirror]


def _random_poses(seed: int, n: int = 240) -> np.ndarray:
    """A walk with random limb offsets that drift, so every feature changes state somewhere."""
    rng = np.random.default_rng(seed)
    walk = synthetic_walk(n, heading_deg=float(rng.uniform(0, 360)))
    drift = np.cumsum(rng.normal(0.0, 0.02, size=walk.shape), axis=0)
    drift[:, ROLE_INDEX["root"]] *= 0.2
    return (walk + drift + rng.normal(0.0, 0.01, size=walk.shape)).astype(np.float64)


def _mirrored(pos: np.ndarray) -> np.ndarray:
    """The mirror image x -> -x, with every l_* role taking its r_* partner's place."""
    out = np.empty_like(pos)
    for r in ROLES:                                     # a loop over the 19 roles
        partner = r.replace("l_", "r_", 1) if r.startswith("l_") else r.replace("r_", "l_", 1)
        out[:, ROLE_INDEX[partner]] = pos[:, ROLE_INDEX[r]] * np.array([-1.0, 1.0, 1.0])
    return out


def test_twins_are_the_mirrored_rows() -> None:
    assert ("F1", "F2") in TWINS and ("F3", "F4") in TWINS and ("right_knee_bent", "left_knee_bent") in TWINS
    # 40 thesis and Müller features, 3 beyond them (issue 12: flight phase, arms stretched forward)
    assert len(catalogue.CATALOGUE) == len(catalogue.TABLE) + len(TWINS) == 43
    f2 = catalogue.feature_definition("F2")
    assert f2.roles == ("r_ankle", "r_hip", "root", "l_ankle")
    assert f2.description.startswith("left foot in front of the plane through right ankle, right hip")
    assert (f2.on, f2.off, f2.unit, f2.relation) == (0.1, 0.0, "hl", "plane_distance")
    assert catalogue.mirror_role("l_wrist") == "r_wrist" and catalogue.mirror_role("neck") == "neck"
    for name in catalogue.CATALOGUE_FEATURES:        # module names bound to their own rows
        fn = getattr(catalogue, name)
        assert fn.__name__ == name and fn.definition is catalogue.feature_definition(name)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("right, left", TWINS)
def test_left_twin_is_the_right_feature_on_mirrored_poses(right, left, seed) -> None:
    pos = _random_poses(seed)
    mirrored = _mirrored(pos)
    left_values = getattr(wf, left)(pos, FPS)
    assert np.array_equal(left_values, getattr(wf, right)(mirrored, FPS))
    reg = wf.DEFAULT_REGISTRY.copy()
    pair = reg.register_feature_set("twin", [left, right])
    q = wf.feature_quantities(pos, FPS, pair, registry=reg).values
    qm = wf.feature_quantities(mirrored, FPS, pair, registry=reg).values
    np.testing.assert_allclose(q[left], qm[right], rtol=1e-12, atol=1e-12)


def test_mirror_test_sees_a_wrong_twin() -> None:
    """The mirroring test is sharp: the right feature on the unmirrored poses differs."""
    pos = _random_poses(0)
    assert not np.array_equal(wf.F2(pos, FPS), wf.F1(pos, FPS))
    assert not np.array_equal(wf.left_knee_bent(pos, FPS), wf.right_knee_bent(pos, FPS))


# ----------------------------------------------------------------------------------------
# quantities against geometry written out here
# ----------------------------------------------------------------------------------------
def _p(pos, role):
    return pos[:, ROLE_INDEX[role]]


def _norm(v):
    return np.linalg.norm(v, axis=-1)


def _angle_deg(u, v):
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1) / (_norm(u) * _norm(v)), -1, 1)))


def _units(pos):
    hl = np.median(0.5 * (_norm(_p(pos, "l_shoulder") - _p(pos, "l_elbow"))
                          + _norm(_p(pos, "r_shoulder") - _p(pos, "r_elbow"))))
    return hl, np.median(_norm(_p(pos, "l_shoulder") - _p(pos, "r_shoulder"))), \
        np.median(_norm(_p(pos, "l_hip") - _p(pos, "r_hip")))


def _forward(pos):
    left = _p(pos, "l_hip") - _p(pos, "r_hip") + _p(pos, "l_shoulder") - _p(pos, "r_shoulder")
    f = np.stack([-left[:, 2], np.zeros(len(pos)), left[:, 0]], axis=1)
    return f / _norm(f)[:, None]


def _window_velocity(x):
    """Centred 5-frame velocity of (F, ...) samples on the interior frames 2 .. F-3."""
    return (x[4:] - x[:-4]) * FPS / 4


def _oracles(pos) -> dict[str, tuple[np.ndarray, slice]]:
    hl, sw, hw = _units(pos)
    fwd = _forward(pos)
    n = np.cross(_p(pos, "l_hip") - _p(pos, "l_ankle"), _p(pos, "root") - _p(pos, "l_ankle"))
    f1 = (np.sum(n * (_p(pos, "r_ankle") - _p(pos, "l_ankle")), axis=1) / _norm(n)
          * np.sign(np.sum(n * fwd, axis=1)) / hl)
    shoulders = _p(pos, "l_shoulder") - _p(pos, "r_shoulder")
    axis = shoulders / _norm(shoulders)[:, None]
    rel_v = _window_velocity(_p(pos, "r_wrist") - _p(pos, "root"))
    gap = _norm(_p(pos, "l_wrist") - _p(pos, "r_wrist"))
    inner = slice(2, -2)
    everything = slice(None)
    return {
        "F1": (f1, everything),
        "F3": (_angle_deg(_p(pos, "r_shoulder") - _p(pos, "r_elbow"), _p(pos, "r_wrist") - _p(pos, "r_elbow")),
               everything),
        "right_humerus_abducted": (_angle_deg(_p(pos, "r_elbow") - _p(pos, "r_shoulder"),
                                              _p(pos, "root") - _p(pos, "neck")), everything),
        "spine_horizontal": (_angle_deg(_p(pos, "neck") - _p(pos, "root"), np.array([0.0, 1.0, 0.0])), everything),
        "hands_apart": (np.sum((_p(pos, "l_wrist") - _p(pos, "r_wrist")) * axis, axis=1) / sw, everything),
        "right_hand_sideways": (-np.sum((_p(pos, "r_wrist") - _p(pos, "r_shoulder")) * axis, axis=1) / hl,
                                everything),
        "right_foot_raised": ((_p(pos, "r_ankle")[:, 1] - pos[:, :, 1].min(axis=1)) / hl, everything),
        "right_hand_raised": ((_p(pos, "r_wrist")[:, 1] - _p(pos, "head")[:, 1]) / hl, everything),
        "feet_apart": (np.sum((_p(pos, "l_ankle") - _p(pos, "r_ankle")) * (_p(pos, "l_hip") - _p(pos, "r_hip")),
                              axis=1) / _norm(_p(pos, "l_hip") - _p(pos, "r_hip")) / hw, everything),
        "right_hand_fast": (_norm(_window_velocity(_p(pos, "r_wrist"))) / hl, inner),
        "right_hand_forward_motion": (np.sum(rel_v * fwd[inner], axis=1) / hl, inner),
        "hands_approaching": (-_window_velocity(gap) / hl, inner),
        "hands_moving_apart": (_window_velocity(gap) / hl, inner),
    }


@pytest.mark.parametrize("seed", [3, 4])
def test_quantities_equal_independent_geometry(seed) -> None:
    pos = _random_poses(seed)
    oracles = _oracles(pos)
    q = wf.feature_quantities(pos, FPS, "catalogue")
    assert list(q.values.columns) == list(catalogue.CATALOGUE_FEATURES)
    assert q.values.shape == (len(pos), 43) and (q.values.dtypes == np.float64).all()
    for name, (expected, frames) in oracles.items():
        got = q.values[name].to_numpy()[frames]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9, err_msg=name)


def test_quantities_are_what_the_features_threshold() -> None:
    """A feature is ON exactly where its quantity is past ``on`` (away from the band)."""
    pos = _random_poses(5)
    q = wf.feature_quantities(pos, FPS, "catalogue")
    values = wf.compute_features(pos, FPS, "catalogue")
    for j, name in enumerate(catalogue.CATALOGUE_FEATURES):
        row = q.thresholds.loc[name]
        x = q.values[name].to_numpy()
        if row["switches_on"] == "above":
            on, off = x >= row["on"] + 1e-9, x < row["off"] - 1e-9
        elif row["switches_on"] == "below":
            on, off = x <= row["on"] - 1e-9, x > row["off"] + 1e-9
        else:
            on, off = x >= row["on"] + 1e-9, np.abs(x) < row["off"] - 1e-9
        if row["switches_on"] == "ternary":
            assert (values[on, j] == 1).all() and (values[off, j] == 2).all(), name
        else:
            assert (values[on, j] == 1).all() and (values[off, j] == 0).all(), name


def test_thresholds_table_matches_each_features_defaults() -> None:
    q = wf.feature_quantities(synthetic_walk(30), FPS, "catalogue")
    for name in catalogue.CATALOGUE_FEATURES:
        params = inspect.signature(getattr(wf, name)).parameters
        row = q.thresholds.loc[name]
        d = catalogue.feature_definition(name)
        assert (row["on"], row["off"]) == (params["on"].default, params["off"].default) == (d.on, d.off), name
        assert row["unit"] == d.unit and row["relation"] == d.relation and row["values"] == d.values
        window = params["window"].default if "window" in params else None
        assert (None if pd.isna(row["window"]) else int(row["window"])) == window, name
    assert q.thresholds.loc["F3", "switches_on"] == "below" and q.thresholds.loc["F1", "switches_on"] == "above"
    assert q.thresholds.loc["F1", "unit"] == "hl" and q.thresholds.loc["F3", "unit"] == "deg"
    assert q.thresholds.loc["right_hand_fast", "unit"] == "hl/s"


def test_partial_thresholds_and_user_features_in_the_quantities() -> None:
    reg = wf.DEFAULT_REGISTRY.copy()
    reg.register_feature("F1", functools.partial(wf.F1, on=0.5, off=0.4), joints=reg.feature("F1").joints,
                         replace=True)
    reg.register_feature("wrist_up", lambda pos, fps: (pos[:, ROLE_INDEX["r_wrist"], 1] > 1).astype("int8"),
                         joints=("r_wrist",))
    reg.register_feature("fast_slow_window", functools.partial(wf.right_hand_fast, window=9),
                         joints=("r_wrist",))
    reg.register_feature_set("mine", ["F1", "wrist_up", "fast_slow_window"])
    pos = _random_poses(6)
    q = wf.feature_quantities(pos, FPS, "mine", registry=reg)
    assert (q.thresholds.loc["F1", "on"], q.thresholds.loc["F1", "off"]) == (0.5, 0.4)
    np.testing.assert_array_equal(q.values["F1"], wf.feature_quantities(pos, FPS, "legs").values["F1"])
    assert q.values["wrist_up"].isna().all() and pd.isna(q.thresholds.loc["wrist_up", "relation"])
    assert int(q.thresholds.loc["fast_slow_window", "window"]) == 9
    default_window = wf.feature_quantities(pos, FPS, "upper").values["right_hand_fast"]
    assert not np.allclose(q.values["fast_slow_window"], default_window)


def test_partial_of_a_generated_function_keeps_working() -> None:
    pos = _random_poses(7)
    tight = functools.partial(wf.F1, on=0.5, off=0.4)
    assert not np.array_equal(tight(pos, FPS), wf.F1(pos, FPS))
    with pytest.raises(ValueError, match="need on >= off"):
        wf.F1(pos, FPS, on=0.0, off=0.1)
    with pytest.raises(TypeError):
        wf.F1(pos, FPS, window=5)                       # no velocity window on a plane distance


def test_feature_digest_follows_thresholds() -> None:
    reg = wf.DEFAULT_REGISTRY.copy()
    before = {n: feature_digest(n, reg) for n in ("F1", "F3", "right_hand_fast")}
    assert None not in before.values() and len(set(before.values())) == 3
    joints = reg.feature("F1").joints
    reg.register_feature("F1", functools.partial(wf.F1, on=0.5, off=0.4), joints=joints, replace=True)
    moved = feature_digest("F1", reg)
    reg.register_feature("F1", functools.partial(wf.F1, on=0.5, off=0.41), joints=joints, replace=True)
    assert len({before["F1"], moved, feature_digest("F1", reg)}) == 3
    reg.register_feature("F1", wf.F1, joints=joints, replace=True)
    assert feature_digest("F1", reg) == before["F1"]
    assert {n: feature_digest(n, reg) for n in before} == before


def test_core_femur_length_is_the_median_thigh() -> None:
    pos = _random_poses(8)
    thigh = 0.5 * (_norm(_p(pos, "l_hip") - _p(pos, "l_knee")) + _norm(_p(pos, "r_hip") - _p(pos, "r_knee")))
    assert femur_length(pos) == pytest.approx(float(np.median(thigh)), rel=1e-12)
    starts = np.array([0, 100])
    np.testing.assert_allclose(femur_length(pos, starts), [np.median(thigh[:100]), np.median(thigh[100:])],
                               rtol=1e-12)
