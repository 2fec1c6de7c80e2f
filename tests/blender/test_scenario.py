"""Scenario render and export with real Blender: captions on screen at their times, the viewer camera
sees the agent (bones from the saved scene projected into the frames), the export re-imports."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.blender

bpy = pytest.importorskip("bpy")

from fva_blender.blender import export, session  # noqa: E402
from fva_blender.blender.scene import projection_matrices  # noqa: E402
from fva_blender.blender.scenario_job import export_scenario, render_scenario  # noqa: E402
from fva_blender.io import video  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
AR_LAB = REPO / "scenes" / "ar_lab.toml"
FPS = 10.0
W, H = 320, 240


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("scenario") / "fva.mp4"
    blend = out.with_suffix(".blend")
    # 10 s at 10 fps: introduction (caption, 0-6 s), waiting (no caption), the A1 command at 9 s.
    result, facts = render_scenario(AR_LAB, variant="fva", rig="default", out_mp4=out, resolution=(W, H), fps=FPS,
                                    n_tasks=1, max_frames=100, blend=blend)
    return result, facts, video.read_frames(result.mp4)


def _card_and_text(frame: np.ndarray) -> tuple[float, float]:
    """Fraction of the bottom band's rows that are a dark card across the picture, and of its
    pixels that are light text on it."""
    band = frame[int(0.80 * H):, int(0.1 * W):int(0.9 * W)].astype(int)
    dark = band.max(axis=-1) < 40
    light = band.min(axis=-1) > 140
    card_rows = (dark | light).mean(axis=1) > 0.9
    return float(card_rows.mean()), float(light.mean())


def test_captions_appear_at_their_times(rendered):
    result, facts, frames = rendered
    spans = facts["captions"]
    assert spans[0]["text"].startswith("Hello! I am your lab assistant") and spans[0]["first_frame"] == 1
    assert spans[1]["text"].startswith("Okay! I am checking") and spans[1]["first_frame"] == 91
    shown = [spans[0]["first_frame"] + 5, spans[0]["last_frame"] - 2, spans[1]["first_frame"] + 3]
    hidden = [spans[0]["last_frame"] + 5, spans[1]["first_frame"] - 3]
    for f in shown:
        card, text = _card_and_text(frames[f - 1])
        assert card > 0.3 and text > 0.002, f"frame {f}: no caption ({card:.2f} card rows, {text:.3f} text)"
    for f in hidden:
        card, text = _card_and_text(frames[f - 1])
        assert card == 0.0, f"frame {f}: a caption is showing ({card:.2f} card rows)"
    sidecar = json.loads(result.sidecar.read_text())
    assert sidecar["captions"] == spans and sidecar["options"]["camera"] == "viewer"
    assert result.mp4.with_suffix(".trajectory.png").is_file() and result.mp4.with_suffix(".timeline.json").is_file()


def test_viewer_camera_sees_the_agent(rendered):
    result, facts, frames = rendered
    with session.quiet():
        bpy.ops.wm.open_mainfile(filepath=str(result.blend))
    scene = bpy.context.scene
    cam = scene.camera
    assert np.allclose(np.array(cam.matrix_world.translation), [0.0, -1.3, 1.2], atol=1e-4)   # seated eye
    rig = next(o for o in scene.objects if o.type == "ARMATURE")
    for f in (10, 40, 80):
        scene.frame_set(f)
        mw = np.array(rig.matrix_world)
        proj = projection_matrices(scene, [f])[0]
        pixels = {}
        for name in ("mixamorig:Spine2", "mixamorig:Head", "mixamorig:HeadTop_End"):   # the whole face in frame
            x, y, _, w = proj @ (mw @ np.r_[np.array(rig.pose.bones[name].head), 1.0])
            u, v = (x / w + 1) / 2 * W, (1 - y / w) / 2 * H
            assert 0 <= u < W and 0 <= v < H, f"frame {f}: {name} at pixel ({u:.0f}, {v:.0f}) is off screen"
            pixels[name] = (int(u), int(v))
        u, v = pixels["mixamorig:Spine2"]
        patch = frames[f - 1][max(0, v - 3):v + 3, max(0, u - 3):u + 3].astype(int)
        assert np.median(patch[..., 2] - patch[..., 0]) > 25, f"frame {f}: the chest pixel is not the blue shirt"


def test_export_reimports(tmp_path):
    out = tmp_path / "agent.glb"
    r = export_scenario(AR_LAB, variant="default", rig="default", out=out, fps=10.0, n_tasks=1)
    doc = json.loads(r["timeline"].read_text())
    clips = {c["name"]: c for c in doc["export"]["clips"]}
    assert {"introduction", "A1.accept", "A1.walk_out", "A1.perform", "A1.walk_back", "A1.complete", "bye"} <= set(clips)
    session.reset()
    arm = export.import_for_check(out, 10.0)
    act = arm.animation_data.action
    first, last = act.frame_range
    assert last - first == r["frames"] - 1
    scene = bpy.context.scene
    perform = clips["A1.perform"]
    mid = (perform["start_frame"] + perform["end_frame"]) // 2
    scene.frame_set(int(first) + mid)
    hips = next(b for b in arm.pose.bones if b.parent is None)
    p = np.array(arm.matrix_world) @ np.r_[np.array(hips.head), 1.0]
    steps = doc["agents"][0]["steps"]
    want = np.array(steps[int(round(mid / 10.0 * doc["fps"]))]["position"])
    assert p[1] > 2.1, "during A1.perform the exported agent is not in the adjacent room"
    assert np.linalg.norm(p[:2] - want) < 0.1
