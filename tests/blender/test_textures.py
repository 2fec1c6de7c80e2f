"""Textured characters look textured: a GLB whose material takes its base colour from an image.

The GLB is made here with bpy: the Xbot fixture with both meshes given one material whose Base
Color is a green image texture, exported as .glb. Workbench's preview must show that green (its
TEXTURE colour mode; the untextured Xbot keeps its own material colours, which are not green),
and Cycles and EEVEE must use the imported material too.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR, XBOT  # noqa: E402

TEXTURE_RGB = (0.05, 0.70, 0.10)      # linear; clearly green after the view transform


def _textured_xbot(xbot, folder):
    """Write ``folder/textured.glb``: Xbot with an image-textured base colour."""
    import bpy

    from fva_blender.blender import session

    session.reset()
    with session.quiet():
        bpy.ops.import_scene.gltf(filepath=str(xbot), disable_bone_shape=True)
    img = bpy.data.images.new("green", 32, 32)
    px = np.empty((32, 32, 4), np.float32)
    px[...] = (*TEXTURE_RGB, 1.0)
    px[::8] = (0.02, 0.45, 0.05, 1.0)          # a few darker stripes: a real texture, not a flat colour
    img.pixels.foreach_set(px.ravel())
    img.filepath_raw = str(folder / "green.png")
    img.file_format = "PNG"
    img.save()
    mat = bpy.data.materials.new("Textured")
    mat.diffuse_color = (0.8, 0.8, 0.8, 1.0)     # what Workbench's MATERIAL mode would show: grey
    nodes = mat.node_tree.nodes
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    mat.node_tree.links.new(tex.outputs["Color"], nodes["Principled BSDF"].inputs["Base Color"])
    for ob in bpy.data.objects:
        if ob.type == "MESH":
            if not ob.data.uv_layers:
                ob.data.uv_layers.new()
            ob.data.materials.clear()
            ob.data.materials.append(mat)
    out = folder / "textured.glb"
    with session.quiet():
        bpy.ops.export_scene.gltf(filepath=str(out), export_format="GLB", export_animations=False)
    return out


@pytest.fixture(scope="module")
def textured_glb(tmp_path_factory):
    if not XBOT.is_file():
        pytest.skip(f"Mixamo fixture not found at {XBOT}")
    return _textured_xbot(XBOT, tmp_path_factory.mktemp("textured"))


def _green_fraction(frames: np.ndarray) -> float:
    f = frames.astype(float)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    return float(((g > 60) & (g > 1.5 * r) & (g > 1.5 * b)).mean())


def _render(rig, out, engine, frames):
    from fva_blender.blender.jobs import render_gait
    from fva_blender.io import video

    render_gait(CMU_DIR / "02_01_mb.bvh", rig=rig, engine=engine, resolution=(160, 120), fps=5.0,
                out_mp4=out, max_frames=frames)
    return video.read_frames(out)


def test_textured_glb_shows_its_texture(textured_glb, xbot_path, tmp_path):
    glb = textured_glb
    textured = _render(glb, tmp_path / "wb.mp4", "workbench", 3)
    plain = _render(xbot_path, tmp_path / "plain.mp4", "workbench", 3)
    # The character covers a few percent of the frame; in the textured one that area is green.
    assert _green_fraction(textured) > 0.01, _green_fraction(textured)
    assert _green_fraction(plain) < 0.001
    for engine in ("cycles", "eevee"):
        frames = _render(glb, tmp_path / f"{engine}.mp4", engine, 1)
        assert _green_fraction(frames) > 0.01, (engine, _green_fraction(frames))


def test_scene_colour_mode_follows_the_materials(textured_glb, xbot_path):
    """TEXTURE only when a rendered mesh has a base-colour image; the built-in character keeps MATERIAL."""
    import bpy

    from fva_blender.blender import render, session
    from fva_blender.blender.character import build_character

    for rig, mode in (("default", "MATERIAL"), (xbot_path, "MATERIAL"), (textured_glb, "TEXTURE")):
        session.reset()
        build_character(rig)
        render.configure_engine(bpy.context.scene, "workbench")
        assert bpy.context.scene.display.shading.color_type == mode, rig
    render.configure_engine(bpy.context.scene, "workbench", flat=True)       # point lights: plain colours
    assert bpy.context.scene.display.shading.color_type == "MATERIAL"
