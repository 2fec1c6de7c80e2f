"""One built character reused by consecutive jobs of a worker process (skeleton studies).

A skeleton-only study renders dozens of short walks on the same figure with the ``fast`` path;
building the figure (``session.reset`` + ``build_character``: the mannequin mesh, ~0.7 s) costs
about a third of each 4 s clip's drawing. ``reused_character(rig)`` builds it once, and for the
next job removes everything the previous job added (stage, camera, lights, actions) and puts the
armature back at rest, so the scene is the one a fresh build gives. ``styled(character, style)``
keeps the style's rigid mesh too (it is built from the rest pose alone, ~20 ms a job).
Only the fast path uses it: its pixels come from evaluated bone positions and the camera, which
this restores exactly (the batch tests compare a reused run with fresh processes byte for byte).
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy

from fva_blender.blender import styles
from fva_blender.blender.character import Character, build_character
from fva_blender.blender.styles import Figure

_cached: dict[str, tuple[Character, set[str]]] = {}      # rig -> (character, names of the objects kept)
_figures: dict[str, Figure] = {}                             # style -> the kept character's figure


def reused_character(rig: str) -> Character:
    """The character for ``rig``, built now or kept from the previous job and cleaned."""
    hit = _cached.get(rig)
    if hit is not None and _alive(hit[0]):
        character, keep = hit
        _restore(character, keep)
        return character
    forget()
    session.reset()
    character = build_character(rig)
    _cached[rig] = (character, {character.rig.name, *(m.name for m in character.meshes)})
    return character


def styled(character: Character, style: str) -> Figure:
    """``styles.apply_style`` for a character from ``reused_character``: the figure is kept for
    the next job of the same style (a job in another style replaces it)."""
    kept = next((keep for c, keep in _cached.values() if c is character), None)
    figure = _figures.get(style)
    if kept is not None and figure is not None and all(ob.name in bpy.data.objects for ob in figure.objects):
        styles.hide_body(character)
        return figure
    for old in _figures.values():
        for ob in old.objects:
            if kept is not None:
                kept.discard(ob.name)
            if ob.name in bpy.data.objects:
                bpy.data.objects.remove(ob, do_unlink=True)
    _figures.clear()
    figure = styles.apply_style(character, style)
    if kept is not None:
        _figures[style] = figure
        kept.update(ob.name for ob in figure.objects)
    return figure


def forget() -> None:
    """Drop the cached character (the next job builds a fresh one)."""
    _cached.clear()
    _figures.clear()


def _alive(character: Character) -> bool:
    try:
        return character.rig.name in bpy.data.objects
    except ReferenceError:          # the scene was reset by someone else
        return False


def _restore(character: Character, keep: frozenset[str]) -> None:
    """Remove what a job added to the scene; armature at rest, no animation, body visible."""
    for ob in list(bpy.data.objects):
        if ob.name not in keep:
            bpy.data.objects.remove(ob, do_unlink=True)
    for coll in (bpy.data.actions, bpy.data.cameras, bpy.data.lights, bpy.data.worlds):
        for block in list(coll):
            coll.remove(block)
    for coll in (bpy.data.meshes, bpy.data.materials):
        for block in list(coll):
            if block.users == 0:
                coll.remove(block)
    rig = character.rig
    rig.animation_data_clear()
    for pb in rig.pose.bones:
        pb.location = (0.0, 0.0, 0.0)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.scale = (1.0, 1.0, 1.0)
    for mesh in character.meshes:
        mesh.hide_render = False
    scene = bpy.context.scene
    scene.world = None
    scene.camera = None
    scene.frame_set(1)
