"""The feature-based friendliness estimate: bounded, monotone, explained; no magic numbers pinned."""
from __future__ import annotations

import numpy as np
import pytest

from fva_blender.errors import FVAError
from fva_blender.friendliness.estimate import FEATURE_RAMPS, FEATURE_WEIGHTS, estimate_friendliness

TYPICAL = {"speed_m_s": 1.3, "cadence_steps_s": 1.8, "stride_norm": 1.5, "arm_swing_deg": 30.0,
           "head_pitch_deg": 0.0, "torso_lean_deg": 5.0}
# +1: more of it reads friendlier (pace, stride, arm swing, head up); -1: forward lean reads less.
DIRECTION = {"speed_m_s": +1, "stride_norm": +1, "arm_swing_deg": +1, "head_pitch_deg": +1, "torso_lean_deg": -1}


@pytest.mark.parametrize("name", sorted(DIRECTION))
def test_monotone_in_each_feature(name):
    ref, span, _ = FEATURE_RAMPS[name]
    values = np.linspace(ref - 4 * span, ref + 4 * span, 81)
    fs = np.array([estimate_friendliness(dict(TYPICAL, **{name: v}))[0] for v in values])
    steps = np.diff(fs) * DIRECTION[name]
    assert np.all(steps >= -1e-12)
    assert fs.max() - fs.min() > 0.05          # the feature actually matters


def test_cadence_is_recorded_but_not_scored():
    f1, ex = estimate_friendliness(TYPICAL)
    f2, _ = estimate_friendliness(dict(TYPICAL, cadence_steps_s=3.0))
    assert f1 == f2 and ex["features"]["cadence_steps_s"] == 1.8 and "cadence_steps_s" not in ex["scores"]


def test_bounded_inside_unit_interval_even_for_extremes():
    rng = np.random.default_rng(0)
    for _ in range(500):
        feats = {k: float(rng.uniform(-1000, 1000)) for k in TYPICAL}
        f, _ = estimate_friendliness(feats)
        assert 0.1 - 1e-12 <= f <= 0.9 + 1e-12
    cheerful = {"speed_m_s": 9, "stride_norm": 9, "arm_swing_deg": 200, "head_pitch_deg": 60, "torso_lean_deg": -60}
    dejected = {"speed_m_s": 0, "stride_norm": 0, "arm_swing_deg": 0, "head_pitch_deg": -60, "torso_lean_deg": 60}
    assert estimate_friendliness(cheerful)[0] == pytest.approx(0.9)
    assert estimate_friendliness(dejected)[0] == pytest.approx(0.1)


def test_sad_walk_below_typical_below_brisk_walk():
    # Roether et al. 2009: sad = slow, head down, little arm swing, flexed trunk
    sad = dict(TYPICAL, speed_m_s=0.8, arm_swing_deg=12, head_pitch_deg=-15, torso_lean_deg=12, stride_norm=1.2)
    brisk = dict(TYPICAL, speed_m_s=1.7, arm_swing_deg=45, head_pitch_deg=5, torso_lean_deg=2, stride_norm=1.8)
    f_sad, f_typ, f_brisk = (estimate_friendliness(x)[0] for x in (sad, TYPICAL, brisk))
    assert f_sad < f_typ < f_brisk
    assert f_typ == pytest.approx(0.5)       # the reference walk sits at the middle by construction


def test_explanation_says_estimate_and_lists_inputs():
    _, ex = estimate_friendliness(TYPICAL)
    assert "not measured" in ex["note"] and "Roether" in ex["note"]
    assert set(ex["scores"]) == set(FEATURE_WEIGHTS) and sum(ex["weights"].values()) == pytest.approx(1.0)


def test_missing_or_non_finite_features_are_errors():
    with pytest.raises(FVAError, match="arm_swing_deg"):
        estimate_friendliness({k: v for k, v in TYPICAL.items() if k != "arm_swing_deg"})
    with pytest.raises(FVAError, match="speed_m_s"):
        estimate_friendliness(dict(TYPICAL, speed_m_s=float("nan")))
