"""Batch logic without Blender: sharding, tasks, manifest format, resume decisions, merging, loops."""
from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st

from fva_blender.stimuli import batch
from fva_blender.stimuli.expand import parse_shard, sha256_file, shard
from fva_blender.behavior.agents import AgentSpec
from fva_blender.stimuli.job import AgentJob, Job, RenderSpec
from fva_blender.io.manifest import CSV_HEADER, ManifestError, read_manifest, write_manifest
from fva_blender.stimuli.run import file_names, record_path
from fva_blender.errors import SceneError

REPO = Path(__file__).resolve().parents[1]


def make_job(i: int, out: Path, duration: float = 2.0, agents: int = 1) -> Job:
    ag = tuple(AgentJob(rating_id=f"r{i}.{k}", spec=AgentSpec(), side="center" if agents == 1 else
                        ("left", "right")[k], f_pred=(0.2, 0.2), cues={"f": 0.2, "gait": "tired", "hand": "absent",
                        "head": "absent", "xi": 0}) for k in range(agents))
    return Job(id=f"s{i:03d}", group=f"g{i % 3}", kind="scene", description=f"stimulus {i}", seed=i, agents=ag,
               render=RenderSpec(duration_s=duration), out_dir=str(out))


def fake_done(job: Job, out: Path, payload: bytes = b"video") -> dict:
    """Write a job's three files and its record the way run_job does (no rendering here)."""
    names = file_names(job.id)
    for k, data in (("file", payload), ("contact_sheet", b"png"), ("sidecar", b"{}")):
        (out / names[k]).write_bytes(data + job.id.encode())
    entry = {"id": job.id, "group": job.group, **names, "sha256": sha256_file(out / names["file"]),
             "contact_sheet_sha256": sha256_file(out / names["contact_sheet"]),
             "sidecar_sha256": sha256_file(out / names["sidecar"]), "frames": 60, "fps": 30.0,
             "resolution": [640, 480], "duration_s": 2.0, "description": job.description, "seed": job.seed,
             "agents": [{"rating_id": a.rating_id, "side": a.side, "f_pred": 0.2, "cues": a.cues, "rig": a.spec.rig,
                         "description": a.description} for a in job.agents],
             "inputs": {}, "confounds": {"duration_s": 2.0, "walking_speed_m_s": 0.0, "figure_height_px": 300.0,
                                         "figure_height_frac": 0.625, "mean_luminance": 120.0}}
    p = record_path(out, job.id)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"job_key": job.key, "entry": entry, "blender": "5.0.1"}))
    return entry


@settings(max_examples=40, derandomize=True, deadline=None)
@given(n_jobs=st.integers(0, 60), n_shards=st.integers(1, 9))
def test_shards_are_disjoint_and_cover(tmp_path_factory, n_jobs, n_shards):
    out = Path("/nonexistent")
    jobs = [make_job(i, out) for i in range(n_jobs)]
    parts = [shard(jobs, i, n_shards) for i in range(1, n_shards + 1)]
    ids = [j.id for p in parts for j in p]
    assert sorted(ids) == sorted(j.id for j in jobs) and len(ids) == len(set(ids))
    sizes = [len(p) for p in parts]
    assert max(sizes) - min(sizes) <= 1


@settings(max_examples=30, derandomize=True, deadline=None)
@given(n_jobs=st.integers(1, 80), workers=st.integers(1, 8), chunk=st.one_of(st.none(), st.integers(1, 20)))
def test_tasks_hold_every_job_once(n_jobs, workers, chunk):
    jobs = [make_job(i, Path("/x"), duration=float(i % 7)) for i in range(n_jobs)]
    tasks = batch.make_tasks(jobs, workers, chunk)
    ids = [d["id"] for t in tasks for d in t]
    assert sorted(ids) == [j.id for j in jobs]
    assert all(t for t in tasks)
    if chunk:
        assert max(len(t) for t in tasks) <= chunk


def test_fast_path_sets_get_one_task_per_worker():
    """Skeleton studies (fast engine only) start one child interpreter per worker; any Blender
    engine in the set keeps TASKS_PER_WORKER tasks per worker."""
    fast = [replace(make_job(i, Path("/x")), render=RenderSpec(engine="fast", style="skeleton", duration_s=4.0))
            for i in range(49)]
    assert len(batch.make_tasks(fast, 2, None)) == 2 * batch.FAST_TASKS_PER_WORKER == 2
    mixed = fast[:48] + [make_job(99, Path("/x"))]
    assert len(batch.make_tasks(mixed, 2, None)) == 2 * batch.TASKS_PER_WORKER


@pytest.mark.parametrize("text", ["0/2", "3/2", "a/b", "", "2"])
def test_bad_shard(text):
    with pytest.raises(SceneError, match="--shard"):
        parse_shard(text)


def test_resume_plan(tmp_path):
    jobs = [make_job(i, tmp_path) for i in range(4)]
    fake_done(jobs[0], tmp_path)
    fake_done(jobs[1], tmp_path)
    (tmp_path / "s001.mp4").write_bytes(b"truncated")              # output changed after its record
    stale = make_job(2, tmp_path)
    fake_done(stale, tmp_path)
    jobs[2] = make_job(2, tmp_path, duration=3.0)                   # the set changed: another job key
    todo, done = batch.plan(jobs, tmp_path)
    assert [j.id for j in done] == ["s000"]
    assert [j.id for j in todo] == ["s001", "s002", "s003"]
    assert not record_path(tmp_path, "s001").exists()               # a record always means "done"
    assert not record_path(tmp_path, "s002").exists()


def test_merge_writes_contract_manifest_and_flags_missing(tmp_path):
    jobs = [make_job(i, tmp_path, agents=2 if i == 1 else 1) for i in range(3)]
    for j in jobs[:2]:
        fake_done(j, tmp_path)
    info = {"name": "t", "file": "t.toml", "sha256": "0" * 64}
    path, missing = batch.merge(tmp_path, jobs, info)
    assert missing == ["s002"]
    doc = read_manifest(path)
    assert doc["complete"] is False and doc["missing"] == ["s002"] and doc["n_expected"] == 3
    assert [s["id"] for s in doc["stimuli"]] == ["s000", "s001"]
    rows = list(csv.reader((tmp_path / "manifest.csv").open()))
    assert rows[0] == CSV_HEADER and len(rows) == 1 + 1 + 2            # one row per (stimulus, agent)
    assert (tmp_path / "confounds.csv").is_file() and (tmp_path / "confounds.png").stat().st_size > 1000
    first = path.read_bytes()
    fake_done(jobs[2], tmp_path)
    batch.merge(tmp_path, jobs, info, chart=False)
    doc = read_manifest(tmp_path)
    assert doc["complete"] is True and len(doc["stimuli"]) == 3
    batch.merge(tmp_path, jobs, info, chart=False)
    assert path.read_bytes() == (tmp_path / "manifest.json").read_bytes() != first   # reruns: same bytes
    assert not list(tmp_path.glob(".manifest.*"))                     # no temporaries left


def test_read_manifest_errors_name_key(tmp_path):
    jobs = [make_job(0, tmp_path)]
    fake_done(jobs[0], tmp_path)
    path, _ = batch.merge(tmp_path, jobs, {"name": "t", "file": "t", "sha256": ""}, chart=False)
    doc = json.loads(path.read_text())
    doc["stimuli"][0]["agents"][0]["side"] = "top"
    path.write_text(json.dumps(doc))
    with pytest.raises(ManifestError, match=r"stimuli\[0\]\.agents\[0\]\.side"):
        read_manifest(path)
    doc["stimuli"][0]["agents"][0]["side"] = "left"
    del doc["stimuli"][0]["sha256"]
    path.write_text(json.dumps(doc))
    with pytest.raises(ManifestError, match=r"stimuli\[0\]\.sha256: missing"):
        read_manifest(path)
    with pytest.raises(ManifestError, match="format"):
        write_manifest(tmp_path, {"format": "x"})


def test_clean_staging_removes_only_dead_local_workers(tmp_path):
    import os
    import socket

    host = socket.gethostname()
    stage = tmp_path / ".fva" / "staging"
    dead, alive, other = (stage / f"a.{host}.999999", stage / f"b.{host}.{os.getpid()}", stage / "c.elsewhere.1")
    for d in (dead, alive, other):
        d.mkdir(parents=True)
    assert batch.clean_staging(tmp_path) == 1
    assert not dead.exists() and alive.exists() and other.exists()


def test_fit_length_trims_and_loops_with_travel():
    from fva_blender.core.motion import Motion
    from fva_blender.core.skeleton import Skeleton
    from fva_blender.stimuli.cycles import fit_length

    sk = Skeleton(names=["root"], parents=[-1], offsets=np.zeros((1, 3)), rest_rotations=np.array([[1.0, 0, 0, 0]]),
                  end_sites={}, channels=[])
    n, period = 50, 20
    t = np.arange(n)
    ang = 0.3 * np.sin(2 * np.pi * t / period)
    rot = np.stack([np.cos(ang / 2), np.zeros(n), np.zeros(n), np.sin(ang / 2)], axis=1)[:, None]
    root = np.c_[np.zeros(n), -0.05 * t, 0.9 + 0.01 * np.sin(2 * np.pi * t / period)]
    m = Motion(sk, rot, root, 30.0)
    assert fit_length(m, 30).n_frames == 30
    long = fit_length(m, 130, period=period)
    assert long.n_frames == 130 and long.meta["looped"]["loop_frames"] == period
    steps = np.diff(long.root_positions[:, 1])
    assert np.allclose(steps, -0.05, atol=1e-9)                       # keeps walking, no jump back
    assert np.allclose(long.rotations[period:2 * period], m.rotations[:period])
    assert m.n_frames == n                                             # input unchanged


def test_face_heading_turns_travel_to_minus_y():
    from fva_blender.retarget.humanoid import CANONICAL_JOINTS, CanonicalMotion
    from fva_blender.stimuli.cycles import face_heading

    n, c = 10, len(CANONICAL_JOINTS)
    hips = np.c_[np.linspace(0, 2, n), np.zeros(n), np.ones(n)]        # walks along +X
    canon = CanonicalMotion(np.tile([1.0, 0, 0, 0], (n, c, 1)), hips, 30.0, 0.9, np.ones(c, bool))
    out = face_heading(canon, 0.0)
    travel = out.hips_positions[-1] - out.hips_positions[0]
    assert np.allclose(travel, [0, -2, 0], atol=1e-9)
    assert abs(out.meta["turned_deg"] + 90.0) < 1e-6


def test_cli_bad_set_is_one_line_exit_2(tmp_path):
    from fva_blender.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("format = 1\n[set]\nname = 3\n")
    res = CliRunner().invoke(main, ["stimuli", "render", str(bad), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "set.name" in res.output and str(bad) in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()
    res = CliRunner().invoke(main, ["stimuli", "render", str(REPO / "scenes" / "validation.toml"), "-o",
                                    str(tmp_path / "o"), "--shard", "5/4"])
    assert res.exit_code == 2 and "--shard" in res.output


def test_skeleton_jobs_share_one_camera(tmp_path):
    from fva_blender.stimuli.skeletons import skeleton_jobs

    gaits = tmp_path / "g"
    gaits.mkdir()
    for name in ("b.bvh", "a.bvh"):
        (gaits / name).symlink_to(REPO / "mocap" / "brisk.bvh")
    (gaits / "notes.txt").write_text("ignored")
    jobs, info = skeleton_jobs(gaits, tmp_path / "o", duration_s=3.0)
    assert [j.id for j in jobs] == ["a", "b"] and [j.agents[0].rating_id for j in jobs] == ["a", "b"]
    assert len({j.render for j in jobs}) == 1 and jobs[0].render.camera == "viewer"
    assert jobs[0].render.duration_s == 3.0 and jobs[0].agents[0].spec.in_place
    across, _ = skeleton_jobs(gaits, tmp_path / "o", duration_s=3.0, in_place=False)
    assert across[0].render.eye_m[0] > jobs[0].render.eye_m[0]       # farther back for a 5 m walk
    with pytest.raises(SceneError, match="no .bvh files"):
        skeleton_jobs(tmp_path / "o2" if (tmp_path / "o2").mkdir() is None else None, tmp_path)


def test_looped_real_walk_has_no_jump_at_the_seams():
    from fva_blender.core.motion import BVH_TO_WORLD, change_basis, resample
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.features import gait_features
    from fva_blender.stimuli.cycles import fit_length, stride_period_frames

    walk = change_basis(resample(read_bvh(REPO / "mocap" / "tired.bvh"), 30.0), BVH_TO_WORLD)   # Z-up
    short = walk.slice(0, 45)                                          # 1.5 s
    period = stride_period_frames(gait_features(walk)["cadence_steps_s"], 30.0)
    looped = fit_length(short, 150, period)
    k = looped.meta["looped"]["loop_frames"]
    pos = looped.fk()[0]
    pos = pos - pos[:, :1] * np.array([1.0, 1.0, 0.0])                # the body relative to its hips path
    step = np.linalg.norm(np.diff(pos, axis=0), axis=2).max(axis=1)    # largest joint move per frame
    seams = [i - 1 for i in range(k, 150, k)]
    assert step[seams].max() < 3.0 * np.median(step)
    travel = np.diff(looped.root_positions[:, :2], axis=0)
    assert np.linalg.norm(travel, axis=1).max() < 3.0 * np.median(np.linalg.norm(travel, axis=1))


def test_measured_sides_must_match_the_manifest():
    from fva_blender.errors import RenderError
    from fva_blender.stimuli.run import check_sides

    job = make_job(1, Path("/x"), agents=2)
    check_sides(job, {"agents": [{"label": "r1.0", "side": "left"}, {"label": "r1.1", "side": "right"}]})
    with pytest.raises(RenderError, match="should stand left but was rendered right"):
        check_sides(job, {"agents": [{"label": "r1.0", "side": "right"}]})


def test_default_jobs_are_the_cores_this_process_may_use_within_memory(monkeypatch):
    from fva_blender.stimuli import executors

    monkeypatch.setattr(executors.os, "sched_getaffinity", lambda pid: {0, 3, 5})
    monkeypatch.setattr(executors, "_available_memory", lambda: 64 << 30)
    assert executors.default_workers() == 3                      # the allowed cores, not os.cpu_count()
    monkeypatch.setattr(executors, "_available_memory", lambda: int(2.5 * (1 << 30)))
    assert executors.default_workers() == 2                      # memory for two workers only
    monkeypatch.setattr(executors, "_available_memory", lambda: 1 << 20)
    assert executors.default_workers() == 1
    monkeypatch.delattr(executors.os, "sched_getaffinity")         # macOS: the machine's cores
    monkeypatch.setattr(executors.os, "cpu_count", lambda: 5)
    monkeypatch.setattr(executors, "_available_memory", lambda: 64 << 30)
    assert executors.default_workers() == 5


@pytest.mark.parametrize("args, message", [
    (["--control", "inverted"], "--control inverted needs --style points and --engine fast"),
    (["--style", "points", "--dots", "13", "--engine", "workbench"], "--dots 13 needs --style points and --engine fast"),
])
def test_point_light_controls_need_points_on_the_fast_engine(tmp_path, args, message):
    (tmp_path / "walks").mkdir()
    (tmp_path / "walks" / "a.bvh").write_bytes((REPO / "mocap" / "default_walk.bvh").read_bytes())
    from fva_blender.cli import main

    res = CliRunner().invoke(main, ["stimuli", "skeletons", str(tmp_path / "walks"), "-o", str(tmp_path / "out"), *args])
    assert res.exit_code == 2 and message in res.output and res.output.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_a_confound_without_value_is_null_in_the_manifest_and_reads_back(tmp_path, monkeypatch):
    """A one-frame BVH has no walking speed (NaN): the entry stores null, which the manifest
    (JSON, no NaN) holds and every reader takes; confounds.csv leaves the cell empty."""
    from types import SimpleNamespace

    from fva_blender.io.manifest import read_stimulus_set
    from fva_blender.retarget.features import walking_speed_m_s
    from fva_blender.stimuli import confounds, run

    nan = walking_speed_m_s(np.zeros((1, 3)), 30.0)
    assert np.isnan(nan)
    job = make_job(0, tmp_path)
    job = replace(job, agents=(replace(job.agents[0], spec=AgentSpec(action="walk", bvh="one_frame.bvh")),))
    monkeypatch.setattr(confounds, "sheet_confounds", lambda *a, **k: {
        "figure_height_px": 300.0, "figure_height_frac": 0.625, "mean_luminance": 120.0})
    result = SimpleNamespace(n_frames=60, fps=30.0, sheet_image=None, motion_energy=float("inf"))
    entry = run._entry(job, result, tmp_path, {"walking_speed_m_s": nan})
    assert entry["confounds"]["walking_speed_m_s"] is None and entry["confounds"]["motion_energy"] is None
    assert entry["confounds"]["duration_s"] == 2.0
    done = fake_done(job, tmp_path)                                 # the files and a record, then this entry
    rec = record_path(tmp_path, job.id)
    entry = dict(done, confounds=entry["confounds"])
    rec.write_text(json.dumps({"job_key": job.key, "entry": entry, "blender": "5.0.1"}))
    path, _ = batch.merge(tmp_path, [job], {"name": "t", "file": "t.toml", "sha256": "0" * 64})
    assert '"walking_speed_m_s": null' in path.read_text()
    assert read_manifest(path)["stimuli"][0]["confounds"]["walking_speed_m_s"] is None
    assert read_stimulus_set(tmp_path).stimuli[0].id == job.id
    rows = list(csv.DictReader((tmp_path / "confounds.csv").open()))
    assert rows[0]["walking_speed_m_s"] == "" and rows[0]["motion_energy"] == ""
    assert (tmp_path / "confounds.png").stat().st_size > 1000


@pytest.mark.parametrize("where, value", [("confounds.walking_speed_m_s", float("nan")),
                                          ("confounds.mean_luminance", "bright"),
                                          ("confounds.duration_s", True)])
def test_write_manifest_refuses_a_confound_that_is_no_number(tmp_path, where, value):
    entry = fake_done(make_job(0, tmp_path), tmp_path)
    entry["confounds"][where.split(".")[1]] = value
    doc = {"format": "fva-stimuli-manifest/1", "set": {"name": "t"}, "versions": {}, "stimuli": [entry]}
    with pytest.raises(ManifestError, match=rf"stimuli\[0\]\.{where}: expected a finite number, or null"):
        write_manifest(tmp_path, doc)
    assert not (tmp_path / "manifest.json").exists()


def test_write_manifest_refuses_nan_anywhere_naming_the_key(tmp_path):
    entry = fake_done(make_job(0, tmp_path), tmp_path)
    entry["agents"][0]["cues"]["xi"] = float("nan")
    doc = {"format": "fva-stimuli-manifest/1", "set": {"name": "t"}, "versions": {}, "stimuli": [entry]}
    with pytest.raises(ManifestError, match=r"stimuli\[0\]\.agents\[0\]\.cues\.xi: NaN or infinite"):
        write_manifest(tmp_path, doc)
    assert not (tmp_path / "manifest.json").exists()
