"""Foot locking never changes the posture (issue 17): the hips come down at most 0.1 leg length.

The analytic case: model A standing at rest glides forward at 0.2 m/s for 5 s, slowly enough that
both feet count as planted the whole time. Pinned where they landed, the feet end a metre behind
the hips: without the limit the cleanup lowered the hips 0.89 m (the figure lay on the floor, as
the Mixamo download with an animation knelt in issue 17); with it the hips stay within 0.1 leg
length and the pins give way (the feet slide with the body, on the floor).
"""
from __future__ import annotations

import numpy as np
import pytest

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.retarget import footskate as fs
from fva_blender.retarget import legik
from fva_blender.retarget.footskate_legs import give_way
from fva_blender.retarget.solve import load_rig_skeleton


@pytest.fixture(scope="module")
def glide():
    from fva_blender.blender.soles import definition_sole

    sk, rig_map = load_rig_skeleton("model_a")
    found = rig_map.resolve(sk)
    n, fps = 150, 30.0
    rest_pos, _ = sk.rest_world()
    root = np.tile(rest_pos[found["hips"]], (n, 1))
    root[:, 1] -= 0.2 * np.arange(n) / fps              # forward is -Y
    motion = Motion(sk, rot.identity((n, len(sk.names))), root, fps)
    return motion, found, definition_sole("default", sk, found)


def test_without_the_limit_the_pins_would_lay_the_figure_down(glide, monkeypatch):
    motion, found, sole = glide
    monkeypatch.setattr(fs, "MAX_HIPS_LOWERED_LEGS", 10.0)
    out = fs.clean_feet(motion, found, sole, "lock")
    assert out.meta["feet"]["contacts"]["left"] == [[0, motion.n_frames]]     # planted throughout
    assert out.meta["feet"]["hips_lowered_max_m"] > 0.8


def test_a_pin_out_of_reach_gives_way_instead_of_the_body_crouching(glide):
    motion, found, sole = glide
    out = fs.clean_feet(motion, found, sole, "lock")
    feet = out.meta["feet"]
    leg_m = feet["leg_length_m"]
    lowered = motion.root_positions[:, 2] - out.root_positions[:, 2]
    assert lowered.max() <= fs.MAX_HIPS_LOWERED_LEGS * leg_m + 1e-4       # (the report rounds the leg length)
    assert feet["hips_lowered_max_m"] == pytest.approx(fs.MAX_HIPS_LOWERED_LEGS * leg_m, abs=1e-4)
    assert feet["pins_given_way_frames"] > 0
    pos, _ = out.fk()
    rest_pos, _ = motion.skeleton.rest_world()
    for side in ("left", "right"):
        ankle, hip = pos[:, found[f"{side}_foot"]], pos[:, found[f"{side}_upleg"]]
        assert np.abs(ankle[:, 2] - rest_pos[found[f"{side}_foot"], 2]).max() < 0.005      # still on the floor
        assert ankle[-1, 1] - ankle[0, 1] < -0.5                                          # it slid along
        reach = legik.max_reach(np.linalg.norm(motion.skeleton.offsets[found[f"{side}_leg"]]),
                                np.linalg.norm(motion.skeleton.offsets[found[f"{side}_foot"]]))
        assert np.linalg.norm(ankle - hip, axis=1).max() <= reach + 1e-6


def test_give_way_moves_only_pinned_targets_out_of_reach():
    hip = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]])
    target = np.array([[0.0, 0.9, 0.9, 0.0], [0.3, 0.0, 0.0, 0.0], [0.2, 0.2, 0.2, -0.5]])
    before = target.copy()
    reach = np.full(4, 1.0)
    moved = give_way(hip, target, reach, np.array([True, True, False, True]))
    assert moved == 1
    np.testing.assert_array_equal(target[:, [0, 2, 3]], before[:, [0, 2, 3]])   # in reach / not pinned / too low
    assert np.linalg.norm(target[:, 1] - hip[:, 1]) == pytest.approx(1.0)
    assert target[2, 1] == 0.2 and target[1, 1] == 0.0 and 0 < target[0, 1] < 0.9     # slid toward the hip


def test_levelled_reference_stands_on_the_cleanup_floor():
    sk, _ = load_rig_skeleton("model_a")
    off = Motion(sk, rot.identity((4, len(sk.names))), np.ones((4, 3)), 30.0)
    ref = fs.levelled_reference(off, {"floor_level_per_frame_m": [0.0, 0.01, 0.02, -0.01, 0.5]})
    np.testing.assert_allclose(ref.root_positions[:, 2], [1.0, 0.99, 0.98, 1.01])
    np.testing.assert_array_equal(off.root_positions, np.ones((4, 3)))         # the input is not changed
    assert fs.levelled_reference(off, {"mode": "off"}) is off
