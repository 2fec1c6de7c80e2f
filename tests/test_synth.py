"""The procedural walker: layout, determinism, BVH round trip, planted feet, the committed library."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import end_site_positions
from fva_blender.errors import FVAError
from fva_blender.io.bvh import detect_tpose_frame, read_bvh, write_bvh
from fva_blender.retarget.contacts import detect_contacts, foot_points_m, foot_slide, world_fk
from fva_blender.retarget.detect import detect_map
from fva_blender.synth import STYLES, UNIT_M, GaitStyle, random_style, synthesize_gait, walker_skeleton
from fva_blender.synth.body import two_bone_ik
from fva_blender.synth.library import MANIFEST_NAME, library_jobs

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO / "mocap"
CMU_MB_NAMES = ("Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg RightFoot "
                "RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm LeftForeArm LeftHand "
                "LeftFingerBase LeftHandIndex1 LThumb RightShoulder RightArm RightForeArm RightHand "
                "RightFingerBase RightHandIndex1 RThumb").split()
LIBRARY_SEED = 2019


@pytest.fixture(scope="module")
def neutral():
    return synthesize_gait(STYLES["neutral"], duration_s=5.0, seed=7)


def test_skeleton_has_the_cmu_mb_layout_with_a_tpose_rest():
    sk = walker_skeleton()
    assert sk.names == tuple(CMU_MB_NAMES)
    assert sk.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    assert all(c == ("Zrotation", "Yrotation", "Xrotation") for c in sk.channels[1:])
    pos, _ = sk.rest_world()
    ix = sk.index
    tip = end_site_positions(sk, pos[None], rot.identity((1, sk.n_joints)))
    height_m = (tip[ix("Head")][0, 1] - tip[ix("LeftToeBase")][0, 1] + 0.02 / UNIT_M) * UNIT_M
    assert 1.65 < height_m < 1.75 and 29.0 < height_m / UNIT_M < 31.0
    for side, sign in (("Left", 1), ("Right", -1)):   # arms out along +-X, legs straight down
        arm = pos[ix(f"{side}Hand")] - pos[ix(f"{side}Arm")]
        leg = pos[ix(f"{side}Foot")] - pos[ix(f"{side}UpLeg")]
        assert sign * arm[0] > 0.5 / UNIT_M and abs(arm[1]) < 1e-9 and abs(arm[2]) < 1e-9
        assert leg[1] < -0.8 / UNIT_M and abs(leg[0]) < 1e-9 and abs(leg[2]) < 1e-9


def test_skeleton_parents_match_the_real_cmu_file(cmu_dir):
    ref = read_bvh(cmu_dir / "02_01_mb.bvh").skeleton
    sk = walker_skeleton()
    assert sk.names == ref.names and np.array_equal(sk.parents, ref.parents)
    assert sorted(sk.end_sites) == sorted(ref.end_sites)


def test_same_seed_same_motion_and_different_seed_differs():
    a = synthesize_gait(STYLES["relaxed"], duration_s=2.0, seed=11)
    b = synthesize_gait(STYLES["relaxed"], duration_s=2.0, seed=11)
    c = synthesize_gait(STYLES["relaxed"], duration_s=2.0, seed=12)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.root_positions, b.root_positions)
    assert not np.allclose(a.rotations, c.rotations)
    g = np.random.default_rng(5)
    assert np.array_equal(synthesize_gait(STYLES["relaxed"], duration_s=1.0, seed=np.random.default_rng(5)).rotations,
                          synthesize_gait(STYLES["relaxed"], duration_s=1.0, seed=g).rotations)


def test_frames_fps_and_walking_speed(neutral):
    assert neutral.n_frames == 600 and neutral.fps == 120.0
    travel_m = (neutral.root_positions[-1, 2] - neutral.root_positions[0, 2]) * UNIT_M
    assert travel_m / ((neutral.n_frames - 1) / neutral.fps) == pytest.approx(1.3, rel=1e-6)
    assert not detect_tpose_frame(neutral.skeleton, neutral.rotations, neutral.root_positions)


def test_bvh_round_trip_and_detected_as_cmu_mb(neutral, tmp_path):
    path = write_bvh(neutral, tmp_path / "walk.bvh")
    back = read_bvh(path)
    assert back.n_frames == neutral.n_frames and back.fps == 120.0 and not back.meta["tpose_detected"]
    assert np.abs(back.root_positions - neutral.root_positions).max() < 1e-5
    assert np.degrees(rot.angle_between(back.rotations, neutral.rotations)).max() < 1e-3
    assert detect_map(back.skeleton).name == "cmu_mb"


def test_two_bone_ik_puts_the_ankle_on_target():
    rng = np.random.default_rng(0)
    hip = rng.normal(0, 0.2, (200, 3))
    direction = rng.normal(0, 1, (200, 3)) * [0.4, 0.2, 0.4] + [0, -1, 0]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    ankle = hip + direction * rng.uniform(0.3, 0.8, (200, 1))
    pole = np.tile([0.0, 0.0, 1.0], (200, 1))
    thigh, flexion = two_bone_ik(hip, ankle, pole, 0.41, 0.41)
    knee = hip + rot.rotate(thigh, np.tile([0.0, -0.41, 0.0], (200, 1)))
    shin = rot.mul(thigh, rot.from_axis_angle(np.array([1.0, 0, 0]), flexion))
    reached = knee + rot.rotate(shin, np.tile([0.0, -0.41, 0.0], (200, 1)))
    assert np.abs(reached - ankle).max() < 1e-9
    assert np.all(flexion >= 0)
    e = (ankle - hip) / np.linalg.norm(ankle - hip, axis=1, keepdims=True)
    off_line = (knee - hip) - np.sum((knee - hip) * e, axis=1, keepdims=True) * e
    assert np.all(np.sum(off_line * pole, axis=1) > 0)   # the knee bends towards the pole


@pytest.mark.parametrize("name", list(STYLES))
def test_feet_alternate_stay_planted_and_stay_above_the_floor(name):
    motion = synthesize_gait(STYLES[name], duration_s=5.0, seed=3)
    fk = world_fk(motion)
    contacts = detect_contacts(foot_points_m(fk.positions_m, fk.found, motion.fps), motion.fps)
    left, right = contacts.stance["left"], contacts.stance["right"]
    assert np.mean(left | right) > 0.93           # a walk: (almost) always a foot on the ground
    assert np.mean(left & right) > 0.01           # with double support
    starts = sorted([(a, "L") for a, _ in contacts.stances("left")] + [(a, "R") for a, _ in contacts.stances("right")])
    sides = [s for _, s in starts]
    assert all(x != y for x, y in zip(sides, sides[1:])), sides   # strikes alternate L R L R
    report = foot_slide(motion)
    assert report.n_stances >= 4
    assert report.mean_slide_m < 0.02 and report.max_slide_m < 0.03
    tips = end_site_positions(motion.skeleton, *motion.fk())
    for j in ("LeftToeBase", "RightToeBase"):
        z = fk.positions_m[:, motion.skeleton.index(j), 2]
        assert z.min() == pytest.approx(0.02, abs=0.003)      # ball joint 2 cm above the sole
        assert tips[motion.skeleton.index(j)][:, 1].min() * UNIT_M > 0.015


def test_random_styles_are_valid_and_walk():
    rng = np.random.default_rng(42)
    for _ in range(4):
        style = random_style(rng)
        report = foot_slide(synthesize_gait(style, duration_s=4.0, seed=rng))
        assert report.mean_slide_m < 0.02


def test_bad_style_names_the_field():
    with pytest.raises(FVAError, match="stride_m"):
        synthesize_gait(replace(GaitStyle(), stride_m=3.0), duration_s=1.0, seed=0)
    with pytest.raises(FVAError, match="head_pitch_deg"):
        synthesize_gait(replace(GaitStyle(), head_pitch_deg=float("nan")), duration_s=1.0, seed=0)


def test_cli_writes_gaits_and_manifest(tmp_path):
    from fva_blender.cli import main

    res = CliRunner().invoke(main, ["mocap", "synth", "--count", "2", "--seed", "3", "--duration-s", "1.5",
                                    "--out-dir", str(tmp_path)])
    assert res.exit_code == 0, res.output
    files = sorted(tmp_path.glob("*.bvh"))
    assert [f.name for f in files] == ["gait_000.bvh", "gait_001.bvh"]
    assert read_bvh(files[0]).n_frames == 180
    manifest = json.loads((tmp_path / MANIFEST_NAME).read_text())
    assert [g["file"] for g in manifest["gaits"]] == ["gait_000.bvh", "gait_001.bvh"]
    res = CliRunner().invoke(main, ["mocap", "synth", "--style", "brisk", "--seed", "1", "--out-dir", str(tmp_path)])
    assert res.exit_code == 0 and (tmp_path / "brisk.bvh").is_file()
    assert len(json.loads((tmp_path / MANIFEST_NAME).read_text())["gaits"]) == 3
    res = CliRunner().invoke(main, ["mocap", "synth", "--style", "moonwalk", "--seed", "1", "--out-dir", str(tmp_path)])
    assert res.exit_code == 2 and "moonwalk" in res.output and "brisk" in res.output
    help_text = CliRunner().invoke(main, ["mocap", "synth", "--help"]).output
    assert all(name in help_text for name in STYLES)


def test_committed_library_is_what_the_readme_command_makes(tmp_path):
    files = {p.name for p in MOCAP.glob("*.bvh")}
    assert {"default_walk.bvh"} | {f"{n}.bvh" for n in STYLES} <= files
    default = read_bvh(MOCAP / "default_walk.bvh")
    assert default.duration_s == pytest.approx(6.0) and detect_map(default.skeleton).name == "cmu_mb"
    # Regenerate the main job's walk with the README's seed: byte for byte the committed file.
    from fva_blender.synth.library import write_jobs
    write_jobs([j for j in library_jobs() if j.stem == "default_walk"], LIBRARY_SEED, tmp_path)
    assert (tmp_path / "default_walk.bvh").read_bytes() == (MOCAP / "default_walk.bvh").read_bytes()
    readme = (MOCAP / "README.md").read_text()
    assert f"--seed {LIBRARY_SEED}" in readme


@pytest.mark.parametrize("name", ["brisk", "slumped", "bouncy"])
def test_no_joint_snaps_from_frame_to_frame(name):
    """At 120 fps no joint turns more than 8 degrees in a frame (960 deg/s; CMU 02_01 peaks at 8.4)."""
    motion = synthesize_gait(STYLES[name], duration_s=4.0, seed=9)
    step_deg = np.degrees(rot.angle_between(motion.rotations[1:], motion.rotations[:-1]))
    worst = np.unravel_index(np.argmax(step_deg), step_deg.shape)
    assert step_deg.max() < 8.0, (motion.skeleton.names[worst[1]], worst[0], step_deg.max())


def test_arms_swing_against_the_legs(neutral):
    """The left arm is forward while the right leg is forward, and vice versa."""
    fk = world_fk(neutral)
    p, found = fk.positions_m, fk.found
    forward = np.array([0.0, -1.0, 0.0])   # walking direction in world axes (BVH +Z)
    legs = (p[:, found["right_foot"]] - p[:, found["left_foot"]]) @ forward
    for side, sign in (("left", 1.0), ("right", -1.0)):
        arm = (p[:, found[f"{side}_forearm"]] - p[:, found[f"{side}_arm"]]) @ forward
        assert sign * np.corrcoef(arm, legs)[0, 1] > 0.8
