"""Motion synthesis from a scenario timeline: seamless gait cycles played by distance, idle blends,
gestures and gaze at the timeline's steps (pure numpy, on the built-in rig's skeleton)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fva_blender.retarget.contacts import world_fk
from fva_blender.retarget.solve import load_rig_skeleton
from fva_blender.sim import stream, synthesis
from fva_blender.sim.pipeline import rig_measures, run_scenario

REPO = Path(__file__).resolve().parents[1]
AR_LAB = REPO / "scenes" / "ar_lab.toml"


@pytest.fixture(scope="module")
def rig():
    return load_rig_skeleton("model_a")


@pytest.fixture(scope="module")
def scenario_motion(rig):
    tl = run_scenario(AR_LAB, "fva", rig="default", n_tasks=1)
    motion, facts = stream.agent_motion(tl, *rig)
    return tl, motion, facts


@pytest.mark.parametrize("gait", ["brisk", "default_walk"])
def test_gait_cycle_loops_seamlessly(gait):
    cycle = synthesis.gait_cycle(str(REPO / "mocap" / f"{gait}.bvh"), 30.0)
    assert 0.7 < cycle.period_s < 1.5 and cycle.stride_legs > 1.0
    q = cycle.world_rotations
    from fva_blender.core import rotations as rot

    wrap = np.degrees(rot.angle_between(q[-1], q[0])).max()
    step = np.degrees(rot.angle_between(q[1:], q[:-1])).max(axis=1)
    assert wrap < 2.0 * step.max() + 1e-6            # the seam is no bigger jump than a normal frame
    assert np.abs(cycle.offsets[:, :2]).max() < 0.2   # forward travel removed (sway stays)


def test_walking_speed_matches_the_stride(rig, scenario_motion):
    tl, motion, facts = scenario_motion
    legs, _ = rig_measures(*rig)
    speed = tl.cues.speed_m_s[tl.scenario.bfsm.index("walk_out")]
    assert speed == pytest.approx(facts["gaits"]["brisk"]["speed_m_s"], rel=1e-3)   # sim used the clip's pace
    assert facts["gaits"]["brisk"]["stride_m"] == pytest.approx(
        synthesis.gait_cycle(tl.cues.gait_file[0], 30.0).stride_legs * legs, rel=1e-3)


def test_body_follows_the_timeline_without_skating(rig, scenario_motion):
    tl, motion, facts = scenario_motion
    xy = tl.columns[0]["xy"]
    assert motion.n_frames == tl.n_steps
    assert np.linalg.norm(motion.root_positions[:, :2] - xy, axis=1).max() < 0.15
    slide = synthesis.foot_slide_report(motion, rig[1])
    assert slide["n_stances"] > 10 and slide["mean_slide_m"] < 0.06, slide
    # planted feet during the walk: the ankle's horizontal speed drops near zero once per stride
    fk = world_fk(motion, rig[1])
    walk = np.flatnonzero(tl.columns[0]["speed_m_s"] > 1.0)
    ankle = fk.positions_m[:, fk.found["left_foot"], :2]
    v = np.linalg.norm(np.diff(ankle, axis=0), axis=1) * tl.fps
    assert np.percentile(v[walk[walk < len(v)]], 10) < 0.3


def test_gestures_and_gaze_at_the_timeline_steps(scenario_motion):
    tl, motion, facts = scenario_motion
    names = [tl.scenario.bfsm.names[s] for s in tl.columns[0]["state"]]
    starts = {g["gesture"]: g["start_frame"] for g in facts["gestures"]}
    assert names[starts["nod"]] == "complete" and names[starts["nod"] - 1] == "walk_back"
    assert names[starts["wave_open"]] == "bye"
    assert facts["gaze"]["mean_error_deg"] < 2.0 and facts["gaze"]["active_frames"] > 0.5 * tl.n_steps


def test_default_variant_keeps_the_base_head(rig):
    tl = run_scenario(AR_LAB, "default", rig="default", n_tasks=1)
    motion, facts = stream.agent_motion(tl, *rig)
    assert facts["gestures"] == [] and facts["gaze"] is None
