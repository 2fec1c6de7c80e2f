"""BVH whose zero pose is not a standing figure (issue 17, cases 1 and 2), on the real files.

``../shared/fixtures/other``: Bandai-Namco Research Motiondataset 2 (walk, wave with the right
hand) and Reallusion CC3 exported from iClone (the same capture as ``cmu/02_01_mb.bvh``). With every
rotation channel at zero, their skeletons lie in pieces (Bandai: every bone along +X; CC3: legs
along +Y from hips offset +Z); only posed frames show the figure (``retarget/posed.py``).

Time alignment of the iClone file with the CMU one (found from the data, not assumed): iClone frame
``k`` (60 fps) is CMU file frame ``2 + 2k`` (120 fps), i.e. frame ``1 + 2k`` of the CMU motion
after its calibration T-pose is dropped; the iClone file covers CMU file frames 2..342 of 0..343.
Searching CMU offsets -40..60 at stride 2 for the smallest median angle between the eight limb
segments of the two files' own FK: offset 2 gives 0.61 deg, offsets 1 and 3 give 1.04 deg, 0 gives
1.50 deg (``test_the_time_alignment_is_the_one_documented`` repeats the search).

The two files do not agree exactly, whatever the retargeting: iClone re-solved the capture on its
own, larger skeleton (thigh + shin 0.975 m against CMU's 0.84 m), and its legs differ from CMU's
by 2.2-3.0 deg at the 99th percentile (a constant 0.7-2.1 deg per leg segment; arms 0.6-1.1 deg).
So the retargets are compared with what the sources allow: arms within 2 deg (p99), legs within
the sources' own disagreement (+0.25 deg); each file's retarget follows its own FK exactly (up to
the target's constant rest offsets). Their heights differ as their skeletons do (1.47 against
1.80 m), so each height is checked against that file's figure as the posed frames show it.
"""
from __future__ import annotations

import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import REPO
from fva_blender.cli import main
from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, with_rest_frames
from fva_blender.core.skeleton import Skeleton, end_site_positions
from fva_blender.errors import RigError
from fva_blender.io.bvh import read_bvh, write_bvh
from fva_blender.retarget import detect, maps
from fva_blender.retarget.contacts import foot_slide
from fva_blender.retarget.detect import source_map
from fva_blender.retarget.features import gait_features
from fva_blender.retarget.inspect import motion_info
from fva_blender.retarget.quality import left_stays_left
from fva_blender.retarget.rest import file_to_world
from fva_blender.retarget.solve import load_rig_skeleton, retarget

BANDAI = ("bandai2_walk_normal_001.bvh", "bandai2_wave-right-hand_normal_001.bvh")
ICLONE = "iclone_ccbase_cmu_002_01.bvh"
POSED = BANDAI + (ICLONE,)
ARMS = [("left_arm", "left_forearm"), ("left_forearm", "left_hand"), ("right_arm", "right_forearm"),
        ("right_forearm", "right_hand")]
LEGS = [("left_upleg", "left_leg"), ("left_leg", "left_foot"), ("right_upleg", "right_leg"),
        ("right_leg", "right_foot")]
EXPECTED = {   # roles a reader checks by eye in the files
    BANDAI[0]: {"hips": "Hips", "left_upleg": "UpperLeg_L", "right_leg": "LowerLeg_R", "left_arm": "UpperArm_L",
                "right_hand": "Hand_R", "head": "Head", "left_toe": "Toes_L"},
    ICLONE: {"hips": "CC_Base_Hip", "left_upleg": "CC_Base_L_Thigh", "right_leg": "CC_Base_R_Calf",
             "left_arm": "CC_Base_L_Upperarm", "right_hand": "CC_Base_R_Hand", "head": "CC_Base_Head",
             "left_toe": "CC_Base_L_ToeBase"},
}


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def degrees(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def segments(pos: np.ndarray, found: dict[str, int], pairs) -> np.ndarray:
    """(F, S, 3) directions of the segments ``pairs`` (canonical joint pairs)."""
    return np.stack([pos[:, found[b]] - pos[:, found[a]] for a, b in pairs], axis=1)


@pytest.fixture(scope="module")
def mixamo():
    return load_rig_skeleton("mixamo")


@pytest.mark.parametrize("name", POSED)
def test_zero_pose_is_detected_and_the_rest_read_from_posed_frames(name, other_dir):
    m = read_bvh(other_dir / name)
    rebased, rig_map = source_map(m)
    assert rig_map.name == "inferred" and rig_map.posed_rest and rebased.meta["posed_rest"]
    note = rebased.meta["rest_pose"]
    assert note.startswith("rest pose is not a standing figure (") and f"posed frames 0..{m.n_frames - 1}" in note
    rig = rig_map.data["rig"]
    assert (rig["up"], rig["forward"], rig["unit_scale_m"]) == ("+y", "+z", 0.01)
    assert rig["rest_pose"] == "posed" and rig["rest_frames"][0] == "head"
    found = rig_map.resolve(m.skeleton)
    for c, joint in EXPECTED.get(name, EXPECTED[BANDAI[0]]).items():
        assert m.skeleton.names[found[c]] == joint, c
    # The new rest moves no joint on any frame (Bandai animates every joint's translation too).
    assert np.abs(rebased.fk()[0] - m.fk()[0]).max() < 1e-9
    # ... and it stands: legs below the hips, head above, along the file's +Y.
    rest = rebased.skeleton.rest_world()[0]
    assert rest[found["head"], 1] > rest[found["hips"], 1] > rest[found["left_foot"], 1] > rest[found["left_toe"], 1]


def test_the_zero_pose_of_every_cmu_file_is_kept(cmu_dir):
    for path in sorted(cmu_dir.glob("*.bvh")):
        m = read_bvh(path)
        same, rig_map = source_map(m)
        assert same is m and not rig_map.posed_rest, path.name
        assert "posed" not in motion_info(m)["rest_pose"]


def test_the_time_alignment_is_the_one_documented(cmu_dir, other_dir):
    cmu = read_bvh(cmu_dir / "02_01_mb.bvh", keep_tpose=True)
    ic, _ = source_map(read_bvh(other_dir / ICLONE))
    cf, imap = detect.detect_map(cmu.skeleton).resolve(cmu.skeleton), source_map(ic)[1]
    c_dirs = segments(cmu.fk()[0], cf, ARMS + LEGS)
    i_dirs = segments(ic.fk()[0], imap.resolve(ic.skeleton), ARMS + LEGS)
    medians = {}
    for offset in range(-40, 61):
        idx = offset + 2 * np.arange(ic.n_frames)
        ok = (idx >= 0) & (idx < cmu.n_frames)
        if ok.sum() > 100:
            medians[offset] = float(np.median(degrees(c_dirs[idx[ok]], i_dirs[ok])))
    best = min(medians, key=medians.get)
    assert best == 2 and medians[2] < 0.7 and min(medians[1], medians[3]) > 1.0, medians


def _aligned_dirs(cmu_dir, other_dir, mixamo, pairs):
    """Segment directions of both files retargeted onto the Mixamo skeleton (--feet off), and of
    their own FK, at the aligned frames (iClone k <-> CMU motion frame 1 + 2k)."""
    target, tmap = mixamo
    tf = tmap.resolve(target)
    out = {}
    for key, path in (("cmu", cmu_dir / "02_01_mb.bvh"), ("iclone", other_dir / ICLONE)):
        src = read_bvh(path)
        moved, smap = source_map(src)
        own = segments(moved.fk()[0] @ file_to_world(smap, moved.meta).T, smap.resolve(moved.skeleton), pairs)
        out[key] = segments(retarget(src, target, target_map=tmap, feet="off").fk()[0], tf, pairs), own
    frames = 1 + 2 * np.arange(out["iclone"][0].shape[0])
    assert frames[-1] < out["cmu"][0].shape[0]
    return {k: (ret[frames], own[frames]) if k == "cmu" else (ret, own) for k, (ret, own) in out.items()}


def test_iclone_limbs_follow_the_cmu_capture_on_the_mixamo_skeleton(cmu_dir, other_dir, mixamo):
    d = _aligned_dirs(cmu_dir, other_dir, mixamo, ARMS + LEGS)
    retargeted = np.percentile(degrees(d["cmu"][0], d["iclone"][0]), 99, axis=0)    # per segment
    sources = np.percentile(degrees(d["cmu"][1], d["iclone"][1]), 99, axis=0)
    arms, legs = slice(0, len(ARMS)), slice(len(ARMS), None)
    assert np.all(retargeted[arms] <= 2.0), retargeted
    assert np.all(retargeted[legs] <= sources[legs] + 0.25) and np.all(retargeted[legs] <= 3.1), (retargeted, sources)
    # Before: the zero pose gave "up -y", and every limb came out 164-176 deg off.
    assert np.median(degrees(d["cmu"][0], d["iclone"][0])) < 1.0


@pytest.mark.parametrize("name", POSED)
@pytest.mark.parametrize("rig", ["mixamo", "model_a"])
def test_each_file_retargets_onto_its_own_fk(name, rig, other_dir):
    """Every limb points where the file's own FK says (the shins keep the target's 1.27 deg rest lean)."""
    src = read_bvh(other_dir / name)
    moved, smap = source_map(src)
    target, tmap = load_rig_skeleton(rig)
    own = segments(moved.fk()[0] @ file_to_world(smap, moved.meta).T, smap.resolve(moved.skeleton), ARMS + LEGS)
    out = retarget(src, target, target_map=tmap, feet="off")
    p, q = out.fk()
    found = tmap.resolve(target)
    err = degrees(own, segments(p, found, ARMS + LEGS))
    assert np.percentile(err, 99) <= 1.3, np.percentile(err, 99, axis=0)
    head, hips = p[:, found["head"]], p[:, found["hips"]]
    upright = degrees(head - (p[:, found["left_foot"]] + p[:, found["right_foot"]]) / 2, np.array([0, 0, 1.0]))
    assert upright.max() < 20 and np.all(head[:, 2] > hips[:, 2])
    assert left_stays_left(p, q[:, found["hips"]], target, found)["ok"]


def test_the_right_hand_waves_above_the_head(other_dir, mixamo):
    target, tmap = mixamo
    out = retarget(read_bvh(other_dir / BANDAI[1]), target, target_map=tmap, feet="off")
    p = out.fk()[0]
    found = tmap.resolve(target)
    top = p[:, target.index("mixamorig:HeadTop_End")]
    right, left = p[:, found["right_hand"]], p[:, found["left_hand"]]
    assert (right[:, 2] > top[:, 2]).mean() > 0.5 and np.all(left[:, 2] < top[:, 2])


def _posed_extent_m(motion: Motion, scale: float) -> float:
    """Median over frames of the figure's vertical extent (every joint and End Site), metres."""
    pos, quat = motion.fk()
    pts = np.concatenate([pos] + [v[:, None] for v in end_site_positions(motion.skeleton, pos, quat).values()], 1)
    return float(np.median(np.ptp(pts[..., 1], axis=1))) * scale


def test_heights_are_read_from_the_standing_figure(cmu_dir, other_dir):
    """`mocap info` heights: before, 1.87 m for iClone (a lying figure measured along its chains)
    and 2.53 m for Bandai (the zero pose's extent, taken for inches)."""
    rows = {}
    for key, path in (("cmu", cmu_dir / "02_01_mb.bvh"), ("iclone", other_dir / ICLONE)):
        m = read_bvh(path)
        info = motion_info(m)
        rows[key] = (info["figure_height_m"], _posed_extent_m(m, info["unit_scale_m"]))
        # The CMU head End Site and the iClone eyes are the top points: within 3 % of the extent.
        assert abs(info["figure_height_m"] / rows[key][1] - 1) < 0.03, (key, rows[key])
    assert rows["cmu"][0] == pytest.approx(1.474, abs=0.005) and rows["iclone"][0] == pytest.approx(1.804, abs=0.01)
    # Same capture on two skeletons: the heights scale like the figures do, within 3 %.
    assert abs((rows["iclone"][0] / rows["cmu"][0]) / (rows["iclone"][1] / rows["cmu"][1]) - 1) < 0.03
    for name in BANDAI:      # no head top in the file (End Sites on their joints): crown estimated
        info = motion_info(read_bvh(other_dir / name))
        assert info["unit"] == "cm" and 1.4 < info["figure_height_m"] < 1.7, info
        assert "head top estimated" in info["figure_height_method"]


def test_walk_features_and_contacts_read_the_posed_files(other_dir):
    walk = read_bvh(other_dir / BANDAI[0])
    f = gait_features(walk)
    assert 0.7 < f["speed_m_s"] < 1.6 and 1.4 < f["cadence_steps_s"] < 2.4, f
    assert abs(f["torso_lean_deg"]) < 15 and abs(f["head_pitch_deg"]) < 10, f
    slide = foot_slide(walk)        # the capture's own feet: planted, and still while planted
    assert slide.n_stances >= 8 and slide.mean_slide_m < 0.05, slide


def test_the_same_capture_has_the_same_gait(cmu_dir, other_dir):
    """Gait features of the iClone file against CMU's (same capture, different skeleton). The head
    pitch is not compared: a posed-frame rest takes the actor's mean head carriage as level."""
    a, b = gait_features(read_bvh(cmu_dir / "02_01_mb.bvh")), gait_features(read_bvh(other_dir / ICLONE))
    assert b["cadence_steps_s"] == pytest.approx(a["cadence_steps_s"], rel=0.02)
    assert b["stride_norm"] == pytest.approx(a["stride_norm"], rel=0.05)
    assert abs(b["arm_swing_deg"] - a["arm_swing_deg"]) < 3 and abs(b["torso_lean_deg"] - a["torso_lean_deg"]) < 3


def test_map_and_info_say_what_they_used(other_dir, tmp_path):
    src = other_dir / BANDAI[0]
    r = run("mocap", "map", src)
    assert r.exit_code == 0, r.output
    data = tomllib.loads(r.output)
    assert data["rig"]["rest_pose"] == "posed" and data["joints"]["left_upleg"] == "UpperLeg_L"
    assert "# Rest pose is not a standing figure (at zero rotation, no thigh and shin" in r.output
    assert "posed frames 0..272" in r.output
    r = run("mocap", "info", other_dir / ICLONE)
    assert r.exit_code == 0, r.output
    assert "rest pose   rest pose is not a standing figure (at zero rotation its up is -y while its frames " \
           "stand along +y); roles, up, facing and height read from posed frames 0..170" in r.output


def test_a_written_map_gives_byte_identical_output(other_dir, tmp_path, monkeypatch):
    """`fva mocap map FILE -o rigs/NAME.toml`: the map says rest_pose = "posed", and every file it fits
    (here both Bandai files) gets its rest from its own frames, as the inference did."""
    rigs = tmp_path / "rigs"
    rigs.mkdir()
    for p in (REPO / "rigs").glob("*.toml"):
        (rigs / p.name).write_bytes(p.read_bytes())
    auto = []
    for name in BANDAI:
        auto.append(tmp_path / f"{name}.auto.bvh")
        assert run("mocap", "retarget", other_dir / name, "--feet", "off", "-o", auto[-1]).exit_code == 0
    assert run("mocap", "map", other_dir / BANDAI[0], "-o", rigs / "bandai.toml").exit_code == 0
    monkeypatch.setattr(maps, "RIGS_DIR", rigs)
    for name, before in zip(BANDAI, auto):
        moved, rig_map = source_map(read_bvh(other_dir / name))
        assert rig_map.name == "bandai" and rig_map.posed_rest and "rest_pose = \"posed\"" in moved.meta["rest_pose"]
        again = tmp_path / f"{name}.map.bvh"
        assert run("mocap", "retarget", other_dir / name, "--feet", "off", "-o", again).exit_code == 0
        assert again.read_bytes() == before.read_bytes()


def test_a_motion_that_never_stands_is_one_clear_error(other_dir):
    m = read_bvh(other_dir / BANDAI[0])
    still = Motion(m.skeleton, rot.identity(m.rotations.shape[:2]), m.root_positions, m.fps, None, dict(m.meta))
    with pytest.raises(RigError, match="no frame of the motion shows a standing figure") as exc:
        source_map(still, where="still.bvh")
    assert "no thigh and shin" in exc.value.message and exc.value.path == "still.bvh"


def _in_pieces(cmu: Motion, seed: int) -> Motion:
    """A CMU walk re-expressed on a zero pose in pieces (random rest frames), names no map knows."""
    g = np.random.default_rng(seed)
    frames = rot.normalize(g.normal(size=(cmu.skeleton.n_joints, 4)))
    m = with_rest_frames(cmu, frames)
    sk = m.skeleton
    renamed = Skeleton(names=tuple("Pc" + n for n in sk.names), parents=sk.parents, offsets=sk.offsets,
                       end_sites=sk.end_sites, channels=sk.channels)
    return Motion(renamed, m.rotations, m.root_positions, m.fps, None, dict(m.meta))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_any_zero_pose_gives_the_same_limbs(seed, cmu_dir, tmp_path, mixamo):
    """Ground truth from our own data: a CMU walk written on a random zero pose retargets exactly
    as the original does (every limb direction; the shins keep the target's rest lean)."""
    cmu = read_bvh(cmu_dir / "02_01_mb.bvh")
    path = write_bvh(_in_pieces(cmu, seed), tmp_path / "pieces.bvh")
    pieces = read_bvh(path)
    moved, rig_map = source_map(pieces)
    assert rig_map.posed_rest, moved.meta.get("rest_pose")
    target, tmap = mixamo
    found = tmap.resolve(target)
    a = segments(retarget(cmu, target, target_map=tmap, feet="off").fk()[0], found, ARMS + LEGS)
    b = segments(retarget(pieces, target, target_map=tmap, feet="off").fk()[0], found, ARMS + LEGS)
    assert np.percentile(degrees(a, b), 99) < 1.3
    assert np.abs(moved.fk()[0] - cmu.fk()[0]).max() < 1e-4 * np.ptp(cmu.fk()[0])     # 6 digits in the file


@pytest.mark.parametrize("rig, fragment", [
    ('rest_pose = "posed"\nup = "+y"', 'needs [rig] up and forward'),
    ('rest_pose = "posed"\nup = "+y"\nforward = "-y"', 'needs [rig] up and forward'),
    ('rest_pose = "lying"', 'rest_pose must be "zero"'),
])
def test_a_posed_map_without_its_axes_is_one_clear_error(rig, fragment, tmp_path):
    path = tmp_path / "bandai.toml"
    path.write_text(f'[rig]\nname = "bandai"\n{rig}\n\n[joints]\nhips = "Hips"\n')
    with pytest.raises(RigError, match=fragment.replace("[", r"\[").replace("]", r"\]")) as exc:
        maps.load_map(path)
    assert exc.value.path == str(path)
