"""The footskate cleanup's output is pinned: speeding it up (issue 13's speed item) must not move a joint.

``tests/data/footskate_fingerprints.json`` holds, per CMU walk and target (mixamo with its joint
sole, model A and B with their definition soles), projections of the ``feet="lock"`` result (the
legs' basis rotations and the root path, 30 fps) onto fixed random vectors, made with the cleanup as
merged for issue 13 (commit 3807038). Any change of more than ~1e-9 in any value moves a projection
by more than the tolerance. Regenerate (only for an intended change of behaviour) with
``.venv/bin/python tests/test_footskate_regression.py``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import CMU_DIR  # noqa: E402

DATA = Path(__file__).resolve().parent / "data" / "footskate_fingerprints.json"
WALKS = ("02_01_mb", "07_01_daz", "08_04_daz", "xia_old_13_000")
RIGS = ("mixamo", "model_a", "model_b")
N_PROJ = 4
TOL = 2e-10


def _lock(rig: str, walk: str) -> np.ndarray:
    from fva_blender.blender.soles import definition_sole
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.footskate import LEG_PARTS
    from fva_blender.retarget.solve import load_rig_skeleton, retarget

    sk, rig_map = load_rig_skeleton(rig)
    found = rig_map.resolve(sk)
    sole = None if rig == "mixamo" else definition_sole("default" if rig == "model_a" else "default-b", sk, found)
    motion = retarget(read_bvh(CMU_DIR / f"{walk}.bvh"), sk, target_map=rig_map, fps=30, feet="lock", sole=sole)
    legs = [found[f"{s}_{p}"] for s in ("left", "right") for p in LEG_PARTS if f"{s}_{p}" in found]
    return np.concatenate([motion.rotations[:, legs].ravel(), motion.root_positions.ravel()])


def _fingerprint(values: np.ndarray) -> list[float]:
    """Projections onto ``N_PROJ`` fixed vectors whose entries have magnitudes 0.5-1: a change of
    1e-9 in any one value moves each projection by at least 5e-10 (> ``TOL``), while the rounding of
    the sums stays near 1e-13."""
    rng = np.random.default_rng(13)
    w = rng.uniform(0.5, 1.0, (N_PROJ, len(values))) * rng.choice([-1.0, 1.0], (N_PROJ, len(values)))
    return [float(x) for x in w @ values]


CASES = [pytest.param(r, w, id=f"{r}-{w}") for r in RIGS for w in WALKS]


@pytest.mark.parametrize("rig, walk", CASES)
def test_lock_output_unchanged(rig, walk):
    if not (CMU_DIR / f"{walk}.bvh").is_file():
        pytest.skip(f"real mocap fixture {walk}.bvh not found at {CMU_DIR}")
    expected = json.loads(DATA.read_text())[f"{rig}/{walk}"]
    got = _fingerprint(_lock(rig, walk))
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)


def test_fingerprint_sees_a_1e9_change():
    values = np.random.default_rng(0).normal(size=5000)
    moved = values.copy()
    moved[1234] += 1e-9
    assert np.max(np.abs(np.subtract(_fingerprint(moved), _fingerprint(values)))) > TOL


if __name__ == "__main__":
    DATA.write_text(json.dumps({f"{r}/{w}": _fingerprint(_lock(r, w)) for r in RIGS for w in WALKS}, indent=1) + "\n")
    print("wrote", DATA)
