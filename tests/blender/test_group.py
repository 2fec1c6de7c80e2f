"""Real renders of agent groups: both agents in one MP4, sides recorded, heads large, faces and eyes."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

import bpy  # noqa: E402

from fva_blender.blender.group import AgentSpec, default_framing, render_group  # noqa: E402
from fva_blender.blender.jobs import Outputs, RenderOptions  # noqa: E402
from fva_blender.blender.scene import projection_matrices  # noqa: E402
from fva_blender.blender.fastpath import project  # noqa: E402
from fva_blender.errors import RenderError, SceneError  # noqa: E402
from fva_blender.io import video  # noqa: E402

FORWARD = np.array([0.0, -1.0, 0.0])


def sidecar(result) -> dict:
    return json.loads(result.sidecar.read_text())


def stage_mask(frame: np.ndarray) -> np.ndarray:
    """Foreground of a frame whose left corners show the stage (sky above, floor below)."""
    bg = np.stack([np.median(frame[:4, :4].reshape(-1, 3), 0), np.median(frame[-4:, :4].reshape(-1, 3), 0)])
    return video.foreground_mask(frame, bg)


def test_two_agents_upper_framing_nod_reads_and_heads_are_large(tmp_path):
    agents = [AgentSpec(action="nod", position_m=(-0.4, 0.0), label="nodder"),
              AgentSpec(action="idle", rig="default-b", position_m=(0.4, 0.0), label="still")]
    assert default_framing(agents) == "upper"
    res = render_group(agents, RenderOptions(camera="front", fps=10), Outputs(mp4=tmp_path / "nod.mp4"),
                       framing="auto")
    doc = sidecar(res)
    info = video.probe(res.mp4)
    assert (info.width, info.height) == (640, 480) and info.n_frames == doc["frames"]["count"] == 24
    nodder, still = doc["agents"]
    assert (nodder["label"], nodder["side"], still["side"]) == ("nodder", "left", "right")
    assert doc["framing"]["kind"] == "upper" and doc["framing"]["warnings"] == [] and not res.warnings
    for a in (nodder, still):
        assert a["head_px"] >= 80 and a["head_px_from"] == "mesh", a      # a sixth of 480 px
        assert a["in_frame"] and not a["feet_in_frame"]                  # mid-thigh up, sides in shot
    frames = video.read_frames(res.mp4)
    for f in frames[::6]:
        mask = stage_mask(f)
        assert not mask[:3].any() and not mask[:, :3].any() and not mask[:, -3:].any()   # nobody cut at the sides
        assert mask[:, :320].sum() > 0.05 * mask.size / 2 and mask[:, 320:].sum() > 0.05 * mask.size / 2
    # The projection the sidecar used lands where the render drew the head: the silhouette's top.
    x = int(round(still["hips_px"][0]))
    top = np.flatnonzero(stage_mask(frames[0])[:, x - 40:x + 40].any(axis=1))[0]
    assert abs(top - still["box_px"][1]) <= 3, (top, still["box_px"])
    # The nod reads: the nodder's face changes during the strokes, the idle agent's hardly.
    t = nodder["behaviour"]["timing_s"]
    strokes = slice(int(t["ready_s"] * 10), int(t["relax_s"] * 10))

    def head_change(a):
        x0, y0 = int(a["hips_px"][0] - a["head_px"] / 2), int(a["box_px"][1])
        head = frames[:, y0:y0 + int(a["head_px"]), x0:x0 + int(a["head_px"])].astype(float)
        return np.abs(np.diff(head, axis=0)).mean(axis=(1, 2, 3))

    moving, idle = head_change(nodder), head_change(still)
    assert moving[strokes].mean() > 4 * max(moving[:4].mean(), 1e-3)
    assert moving[strokes].mean() > 4 * idle[strokes].mean()


def test_swapping_positions_swaps_the_recorded_and_rendered_sides(tmp_path):
    sides = []
    for order, (xa, xb) in enumerate(((-0.45, 0.45), (0.45, -0.45))):
        agents = [AgentSpec(action="idle", rig="default", position_m=(xa, 0.0), label="blue"),
                  AgentSpec(action="idle", rig="default-b", position_m=(xb, 0.0), label="red")]
        res = render_group(agents, RenderOptions(camera="front", resolution=(160, 120), max_frames=2),
                           Outputs(mp4=tmp_path / f"order{order}.mp4"), framing="full")
        doc = sidecar(res)
        blue, red = doc["agents"]
        f = video.read_frames(res.mp4, [0])[0].astype(int)
        reddish = (f[:, :, 0] - f[:, :, 2] > 60) & (f[:, :, 0] > 90)         # model B's coral top
        bluish = (f[:, :, 2] - f[:, :, 0] > 40)                              # model A's blue top
        red_x, blue_x = np.nonzero(reddish)[1].mean(), np.nonzero(bluish)[1].mean()
        assert (red_x < 80) == (red["side"] == "left") and (blue_x < 80) == (blue["side"] == "left")
        assert {blue["side"], red["side"]} == {"left", "right"}
        assert doc["framing"]["kind"] == "full" and blue["feet_in_frame"] and red["feet_in_frame"]
        sides.append((blue["side"], red["side"]))
        assert doc["framing"]["left_to_right"] == ([0, 1] if blue["side"] == "left" else [1, 0])
    assert sides == [("left", "right"), ("right", "left")]
    again = render_group([AgentSpec(action="idle", rig="default", position_m=(-0.45, 0.0), label="blue"),
                          AgentSpec(action="idle", rig="default-b", position_m=(0.45, 0.0), label="red")],
                         RenderOptions(camera="front", resolution=(160, 120), max_frames=2),
                         Outputs(mp4=tmp_path / "again.mp4"), framing="full")
    assert again.mp4.read_bytes() == (tmp_path / "order0.mp4").read_bytes()      # reruns are byte-identical


def _eye_points(rig):
    """World centres and forward directions of a rig's eye bones at the current frame."""
    mw = np.array(rig.matrix_world)
    out = {}
    for pb in rig.pose.bones:
        if "eye" not in pb.name.lower():
            continue
        pose, rest = mw @ np.array(pb.matrix), mw @ np.array(pb.bone.matrix_local)
        r = pose[:3, :3] / np.linalg.norm(pose[:3, :3], axis=0) @ np.linalg.inv(rest[:3, :3] / np.linalg.norm(rest[:3, :3], axis=0))
        out[pb.name] = (pose[:3, 3], r @ FORWARD)
    return out


@pytest.mark.parametrize("rig", ["default", "default-b"])
def test_face_is_visible_eyes_and_irises_differ_from_skin(rig, tmp_path):
    res = render_group([AgentSpec(action="idle", rig=rig)], RenderOptions(camera="front", max_frames=1),
                       Outputs(mp4=tmp_path / "face.mp4"), framing="upper")
    assert sidecar(res)["agents"][0]["head_px"] >= 80                       # one agent, upper framing, 640x480
    frame = video.read_frames(res.mp4, [0])[0].astype(float)
    scene = bpy.context.scene
    scene.frame_set(1)
    proj = projection_matrices(scene, [1])[0]
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    eyes = _eye_points(arm)
    assert len(eyes) == 2
    r = 0.2 * 0.074                                                           # the smaller eyeball radius (model B)

    def px(point):
        return project(proj, np.asarray(point, float)[None], (640, 480))[0][0]

    def patch(point):
        x, y = px(point)
        return frame[int(y) - 1:int(y) + 2, int(x) - 1:int(x) + 2].reshape(-1, 3).mean(axis=0)

    centre = np.mean([p for p, _ in eyes.values()], axis=0)
    skin = patch(centre + [0, 0, 0.045])                                     # the forehead above the eyes
    yy, xx = np.mgrid[:480, :640]
    for p, _ in eyes.values():
        iris = patch(p)
        # The eye white: the ring between the iris and the eyeball's rim, around the projected centre.
        c, r_px = px(p), np.linalg.norm(px(p + [r, 0, 0]) - px(p))
        dist = np.hypot(xx + 0.5 - c[0], yy + 0.5 - c[1])
        ring = frame[(dist > 0.55 * r_px) & (dist < 0.9 * r_px)]
        white = np.percentile(ring, 75, axis=0)
        assert np.abs(iris - skin).max() > 60 and iris.mean() < skin.mean(), (iris, skin)
        assert white.mean() > skin.mean() + 20, (white, skin)
        assert white.mean() > iris.mean() + 80, (white, iris)


def test_gaze_turns_the_eyes_to_the_camera_on_xbot_and_builtins(tmp_path, xbot_path):
    agents = [AgentSpec(rig=str(xbot_path), action="gaze", position_m=(-0.6, 0.0), heading_deg=-30.0, label="xbot"),
              AgentSpec(rig="default", action="gaze", position_m=(0.0, 0.0), heading_deg=30.0, label="a"),
              AgentSpec(rig="default-b", action="gaze", contact=False, look_at_m=(0.6, -1.5, 0.0),
                        position_m=(0.6, 0.0), label="floor")]
    res = render_group(agents, RenderOptions(camera="front", resolution=(320, 240), fps=10),
                       Outputs(mp4=tmp_path / "gaze.mp4", blend=tmp_path / "gaze.blend"), duration_s=2.0)
    doc = sidecar(res)
    assert [a["side"] for a in doc["agents"]] == ["left", "center", "right"]
    camera = np.array(doc["framing"]["camera_m"])
    bpy.ops.wm.open_mainfile(filepath=str(res.blend))                        # what was rendered
    scene = bpy.context.scene
    targets = [camera, camera, np.array([0.6, -1.5, 0.0])]
    for rig, target, agent in zip(_by_position(scene), targets, doc["agents"]):
        errors, turns = [], []
        for f in range(1, scene.frame_end + 1):
            scene.frame_set(f)
            eyes = _eye_points(rig)
            assert len(eyes) == 2, rig.name
            errors.append(max(_angle(fwd, target - p) for p, fwd in eyes.values()))
            turns.append(max(2 * np.degrees(np.arccos(min(1.0, abs(rig.pose.bones[n].rotation_quaternion[0]))))
                             for n in eyes))
        errors = np.array(errors)
        assert errors[0] > 10 and errors[-5:].max() < 2.0, (agent["label"], errors)
        assert max(turns) > 5.0, (agent["label"], turns)                     # the eyes themselves turned


def _by_position(scene):
    """Armatures left to right (by the world x of their root bone at frame 1)."""
    scene.frame_set(1)
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    return sorted(arms, key=lambda o: (np.array(o.matrix_world) @ np.r_[np.array(o.pose.bones[0].head), 1.0])[0])


def _angle(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def test_bad_group_inputs_fail_before_rendering(tmp_path):
    out = Outputs(mp4=tmp_path / "x.mp4")
    with pytest.raises(SceneError, match="at least one agent"):
        render_group([], RenderOptions(), out)
    with pytest.raises(SceneError, match=r"agents\[1\].action"):
        render_group([AgentSpec(), AgentSpec(action="jump")], RenderOptions(), out)
    with pytest.raises(SceneError, match=r"agents\[1\].position_m: 0.10 m"):
        render_group([AgentSpec(), AgentSpec(position_m=(0.1, 0.0))], RenderOptions(), out)
    with pytest.raises(RenderError, match="framing"):
        render_group([AgentSpec()], RenderOptions(), out, framing="close")
    with pytest.raises(RenderError, match="fast"):
        render_group([AgentSpec(), AgentSpec(position_m=(1.0, 0.0))], RenderOptions(style="skeleton", engine="fast"), out)
    assert not any(tmp_path.iterdir())


def test_upper_framing_warns_when_a_head_is_small():
    from fva_blender.blender.group import _small_heads

    seen = [{"head_px": 95.0}, {"head_px": 76.2}]
    (warning,) = _small_heads("upper", seen, 480)
    assert "agent 1 (76 px)" in warning and "agent 0" not in warning
    assert _small_heads("full", seen, 480) == () and _small_heads("upper", seen[:1], 480) == ()


def test_group_camera_frames_in_front_closer_for_upper_and_from_the_viewer():
    from fva_blender.blender.framing import group_camera
    from fva_blender.blender.scene import StageSpec

    rng = np.random.default_rng(0)
    body = np.c_[rng.uniform(-0.25, 0.25, 30), rng.uniform(-0.1, 0.1, 30), rng.uniform(0.0, 1.8, 30)]
    joints = [np.broadcast_to(body + [dx, 0, 0], (5, 30, 3)) for dx in (-0.4, 0.4)]
    eye_full, at_full = group_camera(StageSpec(camera="front"), joints, 1.8, np.array([0, -1.0]))
    eye_up, at_up = group_camera(StageSpec(camera="front"), joints, 1.8, np.array([0, -1.0]), framing="upper",
                                 cut_z_m=0.75)
    assert np.ptp(eye_full, axis=0).max() == 0 and abs(eye_full[0, 0]) < 0.01      # static, centred
    assert eye_full[0, 1] < eye_up[0, 1] < -1.0                                  # in front; upper is closer
    assert eye_up[0, 2] == pytest.approx(0.5 * (0.75 + body[:, 2].max() + 0.05 * 1.8))
    side, _ = group_camera(StageSpec(camera="side"), joints, 1.8, np.array([0, -1.0]))
    assert side[0, 0] > 1.0                                                       # at the agents' left (+X)
    viewer, at = group_camera(StageSpec(camera="viewer", eye_m=(1.0, -3.0, 1.6)), joints, 1.8, np.array([0, -1.0]))
    np.testing.assert_allclose(viewer[0], (1.0, -3.0, 1.6))
    assert abs(at[0, 0]) < 0.01
