"""Real renders of ``fva render gesture``: waves look different, head gestures and gaze move the head."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from click.testing import CliRunner  # noqa: E402

from fva_blender.cli import main  # noqa: E402
from fva_blender.io import video  # noqa: E402

SMALL = "160x120"


def fva(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def boxes(mp4):
    """Foreground bounding boxes (x0, y0, x1, y1) of every frame, and the frames."""
    frames = video.read_frames(mp4)
    stage = video.border_colours(frames[0])
    return [video.bounding_box(video.foreground_mask(f, stage)) for f in frames], frames


def test_open_wave_raises_the_hand_above_the_head_closed_wave_does_not(tmp_path):
    # at 10 fps frame 16 is 1.5 s in: after the 0.5 s lead-in and the 0.8 s preparation
    for level in ("open", "closed"):
        out = tmp_path / f"wave_{level}.mp4"
        res = fva("render", "gesture", "wave", "--openness", level, "--fps", 10, "--frames", 16,
                  "--resolution", SMALL, "-o", out)
        assert res.exit_code == 0, res.output
        info = video.probe(out)
        assert info.n_frames == 16 and (info.width, info.height) == (160, 120)
        (b0, *_, b1), frames = boxes(out)
        height = b0[3] - b0[1]
        if level == "open":
            assert b1[1] < b0[1] - 0.08 * height, (b0, b1)          # the raised hand tops the figure
        else:
            assert abs(b1[1] - b0[1]) <= 2, (b0, b1)                 # the head stays the top
            assert b1[0] >= b0[0] - 2 and b1[2] <= b0[2] + 2          # and the hand stays in front of the body
            assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 60   # but the arm moved
        doc = json.loads(out.with_suffix(".json").read_text())
        assert doc["job"] == "gesture" and doc["clip"] == f"wave_{level}"
        assert doc["params"]["openness"] == level and doc["options"]["camera"] == "front"


@pytest.mark.parametrize("kind", ["nod", "shake"])
def test_head_gestures_move_the_head_during_the_strokes(kind, tmp_path):
    out = tmp_path / f"{kind}.mp4"
    res = fva("render", "gesture", kind, "--fps", 10, "--resolution", "240x180", "-o", out)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["clip"] == kind and doc["frames"]["count"] == video.probe(out).n_frames
    bxs, frames = boxes(out)
    top, bottom = bxs[0][1], bxs[0][3]
    head = frames[:, top:top + (bottom - top) // 7].astype(float)
    step = np.abs(np.diff(head, axis=0)).mean(axis=(1, 2, 3))                 # (F-1,) head change per frame
    t = doc["timing_s"]
    idle_steps = step[:int(t["start_s"] * 10) - 1]                            # lead-in: idle only
    stroke_steps = step[int(t["ready_s"] * 10) + 1:int(t["relax_s"] * 10) - 1]
    assert stroke_steps.mean() > 4 * max(idle_steps.mean(), 1e-3), (idle_steps, stroke_steps)


def test_gaze_turns_the_head_to_the_camera(tmp_path):
    out = tmp_path / "gaze.mp4"
    res = fva("render", "gesture", "gaze", "--heading", -45, "--fps", 5, "--resolution", SMALL, "-o", out)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["job"] == "gaze" and doc["options"]["camera"] == "viewer"
    assert doc["final_error_deg"] < 2.0 and doc["gaze_error_deg"]["max_error_deg"] < 2.0
    _, frames = boxes(out)
    assert video.frame_differences(frames[:5]).max() < video.frame_differences(frames[5:12]).max()


def test_gaze_rejects_a_camera_preset(tmp_path):
    res = fva("render", "gesture", "gaze", "--camera", "side", "-o", tmp_path / "g.mp4")
    assert res.exit_code == 2 and "--camera does not apply" in res.output
    assert not list(tmp_path.iterdir())


def test_wave_over_a_walk(tmp_path):
    from conftest import CMU_DIR

    bvh = CMU_DIR / "02_01_mb.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} missing")
    out = tmp_path / "walk_wave.mp4"
    res = fva("render", "gesture", "wave", "--gait", bvh, "--fps", 5, "--frames", 8, "--resolution", SMALL, "-o", out)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["base"] == "gait" and video.probe(out).n_frames == 8
    res = fva("render", "gesture", "nod", "--gait", tmp_path / "walk.txt", "-o", tmp_path / "x.mp4")
    assert res.exit_code == 2 and "--gait expects a .bvh" in res.output
