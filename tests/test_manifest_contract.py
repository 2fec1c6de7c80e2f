"""The manifest contract (``fva_blender.io.manifest``): what the batch writes the study reads, from the
folder, ``manifest.json`` or ``manifest.csv``; and bad manifests (the reproducers of
``../shared/fuzz_repro/study``, paths that leave the folder) are one clear error, exit 2, nothing
written."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import CMU_DIR, REPO
from fva_blender.cli import main
from fva_blender.io.manifest import ManifestError, read_stimulus_set
from fva_blender.stimuli import batch
from fva_blender.stimuli.run import _entry, file_names, record_path
from fva_blender.stimuli.skeletons import skeleton_jobs

REPRO = REPO.parent / "shared" / "fuzz_repro" / "study"
needs_repro = pytest.mark.skipif(not REPRO.is_dir(), reason=f"bad-input reproducers not found at {REPRO}")
needs_cmu = pytest.mark.skipif(not CMU_DIR.is_dir(), reason=f"real mocap fixtures not found at {CMU_DIR}")


class _Result:
    """What ``run_job`` hands ``_entry`` after a render (no Blender here: a blank contact sheet)."""

    def __init__(self, n_frames: int, fps: float):
        self.n_frames, self.fps, self.sheet_image = n_frames, fps, np.zeros((3 * 480, 4 * 480, 3), np.uint8)
        self.motion_energy = 0.5


def _skeleton_set(out: Path) -> Path:
    """The records `fva stimuli skeletons` leaves for the CMU fixtures (entries made by the batch's
    own ``_entry``; the videos are stand-in bytes), merged into the manifest by ``batch.merge``."""
    jobs, info = skeleton_jobs(CMU_DIR, out, duration_s=2.0)
    for job in jobs:
        names = file_names(job.id)
        for k in ("file", "contact_sheet", "sidecar"):
            (out / names[k]).write_bytes(b"stand-in " + job.id.encode())
        entry = _entry(job, _Result(60, 30.0), out, {"walking_speed_m_s": 1.2})
        entry.update(sha256=batch.sha256_file(out / names["file"]),
                     contact_sheet_sha256=batch.sha256_file(out / names["contact_sheet"]),
                     sidecar_sha256=batch.sha256_file(out / names["sidecar"]))
        record_path(out, job.id).parent.mkdir(parents=True, exist_ok=True)
        record_path(out, job.id).write_text(json.dumps({"job_key": job.key, "entry": entry}))
    path, missing = batch.merge(out, jobs, info, chart=False)
    assert not missing
    return path


@needs_cmu
def test_the_study_reads_what_the_skeleton_batch_writes(tmp_path):
    path = _skeleton_set(tmp_path)
    doc = json.loads(path.read_text())
    assert all(a["f_pred"] is None for s in doc["stimuli"] for a in s["agents"])      # nothing predicted
    from_folder, from_json, from_csv = (read_stimulus_set(p) for p in (tmp_path, path, tmp_path / "manifest.csv"))
    assert from_folder == from_json and from_json.kind == "skeletons"
    stems = sorted(p.stem for p in CMU_DIR.glob("*.bvh"))
    assert [a.rating_id for a in from_json.agents().values()] == stems and from_json.agents()[stems[0]].f_pred is None
    # the CSV carries everything the study uses but a stimulus's description (and the set's name and
    # kind, taken from the manifest.json beside it)
    strip = (lambda s: replace(s, path=None, stimuli=tuple(replace(x, description="") for x in s.stimuli)))
    assert strip(from_csv) == strip(from_json) and from_csv.kind == "skeletons"
    runner = CliRunner()
    for manifest in (tmp_path, path, tmp_path / "manifest.csv"):
        out = tmp_path / f"assignment-{manifest.name}.json"
        res = runner.invoke(main, ["study", "assign", str(manifest), "--per-participant", "4", "--min-responses",
                                   "2", "-o", str(out)])
        assert res.exit_code == 0, res.output
        assert json.loads(out.read_text())["named"] == 5                     # ceil(10 gaits x 2 / 4)


def test_validate_without_predictions_lists_f_only(tmp_path):
    from fva_blender.friendliness.synthetic import synthetic_ratings_csv
    from study_helpers import agent, moving_square, stimulus, write_manifest, write_mp4

    stims = []
    for g in ("a", "b"):
        write_mp4(tmp_path / f"{g}.mp4", moving_square())
        stims.append(stimulus(tmp_path, g, "gaits", f"{g}.mp4", [agent(g, "center", None)]))
    stims[1]["group"] = "gaits_b"
    manifest = write_manifest(tmp_path, stims)
    (tmp_path / "r.csv").write_text(synthetic_ratings_csv({"a": 0.3, "b": 0.7}, n_participants=2, per_participant=2,
                                                          seed=1))
    runner = CliRunner()
    res = runner.invoke(main, ["study", "validate", str(tmp_path / "r.csv"), "--manifest", str(tmp_path / "manifest.csv")])
    assert res.exit_code == 0, res.output
    assert "no prediction" in res.output and "0 of 0 rated agents as predicted" in res.output
    doc = json.loads(runner.invoke(main, ["study", "validate", str(tmp_path / "r.csv"), "--manifest", str(manifest),
                                          "--json"]).output)
    for row in doc["stimuli"]:
        assert row["f_pred"] is None and row["as_predicted"] is None and row["ci_covers"] is None
        assert 0.0 <= row["ci95"][0] <= row["f_obtained"] <= row["ci95"][1] <= 1.0       # two raters: t = 12.7


def test_ci_covers_null_is_not_printed_as_a_miss(tmp_path):
    from study_helpers import tiny_set

    manifest = tiny_set(tmp_path / "set", n_single=2, pair=False)
    head = "participant,gender,stimulus,item,rating\n"
    items = ("pleasant", "sensitive", "friendly", "helpful", "likable", "approachable", "sociable")
    (tmp_path / "r.csv").write_text(head + "".join(f"p1,female,g0,{it},1\n" for it in items))
    runner = CliRunner()
    res = runner.invoke(main, ["study", "validate", str(tmp_path / "r.csv"), "--manifest", str(manifest)])
    assert res.exit_code == 0, res.output
    line = next(ln for ln in res.output.splitlines() if ln.startswith("g0 "))
    assert "misses" not in line and "no CI (one response)" in line
    doc = json.loads(runner.invoke(main, ["study", "validate", str(tmp_path / "r.csv"), "--manifest", str(manifest),
                                          "--json"]).output)
    assert doc["stimuli"][0]["ci_covers"] is None


# ---------------------------------------------------------------- bad manifests


REPRODUCERS = {
    "manifest_deep.json": "nested too deeply",
    "manifest_fpred_5000_digits.json": "stimuli[0].agents[0].f_pred: a 5001-digit number",
    "manifest_fpred_bigint.json": "stimuli[0].agents[0].f_pred: a 401-digit number",
    "manifest_resolution_inf.json": "stimuli[0].resolution[0]: Infinity is not a number",
    "manifest_resolution_text.json": "stimuli[0].resolution: expected [width, height]",
}


HAVE_JSPSYCH = (REPO / "web" / "node_modules" / "jspsych").is_dir()
COMMANDS = ("assign", "bundle", "validate") if HAVE_JSPSYCH else ("assign", "validate")   # bundle needs npm ci


def _commands(manifest: Path, out: Path) -> dict[str, list[str]]:
    ratings = REPRO / "ratings_min.csv"
    return {"assign": ["study", "assign", str(manifest), "--per-participant", "1", "--min-responses", "1", "-o",
                       str(out / "assignment.json")],
            "bundle": ["study", "bundle", str(manifest), "--per-participant", "1", "--min-responses", "1", "-o",
                       str(out / "bundle")],
            "validate": ["study", "validate", str(ratings), "--manifest", str(manifest), "--json",
                         "--plots", str(out / "plots")]}


def _one_error(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.output, res.output
    for n in needles:
        assert n in lines[0], lines[0]


@needs_repro
@pytest.mark.parametrize("name", sorted(REPRODUCERS))
@pytest.mark.parametrize("command", COMMANDS)
def test_reproducers_in_place(name, command, tmp_path):
    res = CliRunner().invoke(main, _commands(REPRO / name, tmp_path)[command])
    _one_error(res, name, REPRODUCERS[name])
    assert not list(tmp_path.iterdir())                                  # nothing written


@needs_repro
def test_the_minimal_reproducer_base_is_fine(tmp_path):
    s = read_stimulus_set(REPRO / "manifest_min.json")
    assert [x.id for x in s.stimuli] == ["walk", "pair_lr", "pair_rl"] and s.agents()["pair_1"].f_pred == (0.0, 0.5)


def _mini(tmp_path: Path, **changes) -> Path:
    """A copy of the reproducers' valid base manifest (own stub video) with stimulus 0 changed."""
    folder = tmp_path / "set"
    folder.mkdir()
    doc = {"format": "fva-stimuli-manifest/1", "set": {"name": "mini"}, "versions": {},
           "stimuli": [{"id": "walk", "group": "walk", "file": "walk.mp4",
                        "agents": [{"rating_id": "walk", "side": "center", "f_pred": 0.2}]}]}
    (folder / "walk.mp4").write_bytes(b"stub")
    doc["stimuli"][0].update(changes)
    (folder / "manifest.json").write_text(json.dumps(doc), encoding="utf-8")
    return folder / "manifest.json"


@pytest.mark.parametrize("changes, message", [
    ({"id": "../../escape"}, "stimuli[0].id: expected a plain name"),
    ({"id": "solo\n"}, "stimuli[0].id: expected a plain name"),
    ({"id": "a/b"}, "stimuli[0].id: expected a plain name"),
    ({"file": "/etc/passwd"}, "stimuli[0].file: '/etc/passwd' is outside the manifest's folder"),
    ({"file": "../walk.mp4"}, "stimuli[0].file: '../walk.mp4' is outside the manifest's folder"),
    ({"file": "C:\\x.mp4"}, "is outside the manifest's folder"),
    ({"file": "walk\u0000.mp4"}, "stimuli[0].file: expected a file name"),
    ({"file": "x" * 5000}, "stimuli[0].file: a string of 5000 characters"),
    ({"file": "."}, "stimuli[0].file: no such video"),
    ({"duration_s": float("nan")}, "stimuli[0].duration_s: NaN is not a number"),
    ({"duration_s": -1}, "stimuli[0].duration_s: expected a finite number in (0, 86400]"),
    ({"fps": 1e300}, "stimuli[0].fps: expected a finite number in (0, 1000]"),
    ({"frames": 2.5}, "stimuli[0].frames: expected a whole number"),
    ({"resolution": [640, True]}, "stimuli[0].resolution: expected [width, height]"),
    ({"sha256": "abc"}, "stimuli[0].sha256: expected 64 lowercase hex digits"),
    ({"group": " walk"}, "stimuli[0].group: expected a printable name"),
    ({"agents": [{"rating_id": "walk\n", "side": "center"}]}, "stimuli[0].agents[0].rating_id: expected a printable"),
    ({"agents": [{"rating_id": "walk", "side": "center", "f_pred": [0.2, True]}]}, "f_pred: expected a number or"),
    ({"agents": "walk"}, "stimuli[0].agents: expected a list of the rated agents"),
])
def test_dangerous_or_wrong_keys_are_refused(tmp_path, changes, message):
    manifest = _mini(tmp_path, **changes)
    for command in COMMANDS:
        res = CliRunner().invoke(main, _commands(manifest, tmp_path / "out")[command])
        _one_error(res, str(manifest), message)
    assert not (tmp_path / "out").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["set"]


def test_a_link_out_of_the_folder_is_refused(tmp_path):
    outside = tmp_path / "secret.mp4"
    outside.write_bytes(b"not yours")
    manifest = _mini(tmp_path, file="linked.mp4")
    (manifest.parent / "linked.mp4").symlink_to(outside)
    with pytest.raises(ManifestError, match=r"stimuli\[0\].file: 'linked.mp4' leads outside the manifest's folder"):
        read_stimulus_set(manifest)


def test_f_pred_is_optional_and_null_means_none(tmp_path):
    agents = [{"rating_id": "walk", "side": "center"}]
    assert read_stimulus_set(_mini(tmp_path, agents=agents)).agents()["walk"].f_pred is None
    shutil.rmtree(tmp_path / "set")
    agents = [{"rating_id": "walk", "side": "center", "f_pred": None}]
    assert read_stimulus_set(_mini(tmp_path, agents=agents)).agents()["walk"].f_pred is None


@pytest.mark.parametrize("column, value, message", [
    ("id", None, ":1: expected the header id,group,file"),
    ("width", "6\u00b94", ":2: column 'width' must be a whole number written with digits"),
    ("f_pred_hi", "", ":2: columns 'f_pred_lo' and 'f_pred_hi': give both or neither"),
    ("f_pred_lo", "nan", ":2: column 'f_pred_lo' is 'nan'; expected a finite number"),
    ("f_pred_lo", "0.9", ":2: stimuli[0].agents[0].f_pred: expected 0 <= lo <= hi"),
    ("file", "../g0.mp4", ":2: stimuli[0].file: '../g0.mp4' is outside"),
    ("side", "top", ":2: stimuli[0].agents[0].side: expected one of left, right, center"),
])
def test_csv_errors_name_the_line(tmp_path, column, value, message):
    import csv

    from study_helpers import agent, moving_square, stimulus, write_manifest, write_mp4

    write_mp4(tmp_path / "g0.mp4", moving_square())
    write_manifest(tmp_path, [stimulus(tmp_path, "g0", "g0", "g0.mp4", [agent("g0", "center", 0.2)])])
    csv_path = tmp_path / "manifest.csv"
    rows = list(csv.reader(csv_path.open(newline="")))
    if value is None:
        rows[0][rows[0].index(column)] = column + "x"
    else:
        rows[1][rows[0].index(column)] = value
    with csv_path.open("w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    with pytest.raises(ManifestError) as exc:
        read_stimulus_set(csv_path)
    assert str(exc.value).startswith(f"{csv_path}:") and message in str(exc.value), str(exc.value)


def test_the_ar_variants_manifest_is_the_same_contract(tmp_path):
    """`fva scenario render --all-variants` writes its manifest with the same module (entries as its
    ``_entry`` makes them; stand-in files)."""
    from fva_blender.stimuli.variants import write_manifest as write_variants

    scene = tmp_path / "ar_lab.toml"
    scene.write_text("# stand-in\n")
    entries = []
    for rig in ("default", "default-b"):
        for variant, f in (("default", 0.52), ("fva", 0.9)):
            sid = f"ar_lab_{variant}_{rig.replace('-', '_')}"
            for name in (f"{sid}.mp4", f"{sid}.json", f"{sid}.sheet.png"):
                (tmp_path / name).write_text(json.dumps({"blender_version": "5.0.1"}))
            entries.append({"id": sid, "group": f"ar_lab_{rig}", "file": f"{sid}.mp4",
                            "sha256": batch.sha256_file(tmp_path / f"{sid}.mp4"), "sidecar": f"{sid}.json",
                            "contact_sheet": f"{sid}.sheet.png", "frames": 300, "fps": 30.0, "resolution": [640, 480],
                            "duration_s": 10.0, "description": variant, "seed": 1,
                            "agents": [{"rating_id": sid, "side": "center", "f_pred": f, "description": variant,
                                        "rig": rig, "cues": {"f": f, "gait": "brisk", "hand": "open", "head": "present",
                                                             "xi": 1}}],
                            "inputs": {}, "timeline": f"{sid}.timeline.json", "trajectory_plot": f"{sid}.png"})
    path = write_variants(tmp_path, scene, entries)
    s = read_stimulus_set(path)
    assert len(s.stimuli) == 4 and s.agents()["ar_lab_fva_default"].f_pred == (0.9, 0.9)
    assert read_stimulus_set(tmp_path / "manifest.csv").agents()["ar_lab_default_default_b"].f_pred == (0.52, 0.52)


def test_a_cr_only_manifest_csv_reads_like_lf(tmp_path):
    from study_helpers import agent, moving_square, stimulus, write_manifest, write_mp4

    write_mp4(tmp_path / "g0.mp4", moving_square())
    write_manifest(tmp_path, [stimulus(tmp_path, "g0", "g0", "g0.mp4", [agent("g0", "center", [0.2, 0.4])])])
    lf = read_stimulus_set(tmp_path / "manifest.csv")
    (tmp_path / "manifest.csv").write_bytes((tmp_path / "manifest.csv").read_bytes().replace(b"\n", b"\r"))
    assert read_stimulus_set(tmp_path / "manifest.csv") == lf and lf.agents()["g0"].f_pred == (0.2, 0.4)


def _manifest_csv(path: Path, ids: list[str]) -> Path:
    from fva_blender.io.manifest import CSV_HEADER

    row = ",{g},{i}.mp4,,60,30.0,640,480,2.0,1,{i},center,0.2,0.2,brisk,open,present,1,default,"
    path.write_text(",".join(CSV_HEADER) + "\n" + "".join(i + row.format(i=i, g=f"g{i}") + "\n" for i in ids),
                    encoding="utf-8")
    return path


def test_a_manifest_csv_of_20000_stimuli_reads_in_linear_time(tmp_path):
    import time

    from fva_blender.io.manifest import csv_document

    ids = [f"s{i:05d}" for i in range(20_000)]
    t0 = time.perf_counter()
    doc, lines = csv_document(_manifest_csv(tmp_path / "manifest.csv", ids))
    took = time.perf_counter() - t0
    assert [s["id"] for s in doc["stimuli"]] == ids and lines[19_999] == 20_001
    assert took < 10.0, f"{took:.1f} s to read 20,000 rows (a search per row: 100 s)"     # ~1 s


def test_a_stimulus_whose_rows_are_apart_is_refused_naming_the_line(tmp_path):
    from fva_blender.io.manifest import csv_document

    path = _manifest_csv(tmp_path / "manifest.csv", ["a", "b", "a"])
    with pytest.raises(ManifestError, match=r"manifest.csv:4: stimulus 'a': its rows must be consecutive and "
                                            r"agree on columns id, group, file"):
        csv_document(path)


def test_the_manifest_folder_is_resolved_once_per_document(tmp_path, monkeypatch):
    import pathlib

    from study_helpers import tiny_set

    manifest = tiny_set(tmp_path / "set", n_single=3)
    n = len(read_stimulus_set(manifest).stimuli)
    calls = []
    resolve = pathlib.Path.resolve
    monkeypatch.setattr(pathlib.Path, "resolve", lambda self, *a, **k: calls.append(self) or resolve(self, *a, **k))
    read_stimulus_set(manifest)
    folder = manifest.parent if manifest.is_file() else manifest
    assert sum(c == folder for c in calls) == 1 and len(calls) == n + 1      # each video once, the folder once
