"""Characters in any rest orientation (issue 7 item 3) and level heads (issue 12), measured on the rig.

Every number is read from the armature as Blender evaluates it (``frame_set`` + pose matrices),
not from the numpy skeleton. The variants of Xbot are made here with Blender and exported once per
module: rotated 90/180/270 degrees about the vertical with the rotation applied, one with the
armature object rotated and the rotation left on the object (each as .glb and .fbx), a plain FBX
export, and a copy whose head bone rolls 30 degrees at rest.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender
os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR, XBOT  # noqa: E402

if not XBOT.is_file() or not CMU_DIR.is_dir():
    pytest.skip(f"needs {XBOT} and {CMU_DIR} (they sit beside the repo in ../shared)", allow_module_level=True)

import bpy  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from mathutils import Matrix  # noqa: E402

from fva_blender.behavior.stimulus import gaze_motion  # noqa: E402
from fva_blender.blender import qa, session  # noqa: E402
from fva_blender.blender.animation import apply_motion, sample_world_pose  # noqa: E402
from fva_blender.blender.character import build_character  # noqa: E402
from fva_blender.cli import main  # noqa: E402
from fva_blender.core import rotations as rot  # noqa: E402
from fva_blender.core.motion import resample  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget.contacts import world_fk  # noqa: E402
from fva_blender.retarget.quality import head_pitch_roll_deg, rest_pose_errors_deg  # noqa: E402
from fva_blender.retarget.solve import retarget  # noqa: E402

WALK = CMU_DIR / "02_01_mb.bvh"
FRAMES = 45                       # 1.5 s of the walk at 30 fps: a full stride
ROTATED = [("rot90", 90.0, True), ("rot180", 180.0, True), ("rot270", 270.0, True), ("objrot135", 135.0, False)]


def _import_plain(path):
    session.reset()
    with session.quiet():
        bpy.ops.import_scene.gltf(filepath=str(path), bone_heuristic="TEMPERANCE", disable_bone_shape=True)
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    return rig, [o for o in bpy.data.objects if o.type == "MESH"]


def _export(path):
    with session.quiet():
        if path.suffix == ".glb":
            bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", export_animations=False)
        else:
            bpy.ops.export_scene.fbx(filepath=str(path), object_types={"ARMATURE", "MESH"}, add_leaf_bones=False,
                                     bake_anim=False)


def _turn(rig, meshes, angle_deg: float, apply: bool) -> None:
    r = Matrix.Rotation(math.radians(angle_deg), 4, "Z")
    if not apply:
        rig.matrix_world = r @ rig.matrix_world         # the meshes are parented: they follow
        return
    for ob in [rig, *meshes]:      # rotate the data in each object's own axes: the rest pose turns
        a = ob.matrix_world.to_3x3().normalized()
        ob.data.transform((a.inverted() @ r.to_3x3() @ a).to_4x4())


def _roll_head(rig, degrees: float) -> None:
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    rig.data.edit_bones["mixamorig:Head"].roll += math.radians(degrees)
    bpy.ops.object.mode_set(mode="OBJECT")


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    d = tmp_path_factory.mktemp("xbot_variants")
    out = {"xbot": XBOT}
    rig, meshes = _import_plain(XBOT)
    _export(d / "xbot.fbx")
    out["xbot_fbx"] = d / "xbot.fbx"
    _roll_head(rig, 30.0)
    _export(d / "headroll30.glb")
    out["headroll30"] = d / "headroll30.glb"
    for name, angle, apply in ROTATED:
        rig, meshes = _import_plain(XBOT)
        _turn(rig, meshes, angle, apply)
        for ext in (".glb", ".fbx"):
            _export(d / f"{name}{ext}")
            out[f"{name}{ext}"] = d / f"{name}{ext}"
    return out


def _walk_on(rig_path, names=None):
    session.reset()
    ch = build_character(rig_path)
    motion = retarget(read_bvh(WALK), ch.skeleton, target_map=ch.rig_map, fps=30).slice(0, FRAMES)
    apply_motion(ch, motion)
    heads, quats = sample_world_pose(ch, np.arange(1, FRAMES + 1), names)
    return ch, motion, heads, quats


@pytest.fixture(scope="module")
def reference():
    ch, _, heads, _ = _walk_on(XBOT)
    mapped = [ch.skeleton.names[j] for j in ch.rig_map.resolve(ch.skeleton).values()]
    return mapped, heads[:, [ch.skeleton.index(n) for n in mapped]]


@pytest.mark.parametrize("name", [f"{n}{e}" for n, _, _ in ROTATED for e in (".glb", ".fbx")])
def test_rotated_xbot_walks_exactly_like_xbot(variants, reference, name):
    mapped, ref = reference
    ch, motion, heads, _ = _walk_on(variants[name], mapped)
    angle = dict((n, a) for n, a, _ in ROTATED)[name.split(".")[0]]
    assert ch.rest_turn_deg == pytest.approx(min(angle, 360 - angle), abs=1e-3)
    err = np.linalg.norm(heads - ref, axis=-1)
    assert err.max() < 1e-3, f"{name}: worst bone {mapped[int(err.max(axis=0).argmax())]} off by {err.max():.4f} m"
    doc, warnings = qa.qa_block(ch, motion)
    assert doc["left_stays_left"]["ok"] and doc["widths"]["ok"] and not warnings, (doc, warnings)


def test_plus_y_facing_character_gets_no_crossed_arms(variants, monkeypatch):
    session.reset()
    ch = build_character(variants["rot180.glb"])
    assert ch.rest_turn_deg == pytest.approx(180.0)
    motion = retarget(read_bvh(WALK), ch.skeleton, target_map=ch.rig_map, fps=30).slice(0, FRAMES)
    apply_motion(ch, motion)
    names = ["mixamorig:LeftArm", "mixamorig:RightArm", "mixamorig:LeftForeArm", "mixamorig:RightForeArm"]
    heads, _ = sample_world_pose(ch, np.arange(1, FRAMES + 1), names)
    assert np.all(heads[:, 0, 0] > heads[:, 1, 0] + 0.2) and np.all(heads[:, 2, 0] > heads[:, 3, 0] + 0.2)
    assert qa.qa_block(ch, motion)[0]["left_stays_left"]["ok"]
    # The old behaviour (issue 7): left facing +Y, clavicles aligned to the canonical +-X, which
    # turned both 180 degrees and crossed the arms. The qa must say so.
    monkeypatch.setattr("fva_blender.retarget.facing.rest_turn", lambda sk, m: np.eye(3))
    session.reset()
    ch = build_character(variants["rot180.glb"])
    old_map = dataclasses.replace(ch.rig_map, rest_frames=frozenset())
    ch.rig_map = old_map
    motion = retarget(read_bvh(WALK), ch.skeleton, target_map=old_map, fps=30).slice(0, FRAMES)
    apply_motion(ch, motion)
    doc, warnings = qa.qa_block(ch, motion)
    assert not doc["left_stays_left"]["ok"] and any("left" in w for w in warnings)


CHARACTERS = ["default", "default-b", "xbot", "xbot_fbx", "headroll30"]


def _character(variants, name):
    session.reset()
    return build_character(variants.get(name, name))


@pytest.mark.parametrize("name", CHARACTERS)
def test_t_pose_retargets_to_rest_and_the_standing_head_is_level(variants, name):
    ch = _character(variants, name)
    errors = rest_pose_errors_deg(ch.skeleton, ch.rig_map)
    assert len(errors) == 22 and max(errors.values()) < 0.1, errors       # every mapped bone, legs too
    head = qa.standing_head(ch)                      # posed on the rig and read back from Blender
    assert abs(head["pitch_deg"]) <= 1.0 and abs(head["roll_deg"]) <= 1.0, head
    if name == "headroll30":        # the copy really differs: its head bone's rest frame rolled 30 deg
        ref = _character(variants, "xbot")
        j = ref.skeleton.index("mixamorig:Head")
        d = rot.angle_between(ref.skeleton.rest_world()[1][j], ch.skeleton.rest_world()[1][j])
        assert math.degrees(float(d)) == pytest.approx(30.0, abs=0.5)


EYES = {"issue": (1.2, -3.0, 1.1), "above": (1.2, -3.0, 2.4), "below": (1.2, -3.0, 0.3),
        "left": (2.6, -2.4, 1.1), "right": (-0.4, -3.4, 1.1)}


@pytest.mark.parametrize("name", CHARACTERS)
def test_eye_contact_measured_on_the_rig(variants, name):
    ch = _character(variants, name)
    fps = 30.0
    for where, eye in EYES.items():
        motion, facts = gaze_motion(ch.skeleton, ch.rig_map, eye, heading_deg=-35.0, contact_from_s=1.0,
                                    duration_s=2.2, fps=fps)
        apply_motion(ch, motion)
        err, _ = qa.gaze_on_rig(ch, np.array(eye), motion.n_frames)
        k = int(round(2.0 * fps))       # 1 s after contact starts
        assert err[k] < 2.0, f"{name}, eye {where}: {err[k]:.2f} deg off at 1 s after contact"
        assert abs(err[k] - facts["per_frame"]["error_deg"][k]) < 1.0


@pytest.mark.parametrize("walk", ["02_01_mb", "02_02_daz"])
@pytest.mark.parametrize("name", ["default", "default-b", "xbot"])
def test_walk_head_pitch_follows_the_source(variants, name, walk):
    src = resample(read_bvh(CMU_DIR / f"{walk}.bvh"), 30.0)
    fk = world_fk(src)
    h = fk.found["head"]
    src_pitch, _ = head_pitch_roll_deg(fk.orientations[:, h], fk.rest_orientations[h])
    ch = _character(variants, name)
    motion = retarget(src, ch.skeleton, target_map=ch.rig_map)
    apply_motion(ch, motion)
    head = "mixamorig:Head"
    _, quats = sample_world_pose(ch, np.arange(1, motion.n_frames + 1), [head])
    pitch, _ = head_pitch_roll_deg(quats[:, 0], ch.skeleton.rest_world()[1][ch.skeleton.index(head)])
    assert np.abs(pitch - src_pitch).max() < 1.0, np.abs(pitch - src_pitch).max()
    assert np.ptp(src_pitch) > 1.0          # the source's head does move: the comparison can fail


def test_gaze_render_sidecar_has_rig_gaze_and_qa(tmp_path):
    out = tmp_path / "gaze.mp4"
    res = CliRunner().invoke(main, ["render", "gesture", "gaze", "--rig", str(XBOT), "--eye", "1.2", "-3.0", "1.1",
                                    "--heading", "-35", "--frames", "62", "--resolution", "160x120", "-o", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["per_frame"]["rig_error_deg"][60] < 2.0
    assert doc["gaze_error_deg"]["rig_vs_canonical_max_deg"] < 1.0
    qa_doc = doc["qa"]
    assert qa_doc["left_stays_left"]["ok"] and qa_doc["widths"]["ok"] and qa_doc["mesh_follows_bones"]["ok"]
    assert abs(qa_doc["standing_head"]["pitch_deg"]) < 1.0
    assert "warning" not in res.output


def test_mesh_check_fails_when_the_skin_stays_behind(tmp_path):
    session.reset()
    ch = build_character("default")
    motion = retarget(read_bvh(WALK), ch.skeleton, target_map=ch.rig_map, fps=30).slice(0, FRAMES)
    apply_motion(ch, motion)
    assert qa.mesh_follows_bones(ch, FRAMES)["ok"]
    for ob in ch.meshes:
        ob.modifiers["Armature"].show_viewport = False      # the body no longer follows the bones
    bad = qa.mesh_follows_bones(ch, FRAMES)
    assert not bad["ok"] and bad["max_drift_m"] > 0.1


def test_a_rig_that_disagrees_with_the_canonical_gaze_is_a_warning():
    session.reset()
    ch = build_character("default")
    eye = np.array(EYES["issue"])
    motion, facts = gaze_motion(ch.skeleton, ch.rig_map, eye, heading_deg=-35.0, duration_s=2.0)
    apply_motion(ch, motion)
    assert qa._gaze_facts(ch, motion.n_frames, json.loads(json.dumps(facts)), motion.fps) == []
    facts["per_frame"]["error_deg"] = [e + 3.0 for e in facts["per_frame"]["error_deg"]]
    warnings = qa._gaze_facts(ch, motion.n_frames, facts, motion.fps)
    assert len(warnings) == 1 and "differs from the canonical gaze by 3.00 deg" in warnings[0]


def test_export_writes_a_sidecar_with_the_qa_block(tmp_path):
    out = tmp_path / "agent.glb"
    res = CliRunner().invoke(main, ["export", str(WALK), "--rig", "default", "-o", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "agent.glb.json").read_text())
    assert doc["export"] == "agent.glb" and len(doc["inputs"]["motion"]["sha256"]) == 64
    q = doc["qa"]
    assert q["left_stays_left"]["ok"] and q["widths"]["ok"] and q["mesh_follows_bones"]["ok"]
    assert q["standing_head"]["ok"] and q["rest_pose"]["rest_frame_joints_max_deg"] < 0.1
    assert "warning" not in res.output and f"sidecar: {tmp_path / 'agent.glb.json'}" in res.output
