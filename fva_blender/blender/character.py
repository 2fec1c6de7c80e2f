"""Characters in Blender: the built-in mannequins and imported Mixamo rigs.

``build_character(rig)`` returns a :class:`Character`: the armature object, its skinned meshes,
and the armature as a project ``Skeleton`` in **world metres, Z-up** (an imported Xbot armature
object has scale 0.01 and bones in centimetres; the skeleton hides that). Motions retargeted onto
``character.skeleton`` are written by ``animation.apply_motion``.

Built-in characters (``"default"`` = model A, ``"default-b"`` = model B) come from
``rigs/model_*.toml``: each edit bone is set from ``core.skeleton.bone_matrix(head, tail, z_axis)``
so ``bone.matrix_local`` equals the numpy rest frames, and the mannequin body from
``mannequin.py`` is skinned to it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy
import numpy as np
from mathutils import Matrix

from fva_blender.blender import mannequin
from fva_blender.retarget import facing
from fva_blender.core.skeleton import Skeleton, bone_matrix, skeleton_from_bones
from fva_blender.errors import FVAError, RigError
from fva_blender.io import gltf_skin
from fva_blender.retarget.maps import IMPORT_EXTENSIONS, RigMap, load_map, normalize_name
# Bones a rig may lack without harm (the motion never needs them): matched on the normalised name.
OPTIONAL_BONE_HINTS = ("eye", "thumb", "index", "middle", "ring", "pinky", "toeend", "headtopend")


@dataclass
class Character:
    """A character in the current Blender scene.

    rig : the bpy armature object.
    meshes : bpy mesh objects deformed by ``rig``.
    skeleton : the armature as a ``Skeleton`` in world metres (Z-up), bones parents first;
        ``skeleton.names`` are the bone names.
    rig_map : the name map (``mixamo``) for retargeting onto this character.
    height_m : standing height (floor to top of the head) in metres, at rest.
    name : ``model_a``, ``model_b`` or the imported file's stem.
    source : the rig TOML or the imported file.
    materials : the built-in body's materials in ``mannequin.COLOR_PARTS`` order (empty for imports).
    rest_turn_deg : how far an imported character was turned (about the world origin) to face -Y,
        Z up, as its bones said (``retarget.facing``); 0 for characters that already did.
    rest_from_bind : for a glTF saved in a pose, how far the character was moved back onto the
        bind pose of its skin (``stand_on_bind_pose``); empty when it already stood on it.

    ``skeleton`` reflects the armature object's transform when it was built; after moving the
    object, refresh it with ``skeleton_of(character.rig)`` before retargeting.
    """

    rig: object
    meshes: list
    skeleton: Skeleton
    rig_map: RigMap
    height_m: float
    name: str
    source: str = ""
    materials: list = field(default_factory=list)
    rest_turn_deg: float = 0.0
    rest_from_bind: dict = field(default_factory=dict)


def build_character(rig: str | Path, *, collection=None, verbose: bool = False) -> Character:
    """Create a character in the current scene.

    rig : ``"default"`` (model A), ``"default-b"`` (model B), a character TOML like
        ``rigs/model_a.toml``, or a path to a Mixamo-rigged ``.glb``/``.gltf``/``.fbx`` file.
    collection : bpy collection to put the objects in (default: the scene's master collection);
        it must be linked into the current scene.
    verbose : show the importers' log output (otherwise silenced).
    Raises ``FVAError`` for a missing file or an unsupported extension, ``RigError`` when the
    armature lacks bones a retargeted motion needs.
    """
    collection = collection or bpy.context.scene.collection
    path = Path(rig).expanduser()
    if mannequin.definition_path(rig) is not None or path.suffix.lower() == ".toml":
        return _build_builtin(mannequin.load_definition(rig), collection)
    if not path.suffix:
        raise FVAError(f"unknown built-in character '{rig}'; expected default, default-b, or a path to a "
                       f"{', '.join(IMPORT_EXTENSIONS)} or character .toml file")
    if path.suffix.lower() not in IMPORT_EXTENSIONS:
        raise FVAError(f"unsupported character file type '{path.suffix}'; expected one of "
                       f"{', '.join(IMPORT_EXTENSIONS)}, a character .toml or a built-in rig (default, default-b)",
                       path=path)
    if not path.is_file():
        raise FVAError("character file not found", path=path)
    return _import_character(path.resolve(), collection, verbose)


# ----------------------------------------------------------------------------- built-in


def _build_builtin(defn: mannequin.CharacterDef, collection) -> Character:
    rig = _armature_from_bones(defn.name, defn.bones, collection)
    mesh_ob, materials = _body_object(defn, rig, collection)
    skeleton = skeleton_of(rig)
    rig_map = load_map("mixamo")
    rig_map.resolve(skeleton, where=defn.path)
    return Character(rig=rig, meshes=[mesh_ob], skeleton=skeleton, rig_map=rig_map,
                     height_m=_height(rig, [mesh_ob]), name=defn.name, source=defn.path, materials=materials)


def _armature_from_bones(name: str, bones, collection):
    """An armature object whose bones are exactly ``bones`` (``mannequin.BoneDef``, metres)."""
    arm = bpy.data.armatures.new(name)
    rig = bpy.data.objects.new(name, arm)
    collection.objects.link(rig)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = rig  # mode_set needs an active object
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        for b in bones:
            eb = arm.edit_bones.new(b.name)
            m = np.eye(4)
            m[:3, :3] = bone_matrix(b.head, b.tail, b.z_axis)
            m[:3, 3] = b.head
            eb.head, eb.tail = (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)
            eb.matrix = Matrix(m.tolist())      # sets head and roll, keeps length
            eb.length = float(np.linalg.norm(b.tail - b.head))
            if b.parent:
                eb.parent = arm.edit_bones[b.parent]
            eb.use_connect = False          # Mixamo rigs are unconnected; keeps locations free
            eb.use_deform = True
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous
    for pb in rig.pose.bones:
        pb.rotation_mode = "QUATERNION"
    arm.display_type = "STICK"
    return rig


def _body_object(defn: mannequin.CharacterDef, rig, collection):
    """The mannequin mesh object, skinned to ``rig`` (vertex groups + Armature modifier)."""
    body = mannequin.build_body(defn)
    me = mesh_from_arrays(f"{defn.name}_body", body.vertices, body.faces)
    me.polygons.foreach_set("material_index", body.material_index.astype(np.int32))
    materials = [_material(f"{defn.name}_{part}", defn.colors[part]) for part in body.materials]
    for mat in materials:
        me.materials.append(mat)
    me.shade_smooth()
    ob = bpy.data.objects.new(f"{defn.name}_body", me)
    collection.objects.link(ob)
    set_weights(ob, body.bones, body.weights)
    ob.parent = rig
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = rig
    return ob, materials


def mesh_from_arrays(name: str, vertices: np.ndarray, faces: np.ndarray):
    """A bpy mesh from ``vertices (V, 3)`` and triangle ``faces (T, 3)``, built in bulk."""
    me = bpy.data.meshes.new(name)
    n_v, n_f = len(vertices), len(faces)
    me.vertices.add(n_v)
    me.vertices.foreach_set("co", np.asarray(vertices, np.float32).ravel())
    me.loops.add(3 * n_f)
    me.loops.foreach_set("vertex_index", np.asarray(faces, np.int32).ravel())
    me.polygons.add(n_f)
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * n_f, 3, dtype=np.int32))
    me.update()
    if me.validate(verbose=False):
        raise RuntimeError(f"mesh '{name}' needed repairs: the generator produced invalid faces")
    return me


def set_weights(ob, bones, weights: np.ndarray) -> None:
    """Vertex groups named ``bones`` with ``weights (V, len(bones))``; zero weights are skipped.

    ``VertexGroup.add`` takes one weight per call, so weights are quantised to 1/1024 and added
    per distinct value (a few hundred calls instead of one per vertex).
    """
    q = np.round(np.asarray(weights) * 1024).astype(np.int32)
    for k, bone in enumerate(bones):
        vg = ob.vertex_groups.new(name=bone)
        col = q[:, k]
        for value in np.unique(col[col > 0]):
            vg.add(np.flatnonzero(col == value).tolist(), float(value) / 1024.0, "REPLACE")


def _material(name: str, rgb) -> object:
    """A plain diffuse material: Workbench uses ``diffuse_color``, Cycles/EEVEE the BSDF."""
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = (*rgb, 1.0)
    mat.roughness = 0.6
    bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree else None
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
        bsdf.inputs["Roughness"].default_value = 0.6
    return mat


# ----------------------------------------------------------------------------- imported


def _import_character(path: Path, collection, verbose: bool = False) -> Character:
    before = {o.name for o in bpy.data.objects}
    actions_before = set(bpy.data.actions)
    with session.quiet(verbose):
        try:
            if path.suffix.lower() == ".fbx":
                bpy.ops.import_scene.fbx(filepath=str(path), use_anim=False, ignore_leaf_bones=False,
                                         automatic_bone_orientation=False)
            else:
                # TEMPERANCE points bones at a child (lengths of centimetres, not metres), and
                # the bone-shape Icosphere would otherwise land in the scene.
                bpy.ops.import_scene.gltf(filepath=str(path), bone_heuristic="TEMPERANCE",
                                          disable_bone_shape=True, import_shading="NORMALS")
        except RuntimeError as exc:
            raise FVAError(f"Blender could not import the character: {str(exc).strip()}", path=path) from None
    new = [o for o in bpy.data.objects if o.name not in before]
    rig = _pick_armature([o for o in new if o.type == "ARMATURE"], path)
    meshes = [o for o in new if o.type == "MESH" and _deformed_by(o, rig)]
    _show_base_colour_textures(meshes)
    _drop_imported_animation(rig, meshes, actions_before)
    for ob in [rig, *meshes]:
        _move_to(ob, collection)
    for ob in new:
        if ob is not rig and ob not in meshes:
            bpy.data.objects.remove(ob)   # cameras, lights, stray empties from the file
    for pb in rig.pose.bones:       # the pose the file was saved in is not the character
        pb.rotation_mode = "QUATERNION"
        pb.matrix_basis = Matrix.Identity(4)
    bpy.context.view_layer.update()
    moved = stand_on_bind_pose(rig, meshes, path) if path.suffix.lower() in (".glb", ".gltf") else {}
    skeleton = skeleton_of(rig)
    rig_map = load_map("mixamo")
    _check_bones(skeleton, rig_map, path)
    turned = face_convention(rig, meshes, skeleton, rig_map)
    if turned:
        skeleton = skeleton_of(rig)
    return Character(rig=rig, meshes=meshes, skeleton=skeleton, rig_map=rig_map,
                     height_m=_height(rig, meshes), name=path.stem, source=str(path), rest_turn_deg=turned,
                     rest_from_bind=moved)


BIND_MOVE_TOLERANCE_M = 1e-4      # rest heads this close to the skin's bind pose stand on it already
BIND_RIGID_TOLERANCE_M = 5e-3     # the rest must be the bind pose moved as a whole (else left alone)


def stand_on_bind_pose(rig, meshes, path: Path) -> dict:
    """Move a glTF character saved in a pose back onto its skin's bind pose; returns what was done.

    Blender rebuilds the rest pose from the inverse bind matrices except at the root joint, which
    keeps the TRS it was saved with (``io.gltf_skin``): the whole figure, bones and re-bound mesh,
    is then the bind pose moved rigidly by the saved hips' offset. Undoing that move (about the
    world origin, the rig and its meshes together) makes every rest measurement the bind pose's.
    """
    try:
        bind = gltf_skin.bind_positions(path)
    except RigError as exc:         # Blender imported the file: a skin we cannot read leaves it as imported
        return {"moved": False, "reason": exc.message}
    names, _, heads, _ = world_rest(rig)
    common = [k for k, n in enumerate(names) if n in bind]
    if len(common) < 3:
        return {}
    bind_xyz = np.array([bind[names[k]] for k in common])
    r, t, residual = gltf_skin.rigid_fit(heads[common], bind_xyz)
    offset = float(np.abs(bind_xyz @ r.T + t - bind_xyz).max())
    if offset <= BIND_MOVE_TOLERANCE_M or residual > BIND_RIGID_TOLERANCE_M:
        return {} if offset <= BIND_MOVE_TOLERANCE_M else {"residual_m": round(residual, 4), "moved": False}
    undo = np.eye(4)
    undo[:3, :3], undo[:3, 3] = r.T, -r.T @ t
    _transform_group(rig, meshes, undo)
    return {"moved": True, "largest_offset_m": round(offset, 4), "turned_deg": round(facing.turn_degrees(r), 3),
            "shift_m": [round(float(x), 4) for x in t]}


def _transform_group(rig, meshes, m: np.ndarray) -> None:
    """``m (4, 4)`` applied in world space to the rig and its meshes (children follow their parent)."""
    mat = Matrix(m.tolist())
    group = {rig, *meshes}
    for ob in group:
        if ob.parent not in group:
            ob.matrix_world = mat @ ob.matrix_world
    bpy.context.view_layer.update()


def face_convention(rig, meshes, skeleton: Skeleton, rig_map: RigMap) -> float:
    """Turn the rig and its meshes about the world origin so the character faces -Y with Z up
    (``retarget.facing.rest_turn`` reads its axes from the bones); returns the angle in degrees."""
    turn = facing.rest_turn(skeleton, rig_map)
    if np.array_equal(turn, np.eye(3)):
        return 0.0
    m = np.eye(4)
    m[:3, :3] = turn
    _transform_group(rig, meshes, m)
    return round(facing.turn_degrees(turn), 6)


def base_colour_image(mat):
    """The image texture node feeding a material's Principled BSDF Base Color (None if there is none)."""
    nodes = mat.node_tree.nodes if mat is not None and mat.node_tree else ()
    todo = [b.inputs["Base Color"] for b in nodes if b.type == "BSDF_PRINCIPLED"]
    seen = set()
    while todo:
        for link in todo.pop().links:
            node = link.from_node
            if node.type == "TEX_IMAGE" and node.image is not None:
                return node
            if node.name not in seen:
                seen.add(node.name)
                todo.extend(node.inputs)
    return None


def _show_base_colour_textures(meshes) -> None:
    """Make each material's base-colour image its active texture node: the one Workbench's
    TEXTURE colour mode draws (otherwise it may pick a normal or roughness map)."""
    for ob in meshes:
        for slot in ob.material_slots:
            node = base_colour_image(slot.material)
            if node is not None:
                slot.material.node_tree.nodes.active = node


def _pick_armature(armatures, path: Path):
    if not armatures:
        raise RigError("the file contains no armature (a rigged character is needed)", path=path)
    # A file with several armatures: the one with the most bones is the character.
    return max(armatures, key=lambda o: len(o.data.bones))


def _deformed_by(mesh_ob, rig) -> bool:
    return any(m.type == "ARMATURE" and m.object == rig for m in mesh_ob.modifiers) or mesh_ob.parent == rig


def _drop_imported_animation(rig, meshes, actions_before) -> None:
    """Remove the file's own clips (Xbot ships seven as NLA tracks) so only ours play/export."""
    for ob in [rig, *meshes]:
        ad = ob.animation_data
        if ad is not None:
            ad.action = None
            for track in list(ad.nla_tracks):
                ad.nla_tracks.remove(track)
    for act in list(bpy.data.actions):
        if act not in actions_before:
            bpy.data.actions.remove(act)


def _move_to(ob, collection) -> None:
    for c in list(ob.users_collection):
        if c != collection:
            c.objects.unlink(ob)
    if collection not in ob.users_collection:
        collection.objects.link(ob)


def _check_bones(skeleton: Skeleton, rig_map: RigMap, path: Path) -> None:
    """``RigError`` naming the mapped bones the armature lacks (optional ones excepted)."""
    have = {normalize_name(n) for n in skeleton.names}
    missing = [bone for canon, bone in rig_map.joints.items() if normalize_name(bone) not in have]
    required = [b for b in missing if not any(h in normalize_name(b) for h in OPTIONAL_BONE_HINTS)]
    if required:
        raise RigError(f"the armature lacks required bones: {', '.join(required)} "
                       f"(expected Mixamo names, e.g. 'mixamorig:Hips')", path=path)
    rig_map.resolve(skeleton, where=str(path))


# ----------------------------------------------------------------------------- skeleton


def bone_order(rig) -> list:
    """The armature's bones under its main root, parents before children (depth first).

    The main root is the one with the most descendants: extra roots such as the glTF exporter's
    ``neutral_bone`` (added for unskinned vertices) carry no motion and are left out.
    """
    roots = [b for b in rig.data.bones if b.parent is None]
    if not roots:
        raise RigError(f"armature '{rig.name}' has no bones")
    root = max(roots, key=lambda b: len(b.children_recursive))
    order, stack = [], [root]
    while stack:
        b = stack.pop()
        order.append(b)
        stack.extend(reversed(b.children))
    return order


def world_rest(rig) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Bone names (parents first), parent indices ``(J,)``, rest heads ``(J, 3)`` in world metres
    and rest frames ``(J, 3, 3)`` in world axes, from ``head_local``/``matrix_local`` and the
    object's ``matrix_world`` (uniform scale required)."""
    bones = bone_order(rig)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([-1 if b.parent is None else index[b.parent.name] for b in bones])
    mw = np.array(rig.matrix_world)
    scale = np.linalg.norm(mw[:3, :3], axis=0)
    if np.ptp(scale) > 1e-6 * scale.max():
        raise RigError(f"armature '{rig.name}' has non-uniform object scale {np.round(scale, 6)}; "
                       "apply the scale before using it")
    obj_rot = mw[:3, :3] / scale
    heads = np.array([(mw @ np.r_[b.head_local, 1.0])[:3] for b in bones])
    rests = np.array([obj_rot @ np.array(b.matrix_local)[:3, :3] for b in bones])
    return names, parents, heads, rests


def skeleton_of(rig) -> Skeleton:
    """The armature as a project ``Skeleton`` in world metres, Z-up (see module docstring)."""
    names, parents, heads, rests = world_rest(rig)
    return skeleton_from_bones(names, parents, heads, rests)


def evaluated_vertices(ob, depsgraph) -> np.ndarray:
    """(V, 3) world positions (metres) of mesh object ``ob`` as ``depsgraph`` evaluates it (skinned).
    Read from the evaluated object's own mesh: no copy (``to_mesh``) is made."""
    ev = ob.evaluated_get(depsgraph)
    co = np.empty(3 * len(ev.data.vertices), np.float32)
    ev.data.vertices.foreach_get("co", co)
    mw = np.array(ev.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def _height(rig, meshes) -> float:
    """Floor-to-crown height at rest: the evaluated meshes' vertices if any, else the bone heads.
    (The pose is at rest and the scene updated by now: a bounding box kept from the pose the file
    was saved in would measure that pose.)"""
    dg = bpy.context.evaluated_depsgraph_get()
    zs = []
    for ob in meshes:
        ev = ob.evaluated_get(dg)
        co = np.empty(3 * len(ev.data.vertices), np.float32)
        ev.data.vertices.foreach_get("co", co)
        # homogeneous, in float64: for an unrotated object the same sums the mesh's box corners gave
        local = np.c_[co.reshape(-1, 3).astype(float), np.ones(len(co) // 3)]
        zs.append(local @ np.array(ev.matrix_world)[2])
    zs = np.concatenate(zs) if zs else world_rest(rig)[2][:, 2]
    return float(zs.max() - zs.min())
