"""Gesture clips and their timing, checked as geometry on the Mixamo rig after retargeting."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fva_blender.behavior import gestures, idle, layering
from fva_blender.behavior.timing import GestureError, Timing, smootherstep
from fva_blender.core import rotations as rot
from fva_blender.retarget.humanoid import CANONICAL_INDEX
from fva_blender.retarget.solve import from_canonical, load_rig_skeleton

SK, MAP = load_rig_skeleton("mixamo")
BASE = idle.idle(6.0)


def ix(name: str) -> int:
    return SK.index("mixamorig:" + name)


def on_rig(canon):
    """Joint positions and world rotations on the Mixamo rig, (F, J, 3) and (F, J, 4)."""
    return from_canonical(canon, SK, MAP, in_place=True).fk()


def stroke_frames(clip) -> slice:
    return slice(int(math.ceil(clip.timing.ready_s * clip.fps)), int(clip.timing.relax_s * clip.fps) + 1)


@pytest.fixture(scope="module")
def waves():
    out = {}
    for level in gestures.WAVE_LEVELS:
        clip = gestures.wave(level)
        out[level] = (clip, *on_rig(layering.layer(BASE, clip)))
    return out


# --- timing -----------------------------------------------------------------------------------

def test_timing_points_follow_bml_order():
    t = Timing.for_strokes(start_s=0.5, preparation_s=0.3, repeats=3, period_s=0.5, retraction_s=0.2)
    assert (t.start_s, t.ready_s, t.stroke_s, t.relax_s, t.end_s) == pytest.approx((0.5, 0.8, 0.925, 2.3, 2.5))
    assert t.n_frames(30.0) == 76


def test_envelope_is_zero_outside_one_inside_and_smooth():
    t = Timing.for_strokes(start_s=0.5, preparation_s=0.4, repeats=2, period_s=0.5, retraction_s=0.4)
    times = np.linspace(0, 3, 3001)
    w = t.envelope(times)
    assert np.all(w[times <= 0.5] == 0) and np.all(w[times >= t.end_s] == 0)
    assert np.all(w[(times >= t.ready_s) & (times <= t.relax_s)] == 1)
    assert np.all(np.diff(w[(times >= 0.5) & (times <= 0.9)]) >= 0)
    # C1 at the joins: slope near start/ready is ~0 (smootherstep has zero first derivative there)
    slope = np.gradient(w, times)
    assert abs(slope[np.searchsorted(times, 0.5)]) < 1e-2 and abs(slope[np.searchsorted(times, 0.9)]) < 1e-2
    assert smootherstep(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 0.5, 1.0])


@pytest.mark.parametrize("kwargs, field", [
    (dict(preparation_s=0.2, repeats=0, period_s=0.5, retraction_s=0.2), "repeats"),
    (dict(preparation_s=0.2, repeats=2, period_s=-1.0, retraction_s=0.2), "period_s"),
    (dict(preparation_s=-0.1, repeats=2, period_s=0.5, retraction_s=0.2), "preparation_s"),
    (dict(preparation_s=0.2, repeats=2.5, period_s=0.5, retraction_s=0.2), "repeats"),
])
def test_bad_timing_names_the_parameter(kwargs, field):
    with pytest.raises(GestureError, match=field):
        Timing.for_strokes(**kwargs)


def test_timing_points_out_of_order_are_rejected():
    with pytest.raises(GestureError, match="relax_s"):
        Timing(0.0, 1.0, 1.2, 0.9, 2.0)


def test_bad_gesture_options():
    with pytest.raises(GestureError, match="openness"):
        gestures.wave("wide")
    with pytest.raises(GestureError, match="side"):
        gestures.wave("open", side="middle")
    with pytest.raises(GestureError, match="amplitude_deg"):
        gestures.nod(amplitude_deg=0)
    with pytest.raises(GestureError, match="neck_share"):
        gestures.shake(neck_share=1.5)


# --- waves ------------------------------------------------------------------------------------

def test_open_wave_hand_is_above_the_head_and_out_to_the_side(waves):
    clip, pos, _ = waves["open"]
    s = stroke_frames(clip)
    hand = pos[s, ix("RightHand")]
    assert np.all(hand[:, 2] > pos[s, ix("HeadTop_End"), 2])          # wrist above the top of the head
    assert np.all(hand[:, 0] < pos[s, ix("RightArm"), 0] - 0.05)       # outside the right shoulder


def test_slight_wave_hand_is_between_shoulder_and_head_top(waves):
    clip, pos, _ = waves["slight"]
    s = stroke_frames(clip)
    hand = pos[s, ix("RightHand")]
    assert np.all(hand[:, 2] > pos[s, ix("RightArm"), 2] + 0.03)
    assert np.all(hand[:, 2] < pos[s, ix("HeadTop_End"), 2])
    assert np.all(hand[:, 0] < pos[s, ix("RightArm"), 0])


def test_closed_wave_hand_is_low_in_front_of_the_chest(waves):
    clip, pos, _ = waves["closed"]
    s = stroke_frames(clip)
    hand, tip = pos[s, ix("RightHand")], pos[s, ix("RightHandMiddle1")]
    assert np.all(tip[:, 2] < pos[s, ix("RightArm"), 2])               # whole hand below the shoulder
    assert np.all(hand[:, 2] > pos[s, ix("Spine1"), 2])                # ... but at chest height
    assert np.all(np.abs(hand[:, 0]) < 0.12)                           # near the midline
    assert np.all(hand[:, 1] < -0.15)                                  # in front of the chest
    elbow = pos[s, ix("RightForeArm")]
    assert np.all(np.abs(elbow[:, 0]) < 0.22)                          # elbow tucked at the side


def test_openness_orders_height_and_size_of_the_motion(waves):
    height, sweep = {}, {}
    for level, (clip, pos, _) in waves.items():
        s = stroke_frames(clip)
        height[level] = pos[s, ix("RightHand"), 2].mean()
        sweep[level] = np.ptp(pos[s, ix("RightHandMiddle1"), 0])
    assert height["closed"] < height["slight"] < height["open"]
    assert sweep["closed"] < sweep["slight"] < sweep["open"]
    assert sweep["open"] > 0.25 and sweep["closed"] < 0.1


def test_wave_leaves_the_other_arm_and_legs_as_the_base(waves):
    base_pos, _ = on_rig(BASE)
    clip, pos, _ = waves["open"]
    n = clip.n_frames
    for name in ("LeftHand", "LeftForeArm", "LeftFoot", "RightFoot", "Head", "Hips"):
        np.testing.assert_allclose(pos[:, ix(name)], base_pos[:, ix(name)], atol=1e-9)
    assert np.abs(pos[:n, ix("RightHand")] - base_pos[:n, ix("RightHand")]).max() > 0.5


def test_wave_starts_and_ends_in_the_base_pose(waves):
    base_pos, _ = on_rig(BASE)
    clip, pos, _ = waves["slight"]
    np.testing.assert_allclose(pos[0], base_pos[0], atol=1e-9)
    np.testing.assert_allclose(pos[clip.n_frames - 1:], base_pos[clip.n_frames - 1:], atol=1e-9)


def test_wave_motion_is_smooth(waves):
    for level, (clip, _, quat) in waves.items():
        step = np.degrees(rot.angle_between(quat[1:], quat[:-1]))        # (F-1, J) degrees per frame
        assert np.abs(np.diff(step, axis=0)).max() < 5.0, level         # no jumps in angular speed
        s = stroke_frames(clip)
        assert step[s.start:s.stop - 1].max() < 10.0, level             # a brisk but human wave
        assert step.max() < 20.0, level                                 # raising the arm included


def test_left_wave_mirrors_the_right(waves):
    clip, pos, _ = waves["open"]
    lpos, _ = on_rig(layering.layer(BASE, gestures.wave("open", side="left")))
    s = stroke_frames(clip)
    mirrored = lpos[s, ix("LeftHand")] * np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(mirrored, pos[s, ix("RightHand")], atol=2e-3)


def test_wave_repeats_and_period_set_the_strokes():
    clip = gestures.wave("open", repeats=4, period_s=0.5, preparation_s=0.5, retraction_s=0.5, fps=40.0)
    assert clip.timing.relax_s - clip.timing.ready_s == pytest.approx(2.0)
    assert clip.n_frames == int(3.0 * 40) + 1
    pos, _ = on_rig(layering.layer(idle.idle(3.0, fps=40.0), clip))
    x = pos[stroke_frames(clip), ix("RightHandMiddle1"), 0]
    crossings = np.count_nonzero(np.diff(np.sign(x - x.mean())) != 0)
    assert crossings in (7, 8, 9)                                      # 4 side-to-side cycles


# --- folded arms ------------------------------------------------------------------------------

def _segment_distance(p0, p1, q0, q1, samples=50):
    s = np.linspace(0, 1, samples)[:, None]
    a = p0 + s * (p1 - p0)
    b = q0 + s * (q1 - q0)
    return np.linalg.norm(a[:, None] - b[None], axis=-1).min()


def test_folded_arms_cross_in_front_without_touching():
    clip = gestures.folded_arms(hold_s=1.0)
    pos, _ = on_rig(layering.layer(BASE, clip))
    f = int(clip.timing.ready_s * clip.fps) + 5
    p = pos[f]
    # each hand rests on the other arm around the elbow (upper arm or the start of the forearm)
    for hand, other in (("RightHandMiddle1", "Left"), ("LeftHandMiddle1", "Right")):
        tip = p[ix(hand)]
        near = min(_segment_distance(tip, tip, p[ix(other + "Arm")], p[ix(other + "ForeArm")]),
                   np.linalg.norm(tip - p[ix(other + "ForeArm")]))
        assert near < 0.1, hand
    for name in ("RightHand", "LeftHand", "RightForeArm", "LeftForeArm"):
        assert p[ix(name), 1] < -0.1, name                              # in front of the body
        assert p[ix("Spine")][2] < p[ix(name), 2] < p[ix("RightArm"), 2], name
    gap = _segment_distance(p[ix("RightForeArm")], p[ix("RightHand")], p[ix("LeftForeArm")], p[ix("LeftHand")])
    assert gap > 0.04                                                   # forearms stacked, not through each other


# --- head gestures ----------------------------------------------------------------------------

def _head_yaw_pitch(quat):
    rest_q = SK.rest_world()[1][ix("Head")]
    fwd = rot.rotate(rot.mul(quat[:, ix("Head")], rot.conj(rest_q)), np.array([0.0, -1.0, 0.0]))
    return (np.degrees(np.arctan2(fwd[:, 0], -fwd[:, 1])),
            np.degrees(np.arctan2(fwd[:, 2], np.hypot(fwd[:, 0], fwd[:, 1]))))


def test_nod_pitches_and_shake_yaws():
    base_yaw, base_pitch = _head_yaw_pitch(on_rig(BASE)[1])
    nod = gestures.nod(repeats=2, amplitude_deg=12.0)
    shake = gestures.shake(repeats=3, amplitude_deg=18.0)
    n_yaw, n_pitch = _head_yaw_pitch(on_rig(layering.layer(BASE, nod))[1])
    s_yaw, s_pitch = _head_yaw_pitch(on_rig(layering.layer(BASE, shake))[1])
    dp, dy = n_pitch - base_pitch, n_yaw - base_yaw
    assert dp.min() == pytest.approx(-12.0, abs=0.5) and dp.max() == pytest.approx(12.0, abs=0.5)
    assert dp[int(nod.timing.stroke_s * 30)] < -11.0                     # first stroke: chin down
    assert np.abs(dy).max() < 0.5
    dp, dy = s_pitch - base_pitch, s_yaw - base_yaw
    assert dy.max() == pytest.approx(18.0, abs=0.5) and dy.min() == pytest.approx(-18.0, abs=0.5)
    assert np.abs(dp).max() < 1.0


def test_nod_counts_its_repeats_and_is_spread_over_neck_and_head():
    clip = gestures.nod(repeats=3, amplitude_deg=10.0, period_s=0.6, neck_share=0.4)
    out = layering.layer(BASE, clip)
    local, base_local = out.local_rotations(), BASE.local_rotations()
    neck = rot.angle(rot.mul(rot.conj(base_local[:, CANONICAL_INDEX["neck"]]), local[:, CANONICAL_INDEX["neck"]]))
    head = rot.angle(rot.mul(rot.conj(base_local[:, CANONICAL_INDEX["head"]]), local[:, CANONICAL_INDEX["head"]]))
    assert np.degrees(neck.max()) == pytest.approx(4.0, abs=0.1)
    assert np.degrees(head.max()) == pytest.approx(6.0, abs=0.1)
    _, pitch = _head_yaw_pitch(on_rig(out)[1])
    s = stroke_frames(clip)
    downs = np.count_nonzero(np.diff((pitch[s] - pitch[0] < -5).astype(int)) == 1) + (pitch[s.start] - pitch[0] < -5)
    assert downs == 3


def test_gesture_clip_does_not_modify_its_base():
    before = BASE.world_rotations.copy()
    layering.layer(BASE, gestures.wave("open"))
    np.testing.assert_array_equal(BASE.world_rotations, before)


def test_gesture_stimulus_puts_the_gesture_after_a_lead_in():
    from fva_blender.behavior.stimulus import gesture_motion

    motion, facts = gesture_motion("wave", SK, MAP, openness="slight", fps=30.0, lead_s=0.5, tail_s=0.5)
    clip = gestures.wave("slight")
    assert motion.n_frames == int(round((1.0 + clip.timing.duration_s) * 30)) + 1
    assert facts["start_frame"] == 15 and facts["timing_s"]["ready_s"] == pytest.approx(0.5 + clip.timing.ready_s)
    pos, _ = motion.fk()
    assert np.ptp(pos[:15, ix("RightHand"), 2]) < 0.01                              # still during the lead-in
    mid = int(round(facts["timing_s"]["stroke_s"] * 30))
    assert pos[mid, ix("RightHand"), 2] > pos[mid, ix("RightArm"), 2]
    with pytest.raises(GestureError, match="gesture must be one of"):
        gesture_motion("bow", SK, MAP)
