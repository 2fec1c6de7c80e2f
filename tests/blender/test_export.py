"""Export acceptance: re-importing a .glb/.fbx gives the same bones, the same clip length and bone
world positions within 1 mm of the source animation; outputs are atomic; the CLI reports errors."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.blender

bpy = pytest.importorskip("bpy")

from click.testing import CliRunner  # noqa: E402

from fva_blender.blender import animation, character, export, session  # noqa: E402
from fva_blender.cli import main  # noqa: E402
from fva_blender.core import rotations as rot  # noqa: E402
from fva_blender.core.motion import Motion  # noqa: E402
from fva_blender.errors import FVAError  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget.solve import retarget  # noqa: E402

TOL_M = 1e-3
FPS = 30.0


@pytest.fixture(autouse=True)
def fresh_scene():
    session.reset()
    yield


def walk_on(rig, cmu_dir, name="02_01_mb.bvh"):
    ch = character.build_character(rig)
    motion = retarget(read_bvh(cmu_dir / name), ch.skeleton, target_map=ch.rig_map, fps=FPS)
    animation.apply_motion(ch, motion)
    return ch, motion


def check_round_trip(ch, n_frames, path, frames):
    """Export ``ch``, re-import into an empty scene, compare bones, clip length and heads."""
    names = list(ch.skeleton.names)
    source, _ = animation.sample_world_pose(ch, frames)
    export.export_character(ch, path, FPS)
    assert path.is_file() and not list(path.parent.glob(f".{path.stem}.*"))  # no temp left behind
    session.reset()
    arm = export.import_for_check(path, FPS)
    assert sorted(b.name for b in arm.data.bones) == sorted(names)
    act = arm.animation_data.action
    first, last = act.frame_range
    assert last - first == n_frames - 1
    keys = act.layers[0].strips[0].channelbags[0].fcurves[0].keyframe_points
    assert len(keys) == n_frames
    offset = int(first) - 1  # glTF clips start at t = 0 (frame 0), FBX ones at frame 1
    scene = bpy.context.scene
    worst = 0.0
    for k, f in enumerate(frames):
        scene.frame_set(int(f) + offset)
        mw = np.array(arm.matrix_world)
        heads = np.array([(mw @ np.r_[arm.pose.bones[n].head, 1.0])[:3] for n in names])
        worst = max(worst, float(np.abs(heads - source[k]).max()))
    assert worst < TOL_M, f"{path.suffix}: bone heads differ by {worst * 1000:.3f} mm"
    return arm


@pytest.mark.parametrize("ext", [".glb", ".fbx"])
@pytest.mark.parametrize("rig", ["default", "default-b"])
def test_builtin_round_trip(rig, ext, cmu_dir, tmp_path):
    ch, motion = walk_on(rig, cmu_dir)
    frames = np.r_[1, 2, np.arange(7, motion.n_frames, 13), motion.n_frames]
    arm = check_round_trip(ch, motion.n_frames, tmp_path / f"agent{ext}", frames)
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.find_armature() == arm]
    assert len(meshes) == 1 and len(meshes[0].vertex_groups) >= 24


@pytest.mark.parametrize("ext", [".glb", ".fbx"])
def test_xbot_round_trip(ext, xbot_path, cmu_dir, tmp_path):
    ch, motion = walk_on(xbot_path, cmu_dir)
    frames = np.r_[1, np.arange(10, motion.n_frames, 19), motion.n_frames]
    arm = check_round_trip(ch, motion.n_frames, tmp_path / f"xbot{ext}", frames)
    assert len(arm.data.bones) == 67


def test_layered_animation_is_baked_into_the_clip(cmu_dir, tmp_path):
    ch, motion = walk_on("default", cmu_dir)
    f = motion.n_frames
    nod = {"mixamorig:Head": rot.from_axis_angle(np.tile([1.0, 0, 0], (f, 1)), 0.4 * np.sin(np.linspace(0, 6, f)))}
    animation.add_rotation_offsets(ch, nod)
    wave = Motion(ch.skeleton, rot.from_axis_angle(np.tile([0, 1.0, 0], (f, ch.skeleton.n_joints, 1)),
                                                   np.full((f, ch.skeleton.n_joints), 0.8)), motion.root_positions, FPS)
    animation.add_override(ch, wave, ["mixamorig:RightArm"], influence=0.7)
    layered, _ = animation.sample_world_pose(ch, [20])
    plain = motion.fk()[0][19]
    assert np.abs(layered[0] - plain).max() > 0.05  # the layers really change the pose
    check_round_trip(ch, f, tmp_path / "layered.glb", np.array([1, 20, 45, f]))


def test_failed_export_leaves_target_untouched(tmp_path):
    ch = character.build_character("default")
    target = tmp_path / "agent.glb"
    target.write_bytes(b"previous version")
    with pytest.raises(ValueError):
        export.export_character(ch, target, fps=-1.0)   # fails inside the atomic block
    assert target.read_bytes() == b"previous version"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.glb"]
    with pytest.raises(FVAError, match="unsupported export format"):
        export.export_character(ch, tmp_path / "agent.obj", FPS)
    assert not (tmp_path / "agent.obj").exists()


def test_cli_export(cmu_dir, tmp_path):
    out = tmp_path / "sub" / "agent.fbx"
    result = CliRunner().invoke(main, ["export", str(cmu_dir / "05_01_daz.bvh"), "--rig", "default-b",
                                       "-o", str(out), "--in-place"])
    assert result.exit_code == 0, result.output
    assert "exported:" in result.output and str(out) in result.output and "model_b" in result.output
    assert "FBX export" not in result.output   # Blender's own chatter stays out
    assert out.stat().st_size > 100_000


@pytest.mark.parametrize("args, message", [
    (["missing.bvh", "-o", "{tmp}/a.glb"], "no such file"),
    (["{bvh}", "-o", "{tmp}/a.obj"], "unsupported export format"),
    (["{bvh}", "--rig", "{tmp}/nobody.fbx", "-o", "{tmp}/a.glb"], "character file not found"),
    (["{bvh}", "--rig", "{tmp}/rig.blend", "-o", "{tmp}/a.glb"], "unsupported character file type"),
    (["{bvh}", "-o", "/proc/fva_nope/a.glb"], "cannot create output folder"),
])
def test_cli_export_errors(args, message, cmu_dir, tmp_path):
    args = [a.format(tmp=tmp_path, bvh=cmu_dir / "02_01_mb.bvh") for a in args]
    result = CliRunner().invoke(main, ["export", *args])
    assert result.exit_code == 2
    assert result.output.startswith("error: ") and message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not list(tmp_path.glob("a.*")) and not list(tmp_path.glob(".a.*"))
