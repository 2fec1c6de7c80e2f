"""Property-based bad-input test of the manifest JSON reader (``fva_blender.io.manifest``), as
tests/test_fuzz_readers.py does for the other readers: mutated manifests either read as a
``StimulusSet`` whose every value the study may use (ids that name files, videos inside the
manifest's folder, f in [0, 1], finite sizes and durations) or raise the project's error, one clean
line naming the file; never anything else. Derandomized, so every run tries the same examples.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fva_blender.errors import FVAError
from fva_blender.io.manifest import ID, MAX_SIDE_PX, SIDES, read_stimulus_set
from fva_blender.study.assign import assign
from mutations import OPS, PAYLOADS, apply

EXAMPLES = 400
# What a manifest holds and a mutation should try in its place: JSON's own odd values, and the
# paths and ids that would make `bundle` write or read outside its folders.
JSON_PAYLOADS: tuple[bytes, ...] = (
    b"NaN", b"Infinity", b"-Infinity", b"null", b"true", b"[]", b"{}", b'""', b'"../../escape"', b'"/etc/passwd"',
    b'"..\\\\x.mp4"', b'"a/../../b.mp4"', b'"walk.mp4\\u0000"', b'"solo\\n"', b'"center"', b'"left"', b"[0.5, 1.0]",
    b"[1.0, 0.5]", b"[0.2]", b"1e400", b"-0.0", b"1" + b"0" * 30, b"[" * 50 + b"]" * 50, b'"' + b"x" * 300 + b'"',
    b'{"rating_id": "x", "side": "left"}', b'"fva-stimuli-manifest/1"', b'"resolution"', b'"f_pred"', b'"file"',
)


def manifest_seed() -> bytes:
    """The reproducers' valid base manifest plus every optional key the batch writes."""
    doc = {"format": "fva-stimuli-manifest/1", "set": {"name": "mini", "kind": "scenes"}, "versions": {},
           "stimuli": [
               {"id": "walk", "group": "walk", "file": "walk.mp4", "sha256": "0" * 64, "frames": 60, "fps": 30.0,
                "resolution": [640, 480], "duration_s": 2.0, "seed": 7, "description": "a walk",
                "agents": [{"rating_id": "walk", "side": "center", "f_pred": 0.2}]},
               {"id": "pair_lr", "group": "pair", "file": "pair.mp4",
                "agents": [{"rating_id": "pair_1", "side": "left", "f_pred": [0.0, 0.5]},
                           {"rating_id": "pair_2", "side": "right", "f_pred": None}]},
               {"id": "pair_rl", "group": "pair", "file": "videos/pair_rl.mp4",
                "agents": [{"rating_id": "pair_2", "side": "left"},
                           {"rating_id": "pair_1", "side": "right", "f_pred": [0.0, 0.5]}]}]}
    return json.dumps(doc, indent=1).encode()


SEED = manifest_seed()


def manifest_edits():
    payload = st.one_of(st.sampled_from(PAYLOADS + JSON_PAYLOADS), st.sampled_from(JSON_PAYLOADS),
                        st.binary(max_size=6))
    edit = st.tuples(st.sampled_from(OPS), st.integers(0, 2 ** 20), payload)
    return st.lists(edit, min_size=1, max_size=3)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """The manifest's folder with the videos the seed names, and a secret file beside it."""
    root = tmp_path_factory.mktemp("fuzz-manifest")
    d = root / "set"
    (d / "videos").mkdir(parents=True)
    for name in ("walk.mp4", "pair.mp4", "videos/pair_rl.mp4"):
        (d / name).write_bytes(b"stub")
    (root / "escape.mp4").write_bytes(b"outside")
    return d


def _check_valid(s, folder: Path) -> None:
    root = folder.resolve()
    assert s.stimuli
    for st_ in s.stimuli:
        assert ID.fullmatch(st_.id) and len(st_.id) <= 200
        video = (folder / st_.file).resolve()
        assert video.is_relative_to(root) and video.is_file()
        assert st_.group.isprintable() and st_.group == st_.group.strip() and st_.group
        assert st_.duration_s is None or (math.isfinite(st_.duration_s) and st_.duration_s > 0)
        assert st_.resolution is None or all(isinstance(x, int) and 1 <= x <= MAX_SIDE_PX for x in st_.resolution)
        for a in st_.agents:
            assert a.side in SIDES and a.rating_id.isprintable() and a.rating_id == a.rating_id.strip() and a.rating_id
            if a.f_pred is not None:
                lo, hi = a.f_pred
                assert math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= 1.0


@settings(derandomize=True, max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutation=manifest_edits())
def test_manifest_reader(folder, mutation):
    path = folder / "manifest.json"
    path.write_bytes(apply(SEED, mutation))
    before = sorted(p.name for p in folder.parent.rglob("*"))
    try:
        s = read_stimulus_set(path)
    except FVAError as exc:
        text = str(exc)
        assert text.isprintable() and len(text) <= 600 and exc.path is not None, text
        event(f"refused: {type(exc).__name__}")
        return
    finally:
        assert sorted(p.name for p in folder.parent.rglob("*")) == before        # reading writes nothing
    event("valid")
    _check_valid(s, folder)
    try:
        a = assign(s, per_participant=1, min_responses=1, seed=0)
    except FVAError:
        return
    assert a.slots and all(t.stimulus in {x.id for x in s.stimuli} for slot in a.slots for t in slot.trials)
