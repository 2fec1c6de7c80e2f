"""Captions: the agent's text responses shown in the video at the times the timeline gives.

The paper's agent answered in text. Each caption is a Blender text object (white, on a dark
backing card) parented to the scene camera, so it stays at the bottom of the picture wherever the
camera looks, and keyed visible only on its frames (constant interpolation of ``hide_render``).
Real geometry, drawn by whichever engine renders the scene.
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import textwrap
from dataclasses import dataclass

import bpy
from bpy_extras import anim_utils

from fva_blender.blender.scene import material

DEPTH_M = 1.0                  # in front of the camera
CHARS_PER_LINE = 38
LINE_SPACING = 1.15
TEXT_COLOUR = (1.0, 1.0, 1.0)
CARD_COLOUR = (0.05, 0.05, 0.08)


@dataclass(frozen=True)
class Caption:
    """Text shown from ``first_frame`` to ``last_frame`` (Blender frames, inclusive)."""

    text: str
    first_frame: int
    last_frame: int


def caption_spans(texts: list[str | None], frame_start: int = 1) -> list[Caption]:
    """Runs of equal non-empty ``texts`` (one per frame, 0-based) as captions on Blender frames."""
    out: list[Caption] = []
    start = None
    for k, text in enumerate(texts + [None]):
        prev = texts[k - 1] if k else None
        if start is not None and text != prev:
            out.append(Caption(prev, start + frame_start, k - 1 + frame_start))
            start = None
        if text is not None and start is None:
            start = k
    return out


def _key_visibility(ob, caption: Caption, frame_end: int) -> None:
    """Hidden before and after the caption's frames, shown during them (constant keys)."""
    keys = [(1, True), (caption.first_frame, False), (caption.last_frame + 1, True)]
    for frame, hidden in keys:
        if 1 <= frame <= frame_end + 1:
            ob.hide_render = hidden
            ob.keyframe_insert("hide_render", frame=frame)
    ad = ob.animation_data
    for fc in anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot).fcurves:
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"
    ob.hide_render = caption.first_frame > 1


def _text_object(name: str, text: str, size: float, mat):
    curve = bpy.data.curves.new(name, type="FONT")
    curve.body = "\n".join(textwrap.wrap(text, CHARS_PER_LINE)) or " "
    curve.size = size
    curve.space_line = LINE_SPACING
    curve.align_x, curve.align_y = "CENTER", "BOTTOM"
    curve.materials.append(mat)
    return bpy.data.objects.new(name, curve)


def add_captions(scene, parent, captions: list[Caption], tan_half_fov: tuple[float, float], *,
                 height_frac: float = 0.055) -> list:
    """Text objects under ``parent`` (the camera, or an object moving exactly as it does).

    tan_half_fov : tan of half the horizontal and vertical field of view; height_frac : letter
    size as a fraction of the picture height. Returns the objects made.
    """
    half_w, half_h = (DEPTH_M * t for t in tan_half_fov)
    size = min(2.0 * half_h * height_frac, 2.0 * half_w / (0.55 * CHARS_PER_LINE))
    text_mat = material("CaptionText", TEXT_COLOUR, emission=1.0)
    card_mat = material("CaptionCard", CARD_COLOUR)
    made = []
    for i, c in enumerate(captions):
        ob = _text_object(f"Caption{i:02d}", c.text, size, text_mat)
        lines = ob.data.body.count("\n") + 1
        bottom = -half_h + 0.7 * size           # baseline of the last line (align_y BOTTOM)
        ob.location = (0.0, bottom, -DEPTH_M)
        top = bottom + (lines - 1) * size * LINE_SPACING + 0.95 * size
        low = bottom - 0.45 * size
        card = _card(f"CaptionCard{i:02d}", 2.0 * half_w * 0.96, top - low, card_mat)
        card.location = (0.0, 0.5 * (top + low), -DEPTH_M - 0.002)
        for o in (ob, card):
            scene.collection.objects.link(o)
            o.parent = parent
            _key_visibility(o, c, scene.frame_end)
        made += [ob, card]
    return made


def _card(name: str, width: float, height: float, mat):
    mesh = bpy.data.meshes.new(name)
    hw, hh = width / 2.0, height / 2.0
    mesh.from_pydata([(-hw, -hh, 0), (hw, -hh, 0), (hw, hh, 0), (-hw, hh, 0)], [], [(0, 1, 2, 3)])
    mesh.materials.append(mat)
    return bpy.data.objects.new(name, mesh)
