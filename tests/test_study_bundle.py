"""`fva study bundle` (files, runtime, licences, config, atomic output) and the manifest reader."""
from __future__ import annotations

import csv
import io
import json
import re

import pytest
from click.testing import CliRunner

from conftest import REPO
from fva_blender.cli import main
from fva_blender.errors import StudyError
from fva_blender.io.manifest import read_stimulus_set
from study_helpers import tiny_set

needs_npm = pytest.mark.skipif(not (REPO / "web" / "node_modules" / "jspsych").is_dir(),
                               reason="web/node_modules not installed (cd web && npm ci)")


def _run(*args):
    return CliRunner().invoke(main, list(args))


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return tiny_set(tmp_path_factory.mktemp("set"), n_single=3)


def _config(folder):
    text = (folder / "study" / "config.js").read_text()
    return json.loads(text.split("window.FVA_STUDY = ", 1)[1].rstrip().rstrip(";"))


@needs_npm
def test_bundle_contents(manifest, tmp_path):
    out = tmp_path / "study"
    res = _run("study", "bundle", str(manifest), "-o", str(out), "--per-participant", "2", "--min-responses", "3",
               "--endpoint", "https://example.org/collect", "--completion-code", "C0DE")
    assert res.exit_code == 0, res.output
    html = (out / "index.html").read_text()
    scripts = re.findall(r'<script src="([^"]+)"', html)
    assert scripts[0] == "lib/jspsych.js" and scripts[-2:] == ["study/config.js", "study/fva-study.js"]
    for s in scripts + re.findall(r'href="([^"]+)"', html):
        assert not s.startswith(("http:", "https:", "//")) and (out / s).is_file()      # nothing from a CDN
    assert (out / "lib" / "jspsych.js").read_bytes() == \
        (REPO / "web/node_modules/jspsych/dist/index.browser.min.js").read_bytes()
    licences = (out / "lib" / "LICENSES.txt").read_text()
    for pkg in ("jspsych 8.3.0 (MIT)", "@jspsych/plugin-video-button-response 2.1.1",
                "@jspsych/plugin-survey-html-form 2.1.0", "random-words", "seedrandom", "Permission is hereby granted"):
        assert pkg in licences
    sections = licences.split("\n==== ")[1:]
    shipped = [s.split()[0] for s in sections]
    assert "@jspsych/plugin-survey-likert" not in shipped                 # the page no longer uses it
    for sec in sections:                                                  # every notice is complete
        assert re.search(r"^Copyright \S", sec, re.M), sec[:200]
        assert "Permission is hereby granted" in sec or "SIL OPEN FONT LICENSE Version 1.1" in sec, sec[:200]
    font = next(sec for sec in sections if sec.startswith("Open Sans"))
    assert "Copyright 2020 The Open Sans Project Authors" in font and "PERMISSION & CONDITIONS" in font
    assert "@fontsource/open-sans" in (out / "lib" / "jspsych.css").read_text()   # what the notice is for
    assert "warning: no --consent FILE.html: participants see the placeholder consent" in res.output
    cfg = _config(out)
    assert cfg["endpoint"] == "https://example.org/collect" and cfg["completion_code"] == "C0DE"
    assert "no --endpoint" not in res.output and len(cfg["storage_key"]) == 16 and cfg["attention_positions"] == [0]
    assert [i["name"] for i in cfg["items"]] == ["pleasant", "sensitive", "friendly", "helpful", "likable",
                                                 "approachable", "sociable", "unnatural"]
    assert len(cfg["scale_labels"]) == 7 and cfg["csv_columns"][:5] == ["participant", "gender", "stimulus", "item",
                                                                       "rating"]
    assert cfg["assignment"]["per_participant"] == 2 and cfg["assignment"]["named"] == 6
    for sid, page in cfg["stimuli"].items():
        assert (out / page["video"]).is_file() and (out / page["poster"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cfg["stimuli"]["nodding_rl"]["agents"] == [{"rating_id": "nodding.none", "side": "left"},
                                                      {"rating_id": "nodding.nod", "side": "right"}]
    tv = json.loads((out / "timeline_variables.json").read_text())
    assert tv[0]["stimulus"] == ["videos/g0.mp4"]                  # the video plugins want an array
    rows = list(csv.DictReader(io.StringIO((out / "psychopy_conditions.csv").read_text())))
    assert len(rows) == 5 and rows[3]["rating_id_2"] == "nodding.none" and rows[0]["rating_id_2"] == ""
    readme = (out / "README.txt").read_text()
    assert "?pid=p001" in readme and "https://example.org/collect" in readme
    meta = json.loads((out / "bundle.json").read_text())
    assert meta["runtime"]["jspsych"] == "8.3.0" and len(meta["manifest_sha256"]) == 64
    # a second build replaces the first; a folder that is not a bundle is refused
    assert _run("study", "bundle", str(manifest), "-o", str(out), "--per-participant", "1").exit_code == 0
    assert _config(out)["assignment"]["per_participant"] == 1
    other = tmp_path / "other"
    other.mkdir()
    (other / "thesis.tex").write_text("keep me")
    res = _run("study", "bundle", str(manifest), "-o", str(other))
    assert res.exit_code == 2 and "not a study bundle" in res.output and (other / "thesis.tex").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]            # no temp folders left


def test_videos_copy_where_there_is_no_sched_getaffinity(manifest, tmp_path, monkeypatch):
    import os

    from fva_blender.io.machine import usable_cores
    from fva_blender.study.bundle import _copy_media

    monkeypatch.delattr(os, "sched_getaffinity", raising=False)          # macOS, Windows
    monkeypatch.setattr(os, "cpu_count", lambda: 3)
    assert usable_cores() == 3
    stimuli = read_stimulus_set(manifest)
    pages = _copy_media(stimuli, tmp_path)
    assert sorted(pages) == sorted(s.id for s in stimuli.stimuli)
    assert all((tmp_path / p["video"]).is_file() and (tmp_path / p["poster"]).is_file() for p in pages.values())
    monkeypatch.setattr(os, "cpu_count", lambda: None)                   # "cannot tell"
    assert usable_cores() == 1


@pytest.mark.parametrize("videos, checks, positions", [
    (3, 0, []), (2, 1, [0]), (3, 2, [0, 1]), (4, 1, [1]), (6, 2, [1, 3]),
    (3, 3, [0, 1, 2]), (3, 5, [0, 1, 2]), (1, 1, [0]), (1, 100, [0]), (2, 2, [0, 1])])
def test_attention_checks_fall_on_distinct_videos(videos, checks, positions):
    from fva_blender.study.webconfig import attention_positions

    assert attention_positions(videos, checks) == positions
    assert len(positions) == min(videos, checks)                # as many pages as asked for, or every video


def test_each_video_is_read_once_to_check_and_copy_it(manifest, tmp_path, monkeypatch):
    import builtins
    import hashlib

    from fva_blender.study.bundle import _copy_one

    stimuli = read_stimulus_set(manifest)
    s = next(s for s in stimuli.stimuli if s.sha256)
    src = stimuli.video(s)
    opened = []
    real_open = builtins.open
    monkeypatch.setattr(builtins, "open", lambda f, *a, **k: opened.append(str(f)) or real_open(f, *a, **k))
    (tmp_path / "videos").mkdir()
    (tmp_path / "posters").mkdir()
    page = _copy_one(stimuli, s, tmp_path)
    assert opened.count(str(src)) == 1                                  # hashed while copied
    copied = (tmp_path / page["video"]).read_bytes()
    assert copied == src.read_bytes() and hashlib.sha256(copied).hexdigest() == s.sha256


def test_the_storage_key_tells_assignments_apart(manifest):
    from fva_blender.study.assign import assign
    from fva_blender.study.bundle import storage_key

    stimuli = read_stimulus_set(manifest)
    two, three = (assign(stimuli, per_participant=k, min_responses=6, seed=0, participants=12, spare=10)
                  for k in (2, 3))
    assert two.seed == three.seed and len(two.slots) == len(three.slots)    # what the key hashed before
    keys = {storage_key("ab" * 32, a) for a in (two, three)}
    assert len(keys) == 2 and all(re.fullmatch(r"[0-9a-f]{16}", k) for k in keys)
    again = assign(stimuli, per_participant=2, min_responses=6, seed=0, participants=12, spare=10)
    assert storage_key("ab" * 32, two) == storage_key("ab" * 32, again)          # a rebuild resumes
    assert storage_key("cd" * 32, two) not in keys


def test_without_node_modules_says_what_to_install(manifest, tmp_path):
    web = tmp_path / "web"
    web.mkdir()
    res = _run("study", "bundle", str(manifest), "-o", str(tmp_path / "out"), "--web", str(web))
    assert res.exit_code == 2 and res.output.count("\n") == 1
    assert "jsPsych is not installed" in res.output and "npm ci" in res.output and "apt-get install npm" in res.output
    assert not (tmp_path / "out").exists()


@needs_npm
def test_changed_video_is_refused(tmp_path):
    manifest = tiny_set(tmp_path / "set", n_single=2, pair=False)
    (tmp_path / "set" / "g1.mp4").write_bytes((tmp_path / "set" / "g0.mp4").read_bytes())
    res = _run("study", "bundle", str(manifest), "-o", str(tmp_path / "out"), "--per-participant", "1")
    assert res.exit_code == 2 and "g1.mp4 does not match the sha256" in res.output
    assert not (tmp_path / "out").exists()


def _edit(manifest, fn):
    doc = json.loads(manifest.read_text())
    fn(doc)
    manifest.write_text(json.dumps(doc))
    return manifest


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(format="other/1"), "format: expected 'fva-stimuli-manifest/1'"),
    (lambda d: d["stimuli"][0].pop("group"), r"stimuli\[0\].group: missing"),
    (lambda d: d["stimuli"][1]["agents"][0].update(f_pred=[0.8, 0.2]), r"stimuli\[1\].agents\[0\].f_pred: expected 0 <= lo <= hi <= 1"),
    (lambda d: d["stimuli"][1]["agents"][0].update(f_pred="high"), r"f_pred: expected a number or \[lo, hi\]"),
    (lambda d: d["stimuli"][0]["agents"][0].update(side="top"), r"side: expected one of left, right, center"),
    (lambda d: d["stimuli"][0].update(file="gone.mp4"), r"stimuli\[0\].file: no such video"),
    (lambda d: d["stimuli"][1]["agents"][0].update(rating_id="g0"), r"'g0' is already rated in stimuli\[0\] of group 'g0'"),
    (lambda d: d["stimuli"][1].update(id="g0"), r"stimuli\[1\].id: 'g0' repeats stimuli\[0\]"),
    (lambda d: d["stimuli"][0].update(agents=[]), r"needs at least one rated agent"),
])
def test_manifest_errors_name_the_key(tmp_path, change, message):
    manifest = _edit(tiny_set(tmp_path / "set", n_single=2), change)
    with pytest.raises(StudyError, match=message) as exc:
        read_stimulus_set(manifest)
    assert str(exc.value).startswith(str(manifest))


def test_manifest_reads_contract(tmp_path):
    s = read_stimulus_set(tiny_set(tmp_path / "set", n_single=2).parent)        # a folder works too
    assert [x.id for x in s.stimuli] == ["g0", "g1", "nodding_lr", "nodding_rl"]
    assert list(s.groups()) == ["g0", "g1", "nodding"] and s.stimuli[2].is_pair
    assert s.agents()["nodding.nod"].f_pred == (0.5, 1.0) and s.agents()["g1"].f_pred == (0.9, 0.9)
    (tmp_path / "bad.json").write_text('{"format": "fva-stimuli-manifest/1",\n "stimuli": [}')
    with pytest.raises(StudyError, match=r"bad.json:2: column 14: not valid JSON"):
        read_stimulus_set(tmp_path / "bad.json")


@needs_npm
def test_texts_and_consent_override(manifest, tmp_path):
    (tmp_path / "consent.html").write_text("<p>Our IRB-approved consent text.</p>")
    (tmp_path / "texts.json").write_text(json.dumps({"replay": "Nochmal ansehen"}))
    out = tmp_path / "study"
    res = _run("study", "bundle", str(manifest), "-o", str(out), "--per-participant", "1",
               "--consent", str(tmp_path / "consent.html"), "--texts", str(tmp_path / "texts.json"), "--jatos")
    assert res.exit_code == 0, res.output
    assert "warning: no --consent" not in res.output and "no --endpoint or --jatos" not in res.output   # JATOS collects
    cfg = _config(out)
    assert cfg["consent_html"] == "<p>Our IRB-approved consent text.</p>" and cfg["text"]["replay"] == "Nochmal ansehen"
    assert cfg["text"]["continue"] == "Continue to the questions"
    assert '<script src="jatos.js"></script>' in (out / "index.html").read_text()
    (tmp_path / "texts.json").write_text(json.dumps({"replayy": "x"}))
    res = _run("study", "bundle", str(manifest), "-o", str(out), "--texts", str(tmp_path / "texts.json"))
    assert res.exit_code == 2 and "replayy: not a text key" in res.output and res.output.count("\n") == 1


@needs_npm
def test_a_skeleton_study_bundle(tmp_path):
    """A gait study's manifest (f_pred null, every video its own group, kind "skeletons"): the
    bundle speaks of the walking figure, has no pair note, and warns about hosting without an endpoint."""
    from study_helpers import agent, moving_square, stimulus, write_mp4
    from fva_blender.io.manifest import FORMAT, write_manifest

    stims = []
    for g in ("02_01_mb", "05_20_mb", "xia_old_13_000"):
        write_mp4(tmp_path / f"{g}.mp4", moving_square())
        stims.append(stimulus(tmp_path, g, g, f"{g}.mp4", [agent(g, "center", None)]))
    write_manifest(tmp_path, {"format": FORMAT, "set": {"name": "cmu", "kind": "skeletons"}, "versions": {},
                              "stimuli": stims})
    out = tmp_path / "study"
    res = _run("study", "bundle", str(tmp_path), "-o", str(out), "--per-participant", "3", "--min-responses", "2",
               "--attention-checks", "2", "--randomize-items")
    assert res.exit_code == 0, res.output
    assert "warning: no --endpoint or --jatos: hosted online, the answers stay in each participant's Downloads" \
        in res.output and "warning: no --consent" in res.output
    cfg = _config(out)
    assert cfg["title"] == "How do these walkers come across?" and cfg["text"]["subject_single"] == "the walking figure"
    assert "two agents" not in cfg["instructions_pages"][0] and "walking figure" in cfg["consent_html"]
    assert cfg["attention_positions"] == [0, 1] and cfg["randomize_items"] is True
    assert cfg["assignment"]["named"] == 2                       # 3 gaits x 2 responses / 3 each
    assert "<title>How do these walkers come across?</title>" in (out / "index.html").read_text()


@pytest.mark.parametrize("option", ["--consent", "--texts"])
def test_consent_and_texts_from_a_device_or_a_folder_are_one_error_line(tmp_path, option):
    """`--consent /dev/zero` (or `--texts`) would read for ever: refused before any reading, naming
    the file; a folder likewise."""
    manifest = tiny_set(tmp_path / "set", n_single=2, pair=False)
    for bad, message in (("/dev/zero", "is not a regular file"), (str(tmp_path), "is a directory")):
        res = _run("study", "bundle", str(manifest), "-o", str(tmp_path / "out"), "--per-participant", "1",
                   "--min-responses", "1", option, bad)
        assert res.exit_code == 2, res.output
        lines = [ln for ln in res.output.splitlines() if ln.strip() and not ln.startswith("warning")]
        assert len(lines) == 1 and bad in lines[0] and message in lines[0], lines
