"""Exporting an animated character for game engines and AR runtimes: ``.glb`` (glTF 2.0) or ``.fbx``.

``export_character`` writes the armature, its skinned meshes and the scene's evaluated animation
(base gait plus any NLA layers, baked one key per frame) as **one clip** covering the scene's
frame range. The file appears atomically: the exporter writes a temporary name in the target
folder, keeping the extension because both exporters pick the format from it, and it is renamed
when complete.

``import_for_check`` reads such a file back into the current scene the way the acceptance test
needs it (FBX: ``anim_offset=0``; glTF: the scene fps set first, since the importer converts
seconds to frames at the scene's rate).
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import contextlib
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from fva_blender.errors import FVAError
from fva_blender.io.atomic import atomic_path

EXPORT_EXTENSIONS = (".glb", ".fbx")


def export_character(character, path: str | Path, fps: float, *, verbose: bool = False) -> Path:
    """Write ``character`` with its animation to ``path`` (``.glb`` or ``.fbx``); returns the path.

    fps : frame rate of the file's timeline (the scene is set to it while exporting).
    The clip spans the scene's frame range (``apply_motion`` sets it to the motion).
    Raises ``FVAError`` for another extension or an unwritable folder.
    """
    path = Path(path).expanduser()
    ext = path.suffix.lower()
    if ext not in EXPORT_EXTENSIONS:
        raise FVAError(f"unsupported export format '{path.suffix}'; expected .glb or .fbx", path=path)
    scene = bpy.context.scene
    objects = [character.rig, *character.meshes]
    with atomic_path(path) as tmp, _scene_state(scene, objects), session.quiet(verbose):
        session.set_fps(fps, scene)
        try:
            if ext == ".glb":
                _export_gltf(tmp)
            else:
                _export_fbx(tmp)
        except RuntimeError as exc:
            raise FVAError(f"Blender could not export: {str(exc).strip()}", path=path) from None
    return path.resolve()


def _export_gltf(tmp: Path, animations: bool = True, apply_modifiers: bool = False) -> None:
    # SCENE mode bakes what the scene evaluates (gait + layers) into a single animation.
    bpy.ops.export_scene.gltf(
        filepath=str(tmp), export_format="GLB", use_selection=True, export_animations=animations,
        export_apply=apply_modifiers,
        export_animation_mode="SCENE", export_nla_strips_merged_animation_name="gait",
        export_force_sampling=True, export_frame_step=1, export_anim_slide_to_zero=True,
        export_optimize_animation_size=False, export_reset_pose_bones=True,
        export_rest_position_armature=True, export_def_bones=False, export_leaf_bone=False,
        export_skins=True, export_morph=False, export_cameras=False, export_lights=False,
        export_yup=True)


def _export_fbx(tmp: Path) -> None:
    # Neither "all actions" nor "NLA strips": bake the scene's evaluated animation as one take.
    bpy.ops.export_scene.fbx(
        filepath=str(tmp), use_selection=True, object_types={"ARMATURE", "MESH"},
        add_leaf_bones=False, bake_anim=True, bake_anim_use_all_bones=True,
        bake_anim_use_nla_strips=False, bake_anim_use_all_actions=False,
        bake_anim_force_startend_keying=True, bake_anim_step=1.0, bake_anim_simplify_factor=0.0,
        primary_bone_axis="Y", secondary_bone_axis="X", armature_nodetype="NULL",
        use_armature_deform_only=False, path_mode="AUTO")


@contextlib.contextmanager
def _scene_state(scene, objects):
    """Select exactly ``objects`` for the exporter, then restore selection, active and frame."""
    view_layer = bpy.context.view_layer
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    frame, fps, base = scene.frame_current, scene.render.fps, scene.render.fps_base
    try:
        for o in selected:
            o.select_set(False)
        for o in objects:
            o.select_set(True)
        view_layer.objects.active = objects[0]
        yield
    finally:
        for o in objects:
            o.select_set(False)
        for o in selected:
            if o.name in view_layer.objects:
                o.select_set(True)
        view_layer.objects.active = active
        scene.render.fps, scene.render.fps_base = fps, base
        scene.frame_set(frame)


def import_for_check(path: str | Path, fps: float):
    """Import an exported ``.glb``/``.fbx`` into the current scene; return its armature object.

    The scene fps is set to ``fps`` first (glTF converts seconds to frames at the scene rate);
    FBX keys are not offset (the importer's default ``anim_offset`` is 1 frame).
    """
    path = Path(path)
    session.set_fps(fps)
    before = set(bpy.data.objects)
    with session.quiet():
        if path.suffix.lower() == ".fbx":
            bpy.ops.import_scene.fbx(filepath=str(path), anim_offset=0.0, ignore_leaf_bones=False)
        else:
            bpy.ops.import_scene.gltf(filepath=str(path), disable_bone_shape=True)
    armatures = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
    if len(armatures) != 1:
        raise FVAError(f"expected one armature in the exported file, found {len(armatures)}", path=path)
    return armatures[0]


def export_rest_character(rig, out: str | Path, *, detail: float = 1.0, verbose: bool = False) -> dict:
    """The character ``rig`` in its rest pose, without animation, as ``.glb`` (for a live runtime
    that poses the bones itself, ``fva scenario live``); returns facts about it (bones, seconds).

    detail : fraction of the mesh's triangles to keep (Blender's collapse decimation, before the
    armature so the skin weights follow); 1 keeps the mesh as it is. A software-rendered page
    skins every vertex on the CPU, so the live page asks for a lighter mesh.
    """
    import time

    from fva_blender.blender.character import build_character

    out = Path(out)
    if out.suffix.lower() != ".glb":
        raise FVAError(f"the live character is written as .glb, got '{out.suffix}'", path=out)
    if not 0.0 < detail <= 1.0:
        raise FVAError(f"detail must be in (0, 1], got {detail:g}")
    t0 = time.perf_counter()
    session.reset()
    character = build_character(rig, verbose=verbose)
    objects = [character.rig, *character.meshes]
    triangles = 0
    for mesh in character.meshes:
        if detail < 1.0:
            mod = mesh.modifiers.new("live_detail", "DECIMATE")
            mod.ratio = detail
            mod.use_collapse_triangulate = True
            with bpy.context.temp_override(object=mesh):
                bpy.ops.object.modifier_move_to_index(modifier=mod.name, index=0)
        corners = np.empty(len(mesh.data.polygons), np.int64)
        mesh.data.polygons.foreach_get("loop_total", corners)
        triangles += int((corners - 2).sum())
    with atomic_path(out) as tmp, _scene_state(bpy.context.scene, objects), session.quiet(verbose):
        try:
            _export_gltf(tmp, animations=False, apply_modifiers=detail < 1.0)
        except RuntimeError as exc:
            raise FVAError(f"Blender could not export: {str(exc).strip()}", path=out) from None
    sk = character.skeleton
    return {"file": str(out.resolve()), "character": character.name, "detail": detail,
            "source_triangles": triangles, "bones": list(sk.names),
            "parents": sk.parents.tolist(), "offsets": sk.offsets.tolist(),
            "rest_rotations": sk.rest_rotations.tolist(), "export_s": round(time.perf_counter() - t0, 3),
            "blender_version": bpy.app.version_string}


@dataclass(frozen=True)
class ExportResult:
    """What ``export_bvh`` wrote: the file, the character, clip frames and rate, bone count."""

    path: Path
    character: str
    n_frames: int
    fps: float
    n_bones: int
    sidecar: Path | None = None
    warnings: tuple[str, ...] = ()


def export_bvh(src: str | Path, rig: str | Path, out: str | Path, *, fps: float = 30.0,
               in_place: bool = False, verbose: bool = False, feet: str = "lock") -> ExportResult:
    """The whole ``fva export`` job: read ``src`` (BVH), retarget onto ``rig`` (``default``,
    ``default-b`` or a Mixamo file), write the animated character to ``out`` (.glb/.fbx).

    Bad input fails before Blender does any work: unknown output extension, unwritable folder,
    unreadable BVH (``FVAError`` subclasses). ``feet`` : footskate cleanup ``off|floor|lock``.
    """
    from fva_blender.blender.soles import character_sole
    from fva_blender.retarget.footskate import check_mode, levelled_reference
    from fva_blender.blender.animation import apply_motion
    from fva_blender.blender.character import build_character
    from fva_blender.io.atomic import check_writable_dir
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import retarget_with_reference

    out = Path(out)
    if out.suffix.lower() not in EXPORT_EXTENSIONS:
        raise FVAError(f"unsupported export format '{out.suffix}'; expected .glb or .fbx", path=out)
    if fps <= 0:
        raise FVAError(f"--fps must be positive, got {fps:g}")
    check_writable_dir(out)
    check_mode(feet)
    source = read_bvh(src)
    session.reset()
    character = build_character(rig, verbose=verbose)
    sole = character_sole(character) if feet != "off" else None
    motion, off = retarget_with_reference(source, character.skeleton, target_map=character.rig_map, fps=fps,
                                          in_place=in_place, feet=feet, sole=sole)
    reference = None if off is None else levelled_reference(off, motion.meta["feet"])
    apply_motion(character, motion)
    from fva_blender.blender import qa
    facts = {"job": "export", "character": {"name": character.name, "source": character.source}}
    warnings = tuple(qa.annotate(character, motion, facts, reference=reference))
    path = export_character(character, out, fps, verbose=verbose)
    sidecar = _write_export_sidecar(path, facts, src)
    return ExportResult(path=path, character=character.name, n_frames=motion.n_frames, fps=float(fps),
                        n_bones=len(character.skeleton.names), sidecar=sidecar, warnings=warnings)


def _write_export_sidecar(path: Path, facts: dict, src) -> Path:
    """``agent.glb`` -> ``agent.glb.json`` beside it (a .glb and an .fbx of one agent may share a
    folder): the source's hash and the ``qa`` block."""
    import json

    from fva_blender.blender.render import sha256_file
    from fva_blender.io.atomic import write_text_atomic

    doc = {"export": path.name, "inputs": {"motion": {"path": str(Path(src).resolve()), "sha256": sha256_file(src)}},
           **facts, "blender_version": bpy.app.version_string}
    return write_text_atomic(path.with_name(path.name + ".json"), json.dumps(doc, indent=2, default=str) + "\n")
