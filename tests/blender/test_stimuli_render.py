"""The batch engine for real: a tiny set rendered by every executor gives byte-identical files;
kill -9 mid-run, then a rerun, gives the same hashes; skeleton studies on real CMU walks."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fva_blender.io import video
from fva_blender.stimuli.batch import _pid_alive
from fva_blender.io.manifest import read_manifest

REPO = Path(__file__).resolve().parents[2]
FVA = [sys.executable, "-m", "fva_blender.cli"]
TINY = """format = 1
[set]
name = "tiny"
library = "{lib}"
seed = 3
[[stimulus]]
id = "walker"
camera = "side"
duration_s = 2.0
  [[stimulus.agent]]
  rating_id = "walker"
  action = "walk"
  f_pred = 0.9
[[stimulus]]
id = "pair"
camera = "front"
framing = "upper"
answer = "yes"
duration_s = 2.0
  [[stimulus.agent]]
  rating_id = "pair.nod"
  action = "answer"
  f_pred = [0.5, 1.0]
  start_s = 0.0
  [[stimulus.agent]]
  rating_id = "pair.still"
  action = "answer"
  f_pred = [0.0, 0.5]
"""
FRAMES = "8"
pytestmark = pytest.mark.blender


def fva(*args, check=True, **kw):
    env = dict(os.environ, FVA_NO_PROGRESS="1")
    res = subprocess.run(FVA + list(args), capture_output=True, text=True, env=env, cwd=REPO, **kw)
    if check:
        assert res.returncode == 0, res.stderr[-2000:] + res.stdout[-2000:]
    return res


def outputs(folder: Path) -> dict[str, bytes]:
    """Every final file of a run (videos, sheets, sidecars, manifest, confounds table)."""
    keep = [p for p in folder.iterdir() if p.is_file() and p.suffix in (".mp4", ".png", ".json", ".csv")
            and p.name != "confounds.png"]
    return {p.name: p.read_bytes() for p in sorted(keep)}


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("set") / "tiny.toml"
    p.write_text(TINY.replace("{lib}", str(REPO / "mocap" / "gaits.toml")))
    return p


@pytest.fixture(scope="module")
def reference(tiny_set, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    res = fva("stimuli", "render", str(tiny_set), "-o", str(out), "--frames", FRAMES, "--chunk", "2")
    assert "rendered 2, already done 0, failed 0 of 2" in res.stdout
    assert f"manifest: {out / 'manifest.json'}" in res.stdout
    return out


def test_reference_run_is_complete_and_valid(reference):
    doc = read_manifest(reference)
    assert doc["complete"] and [s["id"] for s in doc["stimuli"]] == ["pair", "walker"]
    pair = doc["stimuli"][0]
    assert [a["rating_id"] for a in pair["agents"]] == ["pair.nod", "pair.still"]
    assert [a["side"] for a in pair["agents"]] == ["left", "right"]
    sidecar = json.loads((reference / "pair.json").read_text())
    seen = {a["label"]: a["side"] for a in sidecar["agents"]}         # measured in the rendered scene
    assert seen == {"pair.nod": "left", "pair.still": "right"}
    for st in doc["stimuli"]:
        info = video.probe(reference / st["file"])
        assert (info.n_frames, info.width, info.height) == (int(FRAMES), 640, 480) == (st["frames"], *st["resolution"])
        assert info.codec == "h264" and "timings_s" not in json.loads((reference / st["sidecar"]).read_text())
    assert (reference / "confounds.csv").read_text().count("\n") == 3


def test_the_nodder_moves_its_head_the_other_does_not(reference):
    """What a viewer sees in the pair: only the left (nodding) agent's head moves."""
    frames = video.read_frames(reference / "pair.mp4").astype(float)
    h, w = frames.shape[1:3]
    motion = np.abs(np.diff(frames[:, : h // 3], axis=0)).mean(axis=(0, 1, 3))   # (W,) head band
    left, right = motion[: w // 2].mean(), motion[w // 2:].mean()
    assert left > 3 * right and left > 0.2


def test_rerun_skips_everything(reference, tiny_set):
    before = outputs(reference)
    res = fva("stimuli", "render", str(tiny_set), "-o", str(reference), "--frames", FRAMES)
    assert "rendered 0, already done 2" in res.stdout
    assert outputs(reference) == before


def test_two_processes_give_the_same_bytes(reference, tiny_set, tmp_path):
    fva("stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES, "--jobs", "2")
    assert outputs(tmp_path) == outputs(reference)


@pytest.mark.cluster
def test_dask_local_cluster_gives_the_same_bytes(reference, tiny_set, tmp_path):
    res = fva("stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES, "--dask-local", "2")
    assert "Dask LocalCluster of 2" in res.stderr
    assert outputs(tmp_path) == outputs(reference)


def test_kill_9_mid_run_then_rerun(reference, tiny_set, tmp_path):
    env = dict(os.environ, FVA_NO_PROGRESS="1")
    proc = subprocess.Popen(FVA + ["stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES,
                                   "--chunk", "2"], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    staging = tmp_path / ".fva" / "staging"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (staging.is_dir() and any(staging.iterdir())):
        time.sleep(0.05)
    time.sleep(1.0)                                   # inside the first job: scene built, rendering
    os.killpg(proc.pid, signal.SIGKILL)               # the run and its worker children, all at once
    proc.wait()
    for p in tmp_path.glob("*.mp4"):                  # a final name only ever holds a complete video
        assert video.probe(p).n_frames == int(FRAMES)
    assert not (tmp_path / "manifest.json").exists() or not read_manifest(tmp_path)["complete"]
    res = fva("stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES)
    assert "failed 0 of 2" in res.stdout
    assert outputs(tmp_path) == outputs(reference)
    assert not any((tmp_path / ".fva" / "staging").iterdir())


def test_skeleton_study_on_cmu_walks(cmu_dir, tmp_path):
    gaits = tmp_path / "gaits"
    gaits.mkdir()
    picks = ["02_01_mb", "07_01_daz", "xia_old_13_000"]     # 2.9 s, 2.6 s, 1.6 s: trimmed and looped
    for stem in picks:
        (gaits / f"{stem}.bvh").symlink_to(cmu_dir / f"{stem}.bvh")
    out = tmp_path / "out"
    fva("stimuli", "skeletons", str(gaits), "-o", str(out), "--duration", "2.0", "--jobs", "2")
    doc = read_manifest(out)
    assert [a["rating_id"] for s in doc["stimuli"] for a in s["agents"]] == picks
    assert {s["frames"] for s in doc["stimuli"]} == {60}
    heights = [s["confounds"]["figure_height_px"] for s in doc["stimuli"]]
    assert max(heights) - min(heights) < 0.12 * max(heights)      # same camera and framing for every gait
    for s in doc["stimuli"]:
        frames = video.read_frames(out / s["file"], [0, 59])
        cols = [video.bounding_box(video.foreground_mask(f, video.border_colours(f))) for f in frames]
        centres = [0.5 * (b[0] + b[2]) for b in cols]
        assert all(abs(c - 320) < 90 for c in centres)              # walks in place, mid-frame
        side = json.loads((out / s["sidecar"]).read_text())
        assert side["options"]["camera"] == "viewer" and side["options"]["eye_m"] == doc["stimuli"][0]["render"].get(
            "eye_m", side["options"]["eye_m"])
    eyes = {tuple(json.loads((out / s["sidecar"]).read_text())["options"]["eye_m"]) for s in doc["stimuli"]}
    assert len(eyes) == 1
    one_process = tmp_path / "chunked"           # all three in one interpreter, one after the other
    fva("stimuli", "skeletons", str(gaits), "-o", str(one_process), "--duration", "2.0", "--chunk", "3")
    assert outputs(one_process) == outputs(out)
    looped = json.loads((out / "xia_old_13_000.json").read_text())
    assert looped["fitted"]["laps"] >= 2 and looped["fitted"]["loop_frames"] < 48   # 1.6 s walk looped by strides
    pts = out / "points"
    fva("stimuli", "skeletons", str(gaits), "-o", str(pts), "--duration", "1.0", "--style", "points",
        "--engine", "workbench", "--frames", "4")
    frame = video.read_frames(pts / "02_01_mb.mp4", [0])[0]
    assert frame.mean() < 30                                         # white dots on black


@pytest.mark.cluster
def test_submit_to_a_running_dask_scheduler(reference, tiny_set, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        res = fva("stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES,
                  "--scheduler", cluster.scheduler_address, "--shard", "1/2")
        assert "incomplete: 1 stimuli missing" in res.stdout              # shard 1 of 2: one job
        assert read_manifest(tmp_path)["missing"] == ["walker"]
        fva("stimuli", "render", str(tiny_set), "-o", str(tmp_path), "--frames", FRAMES,
            "--scheduler", cluster.scheduler_address, "--shard", "2/2")
    assert outputs(tmp_path) == outputs(reference)                         # merged shards = one run
    assert sorted(p.name for p in (tmp_path / ".fva" / "shards").iterdir()) == ["shard-1-of-2.json",
                                                                             "shard-2-of-2.json"]


def _children(pid: int) -> set[int]:
    """Direct children of ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        if int(text[text.rindex(")") + 2:].split()[1]) == pid:
            out.add(int(stat.parent.name))
    return out


@pytest.mark.parametrize("whole_group", [False, True])
def test_ctrl_c_stops_the_workers_and_a_rerun_finishes(cmu_dir, tmp_path, whole_group):
    """Ctrl-C (SIGINT to the run, or to its whole process group as a terminal sends it) stops the
    worker children at once: no child is left rendering, no staging folder is left, no new child
    starts; the rerun renders what is missing."""
    gaits = tmp_path / "gaits"
    gaits.mkdir()
    for k, stem in enumerate(["02_01_mb", "07_01_daz", "xia_old_13_000"] * 3):
        (gaits / f"g{k}_{stem}.bvh").symlink_to(cmu_dir / f"{stem}.bvh")
    out = tmp_path / "out"
    args = ["stimuli", "skeletons", str(gaits), "-o", str(out), "--duration", "2.0", "--jobs", "2"]
    proc = subprocess.Popen(FVA + args, cwd=REPO, env=dict(os.environ, FVA_NO_PROGRESS="1"), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / ".fva" / "jobs").glob("*.json")):
        time.sleep(0.05)                               # the first video is done: both children render
    workers = _children(proc.pid)
    assert len(workers) == 2
    (os.killpg if whole_group else os.kill)(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode != 0 and "Traceback" not in err
    assert not any(_pid_alive(w) for w in workers)      # stopped, not left running as orphans
    assert not any((out / ".fva" / "staging").iterdir())
    done = len(list((out / ".fva" / "jobs").glob("*.json")))
    assert done < 9
    res = fva(*args)
    assert f"already done {done}, failed 0 of 9" in res.stdout
