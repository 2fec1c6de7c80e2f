"""Rest-framed legs and feet (docs/legs_rest.md): flat feet in mid-stance on real walks.

A standing character's ankle -> toe segment points 28 deg (built-ins) to 39 deg (Xbot) down, a CMU
capture's 11-18 deg; aligning both to the canonical level foot turned the target's toes up or down
by the difference. With the feet and toes rest-framed on both sides, a foot the capture holds flat
is flat on the character. Measured on character A (numpy pipeline, soles from its definition) with
the feet cleanup on, as ``fva render gait`` runs it.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import cmu_files
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget import footskate_legs as fl
from fva_blender.retarget.detect import detect_map
from fva_blender.retarget.solve import load_rig_skeleton, retarget

WALKS = [f for f in cmu_files() if "05_20" not in f.stem]      # 05_20 is a dance
LEGS = frozenset(f"{s}_{p}" for s in ("left", "right") for p in ("upleg", "leg", "foot", "toe"))


def mid_stance_toe_lifts_m(motion, found, sole) -> list[float]:
    """Per whole stance (not cut by the clip), the median over its frames of the toe's lowest sole
    point minus the heel's (+ = toes up): about 0 when the foot stands flat between heel strike
    and heel off."""
    _, world = motion.fk()
    out = []
    for side, leg in fl._legs(motion.skeleton, found, sole).items():
        heel_toe = fl._heel_toe(leg, fl._sole_z(leg, world[:, leg.foot], world[:, leg.toe]))
        for a, b in motion.meta["feet"]["contacts"][side]:
            if a > 0 and b < motion.n_frames and b - a >= 6:
                out.append(float(np.median(heel_toe[a:b, 1] - heel_toe[a:b, 0])))
    return out


@pytest.fixture(scope="module")
def model_a():
    from fva_blender.blender.soles import definition_sole

    sk, rig_map = load_rig_skeleton("model_a")
    found = rig_map.resolve(sk)
    return sk, rig_map, found, definition_sole("default", sk, found)


def _lifts(model, aligned_legs: bool) -> np.ndarray:
    sk, rig_map, found, sole = model
    lifts = []
    for path in WALKS:
        src = read_bvh(path)
        src_map, tgt_map = detect_map(src.skeleton), rig_map
        if aligned_legs:        # the direction alignment of legs, feet and toes before issue 12's fix
            src_map = replace(src_map, rest_frames=src_map.rest_frames - LEGS)
            tgt_map = replace(rig_map, rest_frames=rig_map.rest_frames - LEGS)
        m = retarget(src, sk, source_map=src_map, target_map=tgt_map, fps=30, feet="lock", sole=sole)
        lifts += mid_stance_toe_lifts_m(m.slice(0, 90), found, sole)
    return np.abs(lifts)


@pytest.mark.skipif(not WALKS, reason="needs the CMU walks in ../shared/fixtures/cmu")
def test_feet_stand_flat_in_mid_stance(model_a):
    lifts = _lifts(model_a, aligned_legs=False)
    assert len(lifts) >= 20
    assert lifts.mean() < 0.008 and lifts.max() < 0.025, np.round(lifts * 100, 2)
    old = _lifts(model_a, aligned_legs=True)        # the check can fail: aligned feet did
    assert old.mean() > 0.012 and old.max() > 0.03, np.round(old * 100, 2)
