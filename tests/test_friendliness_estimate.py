"""The feature-based friendliness estimate: bounded, monotone, explained; no magic numbers pinned."""
from __future__ import annotations

import numpy as np
import pytest

from fva_blender.errors import FVAError
from fva_blender.friendliness.estimate import FEATURE_RAMPS, FEATURE_WEIGHTS, estimate_friendliness

TYPICAL = dict({k: ref for k, (ref, _, _) in FEATURE_RAMPS.items()}, cadence_steps_s=1.8)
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
    sad = dict(TYPICAL, speed_m_s=0.8, arm_swing_deg=12, head_pitch_deg=-15, torso_lean_deg=12, stride_norm=1.3)
    brisk = dict(TYPICAL, speed_m_s=1.7, arm_swing_deg=45, head_pitch_deg=5, torso_lean_deg=2, stride_norm=1.9)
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


def test_estimate_gaits_on_real_files_keeps_ratings(tmp_path):
    """Real BVHs through gait_features: a slumped walk is estimated below a brisk one."""
    import shutil

    from conftest import REPO
    from fva_blender.friendliness.fitting import estimate_gaits
    from fva_blender.friendliness.library import GaitEntry, GaitLibrary, load_library, write_library

    src = REPO / "mocap"
    if not (src / "slumped.bvh").is_file():
        pytest.skip("the default gait BVHs are not in mocap/ yet")
    d = tmp_path / "gaits"
    d.mkdir()
    for name in ("slumped", "neutral", "brisk"):
        shutil.copy(src / f"{name}.bvh", d / f"{name}.bvh")
    out = tmp_path / "gaits.toml"
    rated = GaitEntry("neutral", "gaits/neutral.bvh", 0.61, 12, "ratings", {"ratings_file": "s.csv"})
    write_library(GaitLibrary(entries=(rated,)), out)
    library, kept = estimate_gaits(d, out)
    assert kept == ["neutral"] and library.get("neutral") == rated
    slumped, brisk = library.get("slumped"), library.get("brisk")
    assert slumped.source == brisk.source == "estimate" and slumped.n_raters == 0
    assert 0.1 <= slumped.f < 0.5 < brisk.f <= 0.9
    assert set(FEATURE_WEIGHTS) <= set(slumped.provenance["features"])
    assert slumped.file == "gaits/slumped.bvh"
    write_library(library, out)
    assert load_library(out).get("brisk") == brisk


def test_estimate_names_the_file_when_a_clip_has_no_stride(tmp_path):
    """Half a second of a real walk has no measurable stride period: the error names the file."""
    from conftest import REPO
    from fva_blender.friendliness.fitting import estimate_entry
    from fva_blender.io.bvh import read_bvh, write_bvh

    src = REPO / "mocap" / "neutral.bvh"
    if not src.is_file():
        pytest.skip("the default gait BVHs are not in mocap/ yet")
    motion = read_bvh(src)
    short = tmp_path / "short_walk.bvh"
    write_bvh(motion.slice(0, int(0.5 * motion.fps)), short)
    with pytest.raises(FVAError) as info:
        estimate_entry(short, tmp_path / "gaits.toml")
    assert "short_walk.bvh" in str(info.value) and "stride_norm" in str(info.value)
