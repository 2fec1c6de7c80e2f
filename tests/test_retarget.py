"""Retargeting acceptance on every real fixture, plus invariances on hand-made targets."""
import numpy as np
import pytest

from conftest import TEST_DATA, cmu_params
from fva_blender.core import rotations as rot
from fva_blender.core.motion import BVH_TO_WORLD, change_basis
from fva_blender.core.skeleton import bone_matrix, skeleton_from_bones
from fva_blender.errors import RigError
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget.detect import detect_map
from fva_blender.retarget.maps import load_map, normalize_name
from fva_blender.retarget.quality import segment_offsets_deg
from fva_blender.retarget.solve import load_rig_skeleton, retarget, to_canonical

LIMBS = [("left_arm", "left_forearm"), ("left_forearm", "left_hand"), ("right_arm", "right_forearm"),
         ("right_forearm", "right_hand"), ("left_upleg", "left_leg"), ("left_leg", "left_foot"),
         ("right_upleg", "right_leg"), ("right_leg", "right_foot"), ("left_foot", "left_toe"),
         ("right_foot", "right_toe")]


ARMS = LIMBS[:4]


def limb_angles_deg(src, out, src_found, tgt_found, axes=BVH_TO_WORLD):
    """{(a, b): (F,) degrees between the a -> b segment in the source and in the output}."""
    sp = change_basis(src, axes).fk()[0]
    tp = out.fk()[0]
    angles = {}
    for a, b in LIMBS:
        if a in src_found and b in src_found:
            u = sp[:, src_found[b]] - sp[:, src_found[a]]
            v = tp[:, tgt_found[b]] - tp[:, tgt_found[a]]
            cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
            angles[(a, b)] = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return angles


def assert_limbs_follow(angles, offsets):
    """Arms point exactly where the source's do; the legs' segments (rest-framed on the target,
    docs/legs_rest.md) differ from the source's by their rest difference, the same in every frame."""
    for a, b in ARMS:
        assert offsets[a] == 0.0 and angles[(a, b)].max() < 1e-3, (a, angles[(a, b)].max())
    for (a, b), ang in angles.items():
        assert np.abs(ang - offsets[a]).max() < 1e-3, (a, offsets[a], ang.min(), ang.max())


def foot_heights(out, found):
    """Lowest foot/toe joint per frame, each relative to its own rest height (independent of solve)."""
    pos = out.fk()[0]
    rest = out.skeleton.rest_world()[0]
    idx = [found[c] for c in ("left_foot", "left_toe", "right_foot", "right_toe")]
    return (pos[:, idx, 2] - rest[idx, 2]).min(axis=1)


@pytest.mark.parametrize("path", cmu_params())
def test_acceptance_on_fixture(path):
    src = read_bvh(path)
    target, tmap = load_rig_skeleton("mixamo")
    out = retarget(src, target, target_map=tmap)
    sf = detect_map(src.skeleton).resolve(src.skeleton)
    tf = tmap.resolve(target)
    angles = limb_angles_deg(src, out, sf, tf)
    assert len(angles) >= 8
    offsets = segment_offsets_deg(src, detect_map(src.skeleton), target, tmap)
    assert_limbs_follow(angles, offsets)
    # The rest differences are small for thighs and shins (the shin's 1.3 deg lean); the feet's
    # ankle -> toe segments point 11-18 deg down in CMU, 28 deg on the Mixamo skeleton.
    assert max(offsets[c] for c in ("left_upleg", "left_leg", "right_upleg", "right_leg")) < 1.5, offsets
    assert np.all(np.isfinite(out.rotations)) and np.all(np.isfinite(out.root_positions))
    h = foot_heights(out, tf)
    assert abs(h.min()) < 0.01 and h.min() > -0.01
    assert np.all(np.sum(out.rotations[1:] * out.rotations[:-1], -1) >= 0)   # sign-continuous
    assert np.allclose(np.linalg.norm(out.rotations, axis=-1), 1.0)


def test_limbs_are_exact_when_both_rests_agree(cmu_dir):
    # A walk on the Mixamo skeleton, taken as the source for the same skeleton: every segment of
    # both sides uses the same rest, so every limb, legs and feet included, is copied exactly.
    target, tmap = load_rig_skeleton("mixamo")
    on_mixamo = retarget(read_bvh(cmu_dir / "02_01_mb.bvh"), target, target_map=tmap)
    again = retarget(on_mixamo, target, source_map=tmap, target_map=tmap)
    tf = tmap.resolve(target)
    offsets = segment_offsets_deg(on_mixamo, tmap, target, tmap)
    assert max(offsets.values()) == 0.0
    angles = limb_angles_deg(on_mixamo, again, tf, tf, axes=np.eye(3))
    assert len(angles) == len(LIMBS) and max(a.max() for a in angles.values()) < 1e-3
    # ... while onto the mixamo skeleton from CMU, the feet keep their orientation, not their
    # segment's direction: the Mixamo ankle -> toe points 13-15 deg further down than CMU's.
    cmu = read_bvh(cmu_dir / "02_01_mb.bvh")
    cmu_offsets = segment_offsets_deg(cmu, detect_map(cmu.skeleton), target, tmap)
    assert 10.0 < cmu_offsets["left_foot"] < 20.0 and cmu_offsets["left_arm"] == 0.0


def test_detects_conventions(cmu_dir):
    assert detect_map(read_bvh(cmu_dir / "02_01_mb.bvh").skeleton).name == "cmu_mb"
    assert detect_map(read_bvh(cmu_dir / "02_02_daz.bvh").skeleton).name == "cmu_daz"
    assert detect_map(read_bvh(cmu_dir / "xia_old_13_000.bvh").skeleton).name == "cmu_mb"


def test_missing_required_joints_are_listed():
    m = read_bvh(TEST_DATA / "tiny3.bvh")
    with pytest.raises(RigError, match=r"closest is .* lacks the required joints .*left_arm"):
        detect_map(m.skeleton)


def test_names_match_after_normalising():
    assert normalize_name("mixamorig:LeftUpLeg") == normalize_name("Beta:Left_Up_Leg") == "leftupleg"


def _rolled(target, seed):
    """The same skeleton with every bone's roll changed (rest frames differ, heads identical)."""
    rng = np.random.default_rng(seed)
    rest_pos, rest_q = target.rest_world()
    mats = []
    for j in range(target.n_joints):
        y = rot.rotate(rest_q[j], np.array([0, 1.0, 0]))
        hint = rng.normal(size=3)
        mats.append(bone_matrix(rest_pos[j], rest_pos[j] + y, hint))
    return skeleton_from_bones(target.names, target.parents, rest_pos, np.stack(mats), target.end_sites)


def test_rest_rolls_do_not_change_the_pose(cmu_dir):
    src = read_bvh(cmu_dir / "02_01_mb.bvh").slice(0, 60)
    target, tmap = load_rig_skeleton("mixamo")
    a = retarget(src, target, target_map=tmap).fk()[0]
    b = retarget(src, _rolled(target, 1), target_map=tmap).fk()[0]
    assert np.abs(a - b).max() < 1e-6


def test_in_place_and_leg_length_scaling(cmu_dir):
    src = read_bvh(cmu_dir / "02_01_mb.bvh")
    target, tmap = load_rig_skeleton("mixamo")
    walk = retarget(src, target, target_map=tmap)
    half_heads = target.rest_world()[0] * 0.5
    half = skeleton_from_bones(target.names, target.parents, half_heads,
                               np.stack([rot.to_matrix(q) for q in target.rest_world()[1]]),
                               {j: v * 0.5 for j, v in target.end_sites.items()})
    small = retarget(src, half, target_map=tmap)
    travel = np.linalg.norm(walk.root_positions[-1, :2] - walk.root_positions[0, :2])
    assert travel > 0.5   # a walk goes somewhere
    assert np.isclose(np.linalg.norm(small.root_positions[-1, :2] - small.root_positions[0, :2]), travel / 2)
    still = retarget(src, target, target_map=tmap, in_place=True)
    assert np.allclose(still.root_positions[:, :2], still.root_positions[0, :2])
    assert np.allclose(still.rotations, walk.rotations)


def test_fps_resampling_in_retarget(cmu_dir):
    src = read_bvh(cmu_dir / "02_01_mb.bvh")
    target, tmap = load_rig_skeleton("mixamo")
    out = retarget(src, target, target_map=tmap, fps=30)
    assert out.fps == 30 and out.n_frames == (src.n_frames - 1) // 4 + 1


def test_canonical_motion_is_a_t_pose_for_a_t_pose_source():
    """A skeleton with arms out, legs down and zero rotations maps to identity orientations."""
    target, tmap = load_rig_skeleton("mixamo")
    from fva_blender.core.motion import Motion
    F = 3
    m = Motion(target, rot.identity((F, target.n_joints)), np.tile(target.offsets[0], (F, 1)), 30.0)
    canon = to_canonical(m, tmap)
    dirs = canon.directions()
    from fva_blender.retarget.humanoid import CANONICAL_INDEX as I, CANONICAL_REST_DIR as D
    for c in ("left_arm", "right_forearm", "left_upleg", "spine"):
        assert np.allclose(dirs[:, I[c]], D[c], atol=1e-9)


def test_unknown_rig_name():
    with pytest.raises(RigError, match="no rig definition 'nope'"):
        load_map("nope")
