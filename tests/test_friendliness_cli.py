"""``fva model fit`` -> ``fva model pick`` round trip and error paths, through click's runner."""
from __future__ import annotations

import json
import shutil
import tomllib

import pytest
from click.testing import CliRunner

from conftest import TEST_DATA
from fva_blender.cli import main
from fva_blender.friendliness.library import GaitEntry, GaitLibrary, load_library, write_library

TINY_CSV = TEST_DATA / "ratings_tiny.csv"


@pytest.fixture
def gaits(tmp_path):
    """A folder with real (tiny) BVH files named after the fixture's stimuli, plus one unrated."""
    d = tmp_path / "gaits"
    d.mkdir()
    for name in ("walk_a", "walk_b", "walk_c"):
        shutil.copy(TEST_DATA / "tiny3.bvh", d / f"{name}.bvh")
    return d


def _run(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_fit_then_pick_round_trip(tmp_path, gaits):
    out = tmp_path / "lib" / "gaits.toml"
    res = _run("model", "fit", str(TINY_CSV), "--gaits", str(gaits), "-o", str(out))
    assert res.exit_code == 0, res.output
    assert "Cronbach's alpha (7 items) = 0.993" in res.output
    assert "gender t-test per response: not run" in res.output       # one male response only
    assert "gender t-test per participant: not run" in res.output
    assert "mean unnaturalness (1-7) = 3.67 over 3 responses" in res.output
    assert "not rated and not in the library: walk_c" in res.output
    assert "fewer than 10 raters (the paper's minimum) for walk_a, walk_b" in res.output
    assert "walk_a                        0.524      2  3.00  ratings" in res.output
    lib = load_library(out)
    a, b = lib.get("walk_a"), lib.get("walk_b")
    assert (a.f, a.n_raters, a.source) == (pytest.approx(11 / 21), 2, "ratings")
    assert b.f == pytest.approx(11 / 12) and a.provenance["ratings_file"] == "ratings_tiny.csv"
    assert lib.resolve(a) == (gaits / "walk_a.bvh").resolve() and a.file == "../gaits/walk_a.bvh"

    res = _run("model", "pick", "0.9", "--library", str(out), "--json")
    d = json.loads(res.output)
    assert (d["gait"], d["m_hand"], d["m_head"], d["xi_f"], d["gait_source"]) == \
        ("walk_b", "open", "present", True, "ratings")
    assert d["delta_f"] == pytest.approx(abs(11 / 12 - 0.9))
    res = _run("model", "pick", "0.3", "--library", str(out))
    assert res.exit_code == 0
    assert "walk_a" in res.output and "m_hand   absent" in res.output and "xi_f     0" in res.output


def test_fit_replaces_estimates_and_keeps_unrated(tmp_path, gaits):
    out = tmp_path / "gaits.toml"
    write_library(GaitLibrary(entries=tuple(GaitEntry(n, f"gaits/{n}.bvh", 0.4, 0, "estimate", {"method": "h"})
                                            for n in ("walk_a", "walk_c"))), out)
    res = _run("model", "fit", str(TINY_CSV), "--gaits", str(gaits), "-o", str(out))
    assert res.exit_code == 0, res.output
    lib = load_library(out)
    assert [(e.name, e.source) for e in sorted(lib.entries, key=lambda e: e.name)] == \
        [("walk_a", "ratings"), ("walk_b", "ratings"), ("walk_c", "estimate")]
    assert lib.get("walk_c").f == 0.4 and "not rated and not in" not in res.output


def test_fit_errors_write_nothing(tmp_path, gaits):
    out = tmp_path / "gaits.toml"
    (gaits / "walk_b.bvh").unlink()
    res = CliRunner().invoke(main, ["model", "fit", str(TINY_CSV), "--gaits", str(gaits), "-o", str(out)])
    assert res.exit_code == 2 and not out.exists()
    assert "ratings_tiny.csv:18: column 'stimulus': no gait file walk_b.bvh" in res.output

    bad = tmp_path / "bad.csv"
    bad.write_text(TINY_CSV.read_text().replace("walk_a,sociable,5", "walk_a,sociable,9"))
    res = CliRunner().invoke(main, ["model", "fit", str(bad), "--gaits", str(gaits), "-o", str(out)])
    assert res.exit_code == 2 and not out.exists() and "bad.csv:8: column 'rating': 9" in res.output


def test_pick_errors(tmp_path):
    for arg in ("1.5", "abc", "nan"):
        res = CliRunner().invoke(main, ["model", "pick", arg, "--library", str(tmp_path / "x.toml")])
        assert res.exit_code == 2 and "[0, 1]" in res.output
    res = CliRunner().invoke(main, ["model", "pick", "0.5", "--library", str(tmp_path / "x.toml")])
    assert res.exit_code == 2 and "gait library not found" in res.output


def test_synthetic_study_fit_recovers_order(tmp_path, gaits):
    from fva_blender.friendliness.synthetic import synthetic_ratings_csv

    csv_path = tmp_path / "synthetic.csv"
    csv_path.write_text(synthetic_ratings_csv({"walk_a": 0.2, "walk_b": 0.5, "walk_c": 0.9}, n_participants=40,
                                              seed=11))
    out = tmp_path / "gaits.toml"
    res = _run("model", "fit", str(csv_path), "--gaits", str(gaits), "-o", str(out))
    assert "gender (Welch's t-test, female - male, per response): t = " in res.output
    assert "gender (Welch's t-test, female - male, per participant): t = " in res.output
    data = tomllib.loads(out.read_text())
    fs = [data["gaits"][n]["f"] for n in ("walk_a", "walk_b", "walk_c")]
    assert fs == sorted(fs) and all(data["gaits"][n]["n_raters"] == 40 for n in data["gaits"])


def test_synth_ratings_then_fit(tmp_path, gaits):
    lib_path = tmp_path / "gaits.toml"
    write_library(GaitLibrary(entries=tuple(GaitEntry(n, f"gaits/{n}.bvh", f, 0, "estimate", {"method": "h"})
                                            for n, f in (("walk_a", 0.15), ("walk_b", 0.5), ("walk_c", 0.85)))),
                  lib_path)
    csv_path = tmp_path / "synthetic.csv"
    res = _run("model", "synth-ratings", "--library", str(lib_path), "--participants", "30",
               "--per-participant", "3", "--seed", "2", "-o", str(csv_path))
    assert res.exit_code == 0 and "SYNTHETIC" in res.output
    assert csv_path.read_text().splitlines()[1].startswith("synthetic-000,")
    res = _run("model", "fit", str(csv_path), "--gaits", str(gaits), "-o", str(lib_path))
    assert res.exit_code == 0, res.output
    lib = load_library(lib_path)
    for name, f in (("walk_a", 0.15), ("walk_b", 0.5), ("walk_c", 0.85)):
        e = lib.get(name)
        assert e.source == "ratings" and e.n_raters == 30 and e.f == pytest.approx(f, abs=0.08)


def test_library_paths_relative_when_near_absolute_when_far(tmp_path, gaits):
    near = tmp_path / "gaits.toml"                   # gait folder beside the library
    far = tmp_path / "a" / "b" / "c" / "gaits.toml"  # three levels away
    for out in (near, far):
        assert _run("model", "fit", str(TINY_CSV), "--gaits", str(gaits), "-o", str(out)).exit_code == 0
    assert load_library(near).get("walk_a").file == "gaits/walk_a.bvh"
    assert load_library(far).get("walk_a").file == (gaits / "walk_a.bvh").resolve().as_posix()
    assert load_library(far).resolve(load_library(far).get("walk_a")) == (gaits / "walk_a.bvh").resolve()
