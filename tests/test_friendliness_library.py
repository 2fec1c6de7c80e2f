"""Gait library TOML: write -> read round trip, malformed files, merge rules."""
from __future__ import annotations

import tomllib

import pytest

from fva_blender.friendliness.library import (GaitEntry, GaitLibrary, GaitLibraryError, format_library,
                                              load_library, merge_estimates, merge_fitted, write_library)

RATED = GaitEntry("walk_a", "gaits/walk_a.bvh", 11 / 21, 12, "ratings",
                  {"ratings_file": "study.csv", "f_raw": 29 / 7, "item_means": {"friendly": 5.0, "pleasant": 4.0}})
ESTIMATED = GaitEntry("brisk walk.v2", "brisk walk.v2.bvh", 0.7125, 0, "estimate",
                      {"method": 'heuristic "v1"\\', "features": {"speed_m_s": 1.6}, "weights": {"speed_m_s": 0.3}})


def test_round_trip_is_exact(tmp_path):
    path = write_library(GaitLibrary(entries=(RATED, ESTIMATED)), tmp_path / "gaits.toml")
    lib = load_library(path)
    assert {e.name: e for e in lib.entries} == {"walk_a": RATED, "brisk walk.v2": ESTIMATED}
    assert lib.path == path.resolve()
    assert lib.resolve(lib.get("walk_a")) == (tmp_path / "gaits" / "walk_a.bvh").resolve()


def test_written_text_is_sorted_and_says_what_estimates_are():
    text = format_library(GaitLibrary(entries=(RATED, ESTIMATED)))
    assert text.index('[gaits."brisk walk.v2"]') < text.index("[gaits.walk_a]")
    assert "not a measurement" in text
    assert tomllib.loads(text)["format"] == 1


def test_get_unknown_name():
    with pytest.raises(GaitLibraryError, match="walk_a"):
        GaitLibrary(entries=(RATED,)).get("nope")


@pytest.mark.parametrize("body, key", [
    ('[gaits.a]\nfile = "a.bvh"\nf = 1.2\nn_raters = 0\nsource = "estimate"\n', "gaits.a.f"),
    ('[gaits.a]\nfile = "a.bvh"\nf = "high"\nn_raters = 0\nsource = "estimate"\n', "gaits.a.f"),
    ('[gaits.a]\nfile = "a.bvh"\nf = 0.5\nn_raters = 0\nsource = "guess"\n', "gaits.a.source"),
    ('[gaits.a]\nfile = "a.bvh"\nf = 0.5\nn_raters = 0\nsource = "ratings"\n', "gaits.a.n_raters"),
    ('[gaits.a]\nfile = "a.bvh"\nf = 0.5\nn_raters = -1\nsource = "estimate"\n', "gaits.a.n_raters"),
    ('[gaits.a]\nf = 0.5\nn_raters = 0\nsource = "estimate"\n', "gaits.a.file"),
    ('[gaits.a]\nfile = "a.bvh"\nf = 0.5\nn_raters = 0\nsource = "estimate"\nprovenance = 3\n',
     "gaits.a.provenance"),
])
def test_malformed_entries_name_the_key(tmp_path, body, key):
    p = tmp_path / "gaits.toml"
    p.write_text("format = 1\n" + body)
    with pytest.raises(GaitLibraryError, match=key.replace(".", r"\.")) as info:
        load_library(p)
    assert info.value.path == str(p)


def test_bad_toml_format_version_and_missing_file(tmp_path):
    p = tmp_path / "gaits.toml"
    p.write_text("format = 1\n[gaits.a\n")
    with pytest.raises(GaitLibraryError, match="not valid TOML"):
        load_library(p)
    p.write_text("format = 2\n")
    with pytest.raises(GaitLibraryError, match="'format'"):
        load_library(p)
    with pytest.raises(GaitLibraryError, match="not found"):
        load_library(tmp_path / "none.toml")


def test_merge_fitted_replaces_rated_keeps_others():
    old_a = GaitEntry("walk_a", "walk_a.bvh", 0.3, 0, "estimate")
    old_b = GaitEntry("walk_b", "walk_b.bvh", 0.6, 0, "estimate")
    merged = merge_fitted(GaitLibrary(entries=(old_a, old_b)), [RATED])
    assert {e.name: e for e in merged.entries} == {"walk_a": RATED, "walk_b": old_b}
    assert merge_fitted(None, [RATED]).entries == (RATED,)


def test_merge_estimates_never_replaces_ratings():
    new_a = GaitEntry("walk_a", "walk_a.bvh", 0.3, 0, "estimate")
    new_c = GaitEntry("walk_c", "walk_c.bvh", 0.4, 0, "estimate")
    old_c = GaitEntry("walk_c", "walk_c.bvh", 0.9, 0, "estimate")
    merged, kept = merge_estimates(GaitLibrary(entries=(RATED, old_c)), [new_a, new_c])
    assert kept == ["walk_a"]
    assert {e.name: e for e in merged.entries} == {"walk_a": RATED, "walk_c": new_c}


def test_nothing_written_on_unstorable_value(tmp_path):
    p = tmp_path / "gaits.toml"
    p.write_text("keep me")
    bad = GaitEntry("x", "x.bvh", 0.5, 0, "estimate", {"score": float("nan")})
    with pytest.raises(ValueError):
        write_library(GaitLibrary(entries=(bad,)), p)
    assert p.read_text() == "keep me"


def test_default_library_is_current_with_the_mocap_folder():
    """mocap/gaits.toml covers every mocap/*.bvh, and each estimate was made from today's file."""
    import hashlib

    from fva_blender.cli.model import DEFAULT_LIBRARY

    if not DEFAULT_LIBRARY.is_file():
        pytest.skip(f"no default library at {DEFAULT_LIBRARY}")
    lib = load_library(DEFAULT_LIBRARY)
    fix = "; regenerate with `fva model estimate --gaits mocap -o mocap/gaits.toml`"
    bvhs = {p.stem for p in DEFAULT_LIBRARY.parent.glob("*.bvh")}
    assert bvhs == set(lib.names), f"library and mocap/*.bvh differ{fix}"
    for e in lib.entries:
        path = lib.resolve(e)
        assert path.is_file(), f"{e.name}: {path} missing{fix}"
        if e.source == "estimate":
            assert e.provenance["gait_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest(), \
                f"{e.name}: BVH changed since its f was estimated{fix}"
            assert 0.1 <= e.f <= 0.9 and e.n_raters == 0
