"""The qa block warns when foot locking lowers the rendered body (issue 17: it gave no warning).

Measured in Blender on model A's skinned mesh: the top of the body with the cleaned motion against
the same body posed by the uncleaned motion on the levelled floor. A real walk keeps it within a
centimetre or two; the glide of tests/test_posture.py (both feet pinned while the body moves on)
brings the hips down by the most the cleanup allows, 0.1 leg length (8.9 cm), and must be named.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("bpy")

from fva_blender.blender import session  # noqa: E402

from conftest import CMU_DIR  # noqa: E402
from fva_blender.blender import qa  # noqa: E402
from fva_blender.blender.animation import apply_motion  # noqa: E402
from fva_blender.blender.character import build_character  # noqa: E402
from fva_blender.blender.soles import character_sole  # noqa: E402
from fva_blender.core import rotations as rot  # noqa: E402
from fva_blender.core.motion import Motion  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget import footskate as fs  # noqa: E402
from fva_blender.retarget.solve import retarget  # noqa: E402

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def model_a():
    session.reset()
    ch = build_character("default")
    return ch, character_sole(ch)


def _qa(ch, off: Motion, lock: Motion):
    apply_motion(ch, lock)
    return qa.qa_block(ch, lock, reference=fs.levelled_reference(off, lock.meta["feet"]))


def test_a_walk_keeps_its_posture_and_no_warning(model_a):
    if not (CMU_DIR / "02_01_mb.bvh").is_file():
        pytest.skip(f"real mocap fixture not found at {CMU_DIR}")
    ch, sole = model_a
    src = read_bvh(CMU_DIR / "02_01_mb.bvh")
    off = retarget(src, ch.skeleton, target_map=ch.rig_map, fps=30)
    lock = retarget(src, ch.skeleton, target_map=ch.rig_map, fps=30, feet="lock", sole=sole)
    doc, warnings = _qa(ch, off, lock)
    assert doc["posture"]["ok"] and doc["posture"]["top_below_off_max_m"] < 0.03
    assert doc["posture"]["frames_sampled"] == qa.POSTURE_SAMPLES
    assert not [w for w in warnings if "posture" in w]


def test_a_body_lowered_past_5_cm_is_named(model_a):
    ch, sole = model_a
    found = ch.rig_map.resolve(ch.skeleton)
    n, rest_pos = 150, ch.skeleton.rest_world()[0]
    root = np.tile(rest_pos[found["hips"]], (n, 1))
    root[:, 1] -= 0.2 * np.arange(n) / 30.0
    off = Motion(ch.skeleton, rot.identity((n, len(ch.skeleton.names))), root, 30.0)
    lock = fs.clean_feet(off, found, sole, "lock")
    doc, warnings = _qa(ch, off, lock)
    below = doc["posture"]["top_below_off_max_m"]
    assert not doc["posture"]["ok"] and 0.08 < below < 0.095            # the 0.1 leg length the cleanup allows
    assert any("foot locking lowered the top of the body" in w and "posture changed" in w for w in warnings)
