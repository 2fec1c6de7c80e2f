"""Writing motions into Blender 5.0 actions, layering clips, and reading poses back.

Every Blender-version-specific animation call lives here (5.0 slotted/layered actions:
Action -> slot + layer -> keyframe strip -> channelbag(slot) -> fcurves; notes §2).

Layers, bottom to top (Blender evaluates the NLA stack upwards; the active action sits above
every track, so once a layer exists the gait moves into the bottom track):

1. ``apply_motion``: the base gait. Alone it is the armature's active action (simplest to
   play, bake and export).
2. ``add_override(character, motion, bones, influence)``: a clip that REPLACEs the rotations
   of ``bones`` only (e.g. an upper-body gesture over a walk); other bones keep the gait.
   ``influence`` is a constant or a per-frame ``(F,)`` curve (fade gestures in and out).
   Blender blends REPLACE per component, so the override's quaternions are flipped onto the
   hemisphere of the gait underneath first; the result is the normalised lerp.
3. ``add_rotation_offsets(character, {bone: (F, 4)})``: per-frame local offsets COMBINEd on top:
   ``basis = below * offset`` (Hamilton product, offset applied in the bone's posed frame), e.g.
   a gaze correction on neck and head, with the gait and gestures still underneath.
   ``local_offsets_from_world`` converts world-axis turns (e.g. a yaw toward the viewer) into
   such local offsets for the pose the layers below produce.

``clear_animation`` removes all of it. ``sample_world_pose`` evaluates the armature for given
frames and returns world joint positions/orientations for checks and fast skeleton drawing.
"""
from __future__ import annotations

import contextlib

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy
import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion

BASE_TRACK = "fva_base"
LINEAR = 1  # Blender's enum value for keyframe interpolation 'LINEAR' (0 CONSTANT, 2 BEZIER)


def _rot_path(bone: str) -> str:
    return f'pose.bones["{bone}"].rotation_quaternion'


def _loc_path(bone: str) -> str:
    return f'pose.bones["{bone}"].location'


def new_action(rig, name: str):
    """An empty layered action with one slot for ``rig`` and its channelbag."""
    act = bpy.data.actions.new(name)
    slot = act.slots.new(id_type="OBJECT", name=rig.name)
    bag = act.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    return act, slot, bag


def write_channels(bag, path: str, values: np.ndarray, frame_start: int, group: str) -> None:
    """One LINEAR fcurve per column of ``values (F, C)``, keyed on frames ``frame_start + k``."""
    values = np.asarray(values, float)
    n = values.shape[0]
    co = np.empty((n, 2), np.float32)
    co[:, 0] = frame_start + np.arange(n)
    interp = np.full(n, LINEAR, np.int32)
    for c in range(values.shape[1]):
        fc = bag.fcurves.new(path, index=c, group_name=group)
        fc.keyframe_points.add(n)
        co[:, 1] = values[:, c]
        fc.keyframe_points.foreach_set("co", co.ravel())
        fc.keyframe_points.foreach_set("interpolation", interp)
        fc.update()  # without it the handles stay at (0, 0) and in-betweens are wrong


def root_locations(rig, bone_name: str, root_positions: np.ndarray) -> np.ndarray:
    """Pose-bone ``location (F, 3)`` (armature units, bone rest frame) that puts the bone's head
    at ``root_positions (F, 3)`` world metres: ``R_rest^T (M_world^-1 p - head_local)``."""
    bone = rig.data.bones[bone_name]
    inv = np.linalg.inv(np.array(rig.matrix_world))
    p_arm = np.c_[root_positions, np.ones(len(root_positions))] @ inv.T
    r_rest = np.array(bone.matrix_local)[:3, :3]
    return (p_arm[:, :3] - np.array(bone.head_local)) @ r_rest


def _check_bones(rig, names) -> None:
    missing = [n for n in names if n not in rig.pose.bones]
    if missing:
        raise ValueError(f"armature '{rig.name}' has no bones {missing[:8]} (motion on another skeleton?)")


def clear_animation(character) -> None:
    """Remove the armature's action, all NLA tracks (and their clips once unused) and any pose."""
    rig = character.rig
    ad = rig.animation_data_create()
    used = [ad.action] + [s.action for t in ad.nla_tracks for s in t.strips]
    ad.action = None
    for track in list(ad.nla_tracks):
        ad.nla_tracks.remove(track)
    for act in {a for a in used if a is not None}:
        if act.users == 0:  # orphaned clips would otherwise pile up over repeated jobs
            bpy.data.actions.remove(act)
    for pb in rig.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.location = (0.0, 0.0, 0.0)
        pb.scale = (1.0, 1.0, 1.0)


def apply_motion(character, motion: Motion, *, name: str = "gait", frame_start: int = 1):
    """Write ``motion`` as the character's base animation and return the bpy Action.

    motion : on ``character.skeleton`` (or a skeleton with the same bone names):
        ``rotations (F, J, 4)`` wxyz basis quaternions, ``root_positions (F, 3)`` root head in
        world metres, ``fps``.
    Keys are LINEAR, one per frame on Blender frames ``frame_start .. frame_start + F - 1``. The
    scene's fps and frame range are set to the motion. Previous layers are removed.
    """
    rig = character.rig
    names = motion.skeleton.names
    _check_bones(rig, names)
    if motion.translations is not None and not np.all(np.isnan(motion.translations[:, 1:])):
        raise ValueError("motions with animated non-root translations cannot be written to an armature")
    clear_animation(character)
    act, slot, bag = new_action(rig, name)
    quats = rot.make_continuous(np.asarray(motion.rotations, float))  # LINEAR keys need one hemisphere
    for j, bone in enumerate(names):
        write_channels(bag, _rot_path(bone), quats[:, j], frame_start, bone)
    locs = root_locations(rig, names[0], np.asarray(motion.root_positions, float))
    write_channels(bag, _loc_path(names[0]), locs, frame_start, names[0])
    _assign(rig, act, slot)
    session.set_fps(motion.fps)
    session.set_frame_range(frame_start, motion.n_frames)
    return act


def _assign(rig, act, slot) -> None:
    ad = rig.animation_data_create()
    ad.action = act
    ad.action_slot = slot  # required: auto-selection only works when the slot is named after the object


def action_frame_range(act) -> tuple[float, float]:
    """First and last keyed frame of an action."""
    lo, hi = act.frame_range
    return float(lo), float(hi)


# ----------------------------------------------------------------------------- layers


def _push_base_to_nla(rig):
    """Move the active action into the bottom NLA track (once); return that track."""
    ad = rig.animation_data_create()
    if BASE_TRACK in ad.nla_tracks:
        return ad.nla_tracks[BASE_TRACK]
    if ad.action is None:
        raise ValueError("apply_motion first: there is no base gait to layer on")
    act, slot = ad.action, ad.action_slot
    lo, _ = action_frame_range(act)
    track = ad.nla_tracks.new()
    track.name = BASE_TRACK
    strip = track.strips.new(act.name, int(lo), act)
    strip.action_slot = slot
    strip.extrapolation = "HOLD"
    strip.blend_type = "REPLACE"
    ad.action = None
    return track


def _add_layer(rig, act, slot, frame_start: int, blend: str, influence, name: str):
    ad = rig.animation_data
    top = ad.nla_tracks[len(ad.nla_tracks) - 1]
    track = ad.nla_tracks.new(prev=top)
    track.name = name
    strip = track.strips.new(name, int(frame_start), act)
    strip.action_slot = slot
    strip.blend_type = blend
    strip.extrapolation = "NOTHING"  # outside its frames a layer leaves the ones below alone
    _set_influence(strip, influence, frame_start)
    return strip


def _set_influence(strip, influence, frame_start: int) -> None:
    values = np.atleast_1d(np.asarray(influence, float))
    if values.size == 1 and values[0] == 1.0:
        return  # the default: full influence, no curve needed
    if np.any((values < 0) | (values > 1)):
        raise ValueError("influence must lie in 0..1")
    # Enabling animated influence creates an fcurve keyed (start, 0.0): overwrite its keys.
    strip.use_animated_influence = True
    fc = strip.fcurves.find("influence")
    if values.size == 1:
        values = np.repeat(values, 2)
        frames = np.array([strip.frame_start, strip.frame_end])
    else:
        frames = frame_start + np.arange(values.size)
    fc.keyframe_points.clear()
    fc.keyframe_points.add(values.size)
    fc.keyframe_points.foreach_set("co", np.c_[frames, values].astype(np.float32).ravel())
    fc.keyframe_points.foreach_set("interpolation", np.full(values.size, LINEAR, np.int32))
    fc.update()


def _base_quaternions(rig, bone: str, frames: np.ndarray) -> np.ndarray | None:
    """The base gait's quaternion keys of ``bone`` at ``frames`` (linear in-betweens), or None."""
    strip = rig.animation_data.nla_tracks[BASE_TRACK].strips[0]
    bag = strip.action.layers[0].strips[0].channelbag(strip.action_slot)
    out = np.empty((len(frames), 4))
    for c in range(4):
        fc = bag.fcurves.find(_rot_path(bone), index=c) if bag else None
        if fc is None:
            return None
        co = np.empty(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[:, c] = np.interp(frames, co[0::2], co[1::2])
    return out


def add_override(character, motion: Motion, bones, *, influence=1.0, name: str = "override",
                 frame_start: int = 1):
    """Layer ``motion``'s rotations of ``bones`` over the gait (REPLACE); returns the NLA strip.

    motion : on the character's skeleton (same bone names); its root position is not used.
    bones : bone names to override (e.g. the upper body); the others keep the layers below.
    influence : 0..1, a constant or per-frame ``(F,)`` from ``frame_start``.
    """
    rig = character.rig
    bones = list(bones)
    _check_bones(rig, bones)
    _push_base_to_nla(rig)
    act, slot, bag = new_action(rig, name)
    frames = frame_start + np.arange(motion.n_frames, dtype=float)
    quats = rot.make_continuous(np.asarray(motion.rotations, float))
    for bone in bones:
        q = quats[:, motion.skeleton.index(bone)]
        base = _base_quaternions(rig, bone, frames)
        if base is not None:  # same hemisphere as the gait: Blender lerps the components
            q = np.where(np.sum(q * base, axis=-1, keepdims=True) < 0, -q, q)
        write_channels(bag, _rot_path(bone), q, frame_start, bone)
    return _add_layer(rig, act, slot, frame_start, "REPLACE", influence, name)


def add_rotation_offsets(character, offsets: dict, *, influence=1.0, name: str = "offsets",
                         frame_start: int = 1):
    """COMBINE per-frame local rotation offsets on top of all layers; returns the NLA strip.

    offsets : {bone name: (F, 4) wxyz}; the final basis is ``below * offset`` (Hamilton
        product), i.e. the offset turns the bone about its own posed axes. Identity = no change.
    """
    rig = character.rig
    _check_bones(rig, list(offsets))
    _push_base_to_nla(rig)
    act, slot, bag = new_action(rig, name)
    for bone, q in offsets.items():
        q = rot.make_continuous(rot.normalize(np.asarray(q, float)))
        write_channels(bag, _rot_path(bone), q, frame_start, bone)
    return _add_layer(rig, act, slot, frame_start, "COMBINE", influence, name)


def local_offsets_from_world(character, world_offsets: dict, *, frame_start: int = 1) -> dict:
    """Turn world-space rotations into the local offsets ``add_rotation_offsets`` takes.

    world_offsets : {bone: (F, 4) wxyz}: rotate that bone by ``R`` in world axes (about its head),
        on top of whatever its ancestors' offsets already did. For gaze: a yaw share on the neck
        and the rest on the head add up to the full turn.
    The current layers are evaluated on frames ``frame_start ..`` to find each bone's posed
    frame, so call this after the layers it should sit on. Returns {bone: (F, 4)} local offsets.
    """
    sk = character.skeleton
    n = len(next(iter(world_offsets.values())))
    _, below = sample_world_pose(character, frame_start + np.arange(n))
    delta = rot.identity((n, sk.n_joints))         # accumulated world change of each bone
    out = {}
    for j, name in enumerate(sk.names):
        parent_delta = delta[:, sk.parents[j]] if j else rot.identity((n,))
        if name not in world_offsets:
            delta[:, j] = parent_delta
            continue
        r = rot.normalize(np.asarray(world_offsets[name], float))
        moved = rot.mul(parent_delta, below[:, j])  # the bone after its ancestors' offsets
        out[name] = rot.mul(rot.conj(moved), rot.mul(r, moved))
        delta[:, j] = rot.mul(r, parent_delta)
    return out


# ----------------------------------------------------------------------------- reading back


class PoseReader:
    """Reads the evaluated armature's world bone frames, one frame at a time, for ``names``
    (default: ``character.skeleton.names``); ``sample_world_pose`` and the fast path's single
    evaluation pass share it, so both give the same numbers."""

    def __init__(self, character, names=None):
        self.rig = character.rig
        names = list(names or character.skeleton.names)
        index = {pb.name: i for i, pb in enumerate(self.rig.pose.bones)}
        self.sel = np.array([index[n] for n in names])
        self.buf = np.empty(len(self.rig.pose.bones) * 16, np.float32)
        self.heads, self.frames_r = [], []

    def read(self) -> None:
        """Append the pose of the frame the scene was last set to."""
        mw = np.array(self.rig.matrix_world)
        self.rig.pose.bones.foreach_get("matrix", self.buf)
        # foreach_get flattens each 4x4 column by column
        mats = self.buf.reshape(-1, 4, 4).transpose(0, 2, 1)[self.sel].astype(float)
        world = mw @ mats
        self.heads.append(world[:, :3, 3])
        self.frames_r.append(world[:, :3, :3] / np.linalg.norm(world[:, :3, :3], axis=1, keepdims=True))

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """Heads ``(F, J, 3)`` and orientations ``(F, J, 4)`` wxyz of the frames read."""
        n = len(self.sel)
        heads = np.array(self.heads).reshape(-1, n, 3)
        frames_r = np.array(self.frames_r).reshape(-1, n, 3, 3)
        return heads, rot.from_matrix(frames_r)      # one call for every frame: same values, less overhead


def sample_world_pose(character, frames, names=None) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the armature at Blender ``frames`` and return world bone heads ``(F, J, 3)`` in
    metres and world orientations ``(F, J, 4)`` wxyz of the bone frames, for ``names``
    (default: ``character.skeleton.names``, i.e. the skeleton's joint order)."""
    reader = PoseReader(character, names)
    scene = bpy.context.scene
    keep = scene.frame_current
    try:
        with meshes_hidden(character.meshes):      # only the armature is read: skip skinning the meshes
            for f in frames:
                scene.frame_set(int(np.floor(f)), subframe=float(f - np.floor(f)))
                reader.read()
    finally:
        scene.frame_set(keep)
    return reader.result()


@contextlib.contextmanager
def meshes_hidden(meshes):
    """``meshes`` hidden in the viewport (so the depsgraph does not skin them per frame), then restored."""
    hidden = [ob.hide_viewport for ob in meshes]
    try:
        for ob in meshes:
            ob.hide_viewport = True
        yield
    finally:
        for ob, h in zip(meshes, hidden):
            ob.hide_viewport = h
