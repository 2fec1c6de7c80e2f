"""Property-based bad-input tests (issue 8): mutated real files through the functions the CLI calls.

Seeds are the project's own files (tests/data, mocap/, rigs/). The property, for every reader:
the call returns valid, finite data or raises the project's error (``FVAError``), never anything
else, and a failed command leaves no file behind. Derandomized (the same examples on every run);
budgets are in ``EXAMPLES`` (docs/bad_input.md gives the counts and timings).
"""
from __future__ import annotations

import hashlib
import itertools
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import FVAError
from fva_blender.friendliness.fitting import fit_gaits
from fva_blender.friendliness.library import format_library, load_library, write_library
from fva_blender.friendliness.model import decide
from fva_blender.io.bvh import MAX_ABS_VALUE, read_bvh, write_bvh
from fva_blender.retarget.export_bvh import write_retargeted_bvh
from fva_blender.retarget.inspect import motion_info
from fva_blender.retarget.maps import load_map
from fva_blender.retarget.solve import load_rig_skeleton, retarget

from conftest import REPO, TEST_DATA
from mutations import apply, edits

EXAMPLES = {"bvh": 2000, "bvh_generated": 300, "bvh_retarget": 200, "rig": 2000, "character": 150, "library": 2000, "ratings": 2000}


def fuzz_settings(name: str):
    return settings(derandomize=True, max_examples=EXAMPLES[name], deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def walk_cut(n_frames: int = 6) -> bytes:
    """mocap/default_walk.bvh cut to its first ``n_frames`` frames (a small, mappable CMU-style file)."""
    lines = (REPO / "mocap" / "default_walk.bvh").read_bytes().split(b"\n")
    m = next(i for i, ln in enumerate(lines) if ln.strip() == b"MOTION")
    return b"\n".join(lines[:m + 1] + [b"Frames: %d" % n_frames, lines[m + 2]] + lines[m + 3:m + 3 + n_frames]) + b"\n"


BVH_SEEDS = ((TEST_DATA / "tiny3.bvh").read_bytes(), walk_cut())
RIG_SEEDS = tuple((REPO / "rigs" / n).read_bytes() for n in ("cmu_mb.toml", "mixamo.toml", "model_b.toml"))


def library_cut(n_gaits: int = 2) -> bytes:
    """mocap/gaits.toml with only its first ``n_gaits`` gaits (provenance included)."""
    text = (REPO / "mocap" / "gaits.toml").read_bytes()
    starts = [m.start() for m in re.finditer(rb"^\[gaits\.[^.\]]+\]$", text, re.M)]
    return text[:starts[n_gaits]] if len(starts) > n_gaits else text


LIBRARY_SEED = library_cut()
RATINGS_SEEDS = tuple((TEST_DATA / n).read_bytes() for n in ("ratings_tiny.csv", "ratings_gender.csv"))
_counter = itertools.count()


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def mixamo():
    return load_rig_skeleton("mixamo")


def _fresh(work: Path, name: str) -> Path:
    """A new empty folder per example (so a leftover file is attributable to this example)."""
    d = work / f"{name}{next(_counter)}"
    d.mkdir()
    return d


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays if a is not None)


def _assert_motion(motion) -> None:
    assert motion.n_frames >= 1 and math.isfinite(motion.fps) and motion.fps > 0
    tr = motion.translations
    animated = None if tr is None else tr[:, ~np.isnan(tr[0, :, 0])]
    assert _finite(motion.rotations, motion.root_positions, motion.skeleton.offsets, animated)
    assert np.allclose(np.linalg.norm(motion.rotations, axis=-1), 1.0, atol=1e-6)


def _assert_clean(exc: FVAError) -> None:
    """One readable line that names the file: no control characters, no 10 kB messages."""
    text = str(exc)
    assert text.isprintable() and len(text) <= 600, text
    assert exc.path is not None, text


def attempt(fn, *args, **kwargs):
    """``fn(...)``, or None when it raised the project's error (checked: one clean line, file named)."""
    try:
        result = fn(*args, **kwargs)
    except FVAError as exc:
        _assert_clean(exc)
        event(f"{fn.__name__}: {type(exc).__name__}")     # --hypothesis-show-statistics
        return None
    event(f"{fn.__name__}: valid")
    return result


def _write(folder: Path, name: str, data: bytes) -> tuple[Path, str]:
    p = folder / name
    p.write_bytes(data)
    return p, hashlib.sha256(data).hexdigest()


# ---------------------------------------------------------------- BVH


@fuzz_settings("bvh")
@given(seed=st.sampled_from(BVH_SEEDS), mutation=edits())
def test_bvh_reader_and_info(work, seed, mutation):
    """`fva mocap info`: read_bvh + motion_info."""
    folder = _fresh(work, "bvh")
    src, digest = _write(folder, "in.bvh", apply(seed, mutation))
    motion = attempt(read_bvh, src)
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest
    if motion is None:
        return
    _assert_motion(motion)
    info = motion_info(motion)
    assert all(math.isfinite(v) for v in info.values() if isinstance(v, float))


ORDERS = ("ZYX", "ZXY", "XYZ", "YXZ", "YZX", "XZY")


@st.composite
def generated_motions(draw):
    """A random tree in depth-first order, as a BVH lists it (chains, stars, anything between),
    per-joint Euler orders, offsets and positions up to 1e6 units, any angles; 1-5 frames."""
    n = draw(st.integers(1, 40))
    parents, path = [-1], [0]       # path: the previous joint and its ancestors
    for j in range(1, n):
        k = draw(st.integers(0, len(path) - 1))
        parents.append(path[k])
        path = path[:k + 1] + [j]
    coord = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
    offsets = draw(st.lists(st.tuples(coord, coord, coord), min_size=n, max_size=n))
    orders = [draw(st.sampled_from(ORDERS)) for _ in range(n)]
    channels = tuple((("Xposition", "Yposition", "Zposition") if j == 0 else ()) +
                     tuple(f"{a}rotation" for a in orders[j]) for j in range(n))
    n_frames = draw(st.integers(1, 5))
    angles = np.array(draw(st.lists(st.floats(-720, 720), min_size=n_frames * n * 3, max_size=n_frames * n * 3)))
    angles = np.radians(angles.reshape(n_frames, n, 3))
    rotations = np.stack([rot.from_euler(angles[:, j], orders[j]) for j in range(n)], axis=1)
    root = np.array(draw(st.lists(st.tuples(coord, coord, coord), min_size=n_frames, max_size=n_frames)))
    fps = draw(st.sampled_from((24.0, 30.0, 60.0, 120.0)))
    sk = Skeleton(names=[f"j{j}" for j in range(n)], parents=parents, offsets=offsets, channels=channels)
    return Motion(sk, rotations, root, fps)


@fuzz_settings("bvh_generated")
@given(motion=generated_motions())
def test_generated_bvh_round_trips(work, motion):
    """Generated (not mutated) files: whatever tree and numbers within the limits, write -> read
    gives the same motion (to the 6 decimals written)."""
    path = write_bvh(motion, _fresh(work, "gen") / "g.bvh")
    back = read_bvh(path, keep_tpose=True)
    assert back.skeleton.parents.tolist() == motion.skeleton.parents.tolist() and back.fps == motion.fps
    assert np.allclose(back.skeleton.offsets, motion.skeleton.offsets, atol=1e-6, rtol=0)
    assert np.allclose(back.root_positions, motion.root_positions, atol=1e-6, rtol=0)
    dots = np.abs(np.sum(back.rotations * motion.rotations, axis=-1))
    assert np.all(dots > 1 - 1e-9) and MAX_ABS_VALUE >= 1e6


def _retarget_and_write(src: Path, out: Path, target, target_map):
    motion = retarget(read_bvh(src), target, target_map=target_map, fps=30.0)
    write_retargeted_bvh(motion, out)
    return motion


@fuzz_settings("bvh_retarget")
@given(mutation=edits())
def test_bvh_retarget_writes_all_or_nothing(work, mixamo, mutation):
    """`fva mocap retarget`: read, retarget onto Mixamo, write atomically."""
    folder = _fresh(work, "rt")
    src, digest = _write(folder, "in.bvh", apply(BVH_SEEDS[1], mutation))
    out = folder / "out" / "walk_mixamo.bvh"
    out.parent.mkdir()
    motion = attempt(_retarget_and_write, src, out, *mixamo)
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest
    if motion is None:
        assert list(out.parent.iterdir()) == []
        return
    _assert_motion(motion)
    _assert_motion(read_bvh(out))
    assert [p.name for p in out.parent.iterdir()] == [out.name]


# ---------------------------------------------------------------- rig TOML


@fuzz_settings("rig")
@given(seed=st.sampled_from(RIG_SEEDS), mutation=edits())
def test_rig_toml(work, seed, mutation):
    """`--rig FILE.toml`: the name map and (when there are [[bones]]) the rest skeleton."""
    folder = _fresh(work, "rig")
    path, _ = _write(folder, "rig.toml", apply(seed, mutation))
    rig_map = attempt(load_map, path)
    if rig_map is None:
        return
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in rig_map.joints.items())
    assert rig_map.unit_scale_m is None or (math.isfinite(rig_map.unit_scale_m) and rig_map.unit_scale_m > 0)
    loaded = attempt(load_rig_skeleton, path)
    if loaded is None:
        return
    skeleton = loaded[0]
    rest_pos, rest_q = skeleton.rest_world()
    assert _finite(rest_pos, rest_q, skeleton.offsets, skeleton.rest_rotations)


@fuzz_settings("character")
@given(mutation=edits())
def test_character_toml(work, mutation):
    """`fva render --rig FILE.toml`: the character definition and its mannequin body (pure numpy)."""
    from fva_blender.blender.mannequin import build_body, load_definition

    folder = _fresh(work, "char")
    path, _ = _write(folder, "char.toml", apply(RIG_SEEDS[2], mutation))
    definition = attempt(load_definition, path)
    if definition is None:
        return
    assert _finite(build_body(definition).vertices)


# ---------------------------------------------------------------- gait library


@fuzz_settings("library")
@given(mutation=edits())
def test_gait_library(work, mutation):
    """`fva model pick` reads it; `fit`/`estimate` write it back: both must work on what loads."""
    folder = _fresh(work, "lib")
    path, _ = _write(folder, "gaits.toml", apply(LIBRARY_SEED, mutation))
    library = attempt(load_library, path)
    if library is None:
        return
    try:
        decide(0.5, library)
    except FVAError:
        assert not library.entries       # the one way a loaded library cannot answer
    out = folder / "out" / "gaits.toml"
    write_library(library, out)
    again = load_library(out)
    assert [(e.name, e.f, e.n_raters, e.source) for e in again.entries] == \
        sorted([(e.name, e.f, e.n_raters, e.source) for e in library.entries])
    assert format_library(again) == out.read_text(encoding="utf-8")


# ---------------------------------------------------------------- ratings CSV


@pytest.fixture(scope="module")
def gait_dir(work) -> Path:
    """Stand-in gait files for the seeds' stimuli (fit reads their names, not their contents)."""
    d = work / "gaits"
    d.mkdir()
    for stem in ("walk_a", "walk_b", "s1", "s2"):
        shutil.copy(TEST_DATA / "tiny3.bvh", d / f"{stem}.bvh")
    return d


def _fit_and_write(ratings: Path, gaits: Path, out: Path):
    res = fit_gaits(ratings, gaits, out)
    write_library(res.library, out)
    return res


@fuzz_settings("ratings")
@given(seed=st.sampled_from(RATINGS_SEEDS), mutation=edits())
def test_ratings_fit(work, gait_dir, seed, mutation):
    """`fva model fit`: ratings -> statistics -> library, written only when everything passed."""
    folder = _fresh(work, "csv")
    path, digest = _write(folder, "ratings.csv", apply(seed, mutation))
    out = folder / "out" / "gaits.toml"
    res = attempt(_fit_and_write, path, gait_dir, out)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    if res is None:
        assert not out.parent.exists() or list(out.parent.iterdir()) == []
        return
    s = res.summary
    assert all(0.0 <= e.f <= 1.0 for e in res.library.entries)
    assert s.alpha is None or math.isfinite(s.alpha)
    assert len(load_library(out).entries) == len(res.library.entries)
