"""Issue 19 acceptance: the reporter's reproducers in ../shared/fuzz_repro/study/, in place, each with
the command its README gives; and the rules behind them (paths checked where read, limits, strict
JSON, one CSV rule, one number rule) on small inputs of the project's own.

Every bad input: exit status 2, one `error:` line naming the file and the key (or the option), no
traceback, nothing written. Well-formed inputs (old-Mac CR line ends, -0.0, no obstacles, a valid
file of 65,537 rows): the right result.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fva_blender.cli import main
from fva_blender.errors import SceneError, StudyError
from fva_blender.friendliness.ratings import parse_ratings, read_ratings
from fva_blender.sim.scenario import MAX_TIME_S
from fva_blender.stimuli.scenes import load_set
from fva_blender.study.analysis import analyze
from fva_blender.study.ratings_in import read_ratings_fast
from fva_blender.study.responses import parse_responses, read_responses

from conftest import REPO, TEST_DATA
from test_bad_input import assert_one_error
from test_fuzz_study import strict_json

STUDY = REPO.parent / "shared" / "fuzz_repro" / "study"
LIBRARY = REPO / "mocap" / "gaits.toml"
# `fva stimuli render` stops at this pair of options only after the set is loaded and expanded.
NOT_BOTH = ["--dask-local", "1", "--scheduler", "tcp://127.0.0.1:9"]


def run(*args, cwd: Path | None = None):
    if cwd is None:
        return CliRunner().invoke(main, [str(a) for a in args], prog_name="fva")
    old = Path.cwd()
    os.chdir(cwd)
    try:
        return CliRunner().invoke(main, [str(a) for a in args], prog_name="fva")
    finally:
        os.chdir(old)


def needs_repro():
    if not STUDY.is_dir():
        pytest.skip(f"reproducers not found at {STUDY}")


# ---------------------------------------------------------------- the reproducers, in place

SCENES = {  # file: the key the error names, and a fragment of what it says
    "scenes_rig_folder.toml": ("set.rig", "neither a built-in character (default, default-b)"),
    "scenes_rig_missing.toml": ("set.rig", "'default-c' is neither a built-in character (default, default-b)"),
    "scenes_rig_long_name.toml": ("set.rig", "a path of 5004 characters"),
    "scenes_library_long_name.toml": ("set.library", "a path of 5000 characters"),
    "scenes_bvh_long_name.toml": ("stimulus[0].agent[0].bvh", "a path of 5004 characters"),
    "scenes_library_nul.toml": ("set.library", "holds a NUL byte"),
    "scenes_bvh_nul.toml": ("stimulus[0].agent[0].bvh", "holds a NUL byte"),
    "scenes_rig_nul.toml": ("set.rig", "holds a NUL byte"),
    "scenes_id_newline.toml": ("stimulus[0].id", "got 'solo\\n'"),
    "scenes_rating_id_newline.toml": ("stimulus[0].agent[0].rating_id", "got 'solo\\n'"),
}
SCENARIO_ERRORS = {
    "scenario_jitter_huge.toml": ("simulation.jitter_m_s", "in [0, 1], got 1e+300"),
    "scenario_max_time_1e300.toml": ("simulation.max_time_s", f"<= {MAX_TIME_S:g}, got 1e+300"),
}
SCENARIO_FINE = {  # well-formed: a strict-JSON timeline, null where a value does not exist, and why
    "scenario_mini.toml": {},
    "scenario_jitter_negzero.toml": {},          # -0.0 is zero jitter
    "scenario_no_obstacles.toml": {"static": "no obstacles"},
    "scenario_no_participant.toml": {"people": "no participant"},
}
ASSIGN = [  # the README's `study assign manifest_min.json` rows: options, the option named
    (["--per-participant", "1", "--min-responses", "1", "--seed", "-1"], "'--seed': '-1'"),
    (["--per-participant", "2", "--min-responses", "10", "--spare", "-5"], "'--spare': '-5'"),
    (["--per-participant", "1", "--min-responses", "1", "--spare", "-20"], "'--spare': '-20'"),
    (["--per-participant", "1", "--min-responses", "1000000"], "--min-responses 1000000: expected at most 1000"),
    (["--per-participant", "1", "--min-responses", "1", "--spare", "2147483648"],
     "--spare 2147483648: expected a whole number in 0..10000"),
    (["--per-participant", "1", "--min-responses", "1", "--participants", "1000000"],
     "--participants 1000000: expected a whole number in 1..10000"),
]
KNOWN = (set(SCENES) | set(SCENARIO_ERRORS) | set(SCENARIO_FINE) | {
    "manifest_deep.json", "manifest_fpred_5000_digits.json", "manifest_fpred_bigint.json",
    "manifest_resolution_inf.json", "manifest_resolution_text.json"}
         | {"make_responses_int64_overflow.py", "make_responses_wide.py", "ratings_cr.csv", "ratings_min.csv",
            "manifest_min.json", "stub.mp4", "README.md"})


def test_every_reproducer_is_tested_here():
    needs_repro()
    assert {p.name for p in STUDY.iterdir()} == KNOWN


@pytest.mark.parametrize("name", sorted(SCENES))
def test_stimulus_set_reproducers(name, tmp_path):
    needs_repro()
    key, fragment = SCENES[name]
    out = tmp_path / "out"
    res = run("stimuli", "render", name, "-o", out, *NOT_BOTH, cwd=STUDY)
    assert_one_error(res, f"{name}: key '{key}'", fragment)
    assert not out.exists()


@pytest.mark.parametrize("name", sorted(SCENARIO_ERRORS))
def test_scenario_reproducers_refused(name):
    needs_repro()
    key, fragment = SCENARIO_ERRORS[name]
    res = run("scenario", "simulate", STUDY / name, "--tasks", "1", "--json")
    assert_one_error(res, f"{STUDY / name}: key '{key}'", fragment)
    assert res.stdout == ""


@pytest.mark.parametrize("name", sorted(SCENARIO_FINE))
def test_scenario_reproducers_give_strict_json(name):
    needs_repro()
    res = run("scenario", "simulate", STUDY / name, "--tasks", "1", "--json")
    assert res.exit_code == 0 and res.stderr == "", res.output
    doc = strict_json(res.stdout)
    s = doc["summary"]
    assert s["finished"] and doc["agents"][0]["steps"]
    for key in ("static", "people"):
        why = SCENARIO_FINE[name].get(key)
        value = s["min_clearance_m"][key]
        if why is None:
            assert isinstance(value, float) and value > 0
        else:
            assert value is None and any(f"min_clearance_m.{key} is null" in n and why in n for n in s["notes"])
    if name == "scenario_no_participant.toml":
        assert all(st["theta_f_deg"] is None for st in doc["agents"][0]["steps"])


def test_scenario_summary_without_json_says_none(tmp_path):
    needs_repro()
    res = run("scenario", "simulate", STUDY / "scenario_no_participant.toml")
    assert res.exit_code == 0 and "none (nobody) to people" in res.stdout, res.output


@pytest.mark.parametrize("options, fragment", ASSIGN, ids=[" ".join(o[-2:]) for o, _ in ASSIGN])
def test_assignment_option_reproducers(options, fragment, tmp_path):
    needs_repro()
    out = tmp_path / "assignment.json"
    assert_one_error(run("study", "assign", STUDY / "manifest_min.json", *options, "-o", out), fragment)
    assert not out.exists()


MANIFEST_COMMANDS = {  # the README's commands; the reader is issue 18's (one manifest module, io/manifest.py)
    "manifest_deep.json": ["study", "validate", "ratings_min.csv", "--manifest", "{f}", "--json"],
    "manifest_fpred_5000_digits.json": ["study", "assign", "{f}", "--per-participant", "1", "--min-responses", "1"],
    "manifest_fpred_bigint.json": ["study", "assign", "{f}", "--per-participant", "1", "--min-responses", "1"],
    "manifest_resolution_inf.json": ["study", "validate", "ratings_min.csv", "--manifest", "{f}", "--json"],
    "manifest_resolution_text.json": ["study", "validate", "ratings_min.csv", "--manifest", "{f}", "--json"],
}


@pytest.mark.parametrize("name", sorted(MANIFEST_COMMANDS))
def test_manifest_reproducers(name, tmp_path):
    needs_repro()
    import importlib.util

    if importlib.util.find_spec("fva_blender.io.manifest") is None:
        pytest.skip("the manifest reader of issue 18 (fva_blender/io/manifest.py) is not on this branch yet")
    out = tmp_path / "assignment.json"
    args = [a.replace("{f}", name) for a in MANIFEST_COMMANDS[name]]
    res = run(*args, *(["-o", out] if args[1] == "assign" else []), cwd=STUDY)
    assert_one_error(res, name)
    assert not out.exists()


def test_int64_row_key_reproducer_reads(tmp_path):
    needs_repro()
    csv = tmp_path / "ov.csv"
    subprocess.run([sys.executable, STUDY / "make_responses_int64_overflow.py", csv], check=True, timeout=120)
    res = run("study", "analyze", csv, "--json")
    assert res.exit_code == 0, res.output
    measures = {m["measure"]: m for m in strict_json(res.stdout)["measures"]}
    assert len(measures) == 65536 and measures["e0"]["n"] == {"c0": 2}      # p0's and p65536's rows


def test_wide_reproducer_reads(tmp_path):
    """The measures x conditions file (small here; bench/bench_study.py times 100,000 x 1,000)."""
    needs_repro()
    csv = tmp_path / "wide.csv"
    subprocess.run([sys.executable, STUDY / "make_responses_wide.py", csv, "3000", "1000"], check=True, timeout=120)
    res = run("study", "analyze", csv, "--json")
    assert res.exit_code == 0, res.output
    doc = strict_json(res.stdout)["measures"]
    assert len(doc) == 3000 and doc[1234]["mean"] == {"C234": float(1 + 1234 % 7)}
    table = run("study", "analyze", csv)
    assert table.exit_code == 0 and "(1000 conditions: showing C0 and C1; --json has every condition)" in table.stdout
    assert len(table.stdout.splitlines()[3]) < 200        # two condition columns, not a thousand


def test_cr_only_ratings_read_alike_everywhere(tmp_path):
    """Old-Mac CR line ends are well-formed: `study validate` and `model fit` (the canonical reader)
    both read ratings_cr.csv, and read it as its LF twin ratings_min.csv."""
    needs_repro()
    cr, lf = STUDY / "ratings_cr.csv", STUDY / "ratings_min.csv"
    assert b"\r" in cr.read_bytes() and b"\n" not in cr.read_bytes()
    for reader in (read_ratings, read_ratings_fast):
        a, b = reader(cr), reader(lf)
        assert [(r.participant, r.stimulus, r.items.tolist(), r.line) for r in a.responses] == \
            [(r.participant, r.stimulus, r.items.tolist(), r.line) for r in b.responses]
    for ratings in (cr, lf):
        res = run("study", "validate", ratings, "--manifest", STUDY / "manifest_min.json", "--json")
        assert res.exit_code == 0, res.output
    gaits = tmp_path / "gaits"
    gaits.mkdir()
    for stem in ("walk", "pair_1", "pair_2"):
        shutil.copy(TEST_DATA / "tiny3.bvh", gaits / f"{stem}.bvh")
    res = run("model", "fit", cr, "--gaits", gaits, "-o", tmp_path / "gaits.toml")
    assert res.exit_code == 0, res.output


# ---------------------------------------------------------------- the rules, on the project's own files

SET = """format = 1
[set]
library = "{lib}"
SETX
[[stimulus]]
id = "solo"
duration_s = 4.0
STIMX
  [[stimulus.agent]]
  rating_id = "solo"
  action = "ACTION"
  f_pred = 0.2
  AGENTX
"""


def write_set(folder: Path, set_line: str = "", stim_line: str = "", agent_line: str = "", action: str = "idle"):
    p = folder / "set.toml"
    p.write_text(SET.replace("{lib}", str(LIBRARY)).replace("SETX", set_line).replace("STIMX", stim_line)
                 .replace("AGENTX", agent_line).replace("ACTION", action), encoding="utf-8")
    return p


@pytest.fixture
def odd_files(tmp_path) -> Path:
    (tmp_path / "folder.glb").mkdir()
    os.symlink("/dev/zero", tmp_path / "zero.bvh")
    (tmp_path / "text.glb").write_text("not a model\n")
    (tmp_path / "ascii.fbx").write_text("; FBX 7.4.0 project file\n")
    (tmp_path / "map.toml").write_text("[rig]\nname = 'x'\n")
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "gaits.toml").write_text('format = 1\n[gaits.lost]\nfile = "gone.bvh"\nf = 0.2\n'
                                                 'n_raters = 0\nsource = "estimate"\n')
    return tmp_path


PATH_CASES = [  # (set line, stimulus line, agent line, action), the key, what the error says
    (('rig = "Default"', "", "", "idle"), "set.rig", "'Default' is neither a built-in character"),
    (('rig = "/etc/passwd"', "", "", "idle"), "set.rig", "neither a built-in character"),
    (('rig = "folder.glb"', "", "", "idle"), "set.rig", "is a folder; expected a character file"),
    (('rig = "text.glb"', "", "", "idle"), "set.rig", "not a binary glTF file"),
    (('rig = "ascii.fbx"', "", "", "idle"), "set.rig", "an ASCII FBX file; Blender imports binary FBX only"),
    (('rig = "map.toml"', "", "", "idle"), "set.rig", "not a character definition"),
    (('rig = "missing.glb"', "", "", "idle"), "set.rig", "no such character file"),
    (("", 'rig = "default-c"', "", "idle"), "stimulus[0].rig", "neither a built-in character"),
    (("", "", 'bvh = "/etc/passwd"', "walk"), "stimulus[0].agent[0].bvh", "not a BVH file"),
    (("", "", 'bvh = "zero.bvh"', "walk"), "stimulus[0].agent[0].bvh", "is not a regular file"),
    (("", "", 'bvh = "' + "b" * 300 + '.bvh"', "walk"), "stimulus[0].agent[0].bvh", "too long for a file system"),
    (('library = "/etc/passwd"', "", "", "idle"), "set.library", "is not a gait library"),
    (("", "", "", "walk"), "stimulus[0].agent[0].action", "key 'gaits.lost.file'): no such BVH file"),
]


@pytest.mark.parametrize("lines, key, fragment", PATH_CASES, ids=[c[1] + ":" + c[2][:24] for c in PATH_CASES])
def test_paths_in_a_set_are_checked_where_read(odd_files, lines, key, fragment):
    set_line, stim_line, agent_line, action = lines
    if key == "stimulus[0].agent[0].action":
        set_line = f'library = "{odd_files / "lib" / "gaits.toml"}"'
    text = SET.replace('library = "{lib}"\n', "" if set_line.startswith("library") else f'library = "{LIBRARY}"\n')
    p = odd_files / "set.toml"
    p.write_text(text.replace("SETX", set_line).replace("STIMX", stim_line).replace("AGENTX", agent_line)
                 .replace("ACTION", action), encoding="utf-8")
    out = odd_files / "out"
    line = assert_one_error(run("stimuli", "render", p, "-o", out, *NOT_BOTH), f"key '{key}'", fragment)
    assert str(p.name) in line and not out.exists()


@pytest.mark.parametrize("content, key, fragment", [
    (b"glTF\x02\x00\x00\x00\x0c\x00\x00\x00", "stimulus[0].agent[0].bvh", "not a BVH file"),
    (b"HIERARCHY\nROOT Hips\n", "set.rig", "not a binary glTF file")])
def test_one_file_named_as_a_rig_and_a_bvh_is_checked_as_each(tmp_path, content, key, fragment):
    """The content cache is per kind: a file that passed as a BVH is no glTF for the set's rig,
    nor one that passed as the rig a BVH."""
    (tmp_path / "model.glb").write_bytes(content)
    text = SET.replace("{lib}", str(LIBRARY)).replace("SETX", 'rig = "model.glb"').replace("STIMX", "")
    p = tmp_path / "set.toml"
    p.write_text(text.replace("AGENTX", 'bvh = "model.glb"').replace("ACTION", "walk"), encoding="utf-8")
    line = assert_one_error(run("stimuli", "render", p, "-o", tmp_path / "out", *NOT_BOTH), f"key '{key}'", fragment)
    assert "model.glb" in line


def test_a_bvh_named_by_many_keys_is_read_once(tmp_path, monkeypatch):
    from fva_blender.io import sniff

    (tmp_path / "walk.bvh").write_bytes(b"HIERARCHY\nROOT Hips\n")
    (tmp_path / "not.bvh").write_bytes(b"PNG")
    reads = []
    read_head = sniff.read_head
    monkeypatch.setattr(sniff, "read_head", lambda p, *a, **k: reads.append(p) or read_head(p, *a, **k))
    cache: dict = {}
    for i in range(3):
        assert sniff.bvh_file("walk.bvh", f"key 'a[{i}].bvh'", base=tmp_path, error=SceneError, cache=cache) == \
            (tmp_path / "walk.bvh").resolve()
    for i in range(2):
        with pytest.raises(SceneError, match=rf"key 'b\[{i}\].bvh': .*not.bvh: not a BVH file"):
            sniff.bvh_file("not.bvh", f"key 'b[{i}].bvh'", base=tmp_path, error=SceneError, cache=cache)
    assert len(reads) == 2


LIMIT_CASES = [
    (("resolution = [1e300, 480]", "", ""), "set.resolution", "two even whole numbers in 16..8192"),
    (("resolution = [640.5, 480]", "", ""), "set.resolution", "two even whole numbers"),
    (("seed = -1", "", ""), "set.seed", "a whole number in 0..2147483647"),
    (("", "seed = 4294967296", ""), "stimulus[0].seed", "a whole number in 0..2147483647"),
    (("", "", "repeats = 9223372036854775807"), "stimulus[0].agent[0].repeats", "in 1..100"),
    (("", "", "start_s = 4.0"), "stimulus[0].agent[0].start_s", "not within the stimulus's duration_s = 4 s"),
    (("", "", "look_at_m = [1e300, 0, 0]"), "stimulus[0].agent[0].look_at_m", "magnitude at most 10000"),
    (("", 'group = "a\\nb"', ""), "stimulus[0].group", "a printable name"),
    (("", 'description = "' + "d" * 3000 + '"', ""), "stimulus[0].description", "at most 2000"),
]


@pytest.mark.parametrize("lines, key, fragment", LIMIT_CASES, ids=[c[1] for c in LIMIT_CASES])
def test_set_limits_are_named(tmp_path, lines, key, fragment):
    p = write_set(tmp_path, *lines)
    with pytest.raises(SceneError) as exc:
        load_set(p)
    assert str(exc.value).startswith(f"{p}: key '{key}'") and fragment in str(exc.value), str(exc.value)


def test_duration_option_shorter_than_a_start_is_named(tmp_path):
    p = write_set(tmp_path, agent_line="start_s = 2.0")
    assert_one_error(run("stimuli", "render", p, "-o", tmp_path / "out", "--duration", "1.5", *NOT_BOTH),
                     "key 'stimulus[0].agent[0].start_s': 2 s is not within --duration 1.5 s")


def test_ids_never_leave_the_output_folder(tmp_path):
    for bad in ("../../escape", "a/b", ".hidden", "solo\n", "x" * 101, "ｓｏｌｏ"):
        p = write_set(tmp_path)
        p.write_text(p.read_text().replace('id = "solo"', f"id = {json.dumps(bad)}", 1))
        with pytest.raises(SceneError, match=r"key 'stimulus\[0\]\.id'"):
            load_set(p)


def test_a_valid_set_with_own_files_reads(tmp_path):
    """The checks accept what they should: a relative BVH, a character TOML and a GLB of the fixtures."""
    shutil.copy(REPO / "mocap" / "brisk.bvh", tmp_path / "walk.bvh")
    p = write_set(tmp_path, f'rig = "{REPO / "rigs" / "model_b.toml"}"', 'rig = "default-b"',
                  'bvh = "walk.bvh"\n  start_s = 3.5', action="walk")
    s = load_set(p)
    assert s.rig == str(REPO / "rigs" / "model_b.toml") and s.stimuli[0].rig == "default-b"
    assert s.stimuli[0].agents[0].bvh == str(tmp_path / "walk.bvh")
    xbot = REPO.parent / "shared" / "fixtures" / "rigs" / "Xbot.glb"
    if xbot.is_file():
        assert load_set(write_set(tmp_path, f'rig = "{xbot}"')).rig == str(xbot.resolve())   # ../shared may be a link


SCENARIO_LIMITS = [
    ("jitter_m_s = 0.01", "jitter_m_s = 2.0", "simulation.jitter_m_s"),
    ("max_time_s = 20.0", "max_time_s = 1e9", "simulation.max_time_s"),
    ("fps = 10.0", "fps = 1e6", "simulation.fps"),
    ("radius_m = 0.35", "radius_m = 1e300", "participant.radius_m"),
    ("start = [0.0, 0.0]", "start = [1e300, 0.0]", "agents[0].start"),
    ("speed_m_s = 0.9", "speed_m_s = 1e300", "people[0].speed_m_s"),
    ("command_at_s = 1.0", "command_at_s = 1e300", "script.tasks[0].command_at_s"),
    ("seed = 3", "seed = -1", "simulation.seed"),
]


@pytest.mark.parametrize("old, new, key", SCENARIO_LIMITS, ids=[k for _, _, k in SCENARIO_LIMITS])
def test_scenario_limits_are_named(tmp_path, old, new, key):
    text = (TEST_DATA / "scenario_small.toml").read_text()
    assert old in text
    p = tmp_path / "s.toml"
    p.write_text(text.replace(old, new, 1))
    assert_one_error(run("scenario", "simulate", p, "--json"), f"{p}: key '{key}'")


def test_the_step_record_grows_instead_of_being_allocated_up_front():
    from fva_blender.sim.simulate import Record

    r = Record.empty(1, 2, 3)
    r.xy[0, :, 0], r.people_xy[1, :, 1], r.t_s[:] = [1, 2, 3], [4, 5, 6], [0.0, 0.1, 0.2]
    g = r.grown(8)
    assert g.xy.shape == (1, 8, 2) and g.people_xy.shape == (2, 8, 2) and g.t_s.shape == (8,)
    assert g.xy[0, :3, 0].tolist() == [1, 2, 3] and g.people_xy[1, :3, 1].tolist() == [4, 5, 6]
    assert g.t_s[:3].tolist() == [0.0, 0.1, 0.2]


def test_a_run_longer_than_the_first_chunk_records_every_step(monkeypatch):
    """The record starts small and doubles (here from 16 steps): the same record as one allocated
    for the whole run up front, which is what the old code did."""
    from fva_blender.friendliness.library import load_library
    from fva_blender.sim import simulate as sim_module
    from fva_blender.sim.cues import state_cues
    from fva_blender.sim.load import load_scenario

    sc = load_scenario(TEST_DATA / "scenario_small.toml")
    cues = state_cues(sc, sc.variants[0], load_library(LIBRARY), speed_of=lambda p: 1.2)
    whole = sim_module.simulate(sc, cues)
    monkeypatch.setattr(sim_module, "RECORD_CHUNK", 16)
    grown = sim_module.simulate(sc, cues)
    assert grown.steps == whole.steps > 4 * 16 and len(grown.record.t_s) == grown.steps
    for k, v in whole.record.__dict__.items():
        assert np.array_equal(getattr(grown.record, k), v), k


# ---------------------------------------------------------------- responses and ratings: one rule

HEADER = "participant,model,condition,measure,value\n"


@pytest.mark.parametrize("value", ["\u0664", "\uff14", "1_0", "nan", "inf", "4,5", "0x4", "\u00b2"])
def test_response_values_are_ascii_numbers(value):
    with pytest.raises(StudyError, match=r"r.csv:3: column 'value': .* is not a number"):
        parse_responses(HEADER + f"a,M,A,m,3\na,M,B,m,\"{value}\"\n", "r.csv")


def test_response_values_that_are_numbers_read():
    r = parse_responses(HEADER + "a,M,A,m, 3.5 \na,M,B,m,+4\nb,M,A,m,4.\nb,M,B,m,.5e1\n")
    assert r.value.tolist() == [3.5, 4.0, 4.0, 5.0]


def test_line_ends_read_alike_in_every_csv_reader(tmp_path):
    lf = (TEST_DATA / "responses_small.csv").read_text()
    for name, ends in (("cr", "\r"), ("crlf", "\r\n")):
        p = tmp_path / f"{name}.csv"
        p.write_bytes(lf.replace("\n", ends).encode())
        a, b = read_responses(p), read_responses(TEST_DATA / "responses_small.csv")
        assert a.names == b.names and np.array_equal(a.value, b.value)
    ratings = (TEST_DATA / "ratings_tiny.csv").read_text()
    assert [r.items.tolist() for r in parse_ratings(ratings.replace("\n", "\r")).responses] == \
        [r.items.tolist() for r in parse_ratings(ratings).responses]
    bad = tmp_path / "bad.csv"
    bad.write_bytes(lf.replace("\n", "\r").replace("4.286", "x", 1).encode())
    with pytest.raises(StudyError, match=r"bad.csv:2: column 'value': 'x'"):
        read_responses(bad)


def test_row_keys_do_not_wrap():
    """Four columns of 65,536 names each: packed into one int64 they would wrap to equal keys."""
    n = 65536
    rows = [f"p{i},m{i},c{i},e{i},4" for i in range(n)] + [f"p{n},m0,c0,e0,5"]
    r = parse_responses(HEADER + "\n".join(rows))
    assert len(r) == n + 1
    with pytest.raises(StudyError, match=r":65539: duplicate response: participant 'p65536'"):
        parse_responses(HEADER + "\n".join(rows + [f"p{n},m0,c0,e0,6"]))


def test_analysis_names_the_file_when_one_condition(tmp_path):
    p = tmp_path / "one.csv"
    p.write_text(HEADER + "a,M,A,m,3\n")
    assert_one_error(run("study", "analyze", p), f"{p}: column 'condition': need two different conditions")


def test_analysis_of_many_measures_matches_one_at_a_time():
    """All measures at once (the linear-time path) equal each measure analysed on its own file."""
    rng = np.random.default_rng(5)
    rows = []
    for m in range(8):
        conds = [f"c{j}" for j in rng.choice(5, size=rng.integers(2, 5), replace=False)]
        for p in range(rng.integers(2, 9)):
            for model in ("J", "R"):
                rows += [f"p{p},{model},{c},m{m},{rng.integers(1, 8)}" for c in conds if rng.random() < 0.85]
    together = {x.measure: x for x in analyze(parse_responses(HEADER + "\n".join(rows)))}
    compared = 0
    for m in range(8):
        alone = parse_responses(HEADER + "\n".join(r for r in rows if r.split(",")[3] == f"m{m}"))
        if len(alone.names["condition"]) < 2:
            continue
        (one,) = analyze(alone)
        t = together[f"m{m}"]
        assert (one.mean, one.sd, one.n) == (t.mean, t.sd, t.n)
        assert (one.n_blocks, one.blocks_dropped) == (t.n_blocks, t.blocks_dropped)
        assert (one.chi2 is None) == (t.chi2 is None)
        if one.chi2 is not None:
            assert one.chi2 == pytest.approx(t.chi2, rel=1e-12, abs=1e-12) or (np.isnan(one.chi2) and np.isnan(t.chi2))
            assert one.p_value == pytest.approx(t.p_value, rel=1e-12, abs=1e-12) or np.isnan(one.p_value)
        compared += 1
    assert compared >= 6


def test_pids_file_that_is_not_utf8_is_one_error(tmp_path):
    from study_helpers import tiny_set

    manifest = tiny_set(tmp_path / "set", n_single=2, pair=False)
    pids = tmp_path / "pids.txt"
    pids.write_bytes(b"p1\n\xff\xfe\n")
    assert_one_error(run("study", "assign", manifest, "--per-participant", "1", "--min-responses", "1",
                         "--pids", pids, "-o", tmp_path / "a.json"), f"{pids}:2: not UTF-8")
    assert not (tmp_path / "a.json").exists()
