"""Property-based bad-input tests for the newer readers (issue 19): stimulus sets, scenarios, AR
responses and the assignment options, as tests/test_fuzz_readers.py does for the older ones.

Seeds are the project's own files (scenes/validation.toml, a set naming a BVH and a character file
of the project, tests/data/scenario_small.toml, tests/data/responses_small.csv); the mutations are
tests/mutations.py's plus, for the sets, path values that broke the reader (folders, devices,
/etc/passwd, NUL, 5000 characters, a mistyped built-in). The property, for every reader: valid,
checked data or the project's error as one printable line naming the file; never another
exception; nothing written outside the output folder; scenario JSON that a strict parser reads.
Derandomized; budgets in ``EXAMPLES`` (a few thousand in all, ~20 s).
"""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fva_blender.cli import main
from fva_blender.friendliness.library import load_library
from fva_blender.sim.cues import state_cues
from fva_blender.sim.load import load_scenario
from fva_blender.sim.simulate import simulate
from fva_blender.sim.timeline import build_timeline, to_json
from fva_blender.stimuli.expand import expand_set
from fva_blender.stimuli.run import file_names, record_path, staging_dir
from fva_blender.stimuli.scenes import MAX_RESOLUTION, MAX_SEED, load_set
from fva_blender.study.analysis import analyze
from fva_blender.study.responses import read_responses

from conftest import REPO, TEST_DATA
from mutations import apply, edits
from test_fuzz_readers import _fresh, attempt     # one clean error line naming the file; a folder per example
from study_helpers import tiny_set

EXAMPLES = {"set": 500, "scenario": 400, "responses": 1200, "assign": 600}


def fuzz_settings(name: str):
    return settings(derandomize=True, max_examples=EXAMPLES[name], deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


def strict_json(text: str):
    """``json.loads`` that refuses NaN, Infinity and -Infinity (Python's own parser accepts them)."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz_study")
    (d / "a_folder.glb").mkdir()
    os.symlink("/dev/zero", d / "zero.bvh")
    return d


# ---------------------------------------------------------------- stimulus sets

LIBRARY = REPO / "mocap" / "gaits.toml"
VALIDATION = (REPO / "scenes" / "validation.toml").read_bytes().replace(
    b'library = "../mocap/gaits.toml"', b'library = "' + str(LIBRARY).encode() + b'"')
OWN_FILES = f'''format = 1
[set]
name = "own"
library = "{LIBRARY}"
seed = 7
rig = "{REPO / 'rigs' / 'model_b.toml'}"
resolution = [320, 240]
[[stimulus]]
id = "walk.own"
duration_s = 3.0
seed = 12
rig = "default-b"
  [[stimulus.agent]]
  rating_id = "walker"
  action = "walk"
  f_pred = 0.4
  bvh = "{REPO / 'mocap' / 'brisk.bvh'}"
  [[stimulus.agent]]
  rating_id = "waver"
  action = "wave"
  f_pred = [0.67, 1.0]
  repeats = 3
  start_s = 1.0
  look_at_m = [0.0, -1.0, 0.0]
'''.encode()
SET_SEEDS = (VALIDATION, OWN_FILES)
# Values a path key was fuzzed with (issue 19): a folder, a device, a text file, a mistyped
# built-in, NUL, a name too long for the file system, an escape from the output folder.
PATH_VALUES = (b'"."', b'"a_folder.glb"', b'"zero.bvh"', b'"/etc/passwd"', b'"/etc/passwd.glb"', b'"default-c"',
               b'"Default"', b'"x\\u0000.bvh"', b'"' + b"r" * 5000 + b'.glb"', b'"' + b"r" * 300 + b'.bvh"',
               b'"../../escape"', b'"solo\\n"', b'"a/b"', b'".hidden"', b'"/dev/null"', b'""')


@st.composite
def set_edits(draw):
    """tests/mutations.py's edits, or a quoted string of the set replaced by a bad path value."""
    if draw(st.booleans()):
        return ("path", draw(st.integers(0, 2 ** 16)), draw(st.sampled_from(PATH_VALUES)))
    return ("bytes", 0, draw(edits()))


def _apply_set_edit(data: bytes, edit) -> bytes:
    kind, pos, payload = edit
    if kind == "bytes":
        return apply(data, payload)
    strings = list(re.finditer(rb'"[^"\n]*"', data))
    m = strings[pos % len(strings)]
    return data[:m.start()] + payload + data[m.end():]


def _inside(folder: Path, p: Path) -> bool:
    return os.path.commonpath([folder.resolve(), Path(p).resolve()]) == str(folder.resolve())


def _load_and_expand(path: Path, out: Path):
    return expand_set(load_set(path), out)


@fuzz_settings("set")
@given(seed=st.sampled_from(SET_SEEDS), edit=set_edits())
def test_stimulus_set(work, seed, edit):
    """`fva stimuli render SET`: load_set + expand_set (the model's decisions, input hashes)."""
    folder = _fresh(work, "set")
    for name in ("a_folder.glb", "zero.bvh"):           # relative path values resolve next to the set
        os.symlink(work / name, folder / name)
    path = folder / "set.toml"
    path.write_bytes(_apply_set_edit(seed, edit))
    out = folder / "out"
    jobs = attempt(_load_and_expand, path, out)
    assert not out.exists()                             # loading writes nothing
    if jobs is None:
        return
    for job in jobs:
        assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", job.id)
        outputs = [out / n for n in file_names(job.id).values()] + [record_path(out, job.id),
                                                                   staging_dir(out, job.id)]
        assert all(_inside(out, p) for p in outputs), job.id
        w, h = job.render.resolution
        assert 16 <= w <= MAX_RESOLUTION and 16 <= h <= MAX_RESOLUTION and 0 <= job.seed <= MAX_SEED
        for entry in job.inputs.values():
            assert Path(entry["path"]).is_file() and len(entry["sha256"]) == 64
        for a in job.agents:
            assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", a.rating_id)
            d = job.render.duration_s
            assert d is None or a.spec.start_s < d
            assert a.spec.rig in ("default", "default-b") or Path(a.spec.rig).is_file()


# ---------------------------------------------------------------- scenarios

SCENARIO_SEED = (TEST_DATA / "scenario_small.toml").read_bytes()
SIM_STEPS = 12                       # the reader is under test, not the walk: a few steps suffice


@pytest.fixture(scope="module")
def library():
    return load_library(LIBRARY)


def _simulate_json(path: Path, library) -> dict:
    sc = load_scenario(path)
    variant = sc.variants[0]
    cues = state_cues(sc, variant, library, speed_of=lambda p: 1.2)
    result = simulate(sc, cues, max_steps=SIM_STEPS)
    return strict_json(to_json(build_timeline(sc, variant, cues, result)))


@fuzz_settings("scenario")
@given(mutation=edits())
def test_scenario(work, library, mutation):
    """`fva scenario simulate --json`: load + validate + simulate + timeline JSON, strictly parsed."""
    path = _fresh(work, "sc") / "scenario.toml"
    path.write_bytes(apply(SCENARIO_SEED, mutation))
    doc = attempt(_simulate_json, path, library)
    if doc is None:
        return
    s = doc["summary"]
    for key, why in (("static", "obstacles"), ("people", "keep clear of")):
        value = s["min_clearance_m"][key]
        assert (value is None) == any(f"min_clearance_m.{key} is null" in n and why in n for n in s["notes"])
    assert 1 <= s["steps"] <= SIM_STEPS
    for agent in doc["agents"]:
        assert all(math.isfinite(c) for step in agent["steps"] for c in step["position"])


# ---------------------------------------------------------------- AR responses

RESPONSES_SEED = (TEST_DATA / "responses_small.csv").read_bytes()
_ASCII_NUMBER = re.compile(r"\s*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\s*", re.ASCII)


def _read_and_analyze(path: Path):
    r = read_responses(path)
    return r, analyze(r)


@fuzz_settings("responses")
@given(mutation=edits())
def test_responses(work, mutation):
    """`fva study analyze`: read_responses + analyze; every value read by the ASCII number rule."""
    path = _fresh(work, "resp") / "responses.csv"
    text = apply(RESPONSES_SEED, mutation)
    path.write_bytes(text)
    got = attempt(_read_and_analyze, path)
    if got is None:
        return
    r, results = got
    assert len(results) == len(r.names["measure"]) and all(1.0 <= v <= 7.0 for v in r.value.tolist())
    import csv
    import io

    from fva_blender.io.checks import universal_newlines

    rows = list(csv.reader(io.StringIO(universal_newlines(text.decode("utf-8-sig")))))
    col = [h.strip().lower() for h in rows[0]].index("value")
    cells = [row[col] for row in rows[1:] if len(row) > col and any(c.strip() for c in row)]
    assert all(_ASCII_NUMBER.fullmatch(c) for c in cells), cells    # no '١', '１', '1_0', 'nan' was read
    for m in results:
        d = m.to_dict()
        strict_json(json.dumps(d))
        assert d["chi2"] is None or d["chi2"] >= 0.0
        assert d["p_value"] is None or 0.0 <= d["p_value"] <= 1.0


# ---------------------------------------------------------------- assignment options

OPTION_TEXT = ("-1", "-5", "-20", "0", "1", "2", "3", "10", "1_0", "\u0661", "\uff11", "+3", " 4", "1e3", "0x10", "",
               "nan", "2147483648", "9" * 30, "1000000", "9223372036854775808")


def option_value():
    return st.one_of(st.integers(-3, 14).map(str), st.integers(-2 ** 70, 2 ** 70).map(str),
                     st.sampled_from(OPTION_TEXT))


@pytest.fixture(scope="module")
def manifest(tmp_path_factory) -> Path:
    """10 videos (9 singles and a pair), so the default --per-participant 10 fits."""
    return tiny_set(tmp_path_factory.mktemp("assign_set"), n_single=9)


@fuzz_settings("assign")
@given(opts=st.fixed_dictionaries({}, optional={o: option_value() for o in (
    "--per-participant", "--min-responses", "--participants", "--spare", "--seed")}))
def test_assignment_options(work, manifest, opts):
    """`fva study assign`: any option values give an assignment that meets them, or one error line."""
    out = _fresh(work, "assign") / "a.json"
    args = ["study", "assign", str(manifest), "-o", str(out)] + [x for kv in opts.items() for x in kv]
    res = CliRunner().invoke(main, args)
    if res.exit_code == 2:
        lines = res.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and lines[0].isprintable(), res.stderr
        assert not out.exists()
        event("assign: error")
        return
    assert res.exit_code == 0, (res.output, res.exception)
    event("assign: valid")
    doc = strict_json(out.read_text())
    k, m = int(opts.get("--per-participant", "10").strip()), int(opts.get("--min-responses", "10").strip())
    named = doc["slots"][:doc["named"]]
    assert all(len({t["group"] for t in s["trials"]}) == len(s["trials"]) == k for s in doc["slots"])
    counts: dict[str, int] = {}
    for s in named:
        for t in s["trials"]:
            counts[t["group"]] = counts.get(t["group"], 0) + 1
    assert min(counts.values()) >= m and max(counts.values()) - min(counts.values()) <= 1
    if "--spare" in opts:
        assert len(doc["slots"]) - doc["named"] == int(opts["--spare"].strip())
