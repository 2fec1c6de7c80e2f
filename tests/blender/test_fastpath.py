"""The OpenCV fast path draws where Blender renders: projection and pixels compared to the real thing."""
from __future__ import annotations

import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR  # noqa: E402

from fva_blender.io import video  # noqa: E402

WALK = CMU_DIR / "02_01_mb.bvh"
SIZE = (240, 180)


@pytest.fixture
def walk():
    if not WALK.is_file():
        pytest.skip(f"{WALK} missing")
    return WALK


def test_projection_matches_blender_camera(walk):
    """Our numpy projection of the style mesh's parts equals bpy_extras' world_to_camera_view."""
    import bpy
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    from fva_blender.blender import fastpath, scene as stage, session, styles
    from fva_blender.blender.animation import apply_motion
    from fva_blender.blender.character import build_character
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import retarget

    sc = session.reset()
    character = build_character("default")
    motion = retarget(read_bvh(walk), character.skeleton, target_map=character.rig_map, fps=10).slice(0, 12)
    apply_motion(character, motion)
    stage.setup_stage(sc, stage.StageSpec(resolution=SIZE, fps=10, camera="three-quarter"), motion.fk()[0],
                      character.height_m)
    figure = styles.apply_style(character, "points")
    frames = [1, 6, 12]
    ends = fastpath.part_positions(sc, figure, frames)
    mats = stage.projection_matrices(sc, frames)
    for k, f in enumerate(frames):
        sc.frame_set(f)
        px, depth = fastpath.project(mats[k], ends[k, :, 0], SIZE)
        ref = np.array([world_to_camera_view(sc, sc.camera, Vector(p)) for p in ends[k, :, 0]])
        expected = np.c_[ref[:, 0] * SIZE[0], (1 - ref[:, 1]) * SIZE[1]]
        np.testing.assert_allclose(px, expected, atol=0.01)
        np.testing.assert_allclose(depth, ref[:, 2], rtol=1e-6)
        assert np.all((px > 0) & (px < SIZE))           # every marker in shot
    assert bpy.context.scene.frame_current == 12


@pytest.mark.parametrize("style", ["points", "skeleton"])
def test_fast_video_overlays_the_workbench_render(walk, tmp_path, style):
    from fva_blender.blender.jobs import render_gait

    kw = dict(style=style, resolution=SIZE, fps=10, max_frames=10, camera="side")
    fast = render_gait(walk, out_mp4=tmp_path / "fast.mp4", engine="fast", **kw)
    slow = render_gait(walk, out_mp4=tmp_path / "wb.mp4", engine="workbench", **kw)
    info = video.probe(fast.mp4)
    assert (info.n_frames, info.codec, info.pix_fmt, info.constant_rate) == (10, "h264", "yuv420p", True)
    assert info.fps == pytest.approx(10)
    fa, fb = video.read_frames(fast.mp4), video.read_frames(slow.mp4)
    for k in range(0, 10, 3):
        # The figure only: the stage colours differ a little (the fast path is unlit).
        ma = video.foreground_mask(fa[k], video.border_colours(fa[k]), tol=40)
        mb = video.foreground_mask(fb[k], video.border_colours(fb[k]), tol=40)
        iou = (ma & mb).sum() / (ma | mb).sum()
        assert iou > 0.7, f"frame {k + 1}: overlap {iou:.2f}"
        np.testing.assert_allclose(np.argwhere(ma).mean(0), np.argwhere(mb).mean(0), atol=1.5)
        for a, b in zip(video.bounding_box(ma), video.bounding_box(mb)):
            assert abs(a - b) <= 3


def test_fast_engine_refuses_the_character_style(walk, tmp_path):
    from fva_blender.blender.jobs import render_gait
    from fva_blender.errors import RenderError

    with pytest.raises(RenderError, match="skeleton and points styles only"):
        render_gait(walk, out_mp4=tmp_path / "x.mp4", engine="fast", style="character")
    assert list(tmp_path.iterdir()) == []


def test_one_evaluation_pass_reads_what_separate_passes_read(walk):
    """The fast path sets each frame once: the style mesh's parts, the camera and the armature's
    pose it reads equal what part_positions, projection_matrices and sample_world_pose read, and
    the character's own meshes (hidden meanwhile, so Blender does not skin them) come back."""
    from fva_blender.blender import fastpath, scene as stage, session, styles
    from fva_blender.blender.animation import apply_motion, sample_world_pose
    from fva_blender.blender.character import build_character
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import retarget

    sc = session.reset()
    character = build_character("default")
    motion = retarget(read_bvh(walk), character.skeleton, target_map=character.rig_map, fps=10).slice(0, 9)
    apply_motion(character, motion)
    stage.setup_stage(sc, stage.StageSpec(resolution=SIZE, fps=10, camera="side"), motion.fk()[0], character.height_m)
    figure = styles.apply_style(character, "skeleton")
    frames = list(range(sc.frame_start, sc.frame_end + 1))
    ev = fastpath.evaluate(sc, figure, character)
    assert ev.frames == frames == list(range(1, 10))
    np.testing.assert_array_equal(ev.ends, fastpath.part_positions(sc, figure, frames))
    np.testing.assert_array_equal(ev.cameras, stage.projection_matrices(sc, frames))
    heads, quats = sample_world_pose(character, frames)
    np.testing.assert_array_equal(ev.poses[0], heads)
    np.testing.assert_array_equal(ev.poses[1], quats)
    assert not any(m.hide_viewport for m in character.meshes)
    assert sc.frame_current == sc.frame_start


def test_fast_contact_sheet_shows_what_the_video_holds(walk, tmp_path):
    """The fast path builds its contact sheet from the pictures it gave the encoder (no decode):
    the same tiles as a sheet decoded from the MP4, up to H.264's compression error."""
    import cv2

    from fva_blender.blender.jobs import render_gait

    res = render_gait(walk, out_mp4=tmp_path / "fast.mp4", engine="fast", style="skeleton", resolution=(320, 240),
                      fps=10, max_frames=14, camera="side")
    written = cv2.imread(str(res.contact_sheet), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(written, res.sheet_image)
    decoded = video.sheet_image(res.mp4, n_frames=14).astype(int)
    assert decoded.shape == written.shape
    diff = np.abs(decoded - written)
    assert diff.mean() < 0.5 and np.percentile(diff, 99) <= 8       # colours match; edges differ a little
    stage_colour = np.median(written[-3:].reshape(-1, 3), axis=0)
    assert np.abs(stage_colour - np.median(decoded[-3:].reshape(-1, 3), axis=0)).max() <= 1
