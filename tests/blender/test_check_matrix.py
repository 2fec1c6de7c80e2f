"""Issue 17's matrix, run through ``fva mocap check`` itself (the real command, two Blender workers).

Every walk of the fixtures (the CMU and Xia walks, the Bandai-Namco walk and the Reallusion
iClone export of CMU 02_01) x built-in characters A and B, Xbot.glb, x_bot.fbx, y_bot.fbx and Y Bot
saved mid-walk as FBX and GLB (``conftest.animated_ybot``), with --feet lock, the first 60 frames
at 30 fps: the command must call every pair OK, and the numbers it read from Blender's evaluated
meshes must meet the acceptance as the issue words it: the lowest body point within 1.5 cm of the
floor in 95 % of the frames and never 2 cm below it; the top of the body within 5 cm (median) and
10 cm (any frame) of the --feet off render (as rendered, the floor not levelled). A motion no
character can take makes the command exit 1 with the reason in its table.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest

from conftest import CMU_DIR, FIXTURES, REPO, RIGS_DIR, XBOT

pytestmark = pytest.mark.blender

WALKS = [CMU_DIR / f"{w}.bvh" for w in ("02_01_mb", "02_02_daz", "05_01_daz", "06_01_daz", "07_01_daz",
                                        "08_04_daz", "08_05_daz", "xia_neutral_01_000", "xia_old_13_000")] + [
    FIXTURES / "other" / "bandai2_walk_normal_001.bvh",          # zero pose no standing figure (issue 17, 1)
    FIXTURES / "other" / "iclone_ccbase_cmu_002_01.bvh"]         # Reallusion CC3 from iClone (issue 17, 2)
FRAMES = 60


def _fva(*args, cwd=REPO) -> subprocess.CompletedProcess:
    env = dict(os.environ, FVA_NO_PROGRESS="1", PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "fva_blender.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=1800)


@pytest.fixture(scope="module")
def matrix(animated_ybot, tmp_path_factory):
    missing = [p for p in [*WALKS, XBOT, RIGS_DIR / "x_bot.fbx"] if not p.is_file()]
    if missing:
        pytest.skip(f"real fixtures not found: {', '.join(p.name for p in missing)} (under {FIXTURES})")
    out = tmp_path_factory.mktemp("check")
    rigs = ["default", "default-b", XBOT, RIGS_DIR / "x_bot.fbx", RIGS_DIR / "y_bot.fbx",
            animated_ybot["fbx"], animated_ybot["glb"]]
    run = _fva("mocap", "check", *WALKS, *[a for r in rigs for a in ("--rig", r)], "-o", out,
               "--frames", FRAMES, "--sheet-frames", 2, "--jobs", 2)
    return run, out, json.loads((out / "check.json").read_text()) if (out / "check.json").is_file() else None


def test_every_pair_is_ok(matrix):
    run, out, doc = matrix
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert doc["ok"] and len(doc["pairs"]) == len(WALKS) * 7
    bad = [(p["motion"], p["character"], p["failed"]) for p in doc["pairs"] if not p["ok"]]
    assert not bad
    assert f"{len(doc['pairs'])} of {len(doc['pairs'])} pairs passed" in run.stdout


def test_feet_on_the_floor_and_posture_as_the_issue_words_it(matrix):
    _, _, doc = matrix
    for p in doc["pairs"]:
        c, where = p["checks"], (p["motion"], p["character"])
        assert 40 <= p["frames"] <= FRAMES, where         # (xia_old_13_000 lasts 48 frames at 30 fps)
        assert c["floor"]["within_share"] >= 0.95 and c["floor"]["lowest_min_m"] >= -0.02, (where, c["floor"])
        assert c["posture"]["below_uncleaned_median_m"] <= 0.05, (where, c["posture"])
        assert c["posture"]["below_uncleaned_max_m"] <= 0.10, (where, c["posture"])
        assert p["feet"]["hips_lowered_max_m"] <= p["feet"]["hips_lowered_limit_m"] + 1e-4, where


def test_outputs_sheet_and_table(matrix):
    import cv2

    _, out, doc = matrix
    rows = list(csv.DictReader((out / "check.csv").open()))
    assert len(rows) == len(doc["pairs"]) and {r["ok"] for r in rows} == {"True"}
    sheet = cv2.imread(str(out / "check.png"))
    assert sheet.shape[0] > len(WALKS) * 120 and sheet.shape[1] > 7 * 2 * 160
    assert not [p for p in out.iterdir() if p.name.startswith(".")]        # no temporary left behind


def test_a_motion_no_character_takes_fails_the_run(tmp_path):
    bvh = tmp_path / "arm.bvh"
    bvh.write_text("HIERARCHY\nROOT Shoulder\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   " JOINT Elbow\n {\n  OFFSET 0 -30 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   "  End Site\n  {\n   OFFSET 0 -25 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n"
                   "0 0 0 0 0 0\n0 0 0 10 0 0\n")
    skinless = RIGS_DIR / "Walking_InPlace.fbx"          # an armature and keys, no mesh: no character
    if not skinless.is_file():
        pytest.skip(f"Mixamo fixture not found at {skinless}")
    run = _fva("mocap", "check", bvh, "--rig", "default", "--rig", skinless, "-o", tmp_path / "out", "--frames", 2)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "arm" in run.stdout and "not retargeted" in run.stdout and "0 of 2 pairs passed" in run.stdout
    rows = list(csv.DictReader((tmp_path / "out" / "check.csv").open()))
    assert [r["ok"] for r in rows] == ["False", "False"] and {r["failed"] for r in rows} == {"retargeted"}
    assert "no rig map" in rows[0]["reason"] and "no mesh skinned" in rows[1]["reason"]
