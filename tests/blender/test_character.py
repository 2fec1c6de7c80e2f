"""Characters and animation in real Blender: armatures equal the numpy rest frames, written actions
play back exactly as numpy FK predicts, layers compose as documented, and the mannequin bends."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.blender

bpy = pytest.importorskip("bpy")

from fva_blender.blender import animation, character, mannequin, session  # noqa: E402
from fva_blender.core import rotations as rot  # noqa: E402
from fva_blender.core.motion import Motion  # noqa: E402
from fva_blender.core.skeleton import bone_matrix  # noqa: E402
from fva_blender.errors import FVAError, RigError  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget.solve import load_rig_skeleton, retarget  # noqa: E402

TOL_M = 1e-5


@pytest.fixture(autouse=True)
def fresh_scene():
    session.reset()
    yield


def random_motion(skeleton, n_frames=24, scale=1.0, seed=0) -> Motion:
    """Large rotations about random axes on every bone, and a root that travels and bobs."""
    rng = np.random.default_rng(seed)
    j = skeleton.n_joints
    axes = rng.normal(size=(j, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.linspace(0.1, 1.0, n_frames)[:, None] * rng.uniform(-scale, scale, j)[None]
    rotations = rot.from_axis_angle(np.broadcast_to(axes, (n_frames, j, 3)), angles)
    root = np.c_[np.linspace(0, 0.8, n_frames), np.linspace(0, -1.2, n_frames),
                 1.0 + 0.05 * np.sin(np.arange(n_frames))]
    return Motion(skeleton, rotations, root, 30.0)


def frames_of(motion):
    return np.arange(1, motion.n_frames + 1)


@pytest.mark.parametrize("rig", ["default", "default-b"])
def test_builtin_armature_equals_rig_definition(rig):
    ch = character.build_character(rig)
    defn = mannequin.load_definition(rig)
    bones = ch.rig.data.bones
    assert [b.name for b in defn.bones] == list(ch.skeleton.names)
    for b in defn.bones:
        m = np.array(bones[b.name].matrix_local)
        np.testing.assert_allclose(m[:3, :3], bone_matrix(b.head, b.tail, b.z_axis), atol=1e-6)
        np.testing.assert_allclose(m[:3, 3], b.head, atol=1e-6)
        assert bones[b.name].length == pytest.approx(np.linalg.norm(b.tail - b.head), abs=1e-6)
    # the lead's numpy loader reads the same TOML: same skeleton, so retargets agree
    sk, rig_map = load_rig_skeleton(defn.path)
    np.testing.assert_allclose(sk.offsets, ch.skeleton.offsets, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(sk.rest_rotations * ch.skeleton.rest_rotations, -1)), 1.0, atol=1e-6)
    assert ch.rig_map.joints["left_forearm"] == "mixamorig:LeftForeArm"


def test_builtin_characters_differ_and_are_skinned():
    a = character.build_character("default")
    b = character.build_character("default-b")
    assert a.height_m == pytest.approx(1.78, abs=0.01)
    assert b.height_m == pytest.approx(1.66, abs=0.02)
    assert a.name == "model_a" and b.name == "model_b"
    assert a.materials[1].diffuse_color[:3] != b.materials[1].diffuse_color[:3]
    for ch in (a, b):
        (mesh_ob,) = ch.meshes
        assert any(m.type == "ARMATURE" and m.object == ch.rig for m in mesh_ob.modifiers)
        me = mesh_ob.data
        assert len(me.vertices) > 10_000 and len(me.materials) == len(mannequin.COLOR_PARTS)
        totals = np.zeros(len(me.vertices))
        for v in me.vertices:
            totals[v.index] = sum(g.weight for g in v.groups)
        np.testing.assert_allclose(totals, 1.0, atol=0.01)
        assert {g.name for g in mesh_ob.vertex_groups} <= set(ch.skeleton.names)


def test_world_offsets_turn_bones_in_world_axes():
    ch = character.build_character("default")
    sk = ch.skeleton
    base = random_motion(sk, seed=6)
    animation.apply_motion(ch, base)
    f = base.n_frames
    frames = frames_of(base)
    _, before = animation.sample_world_pose(ch, frames)
    up = np.tile([0, 0, 1.0], (f, 1))
    neck_yaw = rot.from_axis_angle(up, np.linspace(0, 0.3, f))
    head_yaw = rot.from_axis_angle(up, np.linspace(0, 0.5, f))
    world = {"mixamorig:Neck": neck_yaw, "mixamorig:Head": head_yaw}
    animation.add_rotation_offsets(ch, animation.local_offsets_from_world(ch, world))
    _, after = animation.sample_world_pose(ch, frames)
    neck, head, eye = (sk.index(f"mixamorig:{n}") for n in ("Neck", "Head", "LeftEye"))
    total = rot.mul(head_yaw, neck_yaw)
    # tolerance in degrees: the keys are float32, and arccos is coarse near zero
    assert np.degrees(rot.angle_between(after[:, neck], rot.mul(neck_yaw, before[:, neck]))).max() < 0.01
    assert np.degrees(rot.angle_between(after[:, head], rot.mul(total, before[:, head]))).max() < 0.01
    assert np.degrees(rot.angle_between(after[:, eye], rot.mul(total, before[:, eye]))).max() < 0.01
    spine2 = sk.index("mixamorig:Spine2")
    assert np.degrees(rot.angle_between(after[:, spine2], before[:, spine2])).max() < 0.01


@pytest.mark.parametrize("rig", ["default", "default-b"])
def test_written_action_plays_back_as_numpy_fk(rig):
    ch = character.build_character(rig)
    motion = random_motion(ch.skeleton, scale=1.5)
    act = animation.apply_motion(ch, motion)
    assert ch.rig.animation_data.action == act and ch.rig.animation_data.action_slot is not None
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, motion.n_frames)
    assert session.get_fps() == 30.0
    heads, quats = animation.sample_world_pose(ch, frames_of(motion))
    pos, q = motion.fk()
    assert np.abs(heads - pos).max() < TOL_M
    assert np.degrees(rot.angle_between(quats, q)).max() < 1e-3


def test_action_on_scaled_armature_object():
    """An armature object with scale 0.01 (bones in cm, as Mixamo exports) still plays in metres."""
    ch = character.build_character("default")
    ch.rig.scale = (0.37, 0.37, 0.37)
    ch.rig.location = (0.5, -0.2, 0.1)
    ch.rig.rotation_euler = (0, 0, 0.7)
    bpy.context.view_layer.update()
    ch.skeleton = character.skeleton_of(ch.rig)
    motion = random_motion(ch.skeleton, seed=3)
    animation.apply_motion(ch, motion, frame_start=11)
    heads, _ = animation.sample_world_pose(ch, frames_of(motion) + 10)
    assert np.abs(heads - motion.fk()[0]).max() < TOL_M


def test_elbow_bend_deforms_mesh_smoothly():
    ch = character.build_character("default")
    sk = ch.skeleton
    n = 2
    rotations = rot.identity((n, sk.n_joints))
    # bend the left elbow 100 degrees about the forearm's local X (a hinge), and the knee
    rotations[1, sk.index("mixamorig:LeftForeArm")] = rot.from_axis_angle(np.array([1.0, 0, 0]), np.radians(100))
    rotations[1, sk.index("mixamorig:LeftLeg")] = rot.from_axis_angle(np.array([1.0, 0, 0]), np.radians(-90))
    root = np.tile(sk.offsets[0], (n, 1))
    animation.apply_motion(ch, Motion(sk, rotations, root, 30.0))
    mesh_ob = ch.meshes[0]
    rest = evaluated_vertices(mesh_ob, 1)
    bent = evaluated_vertices(mesh_ob, 2)
    edges = np.array([e.vertices[:] for e in mesh_ob.data.edges])
    ratio = np.linalg.norm(bent[edges[:, 0]] - bent[edges[:, 1]], axis=1) / \
        np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    assert np.abs(bent - rest).max() > 0.3          # the forearm really moved
    assert ratio.max() < 2.5                        # no vertex left behind (torn faces stretch)
    # every arm/leg vertex stays on its limb: within the limb's radius of the bent bone segments
    heads, _ = animation.sample_world_pose(ch, [2])
    for chain, radius in ((("LeftArm", "LeftForeArm", "LeftHand"), 0.056),
                          (("LeftUpLeg", "LeftLeg", "LeftFoot"), 0.086)):
        joints = heads[0, [sk.index(f"mixamorig:{b}") for b in chain]]
        groups = {mesh_ob.vertex_groups[f"mixamorig:{b}"].index for b in chain[:2]}
        limb = [v.index for v in mesh_ob.data.vertices
                if sum(g.weight for g in v.groups if g.group in groups) > 0.999]
        dist = np.min([segment_distance(bent[limb], joints[k], joints[k + 1]) for k in range(2)], axis=0)
        assert len(limb) > 500 and dist.max() < radius + 0.005
    # the hand follows the forearm rigidly: its vertices keep their distance from the wrist
    wrist = heads[0, sk.index("mixamorig:LeftHand")]
    hand_group = mesh_ob.vertex_groups["mixamorig:LeftHand"].index
    hand_vs = [v.index for v in mesh_ob.data.vertices if any(g.group == hand_group and g.weight > 0.99 for g in v.groups)]
    wrist_rest = ch.skeleton.rest_world()[0][sk.index("mixamorig:LeftHand")]
    np.testing.assert_allclose(np.linalg.norm(bent[hand_vs] - wrist, axis=1),
                               np.linalg.norm(rest[hand_vs] - wrist_rest, axis=1), atol=1e-4)


def segment_distance(points, a, b) -> np.ndarray:
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


@pytest.mark.parametrize("bone", ["mixamorig:LeftHand", "mixamorig:RightFoot"])
def test_wrist_and_ankle_twist_leaves_the_limb_alone(bone):
    """No candy-wrapper: twisting a hand or foot about its own axis moves only the hand/foot."""
    ch = character.build_character("default")
    sk = ch.skeleton
    rotations = rot.identity((2, sk.n_joints))
    rotations[1, sk.index(bone)] = rot.from_axis_angle(np.array([0, 1.0, 0]), np.radians(90))
    animation.apply_motion(ch, Motion(sk, rotations, np.tile(sk.offsets[0], (2, 1)), 30.0))
    mesh_ob = ch.meshes[0]
    moved = np.linalg.norm(evaluated_vertices(mesh_ob, 2) - evaluated_vertices(mesh_ob, 1), axis=1)
    descendants = {bone} | {b.name for b in ch.rig.data.bones[bone].children_recursive}
    groups = {mesh_ob.vertex_groups[n].index for n in descendants if n in mesh_ob.vertex_groups}
    follows = np.array([any(g.group in groups and g.weight > 0 for g in v.groups) for v in mesh_ob.data.vertices])
    assert moved[follows].max() > 0.01 and moved[~follows].max() < 1e-6


def evaluated_vertices(ob, frame) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3) @ np.array(ob.matrix_world)[:3, :3].T + np.array(ob.matrix_world)[:3, 3]


def test_override_replaces_only_its_bones_and_blends_by_influence():
    ch = character.build_character("default")
    sk = ch.skeleton
    base = random_motion(sk, seed=1)
    gesture = random_motion(sk, scale=2.5, seed=2)
    upper = [n for n in sk.names if any(k in n for k in ("Spine", "Neck", "Head", "Arm", "Hand", "Shoulder"))]
    idx = [sk.index(n) for n in upper]
    animation.apply_motion(ch, base)
    ramp = np.linspace(0.0, 1.0, base.n_frames)
    animation.add_override(ch, gesture, upper, influence=ramp)
    qa = rot.make_continuous(base.rotations)
    qb = rot.make_continuous(gesture.rotations)
    qb = np.where(np.sum(qa * qb, -1, keepdims=True) < 0, -qb, qb)
    expected = base.rotations.copy()
    expected[:, idx] = rot.normalize(qa * (1 - ramp[:, None, None]) + qb * ramp[:, None, None])[:, idx]
    heads, _ = animation.sample_world_pose(ch, frames_of(base))
    assert np.abs(heads - Motion(sk, expected, base.root_positions, 30.0).fk()[0]).max() < TOL_M
    # frame 1 (influence 0) is the gait; the last frame (influence 1) has the gesture's arms
    base_pos = base.fk()[0]
    assert np.abs(heads[0] - base_pos[0]).max() < TOL_M
    assert np.abs(heads[-1, idx] - base_pos[-1, idx]).max() > 0.1
    legs = [sk.index(n) for n in sk.names if "Leg" in n or "Foot" in n]
    assert np.abs(heads[:, legs] - base_pos[:, legs]).max() < TOL_M


def test_short_override_applies_only_within_its_frames():
    ch = character.build_character("default-b")
    sk = ch.skeleton
    base = random_motion(sk, n_frames=30, seed=7)
    gesture = random_motion(sk, n_frames=8, scale=2.0, seed=8)
    animation.apply_motion(ch, base)
    arm = ["mixamorig:RightArm", "mixamorig:RightForeArm"]
    animation.add_override(ch, gesture, arm, frame_start=11)
    heads, _ = animation.sample_world_pose(ch, frames_of(base))
    base_pos = base.fk()[0]
    inside = np.zeros(base.n_frames, bool)
    inside[10:18] = True                               # Blender frames 11..18
    expected = base.rotations.copy()
    for n in arm:
        expected[10:18, sk.index(n)] = gesture.rotations[:, sk.index(n)]
    assert np.abs(heads - Motion(sk, expected, base.root_positions, 30.0).fk()[0]).max() < TOL_M
    hand = sk.index("mixamorig:RightHand")
    assert np.abs(heads[~inside, hand] - base_pos[~inside, hand]).max() < TOL_M
    assert np.abs(heads[inside, hand] - base_pos[inside, hand]).max() > 0.05


def test_rotation_offsets_compose_on_top_of_all_layers():
    ch = character.build_character("default")
    sk = ch.skeleton
    base = random_motion(sk, seed=4)
    gesture = random_motion(sk, seed=5)
    animation.apply_motion(ch, base)
    arms = [n for n in sk.names if "Arm" in n]
    animation.add_override(ch, gesture, arms)
    f = base.n_frames
    offsets = {"mixamorig:Neck": rot.from_axis_angle(np.tile([0, 0, 1.0], (f, 1)), np.linspace(0, 0.5, f)),
               "mixamorig:Head": rot.from_axis_angle(np.tile([1.0, 0, 0], (f, 1)), np.linspace(0, -0.4, f))}
    animation.add_rotation_offsets(ch, offsets)
    expected = base.rotations.copy()
    for n in arms:
        expected[:, sk.index(n)] = gesture.rotations[:, sk.index(n)]
    for n, q in offsets.items():
        expected[:, sk.index(n)] = rot.mul(expected[:, sk.index(n)], q)
    heads, quats = animation.sample_world_pose(ch, frames_of(base))
    pos, q = Motion(sk, expected, base.root_positions, 30.0).fk()
    assert np.abs(heads - pos).max() < TOL_M
    assert np.degrees(rot.angle_between(quats, q)).max() < 1e-3
    # the gait is still underneath: re-applying the gait removes every layer
    animation.apply_motion(ch, base)
    assert len(ch.rig.animation_data.nla_tracks) == 0
    assert [a.name for a in bpy.data.actions] == [ch.rig.animation_data.action.name]  # no orphans


def test_retargeted_walk_on_builtin_matches_fk(cmu_dir):
    ch = character.build_character("default-b")
    motion = retarget(read_bvh(cmu_dir / "02_01_mb.bvh"), ch.skeleton, target_map=ch.rig_map, fps=30)
    animation.apply_motion(ch, motion)
    heads, _ = animation.sample_world_pose(ch, frames_of(motion)[::5])
    assert np.abs(heads - motion.fk()[0][::5]).max() < 1e-3


def test_xbot_imports_and_plays_retargeted_walk(xbot_path, cmu_dir):
    ch = character.build_character(xbot_path)
    assert len(ch.skeleton.names) == 67 and ch.skeleton.names[0] == "mixamorig:Hips"
    assert sorted(m.name for m in ch.meshes) == ["Beta_Joints", "Beta_Surface"]
    assert len(bpy.data.actions) == 0 and len(ch.rig.animation_data.nla_tracks) == 0  # file's clips gone
    assert not [o for o in bpy.data.objects if o.name.startswith("Icosphere")]
    assert ch.height_m == pytest.approx(1.8, abs=0.05)
    # skeleton in world metres although the armature object has scale 0.01
    rest = ch.skeleton.rest_world()[0]
    assert rest[ch.skeleton.index("mixamorig:Hips"), 2] == pytest.approx(1.04, abs=0.01)
    motion = retarget(read_bvh(cmu_dir / "02_01_mb.bvh"), ch.skeleton, target_map=ch.rig_map, fps=30)
    animation.apply_motion(ch, motion)
    frames = frames_of(motion)[::3]
    heads, _ = animation.sample_world_pose(ch, frames)
    assert np.abs(heads - motion.fk()[0][::3]).max() < 1e-3
    assert len(bpy.data.actions) == 1


def test_fbx_character_from_xbot(xbot_path, cmu_dir, tmp_path):
    """A Mixamo character in FBX form (made here from the Xbot fixture) imports and plays."""
    from fva_blender.blender import export

    export.export_character(character.build_character(xbot_path), tmp_path / "xbot.fbx", 30.0)
    session.reset()
    ch = character.build_character(tmp_path / "xbot.fbx")
    assert len(ch.skeleton.names) == 67 and len(ch.meshes) == 2
    assert ch.height_m == pytest.approx(1.8, abs=0.05)
    motion = retarget(read_bvh(cmu_dir / "02_01_mb.bvh"), ch.skeleton, target_map=ch.rig_map, fps=30)
    animation.apply_motion(ch, motion)
    heads, _ = animation.sample_world_pose(ch, frames_of(motion)[::7])
    assert np.abs(heads - motion.fk()[0][::7]).max() < 1e-3


def test_gltf_separate_character(tmp_path):
    ch = character.build_character("default-b")
    with session.quiet():
        bpy.ops.export_scene.gltf(filepath=str(tmp_path / "b.gltf"), export_format="GLTF_SEPARATE",
                                  export_animations=False)
    session.reset()
    ch2 = character.build_character(tmp_path / "b.gltf")
    assert ch2.skeleton.names[0] == "mixamorig:Hips" and len(ch2.skeleton.names) == len(ch.skeleton.names)
    heads = dict(zip(ch.skeleton.names, ch.skeleton.rest_world()[0]))
    heads2 = dict(zip(ch2.skeleton.names, ch2.skeleton.rest_world()[0]))
    assert heads2.keys() == heads.keys()
    assert max(np.abs(heads2[n] - heads[n]).max() for n in heads) < 1e-5
    assert ch2.height_m == pytest.approx(ch.height_m, abs=0.01)


def test_character_from_toml_path_and_collection(tmp_path):
    text = mannequin.definition_path("default").read_text().replace('name = "model_a"', 'name = "model_c"', 1)
    text = text.replace("top = [0.06, 0.17, 0.42]", "top = [0.1, 0.5, 0.1]")
    (tmp_path / "model_c.toml").write_text(text)
    coll = bpy.data.collections.new("agents")
    bpy.context.scene.collection.children.link(coll)
    ch = character.build_character(tmp_path / "model_c.toml", collection=coll)
    assert ch.name == "model_c" and ch.rig.name in coll.objects and ch.meshes[0].name in coll.objects
    assert tuple(ch.materials[1].diffuse_color)[:3] == pytest.approx((0.1, 0.5, 0.1))


def test_session_quiet_silences_c_level_output_and_sets_rates():
    code = ("import os; from fva_blender.blender import session\n"
            "with session.quiet():\n    os.write(1, b'C-NOISE'); os.write(2, b'C-ERR'); print('py-noise')\n"
            "with session.quiet(verbose=True):\n    os.write(1, b'SHOWN ')\n"
            "print('after')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["SHOWN", "after"] and "C-ERR" not in out.stderr
    scene = bpy.context.scene
    for fps, (num, base) in ((30, (30, 1.0)), (29.97, (2997, 100.0)), (30000 / 1001, (30000, 1001.0))):
        session.set_fps(fps)
        assert (scene.render.fps, scene.render.fps_base) == (num, base) and session.get_fps() == pytest.approx(fps)
    assert session.set_frame_range(5, 10) == (5, 14) and scene.frame_current == 5


def test_bad_character_inputs(tmp_path):
    with pytest.raises(FVAError, match="unknown built-in character 'model_z'"):
        character.build_character("model_z")
    with pytest.raises(FVAError, match="not found"):
        character.build_character(tmp_path / "nobody.glb")
    (tmp_path / "x.obj").write_text("v 0 0 0\n")
    with pytest.raises(FVAError, match="unsupported character file type"):
        character.build_character(tmp_path / "x.obj")
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"glTF not really")
    with pytest.raises(FVAError, match="could not import"):
        character.build_character(broken)


def test_rig_without_required_bones_names_them(tmp_path):
    ch = character.build_character("default")
    view_layer = bpy.context.view_layer
    view_layer.objects.active = ch.rig
    bpy.ops.object.mode_set(mode="EDIT")
    for name in ("mixamorig:LeftForeArm", "mixamorig:RightUpLeg", "mixamorig:LeftEye"):
        ch.rig.data.edit_bones.remove(ch.rig.data.edit_bones[name])
    bpy.ops.object.mode_set(mode="OBJECT")
    path = tmp_path / "lacking.glb"
    with session.quiet():
        bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", export_animations=False)
    session.reset()
    with pytest.raises(RigError) as info:
        character.build_character(path)
    message = str(info.value)
    assert "mixamorig:LeftForeArm" in message and "mixamorig:RightUpLeg" in message
    assert "LeftEye" not in message  # eyes are optional
    assert str(path) in message
