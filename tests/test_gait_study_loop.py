"""The paper's gait study end to end (Sections 4.1-4.3 and 4.5), as a researcher runs it, no step mocked.

The CMU BVH fixtures -> `fva stimuli skeletons` (real bpy, fast engine) -> `fva study assign` ->
`fva study bundle` -> three participants in headless Chromium answering fixed patterns that give
the gaits different f (one of them reloads mid-study) -> `fva study collect` -> `fva model fit
--gaits` -> a gait library whose f equal the patterns' (Eq 1-2) within 1e-9 -> `fva stimuli render
scenes/validation.toml --library` (10 frames, Workbench) picks Gait 1/2/3 by the nearest fitted f.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import CMU_DIR, REPO
from browser_driver import browser_missing, leave_warning, make_driver, reload_page, run_participant, wait_download

pytestmark = [pytest.mark.browser, pytest.mark.blender,
              pytest.mark.skipif(browser_missing() is not None, reason=browser_missing() or ""),
              pytest.mark.skipif(not CMU_DIR.is_dir(), reason=f"real mocap fixtures not found at {CMU_DIR}")]
if not (REPO / "web" / "node_modules" / "jspsych").is_dir():
    pytestmark.append(pytest.mark.skip(reason="web/node_modules not installed (cd web && npm ci)"))

FVA = [sys.executable, "-m", "fva_blender.cli"]
ITEMS = ["pleasant", "sensitive", "friendly", "helpful", "likable", "approachable", "sociable", "unnatural"]
PIDS = ("p001", "p002", "p003")
TARGETS = {"gait_1": 0.2, "gait_2": 0.5, "gait_3": 0.9}      # scenes/validation.toml's walks (f_pred)


def _fva(*args: str) -> str:
    res = subprocess.run(FVA + list(args), capture_output=True, text=True, env=dict(os.environ, FVA_NO_PROGRESS="1"))
    assert res.returncode == 0, res.stderr + res.stdout
    return res.stdout + res.stderr


def patterns(gaits: list[str]) -> dict[str, dict[str, list[int]]]:
    """Per participant and gait, 7 item answers and "unnatural": gait i sits at its own level of
    the scale (spread over 1..7), each participant a little above or below it, items varying."""
    out = {}
    for p, pid in enumerate(PIDS):
        out[pid] = {}
        for i, g in enumerate(gaits):
            level = 1 + 6 * i / (len(gaits) - 1)
            out[pid][g] = [int(np.clip(round(level + (p - 1) * 0.6 + (k % 3 - 1) * 0.5), 1, 7)) for k in range(7)]
            out[pid][g].append(1 + (i + p) % 7)
    return out


def test_gait_study_from_bvh_to_the_validation_set(tmp_path):
    t0 = time.monotonic()
    gaits = sorted(p.stem for p in CMU_DIR.glob("*.bvh"))
    answers = patterns(gaits)
    f_expected = {g: (np.mean([np.mean(answers[p][g][:7]) for p in PIDS]) - 1) / 6 for g in gaits}
    assert len(set(np.round(list(f_expected.values()), 12))) == len(gaits)          # the gaits differ in f

    # 1. skeleton videos, one per BVH (default --jobs)
    videos = tmp_path / "gaits"
    _fva("stimuli", "skeletons", str(CMU_DIR), "-o", str(videos), "--duration", "1.5")
    # 2. assignment: every participant sees every gait, so each gait gets all three raters
    _fva("study", "assign", str(videos / "manifest.json"), "--per-participant", str(len(gaits)), "--min-responses",
         "3", "--seed", "7", "-o", str(tmp_path / "assignment.json"))
    # 3. the bundle (read from the CSV view of the manifest: the study reads what the batch wrote)
    study = tmp_path / "study"
    out = _fva("study", "bundle", str(videos / "manifest.csv"), "--assignment", str(tmp_path / "assignment.json"),
               "-o", str(study), "--randomize-items")
    assert "warning: no --consent" in out
    config = json.loads((study / "study" / "config.js").read_text().split("=", 1)[1].strip().rstrip(";"))
    assert config["text"]["subject_single"] == "the walking figure" and config["title"] == "How do these walkers come across?"
    # 4. three participants; the third reloads the page in the middle and goes on
    downloads = []
    for pid in PIDS:
        dl, prof = tmp_path / f"{pid}-downloads", tmp_path / f"{pid}-profile"
        dl.mkdir()
        prof.mkdir()
        driver = make_driver(dl, prof)
        try:
            url = (study / "index.html").as_uri() + f"?pid={pid}"
            if pid == "p003":
                first = run_participant(driver, url, answers[pid], ITEMS, reload_after=4)
                assert len(first.rated) == 4 and leave_warning(driver)
                reload_page(driver)
                rest = run_participant(driver, None, answers[pid], ITEMS)
                rated = first.rated + rest.rated
            else:
                rated = run_participant(driver, url, answers[pid], ITEMS).rated
            assert sorted(rid for _, rid, _ in rated) == gaits                     # every gait once, none twice
            downloads.append(wait_download(dl))
        finally:
            driver.quit()
    # 5. collect, 6. fit: the library's f are the patterns' (Eq 1-2)
    ratings = tmp_path / "ratings.csv"
    assert f"3 participants, {3 * len(gaits) * 8} rows" in _fva("study", "collect", *map(str, downloads), "-o",
                                                                str(ratings))
    fitted = tmp_path / "fitted.toml"
    _fva("model", "fit", str(ratings), "--gaits", str(CMU_DIR), "-o", str(fitted))
    library = tomllib.loads(fitted.read_text())["gaits"]
    assert sorted(library) == gaits
    for g in gaits:
        assert library[g]["f"] == pytest.approx(f_expected[g], abs=1e-9) and library[g]["n_raters"] == 3
        assert library[g]["source"] == "ratings"
    # 7. the validation set with the fitted library: each Gait is the walk with the nearest fitted f
    val = tmp_path / "validation"
    out = _fva("stimuli", "render", str(REPO / "scenes" / "validation.toml"), "-o", str(val), "--library", str(fitted),
               "--frames", "10")
    doc = json.loads((val / "manifest.json").read_text())
    walks = {a["rating_id"]: (s, a) for s in doc["stimuli"] for a in s["agents"] if a.get("action") == "walk"}
    assert sorted(walks) == sorted(TARGETS)
    for rid, target in TARGETS.items():
        stim, agent = walks[rid]
        nearest = min(gaits, key=lambda g: (abs(f_expected[g] - target), g))
        d = agent["decision"]
        assert d["gait"] == nearest and d["gait_f"] == pytest.approx(f_expected[nearest], abs=1e-9)
        assert d["delta_f"] == pytest.approx(abs(f_expected[nearest] - target), abs=1e-9)
        assert Path(stim["inputs"]["motion"]["path"]) == (CMU_DIR / f"{nearest}.bvh").resolve()
        assert stim["frames"] == 10 and (val / stim["file"]).is_file()
        assert f"gait: {rid}: f = {target:g} -> {nearest}" in out
    assert time.monotonic() - t0 < 3600                     # the figure for the closing note is printed below
    print(f"gait study loop: {time.monotonic() - t0:.1f} s")
