"""Automatic rig maps (retarget/automap.py): conventions the project has no map for.

The test BVHs are written here from a CMU fixture (tests/bvh_families.py): Bandai-Namco style
(extra root, six channels everywhere, in-chain twist joints, metres), CMU 3ds Max-friendly (Z-up
facing +Y, inches), Reallusion CC (100+ joints: twist, share, face, tongue, eye, finger and toe
bones, cm) and MotionBuilder HumanIK (Character1_ prefix, roll and RIGMESH helpers, non-zero
root offset, mm); all with rotation orders mixed per joint.
"""
import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from bvh_families import FAMILIES, write_family
from conftest import REPO, TEST_DATA
from fva_blender.cli import main
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget import detect, maps
from fva_blender.retarget.automap import helper_kind, infer_map, name_tokens, side_of
from fva_blender.retarget.inspect import motion_info
from fva_blender.retarget.quality import segment_offsets_deg
from fva_blender.retarget.solve import load_rig_skeleton, retarget

LIMBS = [("left_arm", "left_forearm"), ("left_forearm", "left_hand"), ("right_arm", "right_forearm"),
         ("right_forearm", "right_hand"), ("left_upleg", "left_leg"), ("left_leg", "left_foot"),
         ("right_upleg", "right_leg"), ("right_leg", "right_foot"), ("left_foot", "left_toe"),
         ("right_foot", "right_toe"), ("spine", "neck"), ("neck", "head")]


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def cmu_mb(cmu_dir):
    return cmu_dir / "02_01_mb.bvh"


def limb_errors_deg(src, family, out, target_map):
    """(F, L) angle between each limb in the source (its own FK, known axes) and in the output."""
    names = src.skeleton.names
    sp = src.fk()[0] @ family.file_to_world.T
    tp = out.fk()[0]
    tf = target_map.resolve(out.skeleton)
    errs = []
    for a, b in LIMBS:
        u = sp[:, names.index(family.truth[b])] - sp[:, names.index(family.truth[a])]
        v = tp[:, tf[b]] - tp[:, tf[a]]
        cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        errs.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.stack(errs, axis=1)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_family_is_mapped_retargeted_and_measured(name, cmu_mb, tmp_path):
    fam = write_family(name, cmu_mb, tmp_path)
    src = read_bvh(fam.path)
    assert _fitting_maps(src) == []        # no map under rigs/ fits: the inferred one is used
    inf = infer_map(src.skeleton)
    assert {c: inf.roles.get(c) for c in fam.truth} == fam.truth
    assert detect.detect_map(src.skeleton) is inf.rig_map
    target, tmap = load_rig_skeleton("mixamo")
    out = retarget(src, target, target_map=tmap)
    err = limb_errors_deg(src, fam, out, tmap)
    assert np.percentile(err[:, :4], 99) <= 1.0, err.max(axis=0)       # arms: the source's directions
    # Legs and feet: off by their rest difference (rest-framed, docs/legs_rest.md), in every frame.
    offsets = segment_offsets_deg(src, inf.rig_map, target, tmap)
    legs = np.array([offsets[a] for a, _ in LIMBS[4:10]])
    assert np.percentile(np.abs(err[:, 4:10] - legs), 99) <= 1.0, (err.max(axis=0), legs)
    # Height within 3% of the original's, in metres, whatever the file's unit.
    original = motion_info(read_bvh(cmu_mb))["figure_height_m"]
    info = motion_info(src)
    assert info["convention"] == "inferred" and inf.unit_scale_m == fam.unit_m
    assert abs(info["figure_height_m"] / original - 1) < 0.03
    assert "End Site" in info["figure_height_method"]


def _fitting_maps(src):
    fits = []
    for m in maps.available_maps():
        try:
            m.resolve(src.skeleton)
            fits.append(m.name)
        except RigError:
            pass
    return fits


def test_cc_family_has_100_joints_and_helpers_stay_unmapped(cmu_mb, tmp_path):
    src = read_bvh(write_family("cc", cmu_mb, tmp_path).path)
    assert src.skeleton.n_joints >= 100
    inf = infer_map(src.skeleton)
    mapped = set(inf.roles.values())
    for n in src.skeleton.names:
        if any(w in n for w in ("Twist0", "ShareBone", "Tongue", "Eye", "Teeth", "Index", "Pinky", "Breast")):
            assert n not in mapped or n.startswith("CC_Base_NeckTwist"), n
    assert "CC_Base_L_UpperarmTwist02" in inf.helpers and "CC_Base_Tongue03" in inf.helpers
    assert inf.zero_length == ("CC_Base_Pelvis",)       # at the hip joints' place: a zero-length link
    assert any("NeckTwist" in g for g in inf.guesses)     # where it had to guess, it says so
    # End Sites of body joints win over helper chains: toes and head point to their own tips.
    assert inf.tips["left_toe"] == inf.tips["right_toe"] == inf.tips["head"] == "end"


def test_info_names_a_convention_for_every_family(cmu_mb, tmp_path):
    paths = [write_family(n, cmu_mb, tmp_path).path for n in FAMILIES]
    r = run("mocap", "info", *paths, "--json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [x["convention"] for x in rows] == ["inferred"] * len(FAMILIES)
    assert all(1.3 < x["figure_height_m"] < 1.7 for x in rows)
    r = run("mocap", "info", paths[0])
    assert "convention  inferred" in r.output and "head top (End Site)" in r.output


def test_written_map_under_rigs_gives_byte_identical_output(cmu_mb, tmp_path, monkeypatch):
    rigs = tmp_path / "rigs"
    rigs.mkdir()
    for p in (REPO / "rigs").glob("*.toml"):
        shutil.copy(p, rigs / p.name)
    for name in FAMILIES:
        src = write_family(name, cmu_mb, tmp_path).path
        auto = tmp_path / f"{name}_auto.bvh"
        assert run("mocap", "retarget", src, "--fps", 30, "-o", auto).exit_code == 0
        r = run("mocap", "map", src, "-o", rigs / f"my_{name}.toml")
        assert r.exit_code == 0, r.output
        monkeypatch.setattr(maps, "RIGS_DIR", rigs)
        assert detect.detect_map(read_bvh(src).skeleton).name == f"my_{name}"
        fixed = tmp_path / f"{name}_map.bvh"
        assert run("mocap", "retarget", src, "--fps", 30, "-o", fixed).exit_code == 0
        assert fixed.read_bytes() == auto.read_bytes()
        monkeypatch.undo()


def test_map_prints_an_editable_toml(cmu_mb, tmp_path):
    import tomllib
    src = write_family("bandai", cmu_mb, tmp_path).path
    r = run("mocap", "map", src)
    assert r.exit_code == 0, r.output
    data = tomllib.loads(r.output)
    assert data["joints"]["left_arm"] == "UpperArm_L" and data["joints"]["hips"] == "Hips"
    assert data["rig"]["up"] == "+y" and data["rig"]["forward"] == "+z" and data["rig"]["unit_scale_m"] == 1.0
    assert "UpperArmTwist_L" in r.output          # listed as a helper, unmapped
    assert "UpperArmTwist_L" not in data["joints"].values()


def test_ambiguous_skeleton_is_one_clear_error(tmp_path):
    r = run("mocap", "map", TEST_DATA / "tiny3.bvh")
    assert r.exit_code == 2 and "automatic mapping failed" in r.output and "Traceback" not in r.output
    assert "Knee" in r.output or "Ankle" in r.output      # names what it found


def test_sides_without_names_come_from_geometry(cmu_mb, tmp_path):
    """Strip every side token: the feet say which way the figure faces, so left is still left."""
    m = read_bvh(cmu_mb)
    sk = m.skeleton
    names = [n.replace("Left", "A").replace("Right", "B").replace("LHip", "AHip").replace("RHip", "BHip")
             .replace("LThumb", "AThumb").replace("RThumb", "BThumb") for n in sk.names]
    anon = Skeleton(names=names, parents=sk.parents, offsets=sk.offsets, end_sites=sk.end_sites)
    inf = infer_map(anon)
    assert inf.roles["left_arm"] == "AArm" and inf.roles["right_upleg"] == "BUpLeg"
    assert any("rest geometry" in g for g in inf.guesses)


def test_mirrored_names_are_followed_and_reported(cmu_mb):
    sk = read_bvh(cmu_mb).skeleton
    swap = {"Left": "Right", "Right": "Left", "LHip": "RHip", "RHip": "LHip", "LThumb": "RThumb", "RThumb": "LThumb"}
    import re
    names = [re.sub("|".join(swap), lambda mt: swap[mt.group(0)], n) for n in sk.names]
    inf = infer_map(Skeleton(names=names, parents=sk.parents, offsets=sk.offsets, end_sites=sk.end_sites))
    assert inf.roles["left_arm"] == "LeftArm"
    assert any("followed the names" in g for g in inf.guesses)


@pytest.mark.parametrize("name, side, kind", [
    ("UpperArm_L", "L", None), ("CC_Base_R_Upperarm", "R", None), ("Character1_LeftArm", "L", None),
    ("thigh.L", "L", None), ("hand_r", "R", None), ("lShldr", "L", None), ("RIGHTFOOT", "R", None),
    ("mixamorig:LeftHandIndex1", "L", "finger"), ("Character1_LeftArm_RIGMESH", "L", "helper"),
    ("CC_Base_L_ForearmTwist01", "L", "helper"), ("LeftArmRoll", "L", "helper"), ("CC_Base_Tongue02", None, "face"),
    ("CC_Base_JawRoot", None, "face"), ("Hips", None, None), ("lowerback", None, None), ("Chest2", None, None),
])
def test_name_tokens(name, side, kind):
    toks = name_tokens(name)
    assert side_of(toks) == side and helper_kind(toks) == kind, toks


def test_inference_is_cached_per_hierarchy(cmu_mb):
    a = read_bvh(cmu_mb).skeleton
    b = read_bvh(cmu_mb).skeleton
    assert a is not b and infer_map(a) is infer_map(b)


@pytest.mark.parametrize("unit_m", [1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45])
@pytest.mark.parametrize("name", ["bandai", "max"])
def test_unit_is_inferred_from_proportions(name, unit_m, cmu_mb, tmp_path):
    fam = write_family(name, cmu_mb, tmp_path, unit_m=unit_m)
    src = read_bvh(fam.path)
    info = motion_info(src)
    assert info["unit_scale_m"] == pytest.approx(unit_m, rel=1e-12)
    original = motion_info(read_bvh(cmu_mb))["figure_height_m"]
    assert abs(info["figure_height_m"] / original - 1) < 0.03


def test_every_fixture_has_a_height_and_one_unit_per_convention(cmu_dir):
    units = {}
    for f in sorted(cmu_dir.glob("*.bvh")):
        info = motion_info(read_bvh(f))
        assert 1.3 < info["figure_height_m"] < 1.9, (f.name, info["figure_height_m"])
        assert info["figure_height_method"].startswith("floor to")
        units.setdefault(info["convention"], set()).add(info["unit_scale_m"])
    assert units == {"cmu_mb": {0.056444}, "cmu_daz": {0.01}}, units     # the maps' own units


def test_arms_down_rest_pose_maps_the_same(cmu_mb):
    """Rest pose with the arms hanging (not a T-pose): the same roles as the cmu_mb map."""
    from fva_blender.core import rotations as rot
    sk = read_bvh(cmu_mb).skeleton
    offsets = sk.offsets.copy()
    for side, sign in (("Left", -1.0), ("Right", 1.0)):
        q = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(80.0) * sign)
        arm = [j for j, n in enumerate(sk.names) if n.startswith(side) and any(
            w in n for w in ("ForeArm", "Hand", "Finger"))] + [sk.names.index(f"{side[0]}Thumb")]
        offsets[arm] = rot.rotate(q, offsets[arm])
    down = Skeleton(names=sk.names, parents=sk.parents, offsets=offsets, end_sites=sk.end_sites)
    pos, _ = down.rest_world()
    assert pos[sk.names.index("LeftHand"), 1] < pos[sk.names.index("LeftArm"), 1] - 5    # hanging
    inf = infer_map(down)
    assert {c: n for c, n in inf.roles.items()} == maps.load_map("cmu_mb").joints


def test_arms_without_side_names_follow_the_legs(cmu_mb):
    """Only the legs say left/right (and no feet point forward): the arms' sides come from the legs'."""
    sk = read_bvh(cmu_mb).skeleton
    names = [n.replace("LeftShoulder", "ShA").replace("RightShoulder", "ShB").replace("LeftArm", "ArmA")
             .replace("RightArm", "ArmB").replace("LeftForeArm", "ForeArmA").replace("RightForeArm", "ForeArmB")
             .replace("LeftHand", "HandA").replace("RightHand", "HandB").replace("LeftFinger", "FingerA")
             .replace("RightFinger", "FingerB").replace("LThumb", "ThumbA").replace("RThumb", "ThumbB")
             for n in sk.names]
    ends = {j: v for j, v in sk.end_sites.items() if "Toe" not in sk.names[j]}   # no toe tips: no facing
    offsets = sk.offsets.copy()
    for j, n in enumerate(sk.names):
        if "ToeBase" in n:
            offsets[j] = [0.0, -0.5, 0.0]                 # toes straight down
    inf = infer_map(Skeleton(names=names, parents=sk.parents, offsets=offsets, end_sites=ends))
    assert inf.roles["left_arm"] == "ArmA" and inf.roles["right_hand"] == "HandB"
    assert inf.forward == "+z"
    assert any("arm names" in g for g in inf.guesses)


def test_gait_features_do_not_depend_on_the_convention(cmu_mb, tmp_path):
    """A Z-up, inch, 3ds Max-named copy of a walk has the same speed, cadence and angles."""
    from fva_blender.retarget.features import gait_features
    original = read_bvh(cmu_mb)
    copy = read_bvh(write_family("max", cmu_mb, tmp_path, frames=original.n_frames).path)
    a, b = gait_features(original), gait_features(copy)
    assert a.keys() == b.keys()
    for k in a:
        assert b[k] == pytest.approx(a[k], rel=1e-4, abs=1e-4), k


@pytest.mark.parametrize("fixture, known", [("02_01_mb.bvh", "cmu_mb"), ("02_02_daz.bvh", "cmu_daz"),
                                            ("xia_old_13_000.bvh", "cmu_mb")])
def test_inference_agrees_with_the_hand_written_maps(cmu_dir, fixture, known):
    inf = infer_map(read_bvh(cmu_dir / fixture).skeleton)
    assert inf.roles == maps.load_map(known).joints
    assert (inf.up, inf.forward) == ("+y", "+z") and not inf.guesses


def _proper_axis_rotations():
    """The 24 rotations that map coordinate axes onto signed coordinate axes."""
    import itertools
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


@pytest.mark.parametrize("k", range(24))
def test_any_axis_aligned_orientation_is_found(cmu_mb, k):
    """The CMU skeleton turned so that its up and facing are any signed axes: same roles, and the
    inferred file -> world rotation is the one that undoes the turn."""
    from fva_blender.core.motion import BVH_TO_WORLD
    from fva_blender.retarget.rest import file_to_world
    m = _proper_axis_rotations()[k]
    sk = read_bvh(cmu_mb).skeleton
    turned = Skeleton(names=sk.names, parents=sk.parents, offsets=sk.offsets @ m.T,
                      end_sites={j: m @ v for j, v in sk.end_sites.items()})
    inf = infer_map(turned)
    assert inf.roles == maps.load_map("cmu_mb").joints
    assert np.allclose(file_to_world(inf.rig_map, {"up_axis": "y"}), BVH_TO_WORLD @ m.T)


def test_side_and_prefix_spellings(cmu_mb):
    """Left/right as prefix or suffix in any case and separator, under any namespace or prefix."""
    from hypothesis import given, settings, strategies as st

    sk = read_bvh(cmu_mb).skeleton
    truth = maps.load_map("cmu_mb").joints
    words = {"Left": ("Left", "L_", "l", "left_", "LEFT"), "Right": ("Right", "R_", "r", "right_", "RIGHT")}
    suffixes = {"Left": ("_L", ".L", "_l", "Left"), "Right": ("_R", ".R", "_r", "Right")}

    def respell(name, side_style, as_suffix, prefix):
        for side in ("Left", "Right"):
            if name.startswith(side):
                base = name[len(side):]
                name = base + suffixes[side][side_style % 4] if as_suffix else words[side][side_style % 5] + base
        return prefix + name

    @settings(max_examples=15, derandomize=True, deadline=None)
    @given(st.integers(0, 19), st.booleans(), st.sampled_from(["", "Character1_", "CC_Base_", "ns:", "Rig|"]))
    def check(style, as_suffix, prefix):
        names = [respell(n, style, as_suffix, prefix) for n in sk.names]
        inf = infer_map(Skeleton(names=names, parents=sk.parents, offsets=sk.offsets, end_sites=sk.end_sites))
        expected = {c: respell(n, style, as_suffix, prefix) for c, n in truth.items()}
        assert inf.roles == expected
        assert not any("rest geometry" in g or "followed the names" in g for g in inf.guesses), inf.guesses

    check()
