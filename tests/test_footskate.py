"""Footskate cleanup (retarget/footskate.py, legik.py, soles.py): analytic cases, then real CMU walks.

The real-data checks run the numpy pipeline on the built-in character A (its soles measured from
the definition, as the renderer does); tests/blender/test_feet.py measures the skinned mesh.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fva_blender.friendliness.estimate import estimate_friendliness
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget import footskate as fs
from fva_blender.retarget import footskate_contacts as fc
from fva_blender.retarget import footskate_legs as fl
from fva_blender.retarget import footskate_targets as ft
from fva_blender.retarget import legik
from fva_blender.retarget.features import gait_features
from fva_blender.retarget.soles import sole_from_joints, sole_from_vertices
from fva_blender.retarget.solve import load_rig_skeleton, retarget
from conftest import CMU_DIR, cmu_files

WALKS = [f for f in cmu_files() if "05_20" not in f.stem]      # 05_20 is a dance
WALK_PARAMS = [pytest.param(f, id=f.stem) for f in WALKS] or [
    pytest.param(None, marks=pytest.mark.skip(reason=f"no fixtures at {CMU_DIR}"))]


# ----------------------------------------------------------------------------- analytic


def test_hysteresis_enters_on_strict_and_leaves_on_loose():
    enter = np.array([0, 0, 1, 0, 0, 0, 0, 1, 0], bool)
    stay = np.array([1, 1, 1, 1, 1, 0, 1, 1, 1], bool)
    # frames 0-1 are loose only (never entered), 2-4 on until stay fails at 5, 7-8 on again
    assert fc.hysteresis(enter, stay).tolist() == [0, 0, 1, 1, 1, 0, 0, 1, 1]


def test_two_bone_ik_reaches_target_with_knee_in_pole_plane():
    hip = np.array([[0.0, 0.0, 1.0]])
    target = np.array([[0.0, -0.2, 0.2]])
    knee, ankle = legik.solve_two_bone(hip, target, np.array([[0.0, -1.0, 0.0]]), 0.45, 0.42)
    np.testing.assert_allclose(ankle, target, atol=1e-12)
    assert np.linalg.norm(knee - hip) == pytest.approx(0.45)
    assert np.linalg.norm(ankle - knee) == pytest.approx(0.42)
    assert abs(knee[0, 0]) < 1e-12 and knee[0, 1] < -0.2     # in the x = 0 plane, bent forward


def test_two_bone_ik_never_straightens_past_the_minimum_flexion():
    hip = np.zeros((1, 3))
    target = np.array([[0.0, 0.0, -2.0]])                    # far out of reach
    knee, ankle = legik.solve_two_bone(hip, target, np.array([[0.0, -1.0, 0.0]]), 0.5, 0.5)
    assert legik.knee_angle_deg(hip, knee, ankle)[0] == pytest.approx(legik.MIN_KNEE_DEG)
    assert np.linalg.norm(ankle) == pytest.approx(legik.max_reach(0.5, 0.5))
    assert ankle[0, 2] < 0 and abs(ankle[0, 0]) < 1e-12      # as close as it gets, straight below


def test_hips_drop_brings_target_within_reach():
    hip = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    target = np.array([[0.0, 0.6, 0.0], [0.0, 0.0, 0.5]])
    drop = legik.hips_drop_m(hip, target, 0.8)
    assert drop[0] == pytest.approx(1.0 - np.sqrt(0.8 ** 2 - 0.6 ** 2))   # 3-4-5: 0.2 m down
    assert drop[1] == 0.0


def test_ramps_blend_in_and_out_smoothly():
    w, first = ft._ownership([(10, 20)], 30, 3)
    assert np.all(w[10:20] == 1.0) and np.all(w[:7] == 0.0) and np.all(w[23:] == 0.0)
    assert np.all(np.diff(w[6:11]) > 0) and np.all(np.diff(w[19:24]) < 0)
    assert set(first[7:23]) == {10}


def test_stance_of_a_foot_that_stops_on_the_floor():
    fps, n = 30.0, 60
    x = np.where(np.arange(n) < 20, np.arange(n) * 0.05, 1.0)              # walks 1.5 m/s, then stands
    x = np.where(np.arange(n) >= 45, 1.0 + (np.arange(n) - 45) * 0.05, x)  # and leaves
    z = np.where((np.arange(n) >= 20) & (np.arange(n) < 45), 0.0, 0.15)
    pts = np.stack([x, np.zeros(n), z], axis=1)[:, None].repeat(2, axis=1)
    heights = {s: np.c_[z, z] for s in ("left", "right")}
    contacts = fc.detect_contacts(heights, {"left": pts, "right": pts}, fps, 0.9)
    (a, b), = contacts.stances("left")
    assert abs(a - 20) <= 2 and abs(b - 45) <= 2


def test_sole_from_vertices_of_a_box_foot():
    sk, rig_map = load_rig_skeleton("model_a")
    found = rig_map.resolve(sk)
    rest_pos, _ = sk.rest_world()
    boxes = {}
    for side in ("left", "right"):
        ankle, toe = rest_pos[found[f"{side}_foot"]], rest_pos[found[f"{side}_toe"]]
        boxes[f"{side}_foot"] = ankle + np.array([[dx, dy, dz] for dx in (-0.04, 0.04) for dy in (0.05, -0.1)
                                                  for dz in (-ankle[2], 0.0)])
        boxes[f"{side}_toe"] = toe + np.array([[dx, dy, dz] for dx in (-0.04, 0.04) for dy in (0.0, -0.08)
                                               for dz in (-toe[2], 0.01)])
    verts = np.concatenate(list(boxes.values()))
    weights = {sk.names[found[bone]]: (np.arange(len(verts)) // 8 == k).astype(float)
               for k, bone in enumerate(boxes)}
    sole = sole_from_vertices(sk, found, verts, weights)
    depth = sole.heights_m()["left"]
    assert depth["ankle"] == pytest.approx(rest_pos[found["left_foot"], 2])
    assert depth["toe"] == pytest.approx(rest_pos[found["left_toe"], 2])
    assert sole_from_joints(sk, found).heights_m()["left"]["ankle"] == pytest.approx(depth["ankle"])


def test_off_is_the_plain_retarget_and_bad_mode_is_refused(cmu_dir):
    sk, rig_map = load_rig_skeleton("model_a")
    src = read_bvh(cmu_dir / "02_01_mb.bvh")
    plain = retarget(src, sk, target_map=rig_map, fps=30)
    off = retarget(src, sk, target_map=rig_map, fps=30, feet="off")
    np.testing.assert_array_equal(off.rotations, plain.rotations)
    np.testing.assert_array_equal(off.root_positions, plain.root_positions)
    with pytest.raises(Exception, match="unknown feet mode 'skate'"):
        retarget(src, sk, target_map=rig_map, fps=30, feet="skate")


# ----------------------------------------------------------------------------- real walks


@pytest.fixture(scope="module")
def model_a():
    from fva_blender.blender.soles import definition_sole

    sk, rig_map = load_rig_skeleton("model_a")
    found = rig_map.resolve(sk)
    return sk, rig_map, found, definition_sole("default", sk, found)


def _soles_and_knees(motion, found, sole):
    """Lowest sole point (F,), per stance the slip of the pivot (m), the smallest knee angle."""
    pos, q = motion.fk()
    legs = fl._legs(motion.skeleton, found, sole)
    lowest, slips, knees = [], [], []
    for side, g in legs.items():
        z = fl._sole_z(g, q[:, g.foot], q[:, g.toe])
        k = np.argmin(z, axis=1)
        lowest.append(pos[:, g.foot, 2] + z[np.arange(len(k)), k])
        knees.append(legik.knee_angle_deg(pos[:, g.upleg], pos[:, g.leg], pos[:, g.foot]))
        for a, b in motion.meta["feet"]["contacts"][side]:
            f = np.arange(a + 1, b)      # step f-1 -> f turns about the lowest point of frame f-1 or f
            moves = []
            for p in (k[f - 1], k[f]):
                before = pos[f - 1, g.foot] + ft._candidate_offsets(g, q[:, g.foot], q[:, g.toe], f - 1, p)
                after = pos[f, g.foot] + ft._candidate_offsets(g, q[:, g.foot], q[:, g.toe], f, p)
                moves.append(np.linalg.norm((after - before)[:, :2], axis=1))
            slips.append(np.minimum(*moves).sum())
    return np.min(lowest, axis=0), slips, min(k.min() for k in knees)


@pytest.mark.parametrize("path", WALK_PARAMS)
def test_lock_puts_soles_on_the_floor_and_keeps_them_still(path, model_a):
    sk, rig_map, found, sole = model_a
    src = read_bvh(path)
    off = retarget(src, sk, target_map=rig_map, fps=30)
    lock = retarget(src, sk, target_map=rig_map, fps=30, feet="lock", sole=sole)
    lowest, slips, knee_min = _soles_and_knees(lock, found, sole)
    assert np.mean(np.abs(lowest) <= 0.015) >= 0.95 and lowest.min() >= -0.02
    assert knee_min >= 2.0
    assert len(slips) >= 2 and np.mean(slips) <= 0.002      # the foot rolls on its sole without slipping
    _, slips_off, _ = _soles_and_knees(replace(off, meta=lock.meta), found, sole)
    assert np.mean(slips_off) > 0.02                         # ... where the source skated
    # every joint outside the legs keeps its world rotation
    q_off, q_lock = off.fk()[1], lock.fk()[1]
    legs = {j for side in ("left", "right") for p in ("upleg", "leg", "foot", "toe") for j in [found[f"{side}_{p}"]]}
    others = [j for j in range(sk.n_joints) if j not in legs and not set(_ancestors(sk, j)) & legs]
    np.testing.assert_array_equal(q_off[:, others], q_lock[:, others])


def _ancestors(sk, j):
    out = []
    while sk.parents[j] >= 0:
        j = int(sk.parents[j])
        out.append(j)
    return out


@pytest.mark.parametrize("path", WALK_PARAMS)
def test_gait_features_and_estimate_unchanged_by_lock(path, model_a):
    sk, rig_map, _, sole = model_a
    src = read_bvh(path)
    feats = [gait_features(retarget(src, sk, target_map=rig_map, fps=30, feet=mode, sole=sole))
             for mode in ("off", "lock")]
    for key in ("cadence_steps_s", "stride_norm", "arm_swing_deg", "head_pitch_deg", "torso_lean_deg"):
        a, b = feats[0][key], feats[1][key]
        assert abs(b - a) <= 0.03 * abs(a) + 1e-9, key
    assert abs(estimate_friendliness(feats[0])[0] - estimate_friendliness(feats[1])[0]) <= 0.002


def test_nothing_pops_at_contact_changes(model_a, cmu_dir):
    sk, rig_map, found, sole = model_a
    src = read_bvh(cmu_dir / "07_01_daz.bvh")
    speeds = []
    for mode in ("off", "lock"):
        pos = retarget(src, sk, target_map=rig_map, fps=30, feet=mode, sole=sole).fk()[0]
        ankles = pos[:, [found["left_foot"], found["right_foot"]]]
        speeds.append(np.linalg.norm(np.diff(ankles, axis=0), axis=-1).max())
    assert speeds[1] <= 1.5 * speeds[0]


def test_cli_feet_option(cmu_dir, tmp_path):
    from click.testing import CliRunner

    from fva_blender.cli import main

    def run(*args):
        return CliRunner().invoke(main, [str(a) for a in args])

    outs = {}
    for mode in ("off", "lock"):
        outs[mode] = tmp_path / f"{mode}.bvh"
        r = run("mocap", "retarget", cmu_dir / "02_01_mb.bvh", "--fps", "30", "--feet", mode, "-o", outs[mode])
        assert r.exit_code == 0, r.output
    off, lock = (read_bvh(outs[m]).fk()[0] for m in ("off", "lock"))
    assert off.shape == lock.shape and not np.allclose(off, lock)
    r = run("mocap", "retarget", cmu_dir / "02_01_mb.bvh", "--feet", "skate", "-o", tmp_path / "x.bvh")
    assert r.exit_code == 2 and "skate" in r.output and not (tmp_path / "x.bvh").exists()


def test_floor_mode_keeps_the_path_and_in_place_does_not_pin(model_a, cmu_dir):
    sk, rig_map, found, sole = model_a
    src = read_bvh(cmu_dir / "02_01_mb.bvh")
    ankles = [found["left_foot"], found["right_foot"]]
    off, floor = (retarget(src, sk, target_map=rig_map, fps=30, feet=m, sole=sole) for m in ("off", "floor"))
    lowest, _, _ = _soles_and_knees(floor, found, sole)
    assert np.mean(np.abs(lowest) <= 0.015) >= 0.95
    xy_off, xy_floor = off.fk()[0][:, ankles, :2], floor.fk()[0][:, ankles, :2]
    assert np.abs(xy_floor - xy_off).max() < 0.02          # only heights change (IK keeps the knee's plane)
    treadmill = retarget(src, sk, target_map=rig_map, fps=30, feet="lock", sole=sole, in_place=True)
    assert treadmill.meta["feet"]["mode"] == "floor"


def test_report_cut_to_the_rendered_frames():
    report = {"mode": "lock", "contacts": {"left": [[0, 10], [20, 40]], "right": [[8, 25], [35, 50]]}}
    cut = fs.report_for_frames(report, 30)
    assert cut["contacts"] == {"left": [[0, 10], [20, 30]], "right": [[8, 25]]}
    assert fs.report_for_frames({"mode": "off"}, 30) == {"mode": "off"}
