"""Group agents (numpy side): specs, placement, walks along their heading, eyes on their target."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from fva_blender.behavior import eyes
from fva_blender.behavior.agents import AgentSpec, agent_motion, fit_frames, place_motion, to_local
from fva_blender.behavior.gaze import yaw_pitch
from fva_blender.blender import mannequin
from fva_blender.core import rotations as rot
from fva_blender.errors import SceneError
from fva_blender.retarget.solve import load_rig_skeleton

FORWARD = np.array([0.0, -1.0, 0.0])


@pytest.fixture(scope="module")
def model_a():
    sk, rig_map = load_rig_skeleton("rigs/model_a.toml")
    return SimpleNamespace(skeleton=sk, rig_map=rig_map)


def test_spec_is_json_data_and_round_trips():
    spec = AgentSpec(action="gaze", contact=False, look_at_m=(0.4, -1.5, 0), position_m=(1, 2), label="left")
    data = json.loads(json.dumps(spec.to_dict()))
    back = AgentSpec.from_dict(data)
    assert back == spec.check() and back.look_at_m == (0.4, -1.5, 0.0) and back.position_m == (1.0, 2.0)


@pytest.mark.parametrize("data, key", [
    ({"action": "dance"}, "action"), ({"action": "walk"}, "bvh"), ({"openness": "wide"}, "openness"),
    ({"position_m": [1]}, "position_m"), ({"heading_deg": "left"}, "heading_deg"), ({"repeats": 0}, "repeats"),
    ({"start_s": -1}, "start_s"), ({"look_at_m": [0, -1, 0]}, "look_at_m"), ({"contact": "yes"}, "contact"),
    ({"speed": 2}, "speed"), ({"action": "nod", "bvh": "nope.bvh"}, "bvh"),
])
def test_bad_fields_name_the_agent_and_key(data, key):
    with pytest.raises(SceneError) as err:
        AgentSpec.from_dict(data, where="stimuli[3].agents[1]", path="set.toml")
    msg = str(err.value)
    assert msg.startswith("set.toml: stimuli[3].agents[1]") or "nope.bvh" in msg
    assert key in msg


def test_place_motion_turns_about_the_start_and_moves_it(model_a):
    am = agent_motion(AgentSpec(action="idle"), model_a, 10.0, 1.0)
    before = am.motion.rotations.copy()
    placed = place_motion(am.motion, math.radians(90), (2.0, -1.0))
    np.testing.assert_array_equal(am.motion.rotations, before)               # input unchanged
    pos, quat = placed.fk()
    np.testing.assert_allclose(pos[0, 0, :2], [2.0, -1.0], atol=1e-12)
    head = model_a.rig_map.resolve(model_a.skeleton)["head"]
    rest_q = model_a.skeleton.rest_world()[1][head]
    facing = rot.rotate(rot.mul(quat[0, head], rot.conj(rest_q)), FORWARD)
    assert facing[0] > 0.99                                                   # -Y turned 90 degrees = +X
    p = np.array([[0.3, -4.0, 1.6]])
    start = am.motion.root_positions[0, :2]
    world = rot.rotate(rot.from_axis_angle(np.array([0, 0, 1.0]), np.array(math.radians(90))),
                       to_local(p, math.radians(90), start, (2.0, -1.0)) - np.r_[start, 0]) + [2.0, -1.0, 0]
    np.testing.assert_allclose(world, p, atol=1e-12)                          # to_local inverts the placement


def test_actions_fit_one_length(model_a):
    nod = agent_motion(AgentSpec(action="nod"), model_a, 30.0)
    assert nod.natural_duration_s == pytest.approx((nod.motion.n_frames - 1) / 30)
    for action in ("idle", "gaze", "nod", "folded-arms"):
        m = agent_motion(AgentSpec(action=action), model_a, 30.0, 3.0).motion
        assert m.n_frames == 91, action
    held = fit_frames(nod.motion.slice(0, 5), 9)
    np.testing.assert_array_equal(held.rotations[8], nod.motion.rotations[4])


def test_walk_goes_where_it_faces(model_a, cmu_dir):
    bvh = str(sorted(cmu_dir.glob("*.bvh"))[0])
    for heading, expected in ((0.0, (0, -1)), (90.0, (1, 0)), (-135.0, (-0.7071, 0.7071))):
        m = agent_motion(AgentSpec(action="walk", bvh=bvh, heading_deg=heading, position_m=(1, 1)), model_a, 30.0).motion
        travel = m.root_positions[-1, :2] - m.root_positions[0, :2]
        assert np.linalg.norm(travel) > 1.0
        np.testing.assert_allclose(travel / np.linalg.norm(travel), expected, atol=0.03)
        np.testing.assert_allclose(m.root_positions[0, :2], (1, 1), atol=1e-9)


def _eye_directions(motion, rig_map):
    sk = motion.skeleton
    pos, quat = motion.fk()
    rest_q = sk.rest_world()[1]
    out = {}
    for j in eyes.eye_bones(sk, rig_map):
        out[sk.names[j]] = (pos[:, j], rot.rotate(rot.mul(quat[:, j], rot.conj(rest_q[j])), FORWARD))
    return out


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


@pytest.mark.parametrize("contact", [True, False])
def test_eyes_converge_on_their_target(model_a, contact):
    camera = np.array([0.1, -2.2, 1.3])
    floor = np.array([0.4, -1.5, 0.0])
    agent = AgentSpec(action="gaze", position_m=(0.4, 0.0), contact=contact, look_at_m=None if contact else floor)
    m = agent_motion(agent, model_a, 30.0, 3.0, eye_m=camera).motion
    target = camera if contact else floor
    dirs = _eye_directions(m, model_a.rig_map)
    assert set(dirs) == {"mixamorig:LeftEye", "mixamorig:RightEye"}
    late = slice(60, None)                                      # 2 s in: head and eyes settled
    for pos, fwd in dirs.values():
        assert _angle_deg(fwd[late], target - pos[late]).max() < 0.5
        assert _angle_deg(fwd[:10], target - pos[:10]).min() > 3.0    # before contact starts (0.5 s)
    (pl, fl), (pr, fr) = dirs.values()
    assert _angle_deg(fl[-1], fr[-1]) > 0.3                     # converging, not parallel


def test_eyes_lead_the_head_and_stay_within_limits(model_a):
    camera = np.array([0.0, -2.2, 1.3])
    m = agent_motion(AgentSpec(action="gaze", heading_deg=-35.0), model_a, 30.0, 3.0, eye_m=camera).motion
    sk, rig_map = m.skeleton, model_a.rig_map
    head = rig_map.resolve(sk)["head"]
    pos, quat = m.fk()
    head_rel = rot.mul(quat[:, head], rot.conj(sk.rest_world()[1][head]))
    head_fwd = rot.rotate(head_rel, FORWARD)
    limits = eyes.EyeLimits()
    for eye_pos, fwd in _eye_directions(m, rig_map).values():
        head_err = _angle_deg(head_fwd, camera - eye_pos)
        eye_err = _angle_deg(fwd, camera - eye_pos)
        turning = (head_err > 6.0) & (np.arange(m.n_frames) / 30.0 >= 0.5 + eyes.EyeLimits().ramp_s)
        assert turning.sum() >= 3 and eye_err[turning].max() < 1.0      # the eyes are there while the head turns
        yaw, pitch = yaw_pitch(rot.rotate(rot.conj(head_rel), fwd))
        assert np.abs(yaw).max() <= limits.max_yaw_rad + 1e-6 and np.abs(pitch).max() <= limits.max_pitch_rad + 1e-6


def test_no_gaze_leaves_the_eyes_at_rest(model_a):
    sk = model_a.skeleton
    for agent in (AgentSpec(action="idle"), AgentSpec(action="gaze", contact=False), AgentSpec(action="nod")):
        m = agent_motion(agent, model_a, 30.0, 2.0).motion
        for j in eyes.eye_bones(sk, model_a.rig_map):
            np.testing.assert_allclose(np.abs(m.rotations[:, j, 0]), 1.0, atol=1e-12)


def test_rig_without_eye_bones_only_turns_the_head(model_a):
    sk, rig_map = load_rig_skeleton("rigs/model_a.toml")
    am = agent_motion(AgentSpec(action="idle"), model_a, 10.0, 1.0)
    keep = [j for j in range(sk.n_joints) if "Eye" not in sk.names[j]]
    from fva_blender.core.skeleton import Skeleton
    no_eyes = Skeleton([sk.names[j] for j in keep], [keep.index(sk.parents[j]) if sk.parents[j] >= 0 else -1 for j in keep],
                       sk.offsets[keep], sk.rest_rotations[keep])
    motion = replace(am.motion, skeleton=no_eyes, rotations=am.motion.rotations[:, keep])
    out, facts = eyes.aim_eyes(motion, rig_map, [0, -3, 1.6])
    assert out is motion and facts["eye_bones"] == []


@pytest.mark.parametrize("model", ["default", "default-b"])
def test_eyes_sit_in_the_face_and_follow_the_eye_bones(model):
    defn = mannequin.load_definition(model)
    body = mannequin.build_body(defn)
    head = body.parts["head"]
    head_verts = np.unique(body.faces[head[0]:head[1]])
    for side in ("left", "right"):
        f0, f1 = body.parts[f"{side}_iris"]
        iris = np.unique(body.faces[f0:f1])
        bone = f"mixamorig:{side.capitalize()}Eye"
        col = body.bones.index(bone)
        e0, e1 = body.parts[f"{side}_eye"]
        eyeball = np.unique(body.faces[e0:e1])
        np.testing.assert_array_equal(body.weights[np.r_[iris, eyeball], col], 1.0)
        assert set(body.material_index[f0:f1]) == {mannequin.COLOR_PARTS.index("iris")}
        # The front of the iris stands out of the face: nothing of the skull is in front of it.
        front = body.vertices[iris][np.argmin(body.vertices[iris][:, 1])]
        near = body.vertices[head_verts]
        near = near[np.linalg.norm(near[:, [0, 2]] - front[[0, 2]], axis=1) < 0.006]
        assert len(near) and near[:, 1].min() > front[1] + 0.003, (model, side)


def test_cli_agent_options_parse_to_specs_and_bad_ones_exit_2():
    from click.testing import CliRunner

    from fva_blender.cli import main
    from fva_blender.cli.group import parse_agent

    spec = parse_agent("action=gaze, x=-0.4, contact=false, look_at_m=0.4:-1.5:0, label=floor", 0, "default-b")
    assert spec == AgentSpec(rig="default-b", action="gaze", contact=False, look_at_m=(0.4, -1.5, 0.0),
                             position_m=(-0.4, 0.0), label="floor")
    assert parse_agent("action=nod,repeats=3,heading_deg=20,y=1", 1, "default").repeats == 3
    for bad, key in (("action=jump", "action"), ("action=nod,x=abc", "x"), ("nod", "KEY=VALUE"),
                     ("action=nod,in_place=maybe", "in_place")):
        res = CliRunner().invoke(main, ["render", "group", "--agent", "action=idle", "--agent", bad, "-o", "x.mp4"])
        assert res.exit_code == 2 and "--agent #2" in res.output and key in res.output, res.output
