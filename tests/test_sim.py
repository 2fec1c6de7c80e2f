"""The scenario file, its validation, the BFSM, navigation and the AR task timeline (pure numpy)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fva_blender.cli import main
from fva_blender.errors import SceneError
from fva_blender.sim.bfsm import Env, Machine
from fva_blender.sim.crowd import crossing_scenario
from fva_blender.sim.cues import state_cues
from fva_blender.sim.geometry import free_space, static_clearance, box_arrays
from fva_blender.sim.navigation import Roadmap
from fva_blender.sim.pipeline import run_scenario
from fva_blender.sim.load import load_scenario
from fva_blender.sim.scenario import parse_scenario
from fva_blender.sim.simulate import simulate
from fva_blender.sim.timeline import to_dict

REPO = Path(__file__).resolve().parents[1]
AR_LAB = REPO / "scenes" / "ar_lab.toml"
PAPER_TABLE = {   # Task: (command, acceptance, completion), verbatim from the paper's Table 3
    "A1": ("Please check if anyone is in the adjacent room.",
           "Okay! I am checking if anyone is in the adjacent room right now.",
           "There are a few people in the adjacent room."),
    "I3": ("Please tell someone that I am not feeling well.",
           "Okay! I am telling someone that you are not feeling well.",
           "I told someone that you are not feeling well."),
    "I4": ("Please turn off the audio and video recording in the adjacent room.",
           "Okay! I am turning off the audio and video recording in the adjacent room.",
           "I turned off the audio and video recording in the adjacent room."),
}


@pytest.fixture(scope="module")
def lab():
    return load_scenario(AR_LAB)


@pytest.fixture(scope="module")
def fva_timeline():
    return run_scenario(AR_LAB, "fva", rig="default")


def test_ar_lab_matches_the_paper(lab):
    ids = [t.id for t in lab.script.tasks]
    assert ids == ["A1", "A2", "A3", "I1", "I2", "I3", "I4"]
    for t in lab.script.tasks:
        if t.id in PAPER_TABLE:
            assert (t.command, t.acceptance, t.completion) == PAPER_TABLE[t.id]
    assert "lab assistant" in lab.script.introduction and lab.script.bye == "Bye Bye"
    room = next(b for b in lab.floor if b.name == "lab")
    assert (room.x1 - room.x0, room.y1 - room.y0) == (4.0, 4.0)
    assert {v.name: (v.f, v.gestures, v.gaze) for v in lab.variants} == {"default": (0.52, False, False),
                                                                         "fva": (0.97, True, True)}
    assert lab.participant.eye_height_m < 1.4          # seated


def _broken(tmp_path, old: str, new: str) -> Path:
    text = AR_LAB.read_text()
    assert old in text
    p = tmp_path / "broken.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old,new,key", [
    ('to = "perform"', 'to = "perfrom"', "bfsm.states.walk_out.transitions[0].to"),
    ('[{ to = "accept", when = { type = "event", event = "command" } }]',
     '[{ to = "await_command", when = { type = "event", event = "command" } }]', "bfsm.states.accept"),
    ('gaze = true\nfinal = true', 'gaze = true\nfinal = false\ntransitions = [{ to = "end", when = { type = "timer", '
                                  'duration_s = 1.0 } }]', "bfsm.states"),
    ('position = [0.3, 4.35]', 'position = [0.3, 5.0]', "goals.task_spot.position"),
    ('position = [0.3, 4.35]', 'position = [9.0, 4.35]', "goals.task_spot.position"),
    ('type = "timer", duration_s = 5.0', 'type = "clock", duration_s = 5.0', "bfsm.states.perform.transitions[0].when.type"),
])
def test_validation_names_file_and_key(tmp_path, old, new, key):
    path = _broken(tmp_path, old, new)
    with pytest.raises(SceneError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and f"key '{key}'" in msg, msg


def test_validation_messages_say_what(tmp_path):
    cases = [('to = "perform"', 'to = "perfrom"', "unknown state 'perfrom'"),
             ('position = [0.3, 4.35]', 'position = [0.3, 5.0]', "outside the walkable area"),
             ('gaze = true\nfinal = true', 'gaze = true\nfinal = false\ntransitions = [{ to = "end", when = { '
                                           'type = "timer", duration_s = 1.0 } }]', "no final state")]
    for old, new, words in cases:
        with pytest.raises(SceneError, match=re.escape(words)):
            load_scenario(_broken(tmp_path, old, new))


def test_cli_bad_scenario_is_one_line_exit_2(tmp_path):
    path = _broken(tmp_path, 'to = "perform"', 'to = "perfrom"')
    res = CliRunner().invoke(main, ["scenario", "simulate", str(path)])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and "perfrom" in res.output and "Traceback" not in res.output


def test_machine_tries_transitions_in_file_order_and_takes_events(lab):
    m = Machine(lab.bfsm)
    complete, bye, wait = (lab.bfsm.index(n) for n in ("complete", "bye", "await_command"))
    n = 3
    env = Env(10.0, np.array([4.0, 4.0, 1.0]), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool),
              np.array([True, False, True]))
    new, took = m.step(np.full(n, complete), env)
    assert new.tolist() == [bye, wait, complete]          # all_of(timer, tasks_done) is tried first
    env = Env(10.0, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.array([True, False, True]), np.zeros(n, bool))
    new, took = m.step(np.full(n, wait), env)
    assert new.tolist() == [lab.bfsm.index("accept"), wait, lab.bfsm.index("accept")] and took.tolist() == [True, False, True]


def test_roadmap_goes_through_the_door_and_around_the_table(lab):
    free = free_space(lab, 0.25)
    road = Roadmap.build(free)
    (path,) = road.plan(np.array([[0.0, -0.2]]), np.array([0.3, 4.35]))
    pts = np.vstack([[0.0, -0.2], path])
    assert free.visible(pts[:-1], pts[1:]).all()           # every leg stays in the free space
    t = np.linspace(0, 1, 50)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in zip(pts[:-1], pts[1:])])
    door = dense[np.abs(dense[:, 1] - 2.05) < 0.06]
    assert len(door) and np.all(np.abs(door[:, 0]) < 0.5)  # crosses the wall in the door
    assert static_clearance(dense, 0.25, box_arrays(lab.obstacles)).min() >= 0.1 - 1e-6
    straight = np.linalg.norm(np.array([0.3, 4.35]) - np.array([0.0, -0.2]))
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() > straight + 0.01   # detour round the side table


def test_whole_ar_scenario(fva_timeline):
    s = fva_timeline.summary
    assert s["finished"] and not s["overlap"]
    assert s["min_clearance_m"]["static"] > 0.0 and s["min_clearance_m"]["people"] > 0.0
    assert s["states_visited"][:3] == ["introduction", "await_command", "accept"]
    assert s["states_visited"][-2:] == ["bye", "end"]
    assert s["states_visited"].count("perform") == 7
    for task in s["tasks"]:
        assert task["done"] and task["returned"], task
        assert "adjacent_room" in task["rooms"] and task["rooms"][0] == "lab"
        assert task["phases_s"]["perform"] == pytest.approx(5.0, abs=1e-6)
        assert task["facing_away_s"] >= 5.0 - 1e-6
    perform = [v for v in s["visits"] if v["state"] == "perform"]
    assert all(v["duration_s"] == pytest.approx(5.0, abs=1e-6) for v in perform)


def test_captions_cues_and_gaze_follow_the_states(fva_timeline, lab):
    tl = fva_timeline
    col = tl.columns[0]
    names = [lab.bfsm.names[s] for s in col["state"]]
    caps = col["caption"]
    first_accept = names.index("accept")
    assert caps[first_accept] == lab.script.tasks[0].acceptance and caps[0] == lab.script.introduction
    assert caps[names.index("bye")] == "Bye Bye"
    assert all(c is None for n, c in zip(names, caps) if n in ("walk_out", "perform", "walk_back"))
    xi = np.asarray(col["xi"])
    for n, x in zip(names, xi):
        assert x == (n not in ("walk_out", "perform"))
    gest = np.asarray(col["gesture"])
    starts = np.flatnonzero((gest > 0) & (np.r_[0, gest[:-1]] == 0))
    assert [names[k] for k in starts] == ["complete"] * 7 + ["bye"]
    d = to_dict(tl)
    step = d["agents"][0]["steps"][first_accept]
    assert set(step) >= {"t", "state", "position", "heading_deg", "speed_m_s", "gait", "gesture", "xi",
                         "theta_f_deg", "theta_r_deg", "caption"}
    intro = d["agents"][0]["steps"][5]
    assert abs(intro["theta_r_deg"]) < 2.0 and intro["theta_f_deg"] < 0   # participant straight ahead, below


def test_default_variant_has_no_gestures_or_eye_contact(lab):
    from fva_blender.friendliness.library import load_library

    cues = state_cues(lab, lab.variant("default"), load_library(REPO / "mocap" / "gaits.toml"))
    assert not cues.xi.any() and not cues.gesture.any()
    assert set(cues.gait) == {"default_walk"}          # nearest to f = 0.52 in mocap/gaits.toml
    assert cues.decisions[0].xi_f                      # the model alone would allow it (recorded)
    fva = state_cues(lab, lab.variant("fva"), load_library(REPO / "mocap" / "gaits.toml"))
    assert set(fva.gait) == {"brisk"} and fva.wave_openness[lab.bfsm.index("bye")] == "open"


def test_twenty_agents_cross_without_collisions():
    sc = crossing_scenario(20)
    res = simulate(sc, state_cues(sc, sc.variants[0], None), record=False)
    assert res.finished and (res.final_state == sc.bfsm.index("arrived")).all()
    goals = np.array([[a.goals[0].x, a.goals[0].y] for a in sc.agents])
    assert np.linalg.norm(res.final_xy - goals, axis=1).max() < 0.25
    assert res.min_dynamic_clearance_m > 0.0 and res.min_static_clearance_m > 0.0


def test_same_seed_same_run_and_cli_json(tmp_path):
    out = tmp_path / "tl.json"
    res = CliRunner().invoke(main, ["scenario", "simulate", str(AR_LAB), "--variant", "default", "--tasks", "1",
                                    "-o", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["variant"]["f"] == 0.52 and doc["summary"]["tasks"][0]["done"]
    again = run_scenario(AR_LAB, "default", n_tasks=1)
    assert [s["position"] for s in to_dict(again)["agents"][0]["steps"]] == [s["position"] for s in doc["agents"][0]["steps"]]


def test_parse_rejects_bad_types():
    with pytest.raises(SceneError, match="key 'format'"):
        parse_scenario({"format": 2})


def test_two_agents_head_on_pass_each_other():
    sc = crossing_scenario(2, pillar=False)          # exactly opposite: the seeded jitter breaks the tie
    res = simulate(sc, state_cues(sc, sc.variants[0], None), record=False)
    assert res.finished and res.min_dynamic_clearance_m > 0.0


def test_variant_jobs_are_data_and_resume_by_hash(tmp_path):
    from fva_blender.stimuli.variants import is_done, job_hash, sha256_of, variant_jobs

    jobs = variant_jobs(AR_LAB, n_tasks=1, resolution=(320, 240))
    assert [(j["variant"], j["rig"]) for j in jobs] == [("default", "default"), ("default", "default-b"),
                                                        ("fva", "default"), ("fva", "default-b")]
    job = json.loads(json.dumps(jobs[2]))                 # plain JSON round trip
    assert job == jobs[2] and job["scene"]["sha256"] == sha256_of(AR_LAB)
    video = tmp_path / f"{job['id']}.mp4"
    video.write_bytes(b"not really a video")
    (tmp_path / ".jobs").mkdir()
    record = {"job": job, "job_sha256": job_hash(job), "entry": {"file": video.name, "sha256": sha256_of(video)}}
    (tmp_path / ".jobs" / f"{job['id']}.json").write_text(json.dumps(record))
    assert is_done(job, tmp_path) == record["entry"]
    changed = dict(job, options=dict(job["options"], fps=15.0))
    assert is_done(changed, tmp_path) is None              # other options: render again
    video.write_bytes(b"truncated")
    assert is_done(job, tmp_path) is None                  # the video changed: render again


def test_trajectory_plot_draws_the_paths(tmp_path, fva_timeline):
    import matplotlib.image as mpimg

    from fva_blender.sim.plot import trajectory_plot

    out = trajectory_plot([fva_timeline], tmp_path / "paths.png")
    img = (mpimg.imread(out)[..., :3] * 255).astype(int)
    path_blue = (img[..., 2] - img[..., 0] > 80) & (img[..., 2] > 150)     # the alpha-blended path colour
    wall_grey = np.all(np.abs(img - [85, 85, 85]) < 12, axis=-1)
    assert path_blue.sum() > 300 and wall_grey.sum() > 2000
    rows = np.flatnonzero(path_blue.any(axis=1))
    assert rows.max() - rows.min() > 0.5 * img.shape[0]    # the path spans both rooms (top view)
