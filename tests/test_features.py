"""Gait features and foot slide: known synthetic answers, invariances, and the real CMU captures."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fva_blender.core import rotations as rot
from fva_blender.core.motion import resample
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget.contacts import foot_slide
from fva_blender.retarget.features import gait_features, stride_period_s
from fva_blender.synth import STYLES, UNIT_M, GaitStyle, synthesize_gait
from fva_blender.synth.style import LEG_LENGTH_M

from conftest import cmu_params

NOT_WALKS = {"05_20_mb"}   # a dance


def _walk(style: GaitStyle, seed: int = 4, duration_s: float = 5.0):
    return synthesize_gait(style, duration_s=duration_s, seed=seed)


@pytest.mark.parametrize("name", ["slumped", "neutral", "brisk", "stiff"])
def test_features_give_back_the_synthetic_style(name):
    style = STYLES[name]
    f = gait_features(_walk(style))
    assert f["speed_m_s"] == pytest.approx(style.speed_m_s, rel=0.02)
    assert f["cadence_steps_s"] == pytest.approx(style.cadence_steps_s, rel=0.02)
    assert f["stride_norm"] == pytest.approx(style.stride_m / LEG_LENGTH_M, rel=0.03)
    assert f["arm_swing_deg"] == pytest.approx(style.arm_swing_deg, abs=3.0)
    assert f["head_pitch_deg"] == pytest.approx(style.head_pitch_deg, abs=1.5)
    assert f["torso_lean_deg"] == pytest.approx(style.torso_lean_deg, abs=1.0)


def test_more_arm_swing_head_up_and_lean_move_their_features_only():
    base = GaitStyle()
    f0 = gait_features(_walk(base))
    swings = [gait_features(_walk(replace(base, arm_swing_deg=a)))["arm_swing_deg"] for a in (10.0, 30.0, 60.0)]
    assert swings[0] < swings[1] < swings[2]
    up = gait_features(_walk(replace(base, head_pitch_deg=15.0)))
    assert up["head_pitch_deg"] > f0["head_pitch_deg"] + 12
    lean = gait_features(_walk(replace(base, torso_lean_deg=12.0)))
    assert lean["torso_lean_deg"] > f0["torso_lean_deg"] + 7
    assert lean["speed_m_s"] == pytest.approx(f0["speed_m_s"], rel=0.01)


def test_features_do_not_depend_on_heading_or_frame_rate():
    motion = _walk(STYLES["relaxed"])
    f = gait_features(motion)
    # Walk the same gait towards another direction: turn everything 70 degrees about BVH's up (Y).
    turn = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(70.0))
    turned = replace(motion, rotations=motion.rotations.copy(), root_positions=rot.rotate(turn, motion.root_positions))
    turned.rotations[:, 0] = rot.mul(turn, motion.rotations[:, 0])
    g = gait_features(turned)
    h = gait_features(resample(motion, 30.0))
    for k in f:
        assert g[k] == pytest.approx(f[k], abs=1e-6 + 1e-6 * abs(f[k])), k
        tol = {"arm_swing_deg": 1.0, "head_pitch_deg": 0.2, "torso_lean_deg": 0.2}.get(k, 0.02 * abs(f[k]))
        assert h[k] == pytest.approx(f[k], abs=tol), k


def test_stride_period_of_a_pure_rhythm():
    fps = 120.0
    t = np.arange(int(4 * fps)) / fps
    assert stride_period_s(np.sin(2 * np.pi * t / 1.07), fps) == pytest.approx(1.07, abs=0.005)
    assert np.isnan(stride_period_s(np.zeros_like(t), fps))
    assert np.isnan(stride_period_s(np.sin(2 * np.pi * t[:150] / 1.07), fps))   # under 1.5 periods


def test_foot_slide_grows_with_a_skating_root():
    """Drag the whole figure sideways at 0.1 m/s: every planted foot now slides ~0.1 m/s."""
    motion = _walk(STYLES["neutral"])
    clean = foot_slide(motion)
    drift_units = 0.1 / UNIT_M * np.arange(motion.n_frames) / motion.fps
    skating = replace(motion, root_positions=motion.root_positions + drift_units[:, None] * [1.0, 0.0, 0.0])
    dirty = foot_slide(skating)
    assert clean.mean_slide_speed_m_s < 0.03
    assert dirty.mean_slide_speed_m_s == pytest.approx(clean.mean_slide_speed_m_s + 0.1, abs=0.03)
    assert dirty.mean_slide_m > clean.mean_slide_m + 0.04


@pytest.mark.parametrize("path", cmu_params())
def test_real_captures_have_plausible_features_and_slide_more_than_ours(path):
    motion = read_bvh(path)
    f = gait_features(motion)
    slide = foot_slide(motion)
    assert slide.n_stances >= 2 and np.isfinite(slide.mean_slide_m)
    if path.stem in NOT_WALKS:
        assert f["speed_m_s"] < 0.5   # the dancer mostly stays in place
        return
    assert 0.5 < f["speed_m_s"] < 2.0
    assert 1.3 < f["cadence_steps_s"] < 2.4
    assert 1.0 < f["stride_norm"] < 2.5
    assert 5.0 < f["arm_swing_deg"] < 120.0
    assert -45.0 < f["head_pitch_deg"] < 45.0 and -10.0 < f["torso_lean_deg"] < 45.0
    # Same measurement on our walker: its planted feet move less than real captured ones.
    ours = foot_slide(_walk(STYLES["neutral"]))
    assert ours.mean_slide_m < slide.mean_slide_m
    assert slide.mean_slide_m < 0.10   # and real ones are planted too: under 10 cm per stance


def test_features_survive_retargeting_onto_mixamo():
    """The lead's retargeting keeps limb directions, so timing and angles must carry over."""
    from fva_blender.retarget.solve import load_rig_skeleton, retarget

    motion = _walk(STYLES["confident"])
    target, target_map = load_rig_skeleton("mixamo")
    src, dst = gait_features(motion), gait_features(retarget(motion, target), target_map)
    assert dst["cadence_steps_s"] == pytest.approx(src["cadence_steps_s"], rel=0.01)
    assert dst["stride_norm"] == pytest.approx(src["stride_norm"], rel=0.02)
    assert dst["arm_swing_deg"] == pytest.approx(src["arm_swing_deg"], abs=1.0)
    assert dst["head_pitch_deg"] == pytest.approx(src["head_pitch_deg"], abs=1.0)


def test_detect_contacts_on_a_hand_made_step():
    """A foot rests 0.5 s, swings 0.4 s (10 cm up, 0.8 m forward), rests again 0.5 s."""
    from fva_blender.retarget.contacts import detect_contacts, stance_slides_m

    fps = 100.0
    rest, swing = 50, 40
    s = np.linspace(0.0, 1.0, swing)
    x = np.concatenate([np.zeros(rest), 0.8 * (3 * s**2 - 2 * s**3), np.full(rest, 0.8)])
    z = np.concatenate([np.zeros(rest), 0.1 * np.sin(np.pi * s), np.zeros(rest)]) + 0.08
    ankle = np.stack([x, np.zeros_like(x), z], axis=1)[:, None]          # (F, 1, 3), one watched joint
    contacts = detect_contacts({"left": ankle}, fps)
    (a0, b0), (a1, b1) = contacts.stances("left")
    assert a0 == 0 and 45 <= b0 <= 52 and 88 <= a1 <= 95 and b1 == 2 * rest + swing
    assert np.allclose(stance_slides_m(contacts, "left"), 0.0, atol=0.01)


def test_features_of_a_retargeted_bvh_keep_the_gait(cmu_dir, tmp_path):
    """A retargeted walk written as BVH (Mixamo names, Y-up) is read in its file's axes, not the
    Mixamo map's Z-up: timing, normalised stride and arm swing survive the retarget."""
    from click.testing import CliRunner

    from fva_blender.cli import main
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.features import gait_features

    out = tmp_path / "walk_mixamo.bvh"
    assert CliRunner().invoke(main, ["mocap", "retarget", str(cmu_dir / "02_01_mb.bvh"), "-o", str(out)]).exit_code == 0
    a, b = gait_features(read_bvh(cmu_dir / "02_01_mb.bvh")), gait_features(read_bvh(out))
    for key in ("cadence_steps_s", "stride_norm"):
        assert abs(a[key] - b[key]) < 0.01 * abs(a[key])
    assert abs(a["arm_swing_deg"] - b["arm_swing_deg"]) < 0.5
