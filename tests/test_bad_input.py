"""Issue 8 acceptance: every bad-input class through the CLI gives one `error:` line and exit 2.

The corpus under tests/data/bad/ is built from the project's own files by make_corpus.py (checked
below). For each case: exit status 2, exactly one stderr line, starting with `error:`, naming the
file and the line or key; no traceback; the input byte-identical afterwards (sha256); no file left
in the output folder. Well-formed oddities (a 1100-joint deep hierarchy, old-Mac CR line ends)
must read correctly instead.
"""
from __future__ import annotations

import hashlib
import importlib.util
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
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget import maps

from conftest import REPO, TEST_DATA

BAD = TEST_DATA / "bad"
WALK = REPO / "mocap" / "default_walk.bvh"


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], prog_name="fva")


def assert_one_error(res, *fragments: str) -> str:
    """Exit 2, stderr = one `error:` line holding every fragment, no traceback; returns the line."""
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.output and "Warning" not in res.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert lines[0].isprintable() and len(lines[0]) <= 600
    return lines[0]


@pytest.fixture
def out_dir(tmp_path) -> Path:
    d = tmp_path / "out"
    d.mkdir()
    return d


@pytest.fixture
def gaits(tmp_path) -> Path:
    """A gait folder for `model fit` (fit needs the names of the rated gaits' files)."""
    d = tmp_path / "gaits"
    d.mkdir()
    for stem in ("walk_a", "walk_b"):
        shutil.copy(TEST_DATA / "tiny3.bvh", d / f"{stem}.bvh")
    return d


def test_corpus_is_built_from_the_projects_own_files():
    spec = importlib.util.spec_from_file_location("make_corpus", BAD / "make_corpus.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    built = module.cases()
    on_disk = {p.name for p in BAD.iterdir() if p.suffix in (".bvh", ".toml", ".csv")}
    assert on_disk == set(built)
    for name, data in built.items():
        assert (BAD / name).read_bytes() == data, f"{name}: rerun tests/data/bad/make_corpus.py"


# ---------------------------------------------------------------- BVH reader

BVH_CASES = {
    "bvh_channels_superscript_two.bvh": (9, "CHANNELS count of LHipJoint", "'²'"),
    "bvh_channels_5000_digits.bvh": (9, "CHANNELS count of LHipJoint", "5000 digits"),
    "bvh_frames_superscript_two.bvh": (186, "'Frames:'", "'²'"),
    "bvh_frames_5000_digits.bvh": (186, "'Frames:'", "5000 digits"),
    "bvh_offsets_times_1e200.bvh": (12, "OFFSET of LeftUpLeg x", "at most 1e+09"),
    "bvh_no_frame_rows.bvh": (189, "ends after 0 frames", "declared 6"),
}


@pytest.mark.parametrize("name", sorted(BVH_CASES))
@pytest.mark.parametrize("command", ["info", "retarget"])
def test_bad_bvh(name, command, out_dir):
    src = BAD / name
    before = sha(src)
    line, *fragments = BVH_CASES[name]
    args = ["mocap", "info", src] if command == "info" else ["mocap", "retarget", src, "-o", out_dir / "o.bvh"]
    assert_one_error(run(*args), f"{src}:{line}: ", *fragments)
    assert sha(src) == before and list(out_dir.iterdir()) == []


def test_bvh_whose_segments_have_no_length_names_the_file(out_dir):
    src = BAD / "bvh_zero_offsets.bvh"
    assert_one_error(run("mocap", "retarget", src, "-o", out_dir / "o.bvh"), f"{src}: ", "segment 'hips'")
    assert list(out_dir.iterdir()) == []


def test_deep_hierarchy_reads(out_dir):
    res = run("mocap", "info", "--json", BAD / "bvh_nested_1100_joints.bvh")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)[0]["joints"] == 3 + 1100
    motion = read_bvh(BAD / "bvh_nested_1100_joints.bvh")
    pos, _ = motion.fk()
    chain = [motion.skeleton.index(f"d{i}") for i in range(1100)]
    assert motion.skeleton.parents[chain[1:]].tolist() == chain[:-1]
    steps = np.diff(pos[:, chain], axis=1)            # channel-less links: one rigid straight chain
    assert np.isfinite(pos).all() and np.allclose(np.linalg.norm(steps, axis=-1), 1.0)
    assert np.allclose(steps, steps[:, :1])


def test_cr_line_endings_read_like_lf(out_dir):
    cr = read_bvh(BAD / "bvh_cr_line_endings.bvh")
    lf_path = out_dir.parent / "lf.bvh"
    lf_path.write_bytes((BAD / "bvh_cr_line_endings.bvh").read_bytes().replace(b"\r", b"\n"))
    lf = read_bvh(lf_path)
    assert cr.n_frames == lf.n_frames == 6 and np.array_equal(cr.rotations, lf.rotations)
    res = run("mocap", "retarget", BAD / "bvh_cr_line_endings.bvh", "-o", out_dir / "o.bvh")
    assert res.exit_code == 0 and res.stderr == "", res.output


def test_empty_motion_block_prints_no_numpy_warning(capfd):
    with pytest.raises(Exception):
        read_bvh(BAD / "bvh_no_frame_rows.bvh")
    assert capfd.readouterr().err == ""


# ---------------------------------------------------------------- rig TOML and name maps

RIG_CASES = {
    "rig_non_utf8_byte.toml": (":10: ", "not UTF-8"),
    "rig_int_5000_digits.toml": (":12: ", "64-bit integer"),
    "rig_map_self.toml": (": ", "[rig] map", "circle"),
    "rig_map_number.toml": (": ", "[rig] map", "found a number 5"),
    "rig_map_long_name.toml": (": ", "[rig] map", "no rig definition"),
    "rig_rig_array_of_tables.toml": (": ", "[rig]", "array of tables"),
    "rig_tips_array_of_tables.toml": (": ", "[tips]", "array of tables"),
    "rig_joint_value_number.toml": (": ", "[joints] left_forearm", "expected a string"),
    "rig_joint_value_table.toml": (": ", "[joints] right_forearm", "found a table"),
    "rig_tip_value_array.toml": (": ", "[tips] right_toe", "found an array"),
    "rig_bone_head_datetime.toml": (": ", "#1 (mixamorig:Hips) head", "date/time"),
    "rig_bone_tail_equals_head.toml": (": ", "#1 (mixamorig:Hips)", "head and tail coincide"),
    "rig_bone_coordinates_1e300.toml": (": ", "#1 (mixamorig:Hips) head[2]", "1.04e+300"),
}


@pytest.mark.parametrize("name", sorted(RIG_CASES))
def test_bad_rig_toml(name, tmp_path, out_dir):
    rig = tmp_path / name              # a copy: `map = "rig_map_self.toml"` is relative to the file
    shutil.copy(BAD / name, rig)
    before = sha(rig)
    where, *fragments = RIG_CASES[name]
    assert_one_error(run("mocap", "retarget", WALK, "--rig", rig, "-o", out_dir / "o.bvh"), f"{rig}{where}",
                     *fragments)
    assert sha(rig) == before and list(out_dir.iterdir()) == []


def test_rig_name_300_characters(out_dir):
    assert_one_error(run("mocap", "retarget", WALK, "--rig", "x" * 300, "-o", out_dir / "o.bvh"),
                     "no rig definition", "a rig name is up to 100")


@pytest.fixture
def rigs_with_broken_map(tmp_path, monkeypatch) -> Path:
    """rigs/ as it is, plus the corpus's broken map and an undecodable one."""
    d = tmp_path / "rigs"
    d.mkdir()
    for p in maps.RIGS_DIR.glob("*.toml"):
        shutil.copy(p, d)
    shutil.copy(BAD / "map_unit_scale_string.toml", d / "broken_map.toml")
    shutil.copy(BAD / "rig_non_utf8_byte.toml", d / "broken_bytes.toml")
    monkeypatch.setattr(maps, "RIGS_DIR", d)
    monkeypatch.setattr(maps, "_SKIPPED", {})
    return d


def test_broken_map_is_reported_and_skipped(rigs_with_broken_map, out_dir):
    res = run("mocap", "info", WALK)
    assert res.exit_code == 0 and "convention  cmu_mb" in res.stdout, res.output
    warnings = res.stderr.splitlines()
    assert len(warnings) == 2 and all(w.startswith("warning: skipped a broken rig map: ") for w in warnings)
    assert any(f"{rigs_with_broken_map / 'broken_map.toml'}: [rig] unit_scale_m" in w for w in warnings)
    assert any(f"{rigs_with_broken_map / 'broken_bytes.toml'}:10: not UTF-8" in w for w in warnings)
    res = run("mocap", "retarget", WALK, "-o", out_dir / "o.bvh")
    assert res.exit_code == 0 and (out_dir / "o.bvh").is_file()


# ---------------------------------------------------------------- gait library

LIBRARY_CASES = {
    "library_non_utf8_byte.toml": (":14: ", "not UTF-8"),
    "library_int_5000_digits.toml": (":9: ", "64-bit integer"),
    "library_provenance_nan.toml": (": ", "'gaits.bouncy.provenance.extra'", "found a number nan"),
    "library_provenance_datetime.toml": (": ", "'gaits.bouncy.provenance.when'", "date/time"),
    "library_provenance_array_of_tables.toml": (": ", "'gaits.bouncy.provenance.runs[0]'", "found a table"),
}


@pytest.mark.parametrize("name", sorted(LIBRARY_CASES))
def test_bad_gait_library(name, tmp_path, gaits):
    lib = tmp_path / name
    shutil.copy(BAD / name, lib)
    before = sha(lib)
    where, *fragments = LIBRARY_CASES[name]
    assert_one_error(run("model", "pick", "0.5", "--library", lib), f"{lib}{where}", *fragments)
    # `fit` reads the library it is about to rewrite: the error comes first, the file stays as it was
    assert_one_error(run("model", "fit", TEST_DATA / "ratings_tiny.csv", "--gaits", gaits, "-o", lib),
                     f"{lib}{where}", *fragments)
    assert sha(lib) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "gaits"])


# ---------------------------------------------------------------- ratings CSV

RATINGS_CASES = {
    "ratings_utf16.csv": (1, "NUL bytes (UTF-16 text?)"),
    "ratings_utf16le_no_bom.csv": (1, "NUL bytes (UTF-16 text?)"),
    "ratings_arabic_indic_digit.csv": (4, "column 'rating'", "is not an integer"),
    "ratings_10kb_cell.csv": (2, "incomplete response", " ... "),
}


@pytest.mark.parametrize("name", sorted(RATINGS_CASES))
def test_bad_ratings(name, gaits, out_dir):
    src = BAD / name
    before = sha(src)
    line, *fragments = RATINGS_CASES[name]
    assert_one_error(run("model", "fit", src, "--gaits", gaits, "-o", out_dir / "gaits.toml"),
                     f"{src}:{line}: ", *fragments)
    assert sha(src) == before and list(out_dir.iterdir()) == []


# ---------------------------------------------------------------- command line


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan", "1e999", "1_0"])
@pytest.mark.parametrize("command", [["mocap", "retarget", WALK], ["render", "gait", WALK],
                                     ["export", WALK], ["render", "gesture", "wave"]])
def test_bad_fps(command, value, out_dir):
    ext = {"mocap": "bvh", "export": "glb"}.get(command[0], "mp4")
    res = run(*command, "--fps", value, "-o", out_dir / f"o.{ext}")
    assert_one_error(res, "Invalid value for '--fps'", "frames per second")
    assert list(out_dir.iterdir()) == []


@pytest.mark.parametrize("value", ["9" * 5000 + "x2", "\u0663\u0663x64", "640x480x2", "-640x480"])
def test_bad_resolution(value, out_dir):
    assert_one_error(run("render", "gait", WALK, "--resolution", value, "-o", out_dir / "o.mp4"),
                     "--resolution must look like 640x480")
    assert list(out_dir.iterdir()) == []


def test_output_that_is_the_input_is_refused(tmp_path):
    src = tmp_path / "walk.bvh"
    shutil.copy(BAD / "bvh_cr_line_endings.bvh", src)
    before = sha(src)
    os.link(src, tmp_path / "link.bvh")
    (tmp_path / "sub").mkdir()
    for out in (src, tmp_path / "link.bvh", tmp_path / "sub" / ".." / "walk.bvh"):
        assert_one_error(run("mocap", "retarget", src, "-o", out), "refusing to overwrite an input")
    assert sha(src) == before and sorted(p.name for p in tmp_path.iterdir()) == ["link.bvh", "sub", "walk.bvh"]


def test_the_rig_file_a_name_reads_is_an_input_too(tmp_path, monkeypatch):
    rigs = tmp_path / "rigs"
    shutil.copytree(maps.RIGS_DIR, rigs)
    monkeypatch.setattr(maps, "RIGS_DIR", rigs)
    before = sha(rigs / "mixamo.toml")
    assert_one_error(run("mocap", "retarget", WALK, "--rig", "mixamo", "-o", rigs / "mixamo.toml"),
                     "refusing to overwrite an input")
    assert_one_error(run("render", "gait", WALK, "--rig", "default", "--blend", rigs / "model_a.toml",
                         "-o", tmp_path / "o.mp4"), "refusing to overwrite an input")
    assert sha(rigs / "mixamo.toml") == before


def test_render_and_export_refuse_an_input_as_output(tmp_path):
    src = tmp_path / "walk.bvh"
    shutil.copy(BAD / "bvh_cr_line_endings.bvh", src)
    os.link(src, tmp_path / "walk.mp4")
    os.link(src, tmp_path / "walk.glb")
    assert_one_error(run("render", "gait", src, "-o", tmp_path / "walk.mp4"), "refusing to overwrite an input")
    assert_one_error(run("export", src, "-o", tmp_path / "walk.glb"), "refusing to overwrite an input")
    for gesture in (["wave"], ["gaze"]):
        assert_one_error(run("render", "gesture", *gesture, "--gait", src, "-o", tmp_path / "walk.mp4"),
                         "refusing to overwrite an input")
    lib = tmp_path / "gaits.toml"
    shutil.copy(REPO / "mocap" / "gaits.toml", lib)
    assert_one_error(run("model", "synth-ratings", "--library", lib, "-o", lib), "refusing to overwrite an input")


@pytest.mark.parametrize("folder", ["/proc", "/sys"])
@pytest.mark.parametrize("command", [["mocap", "retarget", WALK, "-o", "walk_mixamo.bvh"],
                                     ["render", "gait", WALK, "-o", "walk.mp4"], ["export", WALK, "-o", "walk.glb"],
                                     ["model", "synth-ratings", "-o", "ratings.csv"],
                                     ["mocap", "synth", "--seed", "1", "--out-dir", "."]],
                         ids=["retarget", "render", "export", "synth-ratings", "synth"])
def test_output_under_proc_or_sys(folder, command):
    """As root, os.access says these folders are writable; the check must try for real."""
    args = command[:-1] + [f"{folder}/{command[-1]}"]
    assert_one_error(run(*args), f"error: {folder}", "cannot create")


def test_click_usage_errors_are_one_line(tmp_path):
    assert_one_error(run("mocap", "info", tmp_path), "is a directory", "fva mocap info --help")
    assert_one_error(run("model", "pick", "-1"), "F must be in [0, 1]", "'-1'")
    assert_one_error(run("--no-such-option"), "No such option")
    assert_one_error(run("mocap", "retarget", WALK), "Missing option '-o'")
    bare = run("mocap")                 # no subcommand: click's help, as before, not an error line
    assert "Usage: fva mocap" in bare.output and "error:" not in bare.output


def test_the_real_process_exits_2_without_traceback(tmp_path):
    src = tmp_path / "walk.bvh"
    shutil.copy(BAD / "bvh_cr_line_endings.bvh", src)
    for args in (["mocap", "retarget", str(src), "-o", str(src)], ["mocap", "retarget", str(src), "--fps", "nan",
                                                                    "-o", str(tmp_path / "o.bvh")]):
        proc = subprocess.run([sys.executable, "-m", "fva_blender.cli", *args], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and proc.stderr.startswith("error: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.bvh"]


LONG = "x" * 300


@pytest.mark.parametrize("args", [
    ["mocap", "info", f"{LONG}.bvh"],
    ["mocap", "retarget", WALK, "-o", f"{{out}}/{LONG}.bvh"],
    ["mocap", "retarget", WALK, "--rig", f"{LONG}.toml", "-o", "{out}/o.bvh"],
    ["model", "fit", TEST_DATA / "ratings_tiny.csv", "--gaits", LONG, "-o", "{out}/g.toml"],
    ["model", "pick", "0.5", "--library", f"{LONG}.toml"],
    ["render", "gait", f"{LONG}.bvh", "-o", "{out}/o.mp4"],
    ["export", WALK, "--rig", f"{LONG}.glb", "-o", "{out}/o.glb"],
], ids=["info", "retarget-o", "retarget-rig", "fit-gaits", "pick-library", "render", "export-rig"])
def test_names_too_long_for_the_file_system(args, out_dir):
    line = assert_one_error(run(*[str(a).replace("{out}", str(out_dir)) for a in args]))
    assert "too long" in line and "xxxx ... xxxx" in line
    assert list(out_dir.iterdir()) == []


# ---------------------------------------------------------------- the reporter's reproducers, in place

REPRO = REPO.parent / "shared" / "fuzz_repro"
WELL_FORMED = {"bvh_cr_line_endings.bvh", "bvh_nested_1000_joints.bvh", "seed_02_01_mb_20frames.bvh"}


def _repro_files():
    if not REPRO.is_dir():
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"reproducers not found at {REPRO}"))]
    return [pytest.param(p, id=p.name) for p in sorted(REPRO.glob("*.*")) if p.suffix in (".bvh", ".toml")]


@pytest.mark.parametrize("path", _repro_files())
def test_issue_reproducers(path, out_dir, rigs_with_broken_map):
    """Each of ../shared/fuzz_repro: one error line and exit 2, or (well-formed) read correctly."""
    seed = REPRO / "seed_02_01_mb_20frames.bvh"
    if path.name.startswith("rig_"):
        args = ["mocap", "retarget", seed, "--rig", path, "-o", out_dir / "o.bvh"]
    elif path.name.startswith("library_"):
        args = ["model", "pick", "0.5", "--library", path]
    elif path.name.startswith("map_"):          # a name map: broken under rigs/, the rest keeps working
        shutil.copy(path, rigs_with_broken_map / path.name)
        res = run("mocap", "info", seed)
        assert res.exit_code == 0 and "convention  cmu_mb" in res.stdout
        assert f"warning: skipped a broken rig map: {rigs_with_broken_map / path.name}: [rig] unit_scale_m" \
            in res.stderr.splitlines()[-1]
        return
    else:
        args = ["mocap", "info", path]
    before = sha(path)
    res = run(*args)
    if path.name in WELL_FORMED:
        assert res.exit_code == 0 and "Traceback" not in res.output, res.output
    else:
        line = assert_one_error(res)
        # the error names the file, as given or resolved (../shared may be reached through a link)
        assert str(path) in line or str(path.resolve()) in line, (str(path), line)
    assert sha(path) == before and list(out_dir.iterdir()) == []


def test_issue_fit_inputs_still_fit(out_dir):
    if not (REPRO / "fit_inputs").is_dir():
        pytest.skip(f"reproducers not found at {REPRO}")
    res = run("model", "fit", REPRO / "fit_inputs" / "ratings_tiny.csv", "--gaits", REPRO / "fit_inputs" / "gaits",
              "-o", out_dir / "gaits.toml")
    assert res.exit_code == 0, res.output
    assert [p.name for p in out_dir.iterdir()] == ["gaits.toml"]


@pytest.mark.parametrize("command", [("stimuli", "render"), ("scenario", "simulate")])
def test_scene_files_with_huge_integers_are_one_error(command, tmp_path):
    """Stimulus sets and scenarios read through the same checked TOML loader as every other reader."""
    bad = tmp_path / "set.toml"
    bad.write_text('format = 1\n[set]\nname = "x"\nseed = ' + "9" * 5000 + "\n")
    before = sha(bad)
    extra = ("-o", str(tmp_path / "out")) if command[0] == "stimuli" else ()
    res = run(*command, bad, *extra)
    assert_one_error(res, f"{bad}:4:", "64-bit integer")
    assert sha(bad) == before and not (tmp_path / "out").exists()


def _renamed(cmu_dir, tmp_path, old: str, new: str) -> Path:
    """02_01_mb.bvh with one joint renamed (a fuzz case of issue 19: every name of the map still
    matches, but the roles no longer form a chain)."""
    text = (cmu_dir / "02_01_mb.bvh").read_text()
    assert text.count(f"JOINT {old}\n") == 1
    path = tmp_path / "renamed.bvh"
    path.write_text(text.replace(f"JOINT {old}\n", f"JOINT {new}\n"))
    return path


@pytest.mark.parametrize("old, new, why", [
    ("LeftToeBase", "Hips", "its roles do not form a chain (spine 'LowerBack' is not below hips 'Hips')"),
    ("RightHand", "Head", "lacks the required joints right_hand"),
])
def test_renamed_joints_that_break_the_chain_are_one_clear_error(old, new, why, cmu_dir, tmp_path, out_dir):
    """Was `ValueError: bottom is not an ancestor of top` from retarget/stature.py (issue 19): a name
    map matched by names, its head not below its hips. Now the map does not fit; the inference
    refuses two joints of one name; retarget says both on one line, info reports the file as unknown."""
    src = _renamed(cmu_dir, tmp_path, old, new)
    assert_one_error(run("mocap", "retarget", src, "-o", out_dir / "o.bvh"), f"{src}: ", why,
                     f"joints {new}, {new} have the same name")
    assert list(out_dir.iterdir()) == []
    info = run("mocap", "info", src, "--json")          # info still describes the file
    assert info.exit_code == 0, info.output
    row = json.loads(info.output)[0]
    assert row["convention"] == "unknown" and why in row["convention_note"]


def test_stature_of_a_head_outside_the_spine_names_the_file(cmu_dir):
    from fva_blender.errors import RigError
    from fva_blender.retarget.stature import standing_height

    m = read_bvh(cmu_dir / "02_01_mb.bvh")
    found = maps.load_map("cmu_mb").resolve(m.skeleton)
    found["hips"] = m.skeleton.index("LeftUpLeg")
    with pytest.raises(RigError, match="head joint 'Head' is not below the hips joint 'LeftUpLeg'") as exc:
        standing_height(m.skeleton, found, np.array([0.0, 1.0, 0.0]), where="walk.bvh")
    assert exc.value.path == "walk.bvh"


# Options follow the project's number rule everywhere (ASCII digits, finite, in a named range):
# click's own int/float/IntRange/FloatRange take `1_0`, Arabic-Indic digits and `nan`.
@pytest.mark.parametrize("args, fragment", [
    (["stimuli", "skeletons", "{d}", "-o", "{o}", "--seed", "-1"], "'--seed': '-1' is not a whole number in 0..2147483647"),
    (["stimuli", "skeletons", "{d}", "-o", "{o}", "--fps", "nan"], "'--fps': 'nan' is not a number > 0"),
    (["stimuli", "skeletons", "{d}", "-o", "{o}", "--duration", "nan"], "'--duration': 'nan' is not a number in [0.5, 120]"),
    (["stimuli", "skeletons", "{d}", "-o", "{o}", "--jobs", "1_0"], "'--jobs': '1_0' is not a whole number in 1..256"),
    (["stimuli", "render", "scenes/validation.toml", "-o", "{o}", "--frames", "1_0"], "'--frames': '1_0' is not a whole number"),
    (["stimuli", "render", "scenes/validation.toml", "-o", "{o}", "--chunk", "\u0661"], "'--chunk'"),
    (["scenario", "render", "scenes/ar_lab.toml", "-o", "{o}/x.mp4", "--fps", "inf"], "'--fps': 'inf' is not a number > 0"),
    (["scenario", "live", "scenes/ar_lab.toml", "--port", "99999"], "'--port': '99999' is not a whole number in 1..65535"),
    (["study", "validate", "r.csv", "--manifest", "m.json", "--tolerance", "nan"], "'--tolerance': 'nan' is not a number in [0, 1]"),
    (["mocap", "check", "{w}", "--rig", "default", "-o", "{o}", "--frames", "+5"], "'--frames': '+5' is not a whole number"),
    (["render", "group", "--agent", "action=nod", "-o", "{o}/g.mp4", "--duration", "-1"], "'--duration': -1 is not a number > 0"),
])
def test_options_follow_the_number_rule(tmp_path, out_dir, monkeypatch, args, fragment):
    monkeypatch.chdir(REPO)
    res = run(*[a.format(d=REPO / "mocap", o=out_dir, w=WALK) for a in args])
    assert_one_error(res, fragment)
    assert not any(out_dir.iterdir())


@pytest.mark.parametrize("rig, fragment", [
    ("default-c", "neither a built-in character (default, default-a, default-b, model_a, model_b)"),
    ("/etc/passwd", "nor a path to a .glb, .gltf, .fbx, .toml file"),
    ("{tmp}/missing.glb", "no such character file"),
])
def test_scenario_simulate_refuses_an_unknown_rig(tmp_path, rig, fragment):
    """Simulation reads no imported character, but a mistyped one must not silently become the
    stand-in measures (leg length of the gait's figure, 1.6 m eyes)."""
    res = run("scenario", "simulate", REPO / "scenes" / "ar_lab.toml", "--tasks", "1", "--rig",
              rig.format(tmp=tmp_path))
    assert_one_error(res, fragment)
