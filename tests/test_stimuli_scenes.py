"""Stimulus-set files: the validation set parses, the model decides its cues, bad files name the key."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from fva_blender.errors import SceneError
from fva_blender.stimuli.expand import expand_set, sha256_file
from fva_blender.stimuli.job import job_from_json
from fva_blender.stimuli.scenes import load_set

REPO = Path(__file__).resolve().parents[1]
VALIDATION = REPO / "scenes" / "validation.toml"

MINIMAL = """format = 1
[set]
name = "mini"
library = "{lib}"
[[stimulus]]
id = "s1"
  [[stimulus.agent]]
  rating_id = "a"
  action = "walk"
  f_pred = 0.3
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "set.toml"
    p.write_text(text.replace("{lib}", str(REPO / "mocap" / "gaits.toml")), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def validation_jobs(tmp_path_factory):
    return expand_set(load_set(VALIDATION), tmp_path_factory.mktemp("out"))


def test_validation_set_is_the_papers_study(validation_jobs):
    s = load_set(VALIDATION)
    assert len(s.stimuli) == 9                                    # 9 videos in the paper
    assert sum(len(st.agents) for st in s.stimuli) == 12          # 12 rated agents
    ids = [j.id for j in validation_jobs]
    assert ids == sorted(ids) and len(ids) == 12                  # 3 pairs x 2 orders + 6 singles
    rated = {a.rating_id for j in validation_jobs for a in j.agents}
    assert rated == {"gait_1", "gait_2", "gait_3", "waving_1", "waving_2", "waving_3", "nodding_1", "nodding_2",
                     "shaking_1", "shaking_2", "gazing_1", "gazing_2"}


def test_gaits_are_model_picks(validation_jobs):
    from fva_blender.friendliness.library import load_library
    from fva_blender.friendliness.model import decide

    lib = load_library(REPO / "mocap" / "gaits.toml")
    by_id = {j.id: j for j in validation_jobs}
    for sid, f in (("gait_1", 0.2), ("gait_2", 0.5), ("gait_3", 0.9)):
        (agent,) = by_id[sid].agents
        d = decide(f, lib)
        assert agent.spec.action == "walk" and agent.cues["gait"] == d.gait
        assert Path(agent.spec.bvh) == lib.resolve(lib.get(d.gait))
        assert agent.decision == d.to_dict()
        assert agent.provenance["gait_source"] == d.gait_source and agent.provenance["library_sha256"]
        assert by_id[sid].inputs["motion"] == {"path": agent.spec.bvh, "sha256": sha256_file(agent.spec.bvh)}


def test_pairs_resolve_answers_and_counterbalance(validation_jobs):
    by_id = {j.id: j for j in validation_jobs}
    for base, gesture in (("nodding", "nod"), ("shaking", "shake")):
        lr, rl = by_id[f"{base}_lr"], by_id[f"{base}_rl"]
        assert [a.spec.action for a in lr.agents] == [gesture, "idle"]      # listed left to right
        assert [a.spec.action for a in rl.agents] == ["idle", gesture]
        assert [a.side for a in lr.agents] == ["left", "right"]
        assert lr.group == rl.group == base
        assert [a.spec.position_m[0] < 0 for a in lr.agents] == [True, False]   # screen left = world -X
        nodder = next(a for a in lr.agents if a.spec.action == gesture)
        assert nodder.cues["head"] == "present" and nodder.f_pred == (0.5, 1.0)
    gaze = by_id["gazing_lr"].agents
    assert [a.spec.contact for a in gaze] == [True, False]
    away = gaze[1]
    assert away.spec.look_at_m[2] == 0.0 and away.spec.look_at_m[1] < -1.0      # on the floor, ahead of it (-Y)
    assert abs(away.spec.look_at_m[0] - away.spec.position_m[0]) < 1e-9


def test_waving_levels(validation_jobs):
    by_id = {j.id: j for j in validation_jobs}
    assert [by_id[f"waving_{i}"].agents[0].spec.openness for i in (1, 2, 3)] == ["closed", "slight", "open"]
    assert by_id["waving_1"].agents[0].cues["hand"] == "closed"
    assert by_id["waving_3"].agents[0].cues["hand"] == "open"


def test_jobs_round_trip_json_and_keys_are_stable(validation_jobs, tmp_path):
    again = expand_set(load_set(VALIDATION), tmp_path)                 # another output folder
    for a, b in zip(validation_jobs, again):
        assert job_from_json(a.to_json()) == a
        assert a.key == b.key                                          # the key ignores out_dir
        json.dumps(a.to_dict())
    assert len({j.seed for j in validation_jobs}) == len(validation_jobs)


def test_final_quality_means_cycles(tmp_path):
    (job,) = expand_set(load_set(write(tmp_path, MINIMAL)), tmp_path, quality="final", max_frames=5)
    assert (job.render.engine, job.render.quality, job.render.max_frames) == ("cycles", "final", 5)


def test_seed_change_changes_the_key(tmp_path):
    a = expand_set(load_set(write(tmp_path, MINIMAL)), tmp_path)[0]
    b = expand_set(load_set(write(tmp_path, MINIMAL.replace('name = "mini"', 'name = "mini"\nseed = 5'))), tmp_path)[0]
    assert a.seed != b.seed and a.key != b.key


@pytest.mark.parametrize("edit, key", [
    (('action = "walk"', 'action = "run"'), "stimulus[0].agent[0].action"),
    (("f_pred = 0.3", "f_pred = 1.3"), "stimulus[0].agent[0].f_pred"),
    (("f_pred = 0.3", "f_pred = [0.6, 0.2]"), "stimulus[0].agent[0].f_pred"),
    (("f_pred = 0.3", ""), "stimulus[0].agent[0].f_pred"),
    (('id = "s1"', 'id = "a b"'), "stimulus[0].id"),
    (('rating_id = "a"', 'rating_id = "a"\n  colour = "red"'), "stimulus[0].agent[0].colour"),
    (("format = 1", "format = 2"), "format"),
    (('name = "mini"', 'name = "mini"\nresolution = [641, 480]'), "set.resolution"),
    (('id = "s1"', 'id = "s1"\ncamera = "top"'), "stimulus[0].camera"),
])
def test_errors_name_file_and_key(tmp_path, edit, key):
    p = write(tmp_path, MINIMAL.replace(*edit))
    with pytest.raises(SceneError) as exc:
        load_set(p)
    assert str(p) in str(exc.value) and f"'{key}" in str(exc.value)


def test_model_contradictions_are_errors_unless_overridden(tmp_path):
    text = MINIMAL.replace('action = "walk"', 'action = "nod"')       # f = 0.3: the model says no head gesture
    with pytest.raises(SceneError, match=r"stimulus\[0\]\.agent\[0\].*m_head = absent"):
        expand_set(load_set(write(tmp_path, text)), tmp_path)
    ok = expand_set(load_set(write(tmp_path, text.replace("f_pred = 0.3", "f_pred = 0.3\n  override = true"))),
                    tmp_path)
    assert ok[0].agents[0].spec.action == "nod" and ok[0].agents[0].override
    wave = MINIMAL.replace('action = "walk"', 'action = "wave"\n  openness = "open"').replace("0.3", "0.5")
    with pytest.raises(SceneError, match="openness 'open', but m_hand = closed"):
        expand_set(load_set(write(tmp_path, wave)), tmp_path)


def test_own_bvh_other_rig_and_more_agents(tmp_path):
    text = MINIMAL.replace('f_pred = 0.3', 'f_pred = 0.3\n  bvh = "' + str(REPO / "mocap" / "brisk.bvh") + '"\n'
                           '  rig = "default-b"')
    text += ''.join(f'''  [[stimulus.agent]]
  rating_id = "x{i}"
  action = "idle"
  f_pred = 0.2
''' for i in range(2))
    (job,) = expand_set(load_set(write(tmp_path, text)), tmp_path)
    assert [a.side for a in job.agents] == ["left", "center", "right"]
    walker = next(a for a in job.agents if a.spec.action == "walk")
    assert walker.spec.bvh.endswith("brisk.bvh") and walker.spec.rig == "default-b"
    assert "motion:a" in job.inputs


def test_duplicate_rating_ids_are_refused(tmp_path):
    text = MINIMAL + MINIMAL[MINIMAL.index("[[stimulus]]"):].replace('id = "s1"', 'id = "s2"')
    with pytest.raises(SceneError, match=r"stimulus\[1\]\.agent\[0\]\.rating_id.*already used"):
        load_set(write(tmp_path, text))
