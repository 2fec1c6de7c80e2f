"""Layering gestures over a real walk and the idle: legs untouched, smooth blend in and out."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import CMU_DIR
from fva_blender.behavior import gestures, idle, layering
from fva_blender.behavior.timing import GestureError
from fva_blender.core import rotations as rot
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget.humanoid import CANONICAL_INDEX, CANONICAL_JOINTS, UPPER_BODY
from fva_blender.retarget.solve import from_canonical, load_rig_skeleton, to_canonical

SK, MAP = load_rig_skeleton("mixamo")
LEG_BONES = [n for n in SK.names if any(k in n for k in ("UpLeg", "Leg", "Foot", "Toe"))] + ["mixamorig:Hips"]


@pytest.fixture(scope="module")
def walk():
    path = CMU_DIR / "02_01_mb.bvh"
    if not path.is_file():
        pytest.skip(f"real walk fixture not found at {path}")
    canon = to_canonical(read_bvh(path))
    assert canon.n_frames > 120
    return canon


def fk(canon):
    return from_canonical(canon, SK, MAP).fk()


def test_wave_over_a_walk_keeps_the_legs_walking(walk):
    clip = gestures.wave("open", fps=walk.fps)
    out = layering.layer(walk, clip, start_frame=10)
    base_pos, _ = fk(walk)
    pos, _ = fk(out)
    legs = [SK.index(n) for n in LEG_BONES]
    np.testing.assert_allclose(pos[:, legs], base_pos[:, legs], atol=1e-9)
    # the waving hand is lifted while the other arm keeps its walking swing
    hand, other = SK.index("mixamorig:RightHand"), SK.index("mixamorig:LeftHand")
    mid = 10 + int(clip.timing.ready_s * walk.fps) + 5
    assert pos[mid, hand, 2] > base_pos[mid, hand, 2] + 0.6
    np.testing.assert_allclose(pos[:, other], base_pos[:, other], atol=1e-9)
    # and the hand follows the walker: it travels with the hips
    hips = SK.index("mixamorig:Hips")
    assert np.linalg.norm(pos[mid, hand, :2] - pos[mid, hips, :2]) < 0.6


def test_frames_outside_the_clip_are_the_base_exactly(walk):
    clip = gestures.nod(fps=walk.fps)
    start = 25
    out = layering.layer(walk, clip, start_frame=start)
    np.testing.assert_allclose(out.world_rotations[:start], walk.world_rotations[:start], atol=1e-12)
    stop = start + clip.n_frames
    if stop < walk.n_frames:
        d = rot.angle_between(out.world_rotations[stop:], walk.world_rotations[stop:])
        assert d.max() < 1e-6


def test_additive_nod_rides_on_the_walking_head(walk):
    clip = gestures.nod(amplitude_deg=10.0, neck_share=0.0, fps=walk.fps)
    out = layering.layer(walk, clip)
    h = CANONICAL_INDEX["head"]
    base_local, local = walk.local_rotations()[:, h], out.local_rotations()[:, h]
    n = clip.n_frames
    expected = rot.mul(base_local[:n], rot.slerp(rot.identity((n,)), clip.local_rotations[:, 1], clip.weights))
    assert rot.angle_between(local[:n], expected).max() < 1e-6
    # the nod changes the head by up to its amplitude relative to the walk's own head motion
    assert np.degrees(rot.angle_between(local[:n], base_local[:n]).max()) == pytest.approx(10.0, abs=0.2)


def test_blend_weight_moves_the_arm_gradually_from_base_to_gesture():
    base = idle.idle(4.0)
    clip = gestures.wave("slight")
    out = layering.layer(base, clip)
    c = CANONICAL_INDEX["right_arm"]
    start = rot.angle_between(out.local_rotations()[:, c], base.local_rotations()[:, c])
    ready = int(clip.timing.ready_s * clip.fps)
    assert start[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(start[:ready]) >= -1e-9)                      # monotone rise over preparation
    assert np.degrees(start[ready]) > 60.0


def test_layer_all_applies_in_order_and_records_layers():
    base = idle.idle(5.0)
    out = layering.layer_all(base, [(gestures.wave("closed"), 0), (gestures.nod(), 30)])
    assert [layer["clip"] for layer in out.meta["layers"]] == ["wave_closed", "nod"]
    assert out.meta["layers"][1]["start_frame"] == 30
    both = layering.layer(layering.layer(base, gestures.wave("closed")), gestures.nod(), start_frame=30)
    assert rot.angle_between(out.world_rotations, both.world_rotations).max() < 1e-6


def test_clip_longer_than_the_base_is_cut():
    base = idle.idle(1.0)
    out = layering.layer(base, gestures.wave("open"), start_frame=20)
    assert out.n_frames == base.n_frames
    assert out.meta["layers"][0]["frames"] == base.n_frames - 20


def test_mismatched_fps_is_an_error():
    with pytest.raises(GestureError, match="fps"):
        layering.layer(idle.idle(2.0, fps=30.0), gestures.nod(fps=24.0))


def test_leg_joints_cannot_be_layered():
    clip = gestures.nod()
    bad = replace(clip, joints=("neck", "left_leg"))
    with pytest.raises(GestureError, match="left_leg"):
        layering.layer(idle.idle(2.0), bad)
    assert "left_leg" not in layering.LAYERABLE_JOINTS and "hips" not in layering.LAYERABLE_JOINTS
    assert set(UPPER_BODY) <= set(CANONICAL_JOINTS)


def test_negative_start_frame_is_an_error():
    with pytest.raises(GestureError, match="start_frame"):
        layering.layer(idle.idle(2.0), gestures.nod(), start_frame=-3)


def test_weight_track_places_the_envelope():
    clip = gestures.nod()
    w = layering.weight_track(clip, 100, start_frame=10)
    assert w.shape == (100,) and np.all(w[:10] == 0)
    np.testing.assert_allclose(w[10:10 + clip.n_frames], clip.weights[:90])


def test_idle_stands_with_feet_planted_and_arms_down():
    canon = idle.idle(7.0, sway_m=0.015)
    pos, _ = fk(canon)
    for foot in ("mixamorig:LeftFoot", "mixamorig:RightFoot"):
        j = SK.index(foot)
        assert np.ptp(pos[:, j], axis=0).max() < 2e-3                   # ankles stay put
    hips = SK.index("mixamorig:Hips")
    assert np.ptp(pos[:, hips, 0]) == pytest.approx(0.03, abs=0.003)     # weight shift side to side
    for hand, shoulder in (("RightHand", "RightArm"), ("LeftHand", "LeftArm")):
        h, s = SK.index("mixamorig:" + hand), SK.index("mixamorig:" + shoulder)
        assert np.all(pos[:, h, 2] < pos[:, s, 2] - 0.45)                # hanging at the side
        assert np.all(np.abs(pos[:, h, 0]) > 0.15)


def test_idle_heading_turns_the_whole_figure():
    canon = idle.idle(1.0, heading_rad=np.pi / 2)          # faces +X
    pos, _ = fk(canon)
    toe, ankle = SK.index("mixamorig:LeftToe_End"), SK.index("mixamorig:LeftFoot")
    d = pos[0, toe] - pos[0, ankle]
    assert d[0] > 0.1 and abs(d[1]) < 0.03


def test_swing_twist_blend_hits_both_ends_and_follows_the_great_circle():
    rng = np.random.default_rng(7)
    a = rot.normalize(rng.normal(size=(50, 4)))
    b = rot.normalize(rng.normal(size=(50, 4)))
    axis = np.array([-1.0, 0.0, 0.0])
    keep = np.sum(rot.rotate(a, axis) * rot.rotate(b, axis), axis=-1) > -0.9
    a, b = a[keep], b[keep]
    assert rot.angle_between(layering.blend_swing_twist(a, b, np.zeros(len(a)), axis), a).max() < 1e-6
    assert rot.angle_between(layering.blend_swing_twist(a, b, np.ones(len(a)), axis), b).max() < 1e-6
    mid = rot.rotate(layering.blend_swing_twist(a, b, np.full(len(a), 0.5), axis), axis)
    da, db = rot.rotate(a, axis), rot.rotate(b, axis)
    half = (da + db) / np.linalg.norm(da + db, axis=-1, keepdims=True)
    np.testing.assert_allclose(mid, half, atol=1e-9)                     # the arc's midpoint


def test_closed_wave_raises_the_hand_without_swinging_it_out():
    base = idle.idle(4.0)
    clip = gestures.wave("closed")
    pos, _ = fk(layering.layer(base, clip))
    hand = SK.index("mixamorig:RightHandMiddle1")
    ready = int(clip.timing.ready_s * clip.fps)
    x = pos[:ready + 1, hand, 0]                                          # the right side is -X
    assert x.min() >= min(x[0], x[-1]) - 0.01


def test_gesture_stimulus_over_a_gait_keeps_the_walk(walk):
    from fva_blender.behavior.stimulus import gesture_motion

    motion, facts = gesture_motion("wave", SK, MAP, openness="open", fps=walk.fps, gait=walk)
    plain = from_canonical(walk, SK, MAP)
    assert facts["base"] == "gait" and motion.n_frames == walk.n_frames
    pos, plain_pos = motion.fk()[0], plain.fk()[0]
    legs = [SK.index(n) for n in LEG_BONES]
    np.testing.assert_allclose(pos[:, legs], plain_pos[:, legs], atol=1e-9)
    with pytest.raises(GestureError, match="resample"):
        gesture_motion("nod", SK, MAP, fps=30.0, gait=walk)
