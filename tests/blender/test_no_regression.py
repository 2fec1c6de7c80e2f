"""A change that alters the default render of the built-in characters or Xbot must be deliberate.

Issue 7 (automatic mapping, textures) was checked byte-identical against commit 3f0d303. The
golden SHA-256 values below were then rendered again after the intended changes of issues 12
(rest frames on every mapped bone), 13 (feet locked by default) and 9 (faces on the built-ins),
with bpy 5.0.1 on the project's machine (llvmpipe). A failure here means the default output
changed: if that was intended, render again and update the values (and say why in the commit).
Other Blender builds may encode differently, so the test only runs on that version.

Issue 17 changed ``xbot`` deliberately: its height (which frames the camera) was read from the
mesh's bounding box in the pose Xbot.glb was saved in (its ``agree`` clip: 1.797 m) and is now
measured at rest (1.809 m, as the T-pose download x_bot.fbx). With the old height forced back the
video is byte-identical to the old value (5838d240...), so nothing else in it moved.
"""
from __future__ import annotations

import hashlib
import os

import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR, XBOT  # noqa: E402

GOLDEN = {   # rig -> sha256 of 02_01_mb, character style, Workbench preview, 160x120, 10 fps, 8 frames
    "default": "14a9c92747615293ed498b48c3cfd0ffd33288c4a585f3192299d4b460933ffd",
    "default-b": "ab1e1313e93e75a4739825aa78261f78b989bdf2406596ba7502cb07b81de9a6",
    "xbot": "be152d0afe8b3e7c9b23f96e09ad8bef2b62d7ec932187b52d3818a973a3eabb",
}


@pytest.mark.parametrize("rig", list(GOLDEN))
def test_mp4_is_byte_identical_to_before(rig, tmp_path):
    import bpy

    from fva_blender.blender.jobs import render_gait

    if bpy.app.version_string != "5.0.1":
        pytest.skip(f"golden hashes were made with bpy 5.0.1, this is {bpy.app.version_string}")
    if not (CMU_DIR / "02_01_mb.bvh").is_file() or (rig == "xbot" and not XBOT.is_file()):
        pytest.skip("fixtures not found")
    mp4 = tmp_path / "walk.mp4"
    render_gait(CMU_DIR / "02_01_mb.bvh", rig=XBOT if rig == "xbot" else rig, resolution=(160, 120), fps=10,
                out_mp4=mp4, max_frames=8)
    assert hashlib.sha256(mp4.read_bytes()).hexdigest() == GOLDEN[rig]
