"""Gaze: Eq 6-7 against hand-computed cases, neck limits, speed, settling, line of sight."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import CMU_DIR, cmu_params
from fva_blender.behavior import gaze, idle
from fva_blender.behavior.timing import GestureError
from fva_blender.behavior.visibility import Box, Circle, line_of_sight
from fva_blender.core import rotations as rot
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget.humanoid import CANONICAL_JOINTS
from fva_blender.retarget.solve import from_canonical, load_rig_skeleton, to_canonical

SK, MAP = load_rig_skeleton("mixamo")
FPS = 30.0
DEG = math.pi / 180


def rig_gaze_error_deg(canon, camera):
    """Gaze error measured on the retargeted Mixamo rig itself: eye bones and head bone forward."""
    return rig_gaze_error_deg_motion(from_canonical(canon, SK, MAP), camera)


# --- Eq 6-7 -----------------------------------------------------------------------------------

def test_eq67_paper_frame_agent_facing_plus_x():
    # d = sqrt(2^2 + 1^2 + 0.5^2) = 2.29129; theta_f = asin(0.5 / d) = 12.6044 deg, theta_r = asin(1 / d) = 25.8765 deg
    tf, tr = gaze.eq67_angles(np.array([2.0, 1.0, 2.1]), np.array([0.0, 0.0, 1.6]), gaze.heading_rotation(math.pi / 2))
    assert math.degrees(tf) == pytest.approx(12.6044, abs=1e-3)
    assert math.degrees(tr) == pytest.approx(25.8765, abs=1e-3)


def test_eq67_our_rest_frame_facing_minus_y():
    # same relative geometry for an agent facing -Y: user 2 m ahead (-Y), 1 m to its left (+X), 0.5 m up
    tf, tr = gaze.eq67_angles(np.array([1.0, -2.0, 2.1]), np.array([0.0, 0.0, 1.6]))
    assert math.degrees(tf) == pytest.approx(12.6044, abs=1e-3)
    assert math.degrees(tr) == pytest.approx(25.8765, abs=1e-3)


def test_eq67_agent_facing_minus_x_and_user_on_its_right():
    # facing -X, the agent's left is -Y: a user at +Y is on its right -> theta_r < 0
    q = gaze.heading_rotation(-math.pi / 2)
    tf, tr = gaze.eq67_angles(np.array([-3.0, 1.5, 1.0]), np.array([0.0, 0.0, 1.6]), q)
    d = math.sqrt(9 + 2.25 + 0.36)                                   # 3.40735
    assert math.degrees(tf) == pytest.approx(math.degrees(math.asin(-0.6 / d)), abs=1e-9)  # -10.14 deg
    assert math.degrees(tr) == pytest.approx(-26.1183, abs=1e-3)      # asin(-1.5 / d)


def test_eq67_user_straight_ahead_has_no_rotation():
    # the printed Eq 7 (x component) would give 90 degrees here; the lateral component gives 0
    tf, tr = gaze.eq67_angles(np.array([5.0, 0.0, 1.6]), np.array([0.0, 0.0, 1.6]), gaze.heading_rotation(math.pi / 2))
    assert tf == pytest.approx(0.0, abs=1e-12) and tr == pytest.approx(0.0, abs=1e-12)


def test_eq67_is_invariant_when_agent_and_user_turn_together():
    rng = np.random.default_rng(4)
    p_fva = rng.normal(size=(50, 3))
    p_c = p_fva + rng.normal(size=(50, 3)) * 2
    ref = gaze.eq67_angles(p_c, p_fva)
    h = rng.uniform(-np.pi, np.pi, 50)
    q = gaze.heading_rotation(h)
    turned = gaze.eq67_angles(rot.rotate(q, p_c), rot.rotate(q, p_fva), q)
    np.testing.assert_allclose(turned, ref, atol=1e-12)


def test_eq67_coincident_points_are_an_error():
    with pytest.raises(GestureError, match="coincides"):
        gaze.eq67_angles(np.zeros(3), np.zeros(3))


def test_swing_and_yaw_pitch_are_inverse():
    yaw, pitch = np.array([0.3, -1.2, 1.5]), np.array([0.2, -0.7, 0.0])
    got = gaze.yaw_pitch(rot.rotate(gaze.swing(yaw, pitch), gaze.FORWARD))
    np.testing.assert_allclose(got, (yaw, pitch), atol=1e-12)


# --- eye contact on the idle figure -------------------------------------------------------------

@pytest.mark.parametrize("heading_deg, camera", [
    (0.0, (0.8, -2.5, 1.7)),
    (90.0, (3.0, 1.0, 1.2)),       # the paper's orientation: facing +X
    (-135.0, (-2.0, 2.5, 2.0)),
])
def test_gaze_settles_below_two_degrees(heading_deg, camera):
    base = idle.idle(3.0, heading_rad=math.radians(heading_deg))
    cam = np.array(camera)
    out, trace = gaze.apply_gaze(base, cam, True, start="base")
    assert trace.within_limits.all() and trace.active.all()
    settled = slice(int(1.0 * FPS), None)
    assert np.degrees(trace.error_rad[settled]).max() < 2.0
    assert rig_gaze_error_deg(out, cam)[settled].max() < 2.0     # the same on the retargeted rig
    s = trace.summary(1.0, FPS)
    assert s["max_error_deg"] < 2.0 and s["settled_frames"] > 50


def test_gaze_angles_match_eq67_for_an_upright_agent_facing_plus_x():
    base = idle.idle(1.0, heading_rad=math.pi / 2, breathing_deg=0.0, sway_m=0.0)
    cam = np.array([3.0, 1.0, 2.0])
    _, trace = gaze.apply_gaze(base, cam, True)
    eye = gaze.rig_geometry().eye_positions(_.world_rotations, gaze.rig_geometry().hips_world(base))
    d = cam - eye[-1]
    tf, tr = math.asin(d[2] / np.linalg.norm(d)), math.asin(d[1] / np.linalg.norm(d))
    assert trace.theta_f_rad[-1] == pytest.approx(tf, abs=1e-9)
    assert trace.theta_r_rad[-1] == pytest.approx(tr, abs=1e-9)
    # the yaw that points the head: asin(sin theta_r / cos theta_f)
    assert trace.yaw_rad[-1] == pytest.approx(math.asin(math.sin(tr) / math.cos(tf)), abs=2e-3)
    assert trace.pitch_rad[-1] == pytest.approx(tf, abs=2e-3)


def test_beyond_the_limits_the_head_turns_as_far_as_allowed():
    base = idle.idle(3.0)
    # user 120 degrees to the agent's left (agent faces -Y, left is +X), at eye height
    behind_left = np.array([2.0 * math.sin(120 * DEG), -2.0 * math.cos(120 * DEG), 1.68])
    _, trace = gaze.apply_gaze(base, behind_left, True)
    assert not trace.within_limits.any()
    assert np.degrees(trace.yaw_rad[-30:]) == pytest.approx(90.0, abs=0.2)
    assert np.degrees(trace.error_rad[-1]) == pytest.approx(30.0, abs=2.0)
    above = np.array([0.0, -0.8, 4.0])                             # ~70 degrees up
    _, trace = gaze.apply_gaze(base, above, True)
    assert np.degrees(trace.pitch_rad[-30:]) == pytest.approx(45.0, abs=0.2)
    assert np.degrees(trace.theta_f_rad[-1]) > 60.0


def test_head_speed_is_limited_and_the_turn_takes_time():
    base = idle.idle(3.0, breathing_deg=0.0, sway_m=0.0)
    cam = np.array([2.5 * math.sin(80 * DEG), -2.5 * math.cos(80 * DEG), 1.68])
    limits = gaze.GazeLimits(max_speed_rad_s=math.radians(150.0))
    out, trace = gaze.apply_gaze(base, cam, True, start="base", limits=limits)
    step = np.degrees(np.hypot(np.diff(trace.yaw_rad), np.diff(trace.pitch_rad)))
    assert step.max() <= 150.0 / FPS + 1e-6
    assert step.max() > 0.9 * 150.0 / FPS                          # it does run at the limit
    head = out.world_rotations[:, gaze.CANONICAL_INDEX["head"]]
    assert np.degrees(rot.angle_between(head[1:], head[:-1])).max() <= 150.0 / FPS + 1e-6
    reach = np.argmax(np.degrees(trace.error_rad) < 2.0)
    assert reach >= int(80 / 150 * FPS)                              # >= 0.53 s for an 80 degree turn
    assert reach < int(1.2 * FPS)


def test_moving_user_is_tracked_without_lag():
    base = idle.idle(4.0)
    t = np.arange(base.n_frames) / FPS
    cam = np.stack([-1.5 + 0.6 * t, np.full_like(t, -2.5), 1.7 + 0.1 * np.sin(t)], axis=1)
    out, trace = gaze.apply_gaze(base, cam, True)
    assert np.degrees(trace.error_rad[int(0.5 * FPS):]).max() < 2.0
    assert rig_gaze_error_deg(out, cam)[int(0.5 * FPS):].max() < 2.0


def test_xi_switches_eye_contact_on_and_off():
    base = idle.idle(4.0)
    cam = np.array([1.5, -2.0, 1.7])
    xi = np.arange(base.n_frames) >= 45
    out, trace = gaze.apply_gaze(base, cam, xi)
    head = gaze.CANONICAL_INDEX["head"]
    assert rot.angle_between(out.world_rotations[:45, head], base.world_rotations[:45, head]).max() < 1e-3
    assert not trace.active[:45].any() and trace.active[45:].all()
    assert np.degrees(trace.error_rad[45 + int(0.8 * FPS):]).max() < 2.0
    # xi = 0 throughout: the head is the base's
    out0, _ = gaze.apply_gaze(base, cam, False)
    assert rot.angle_between(out0.world_rotations, base.world_rotations).max() < 1e-3


@pytest.mark.parametrize("path", cmu_params())
def test_gaze_over_a_walk_keeps_eye_contact(path):
    walk = to_canonical(read_bvh(path))
    hips = gaze.rig_geometry().hips_world(walk)
    travel = hips[-1, :2] - hips[0, :2]
    ahead = travel / np.linalg.norm(travel)
    side = np.array([-ahead[1], ahead[0]])
    cam = np.append(hips[-1, :2] + 3.0 * ahead + 1.0 * side, 1.7)
    out, trace = gaze.apply_gaze(walk, cam, True, hips_world_m=hips)
    if not trace.within_limits.all():
        pytest.skip(f"{path.name} does not walk towards the viewer (it leaves the neck limits)")
    s = trace.summary(0.5, walk.fps)
    # the tracker follows the head's world direction, so the chest's sway does not shake the gaze
    assert s["settled_frames"] > 60 and s["max_error_deg"] < 1.0
    assert rig_gaze_error_deg(out, cam)[int(0.5 * walk.fps):].max() < 1.0
    legs = [i for i, n in enumerate(CANONICAL_JOINTS) if "leg" in n or "foot" in n or "toe" in n]
    np.testing.assert_array_equal(out.world_rotations[:, legs], rot.make_continuous(walk.world_rotations)[:, legs])


# --- line of sight ------------------------------------------------------------------------------

def test_line_of_sight_boxes_and_circles():
    eye = np.array([[0.0, 0.0, 1.6]] * 4)
    user = np.array([[4.0, 0.0, 1.6], [4.0, 3.0, 1.6], [4.0, 0.0, 1.6], [0.0, 4.0, 1.6]])
    wall = Box(1.5, -0.5, 2.0, 0.5)
    np.testing.assert_array_equal(line_of_sight(eye, user, [wall]), [False, True, False, True])
    low = Box(1.5, -0.5, 2.0, 0.5, height_m=1.2)                      # a table: the sight line passes over it
    assert line_of_sight(eye, user, [low]).all()
    pillar = Circle(0.0, 2.0, 0.3)
    np.testing.assert_array_equal(line_of_sight(eye, user, [pillar]), [True, True, True, False])
    grazing = Circle(2.0, 0.31, 0.3)                                  # misses the x-axis by 1 cm
    assert line_of_sight(eye[:1], user[:1], [grazing]).all()
    # a rising sight line z = 1 + x / 2 is at 1.95 m where it enters the footprint x in [1.9, 2.1]
    a, b = np.array([[0.0, 0.0, 1.0]]), np.array([4.0, 0.0, 3.0])
    assert not line_of_sight(a, b, [Box(1.9, -1, 2.1, 1, height_m=1.96)])[0]
    assert line_of_sight(a, b, [Box(1.9, -1, 2.1, 1, height_m=1.94)])[0]


def test_obstacle_blocks_eye_contact_until_the_user_steps_out():
    base = idle.idle(4.0)
    t = np.arange(base.n_frames) / FPS
    cam = np.stack([-1.0 + 1.0 * t, np.full_like(t, -3.0), np.full_like(t, 1.7)], axis=1)
    wall = Box(-2.0, -1.6, 0.0, -1.4)                                  # hides the user while x < ~0
    out, trace = gaze.apply_gaze(base, cam, True, obstacles=[wall])
    hidden = ~trace.visible
    assert hidden[:15].all() and trace.visible[-60:].all()
    head = gaze.CANONICAL_INDEX["head"]
    first_seen = int(np.argmax(trace.visible))
    assert rot.angle_between(out.world_rotations[:first_seen, head], base.world_rotations[:first_seen, head]).max() < 1e-3
    assert np.degrees(trace.error_rad[first_seen + int(0.8 * FPS):]).max() < 2.0


def test_bad_obstacles_and_options_are_errors():
    with pytest.raises(GestureError, match="x_min < x_max"):
        Box(1.0, 0.0, 0.5, 1.0)
    with pytest.raises(GestureError, match="radius_m"):
        Circle(0.0, 0.0, -1.0)
    with pytest.raises(GestureError, match="Box or Circle"):
        line_of_sight(np.zeros((1, 3)), np.ones(3), ["wall"])
    base = idle.idle(1.0)
    with pytest.raises(GestureError, match="xi"):
        gaze.apply_gaze(base, np.ones(3), np.ones(5, bool))
    with pytest.raises(GestureError, match="start"):
        gaze.apply_gaze(base, np.ones(3), True, start="later")
    with pytest.raises(GestureError, match="max_speed_rad_s"):
        gaze.GazeLimits(max_speed_rad_s=0.0)


def test_gaze_does_not_modify_its_input():
    base = idle.idle(1.0)
    before = base.world_rotations.copy()
    gaze.apply_gaze(base, np.array([1.0, -2.0, 1.7]), True)
    np.testing.assert_array_equal(base.world_rotations, before)


def test_head_geometry_without_eye_bones_estimates_the_eyes():
    from dataclasses import replace as dc_replace

    with_eyes = gaze.HeadGeometry.from_rig(SK, MAP)
    renamed = dc_replace(SK, names=tuple(n.replace("Eye", "Socket") for n in SK.names))
    without = gaze.HeadGeometry.from_rig(renamed, MAP)
    assert np.linalg.norm(without.eye_m - with_eyes.eye_m) < 0.02
    np.testing.assert_allclose(without.offsets_m, with_eyes.offsets_m)


def test_gaze_stimulus_on_the_mixamo_rig():
    from fva_blender.behavior.stimulus import gaze_motion

    cam = (0.0, -4.5, 1.6)
    motion, facts = gaze_motion(SK, MAP, cam, heading_deg=-40.0, contact_from_s=1.0, duration_s=3.0)
    assert motion.n_frames == 91 and motion.skeleton is SK
    assert facts["gaze_error_deg"]["max_error_deg"] < 2.0 and facts["final_error_deg"] < 2.0
    assert facts["gaze_error_deg"]["active_frames"] == 91 - 30
    per_frame = facts["per_frame"]
    assert len(per_frame["error_deg"]) == 91 and per_frame["active"][29:31] == [False, True]
    assert max(per_frame["error_deg"][60:]) < 2.0 and per_frame["yaw_deg"][0] == pytest.approx(0.0, abs=1.0)
    pos, quat = motion.fk()
    h = SK.index("mixamorig:Head")
    fwd = rot.rotate(rot.mul(quat[:, h], rot.conj(SK.rest_world()[1][h])), np.array([0.0, -1.0, 0.0]))
    yaw = np.degrees(np.arctan2(fwd[:, 0], -fwd[:, 1]))
    assert yaw[0] == pytest.approx(-40.0, abs=1.0) and abs(yaw[-1]) < 3.0        # turned from the body to the camera
    _, facts0 = gaze_motion(SK, MAP, cam, contact=False, heading_deg=-40.0, duration_s=3.0)
    assert facts0["gaze_error_deg"]["active_frames"] == 0 and facts0["final_error_deg"] > 35.0


def test_user_passing_behind_keeps_the_head_on_its_side():
    base = idle.idle(4.0)
    n = base.n_frames
    # the user walks a circle around the agent from its front-left (+X) through behind (+Y) to its right (-X)
    ang = np.radians(np.minimum(np.linspace(60.0, 380.0, n), 300.0))  # yaw of the user (left +), then stops
    cam = np.stack([2.0 * np.sin(ang), -2.0 * np.cos(ang), np.full(n, 1.68)], axis=1)
    _, trace = gaze.apply_gaze(base, cam, True)
    yaw = np.degrees(trace.yaw_rad)
    behind = (np.degrees(ang) > 100) & (np.degrees(ang) < 255)
    assert np.all(yaw[behind] > 80.0)                               # stays turned left while out of reach
    assert yaw[-1] == pytest.approx(-60.0, abs=2.0)                 # then turns right once reachable


def test_gaze_stimulus_over_a_walk_places_the_viewer_ahead():
    from fva_blender.behavior.stimulus import gaze_motion

    path = CMU_DIR / "02_01_mb.bvh"
    if not path.is_file():
        pytest.skip(f"real walk fixture not found at {path}")
    walk = to_canonical(read_bvh(path))
    motion, facts = gaze_motion(SK, MAP, None, contact_from_s=0.0, fps=walk.fps, gait=walk)
    hips = motion.root_positions
    eye = np.array(facts["user_eye_m"])
    travel = hips[-1, :2] - hips[0, :2]
    assert np.dot(eye[:2] - hips[-1, :2], travel) > 0                   # the viewer is ahead of the walk
    assert facts["base"] == "gait" and facts["gaze_error_deg"]["max_error_deg"] < 2.0
    assert rig_gaze_error_deg_motion(motion, eye)[int(0.8 * walk.fps):].max() < 2.0


def rig_gaze_error_deg_motion(motion, camera):
    """(F,) degrees between the Mixamo head bone's forward axis and the eyes -> camera direction."""
    pos, quat = motion.fk()
    eye = pos[:, [SK.index("mixamorig:LeftEye"), SK.index("mixamorig:RightEye")]].mean(axis=1)
    h = SK.index("mixamorig:Head")
    fwd = rot.rotate(rot.mul(quat[:, h], rot.conj(SK.rest_world()[1][h])), np.array([0.0, -1.0, 0.0]))
    to_cam = np.broadcast_to(camera, eye.shape) - eye
    cos = np.sum(fwd * to_cam, axis=1) / np.linalg.norm(to_cam, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_without_contact_a_walk_is_untouched_and_contact_fades_back_to_it():
    path = CMU_DIR / "08_04_daz.bvh"
    if not path.is_file():
        pytest.skip(f"real walk fixture not found at {path}")
    walk = to_canonical(read_bvh(path))
    hips = gaze.rig_geometry().hips_world(walk)
    cam = np.append(hips[-1, :2] + np.array([1.0, 0.5]), 1.7)
    base = rot.make_continuous(walk.world_rotations)
    out, trace = gaze.apply_gaze(walk, cam, False, hips_world_m=hips)
    assert rot.angle_between(out.world_rotations, base).max() < 1e-6
    n = walk.n_frames
    xi = np.arange(n) < n // 3
    out, trace = gaze.apply_gaze(walk, cam, xi, hips_world_m=hips)
    head = gaze.CANONICAL_INDEX["head"]
    assert np.degrees(rot.angle_between(out.world_rotations[n // 6:n // 3, head], base[n // 6:n // 3, head]).max()) > 5.0
    back = int(n // 3 + 2.5 * walk.fps)                             # returned and faded within 2.5 s
    assert rot.angle_between(out.world_rotations[back:], base[back:]).max() < 1e-6
    step = np.degrees(rot.angle_between(out.world_rotations[1:, head], out.world_rotations[:-1, head]))
    assert step.max() < 2.0 * 200.0 / walk.fps                     # no snap when contact ends
