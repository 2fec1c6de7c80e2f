"""Pure video checks (no Blender): a synthetic H.264 clip written with PyAV, probed and inspected."""
from __future__ import annotations

import av
import cv2
import numpy as np
import pytest

from fva_blender.errors import RenderError
from fva_blender.io import video

W, H, N, FPS = 160, 120, 12, 25
BG = (200, 200, 205)
FLOOR = (90, 90, 90)


def _frame(k: int) -> np.ndarray:
    """Sky over floor with a dark square that moves right by 4 px per frame."""
    f = np.empty((H, W, 3), np.uint8)
    f[: H // 2] = BG
    f[H // 2:] = FLOOR
    x = 20 + 4 * k
    f[40:80, x:x + 20] = (30, 60, 160)
    return f


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("v") / "clip.mp4"
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"crf": "10"}
        for k in range(N):
            for pkt in s.encode(av.VideoFrame.from_ndarray(_frame(k), format="rgb24")):
                out.mux(pkt)
        for pkt in s.encode():
            out.mux(pkt)
    return path


def test_probe_reports_the_stream(clip):
    info = video.probe(clip)
    assert (info.n_frames, info.width, info.height) == (N, W, H)
    assert info.fps == pytest.approx(FPS)
    assert (info.codec, info.pix_fmt) == ("h264", "yuv420p")
    assert info.constant_rate


def test_mask_bbox_and_motion(clip):
    frames = video.read_frames(clip)
    assert frames.shape == (N, H, W, 3)
    bg = video.border_colours(frames[0])
    np.testing.assert_allclose(bg, [BG, FLOOR], atol=4)
    for k, f in enumerate(frames):
        box = video.bounding_box(video.foreground_mask(f, bg))
        x0, y0, x1, y1 = box
        # H.264 smears edges by a pixel or two; the square is 20x40 starting at x = 20 + 4k.
        assert abs(x0 - (20 + 4 * k)) <= 2 and abs(x1 - (39 + 4 * k)) <= 2
        assert abs(y0 - 40) <= 2 and abs(y1 - 79) <= 2
    diffs = video.frame_differences(frames)
    assert diffs.shape == (N - 1,) and diffs.min() > 0.5
    assert video.frame_differences(np.stack([frames[0], frames[0]]))[0] == 0


def test_mask_against_clean_plate():
    a, b = _frame(0), _frame(5)
    plate = _frame(0)
    plate[40:80] = np.where(np.arange(H)[40:80, None, None] < H // 2, BG, FLOOR)
    assert video.bounding_box(video.foreground_mask(b, plate)) == (40, 40, 59, 79)
    assert video.bounding_box(video.foreground_mask(plate, plate)) is None
    assert video.foreground_mask(a, BG).sum() > 0


def test_contact_sheet(clip, tmp_path):
    out = video.contact_sheet(clip, tmp_path / "sheet.png", cols=3, rows=2)
    img = cv2.imread(str(out))
    assert img.shape == (2 * H, 3 * W, 3)
    small = cv2.imread(str(video.contact_sheet(clip, tmp_path / "small.png", cols=3, rows=2, max_tile_width=80)))
    assert small.shape == (2 * H // 2, 3 * W // 2, 3)
    assert video.sheet_path(tmp_path / "walk.mp4") == tmp_path / "walk.sheet.png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.png", "small.png"]   # no temporaries left


def test_picked_frames_are_the_full_decodes_frames(clip):
    """Only the picked frames are converted (grab/retrieve), with the very pixels of a full decode."""
    full = video.read_frames(clip)
    picks = [N - 1, 0, 5, 5, 7]
    np.testing.assert_array_equal(video.read_frames(clip, picks), full[sorted(set(picks))])
    assert video.read_frames(clip, [N - 1, N + 3]).shape == (1, H, W, 3)    # past the end: left out


def test_missing_video_is_a_render_error(tmp_path):
    with pytest.raises(RenderError, match="no such video"):
        video.probe(tmp_path / "nope.mp4")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(RenderError, match="not a readable video"):
        video.probe(bad)


def test_render_cli_and_video_checks_import_without_blender():
    import subprocess
    import sys

    code = ("import sys, fva_blender.cli.render, fva_blender.io.video; "
            "assert 'bpy' not in sys.modules and 'cv2' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
