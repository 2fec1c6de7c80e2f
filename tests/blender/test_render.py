"""Real renders (bpy): frame counts, visibility, motion, framing, determinism, styles and bad input.

Clips are kept small (160x120 or less) and the fixture walks are rendered whole at a low frame
rate, so every frame of the path is checked for framing while the tier stays quick.
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

import subprocess  # noqa: E402
import sys  # noqa: E402

from fva_blender.core.motion import resample  # noqa: E402
from fva_blender.io import video  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from conftest import CMU_DIR, REPO, cmu_params  # noqa: E402

SMALL = (160, 120)


def _render(src, out, **kw):
    from fva_blender.blender.jobs import render_gait

    kw.setdefault("resolution", SMALL)
    return render_gait(src, out_mp4=out, **kw)


def _check_clip(mp4, n_expected: int, fps: float, min_fg: float = 0.004):
    """Exact frame count and fps; something in front of the stage in every frame, inside the
    frame, and changing from frame to frame. Returns the decoded frames."""
    info = video.probe(mp4)
    assert info.n_frames == n_expected
    assert info.fps == pytest.approx(fps)
    assert (info.codec, info.pix_fmt, info.constant_rate) == ("h264", "yuv420p", True)
    frames = video.read_frames(mp4)
    h, w = frames.shape[1:3]
    stage = video.border_colours(frames[0])
    for k, f in enumerate(frames):
        mask = video.foreground_mask(f, stage)
        assert mask.mean() > min_fg, f"frame {k + 1}: character not visible"
        x0, y0, x1, y1 = video.bounding_box(mask)
        assert x0 > 0 and y0 > 0 and x1 < w - 1 and y1 < h - 1, f"frame {k + 1}: touches the edge {x0, y0, x1, y1}"
    diffs = video.frame_differences(frames)
    assert diffs.min() > 0.01 and np.median(diffs) > 0.1, f"no movement: {diffs}"
    return frames


@pytest.mark.parametrize("bvh", cmu_params())
def test_fixture_walk_on_default_character(bvh, tmp_path):
    fps = 5.0
    expected = resample(read_bvh(bvh), fps).n_frames
    res = _render(bvh, tmp_path / "walk.mp4", fps=fps)
    assert res.n_frames == expected
    _check_clip(res.mp4, expected, fps)
    assert res.contact_sheet.is_file() and res.sidecar.is_file()


@pytest.mark.parametrize("bvh", cmu_params())
def test_fixture_walk_on_xbot(bvh, xbot_path, tmp_path):
    fps = 4.0
    expected = resample(read_bvh(bvh), fps).n_frames
    res = _render(bvh, tmp_path / "walk.mp4", rig=xbot_path, fps=fps)
    _check_clip(res.mp4, expected, fps)


@pytest.mark.parametrize("camera", ["side", "front", "three-quarter"])
@pytest.mark.parametrize("follow", [True, False], ids=["follow", "fixed"])
def test_camera_presets_keep_the_walker_in_shot(camera, follow, tmp_path):
    bvh = CMU_DIR / "08_04_daz.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    fps = 4.0
    expected = resample(read_bvh(bvh), fps).n_frames
    res = _render(bvh, tmp_path / "c.mp4", fps=fps, camera=camera, follow=follow, style="skeleton")
    frames = _check_clip(res.mp4, expected, fps)
    boxes = [video.bounding_box(video.foreground_mask(f, video.border_colours(f))) for f in frames]
    heights = np.array([b[3] - b[1] for b in boxes])
    if follow:
        # A following camera keeps the figure's size; a fixed one sees it shrink or grow with distance.
        assert heights.min() > 0.8 * heights.max()


def test_viewer_camera_watches_an_in_place_walk(tmp_path):
    bvh = CMU_DIR / "07_01_daz.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    fps = 4.0
    expected = resample(read_bvh(bvh), fps).n_frames
    res = _render(bvh, tmp_path / "v.mp4", fps=fps, camera="viewer", eye_m=(1.5, -4.0, 1.6), in_place=True)
    frames = _check_clip(res.mp4, expected, fps)
    centres = [np.mean(video.bounding_box(video.foreground_mask(f, video.border_colours(f)))[::2]) for f in frames]
    assert np.ptp(centres) < 0.1 * SMALL[0]            # in place: the figure stays where it is in the image


def test_xbot_every_style_and_sidecar(xbot_path, tmp_path):
    bvh = CMU_DIR / "02_01_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    fps = 6.0
    expected = resample(read_bvh(bvh), fps).n_frames
    for style in ("character", "skeleton", "points"):
        res = _render(bvh, tmp_path / f"{style}.mp4", rig=xbot_path, style=style, fps=fps)
        frames = _check_clip(res.mp4, expected, fps)
        if style == "points":
            _check_point_lights(frames)
    doc = json.loads(res.sidecar.read_text())
    from fva_blender.blender.render import sha256_file

    assert doc["inputs"]["motion"]["sha256"] == sha256_file(bvh)
    assert doc["inputs"]["rig"]["sha256"] == sha256_file(xbot_path)
    assert doc["frames"]["count"] == expected and doc["resolution"] == list(SMALL)
    assert doc["blender_version"].startswith("5.0") and doc["options"]["style"] == "points"


def _check_point_lights(frames):
    """Point-light frames: black background, a dozen or so separate white dots."""
    import cv2

    for f in frames[:: max(1, len(frames) // 4)]:
        grey = f.max(axis=-1)
        assert np.median(grey) < 10
        n, _ = cv2.connectedComponents((grey > 128).astype(np.uint8))
        # 15 markers; at 160x120 some touch (hips and pelvis, head and neck), none vanish entirely.
        assert 7 <= n - 1 <= 15, f"{n - 1} dots"


def test_same_inputs_give_identical_bytes(tmp_path):
    bvh = CMU_DIR / "05_01_daz.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    a = _render(bvh, tmp_path / "a.mp4", max_frames=6, style="skeleton", seed=3)
    b = _render(bvh, tmp_path / "b.mp4", max_frames=6, style="skeleton", seed=3)
    assert a.mp4.read_bytes() == b.mp4.read_bytes()
    np.testing.assert_array_equal(video.read_frames(a.mp4), video.read_frames(b.mp4))


def test_identical_bytes_across_processes(tmp_path):
    bvh = CMU_DIR / "02_01_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    here = _render(bvh, tmp_path / "here.mp4", resolution=(96, 72), max_frames=4)
    proc = _cli([bvh, "--resolution", "96x72", "--frames", "4", "-o", tmp_path / "there.mp4"])
    assert proc.returncode == 0, proc.stderr
    assert str(tmp_path / "there.mp4") in proc.stdout          # the CLI prints where it wrote
    assert here.mp4.read_bytes() == (tmp_path / "there.mp4").read_bytes()


def test_cycles_seed_is_deterministic_and_used(tmp_path):
    bvh = CMU_DIR / "02_01_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    clips = [_render(bvh, tmp_path / f"{name}.mp4", engine="cycles", resolution=(64, 48), max_frames=2, seed=seed).mp4
             for name, seed in (("a", 1), ("b", 1), ("c", 2))]
    a, b, c = (video.read_frames(p) for p in clips)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a.astype(int) - c).mean() > 0.05             # another seed, another noise pattern


def test_cycles_png_and_blend_outputs(tmp_path):
    bvh = CMU_DIR / "02_01_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    res = _render(bvh, tmp_path / "c.mp4", engine="cycles", resolution=(96, 72), max_frames=3,
                  png_dir=tmp_path / "frames", blend=tmp_path / "c.blend")
    info = video.probe(res.mp4)
    assert info.n_frames == 3 and (info.width, info.height) == (96, 72)
    pngs = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert res.blend.stat().st_size > 10_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # no temporaries left


# ---------------------------------------------------------------- bad input: one line, exit 2, no file

def _cli(args):
    """The real ``fva`` entry point in a child process: what a user's terminal shows (Blender's
    C-level and Python-level log lines included)."""
    cmd = [sys.executable, "-c", "from fva_blender.cli import main; main()", "render", "gait", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=120,
                          env=dict(os.environ, FVA_NO_PROGRESS="1"))


def _assert_clean_failure(result, out, needle):
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [ln for ln in (result.stdout + result.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], lines
    assert not out.exists()
    if out.parent.is_dir():
        assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.stem}.")]


def test_bad_input_fails_cleanly(tmp_path, xbot_path):
    bvh = CMU_DIR / "02_01_mb.bvh"
    out = tmp_path / "o.mp4"
    _assert_clean_failure(_cli([tmp_path / "missing.bvh", "-o", out]), out, "no such file")
    txt = tmp_path / "walk.txt"
    txt.write_text("HIERARCHY\n")
    _assert_clean_failure(_cli([txt, "-o", out]), out, "expected a .bvh file")
    _assert_clean_failure(_cli([bvh, "--resolution", "321x240", "-o", out]), out, "odd side")
    _assert_clean_failure(_cli([bvh, "-o", tmp_path / "o.avi"]), tmp_path / "o.avi", "must end in .mp4")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    _assert_clean_failure(_cli([bvh, "-o", blocker / "o.mp4"]), blocker / "o.mp4", "output folder")
    _assert_clean_failure(_cli([bvh, "--rig", tmp_path / "nope.glb", "-o", out]), out, "not found")
    _assert_clean_failure(_cli([bvh, "--rig", _rig_without_legs(tmp_path), "-o", out]), out, "mixamorig:LeftUpLeg")


def _rig_without_legs(tmp_path):
    """A .glb whose armature has a Mixamo spine and arms but no legs."""
    import bpy

    from fva_blender.blender import session

    session.reset()
    arm = bpy.data.armatures.new("Half")
    rig = bpy.data.objects.new("Half", arm)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    chain = [("Hips", None, (0, 0, 1.0)), ("Spine", "Hips", (0, 0, 1.1)), ("Neck", "Spine", (0, 0, 1.5)),
             ("Head", "Neck", (0, 0, 1.6)), ("LeftArm", "Spine", (0.2, 0, 1.4)), ("RightArm", "Spine", (-0.2, 0, 1.4))]
    for name, parent, head in chain:
        eb = arm.edit_bones.new(f"mixamorig:{name}")
        eb.head, eb.tail = head, (head[0], head[1], head[2] + 0.1)
        if parent:
            eb.parent = arm.edit_bones[f"mixamorig:{parent}"]
    bpy.ops.object.mode_set(mode="OBJECT")
    path = tmp_path / "half.glb"
    with session.quiet():
        bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB")
    return path


def test_ctrl_c_stops_the_render_and_leaves_nothing(tmp_path):
    import signal
    import time

    bvh = CMU_DIR / "05_20_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    cmd = [sys.executable, "-c", "from fva_blender.cli import main; main()", "render", "gait", str(bvh),
           "--resolution", "160x120", "-o", str(tmp_path / "x.mp4")]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, FVA_NO_PROGRESS="1"))
    deadline = time.monotonic() + 60
    while not any(p.stat().st_size > 0 for p in tmp_path.glob(".x.*.mp4")):   # frames are being written
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "interrupted" in err
    assert list(tmp_path.iterdir()) == []


def test_failed_render_leaves_no_partial_video(tmp_path):
    """A render Blender itself rejects (odd width set behind the checks' back) -> RenderError, no file."""
    import bpy

    from fva_blender.blender import render as rd
    from fva_blender.blender import session
    from fva_blender.errors import RenderError

    scene = session.reset()
    scene.camera = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(scene.camera)
    scene.render.resolution_x, scene.render.resolution_y = 97, 72
    session.set_frame_range(1, 2, scene)
    rd.configure_engine(scene, "workbench")
    out = tmp_path / "x.mp4"
    with pytest.raises(RenderError, match="could not render"):
        rd.render_mp4(scene, out)
    assert list(tmp_path.iterdir()) == []
