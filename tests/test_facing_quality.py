"""Rest orientation (facing from bones), identity-to-rest and the numpy side of the qa block."""
import math

import numpy as np
import pytest

from conftest import CMU_DIR
from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import skeleton_from_bones
from fva_blender.errors import RigError
from fva_blender.retarget import quality as qm
from fva_blender.retarget.facing import rest_axes, rest_turn, turn_degrees
from fva_blender.retarget.maps import load_map
from fva_blender.retarget.solve import load_rig_skeleton, retarget



def _turned(skeleton, m):
    """The skeleton with its whole rest pose turned by the 3x3 ``m`` about the origin."""
    pos, q = skeleton.rest_world()
    mats = m @ rot.to_matrix(q)
    ends = {j: v for j, v in skeleton.end_sites.items()}
    return skeleton_from_bones(skeleton.names, skeleton.parents, pos @ m.T, mats, ends)


def _rz(deg):
    return rot.to_matrix(rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(deg)))


@pytest.mark.parametrize("rig", ["model_a", "model_b"])
def test_t_pose_retargets_to_the_rest_pose(rig):
    sk, m = load_rig_skeleton(rig)
    err = qm.rest_pose_errors_deg(sk, m)
    assert len(err) == 22 and max(err.values()) < 0.1, err        # every mapped bone, legs and feet too
    assert m.uses_rest_frame("head") and m.uses_rest_frame("left_foot") and not m.uses_rest_frame("left_arm")


def test_the_feet_were_the_problem_with_direction_alignment():
    # Aligned to the canonical level foot, a foot whose ankle -> toe points down (28 deg on the
    # Mixamo skeleton) is turned toes-up by that much in the T-pose; its shin leans 1.3 deg.
    sk, m = load_rig_skeleton("mixamo")
    from dataclasses import replace
    legs = {f"{s}_{p}" for s in ("left", "right") for p in ("upleg", "leg", "foot", "toe")}
    old = qm.rest_pose_errors_deg(sk, replace(m, rest_frames=m.rest_frames - legs))
    assert old["left_foot"] == pytest.approx(28.4, abs=0.1) and old["left_leg"] == pytest.approx(1.27, abs=0.01)


def test_the_head_was_the_problem_with_direction_alignment():
    # Without the rest frames, a head whose top sits forward of its joint tilts back under the T-pose.
    sk, m = load_rig_skeleton("mixamo")
    pos, q = sk.rest_world()
    top = sk.index("mixamorig:HeadTop_End")
    pos = pos.copy()
    pos[top] += [0.0, -0.026, 0.0]      # Xbot-like: head -> head top leans 8 deg forward
    leaning = skeleton_from_bones(sk.names, sk.parents, pos, rot.to_matrix(q))
    from dataclasses import replace
    old = replace(m, rest_frames=frozenset(), tips=dict(m.tips, head="mixamorig:HeadTop_End"))
    assert qm.rest_pose_errors_deg(leaning, old)["head"] == pytest.approx(8.2, abs=0.2)
    assert qm.rest_pose_errors_deg(leaning, m)["head"] < 1e-6


@pytest.mark.parametrize("deg", [0.0, 90.0, 180.0, 270.0, 33.0, -120.0])
def test_facing_is_read_from_the_bones(deg):
    sk, m = load_rig_skeleton("mixamo")
    turned = _turned(sk, _rz(deg))
    turn = rest_turn(turned, m)
    assert np.allclose(turn @ _rz(deg), np.eye(3), atol=1e-9)
    assert turn_degrees(turn) == pytest.approx(abs((deg + 180) % 360 - 180), abs=1e-6)


def _a_pose(sk):
    """Arms lowered 45 degrees about each shoulder joint (an A-pose rest)."""
    pos, q = sk.rest_world()
    pos, mats = pos.copy(), rot.to_matrix(q)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        pivot = pos[sk.index(f"mixamorig:{side}Arm")]
        r = rot.to_matrix(rot.from_axis_angle(np.array([0.0, sign, 0.0]), math.radians(45)))
        for j, n in enumerate(sk.names):
            if any(k in n for k in (f"{side}Arm", f"{side}ForeArm", f"{side}Hand")):
                pos[j] = pivot + r @ (pos[j] - pivot)
                mats[j] = r @ mats[j]
    return skeleton_from_bones(sk.names, sk.parents, pos, mats)


def test_facing_of_a_character_lying_down_and_of_an_a_pose():
    sk, m = load_rig_skeleton("mixamo")
    rx = rot.to_matrix(rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), math.radians(90)))   # Y-up file
    assert np.allclose(rest_turn(_turned(sk, rx), m) @ rx, np.eye(3))
    a_pose = _a_pose(sk)
    hand = a_pose.rest_world()[0][a_pose.index("mixamorig:LeftHand")]
    assert hand[2] < 1.2                                   # the arms really hang down
    assert np.array_equal(rest_turn(a_pose, m), np.eye(3))
    assert np.allclose(rest_turn(_turned(a_pose, _rz(90)), m) @ _rz(90), np.eye(3))


def test_near_axis_facing_is_snapped_and_degenerate_rigs_are_refused():
    sk, m = load_rig_skeleton("mixamo")
    assert np.array_equal(rest_turn(_turned(sk, _rz(0.3)), m), np.eye(3))    # within 1 degree: exact
    pos, q = sk.rest_world()
    flat = pos.copy()
    flat[:, 0] = 0.0                                                          # no left/right at all
    with pytest.raises(RigError, match="left from right"):
        rest_axes(skeleton_from_bones(sk.names, sk.parents, flat, rot.to_matrix(q)), m)


def test_rest_frames_must_name_canonical_joints(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[rig]\nrest_frames = ["noggin"]\n[joints]\nhips = "Hips"\n')
    with pytest.raises(RigError, match="rest_frames"):
        load_map(p)


def test_head_pitch_and_roll():
    rest = rot.from_matrix(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]))    # any rest frame
    nod = rot.from_axis_angle(np.array([1.0, 0, 0]), math.radians(10.0))       # face goes down
    tilt = rot.from_axis_angle(np.array([0.0, -1.0, 0]), math.radians(5.0))    # left side up
    pitch, roll = qm.head_pitch_roll_deg(np.stack([rot.mul(nod, rest), rot.mul(tilt, rest)]), rest)
    assert pitch == pytest.approx([-10.0, 0.0], abs=1e-9) and roll == pytest.approx([0.0, 5.0], abs=1e-9)


def _walk_positions():
    if not CMU_DIR.is_dir():
        pytest.skip(f"no fixtures at {CMU_DIR}")
    from fva_blender.io.bvh import read_bvh
    sk, m = load_rig_skeleton("mixamo")
    motion = retarget(read_bvh(CMU_DIR / "02_01_mb.bvh"), sk, target_map=m, fps=30).slice(0, 40)
    pos, q = motion.fk()
    return sk, m.resolve(sk), pos, q


def test_left_stays_left_and_widths_on_a_walk_and_when_mirrored():
    sk, found, pos, q = _walk_positions()
    assert qm.left_stays_left(pos, q[:, found["hips"]], sk, found)["ok"]
    assert qm.width_ratios(pos, sk, found)["ok"]
    swapped = pos.copy()
    for a, b in qm.SIDE_PAIRS:
        swapped[:, [found[a], found[b]]] = pos[:, [found[b], found[a]]]
    assert qm.left_stays_left(swapped, q[:, found["hips"]], sk, found)["frames_failed"] == 40
    wide = pos.copy()
    wide[:, found["left_arm"]] += [0.2, 0.0, 0.0]
    assert not qm.width_ratios(wide, sk, found)["ok"]


def test_mesh_drift():
    rng = np.random.default_rng(0)
    bones = np.tile(np.eye(4), (3, 2, 1, 1))
    bones[1, 0, :3, 3] = [0.5, 0.0, 0.0]                  # bone 0 moves at sample 1
    local = rng.normal(size=(5, 3)) * 0.1
    owner = np.array([0, 0, 1, 1, 1])
    verts = np.stack([local + bones[s, owner, :3, 3] for s in range(3)])
    assert qm.mesh_drift_m(verts, bones, owner).max() < 1e-12
    verts[2, 3] += [0.0, 0.05, 0.0]                       # one vertex left 5 cm behind
    drift = qm.mesh_drift_m(verts, bones, owner)
    assert drift[3] == pytest.approx(0.05) and drift[:3].max() < 1e-12
