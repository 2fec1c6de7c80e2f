"""Issue 7 changed nothing for the built-in characters and Xbot: their MP4s are byte-identical.

The golden SHA-256 values were rendered by the code at commit 3f0d303 (before issue 7) with bpy
5.0.1 on the project's machine (llvmpipe); the same clips rendered by this code must match them.
Other Blender builds may encode differently, so the test only runs on that version.
"""
from __future__ import annotations

import hashlib
import os

import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR, XBOT  # noqa: E402

GOLDEN = {   # rig -> sha256 of 02_01_mb, character style, Workbench preview, 160x120, 10 fps, 8 frames
    "default": "816a43a08d2111370378344281d400d1527cbd6eed8dcef3281653d08dcb72ac",
    "default-b": "18f1fbad91ae2035cd0370ab668b2a4496aad5d2f2791875ef587ca4b81cf3ea",
    "xbot": "bb73aa785f7646d6d31cf816989a12e225d40e237ed28afaa0b538adc7bc631e",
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
