"""The live runtime's stepping is the offline simulation and synthesis, not a second implementation.

- the motion pushed step by step (in chunks of any size, as ``fva scenario live`` does one step per
  tick) equals the whole timeline pushed at once (``stream.agent_motion``, behind render/export);
- the gaze layer, carried frame by frame, equals one call on the whole clip;
- a simulation whose commands arrive while it runs (``Simulator.command``) equals the offline run
  given those command times (``simulate(..., commands=...)``, what ``--commands`` replays).
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fva_blender.behavior import gaze, idle
from fva_blender.core import rotations as rot
from fva_blender.errors import SceneError
from fva_blender.sim.commands import LOG_FORMAT, read_commands
from fva_blender.sim.pipeline import prepare, rig_skeleton, run_scenario
from fva_blender.sim.simulate import Simulator, simulate
from fva_blender.sim.stream import AgentStream

REPO = Path(__file__).resolve().parents[1]
AR_LAB = REPO / "scenes" / "ar_lab.toml"


@pytest.fixture(scope="module")
def timeline():
    return run_scenario(AR_LAB, "fva", n_tasks=1)


def test_stream_in_chunks_equals_the_whole(timeline):
    sk, rm = rig_skeleton("default")
    col, tl = timeline.columns[0], timeline
    n = 520                                    # introduction, command, acceptance, the walk out begins
    eye = np.asarray(tl.scenario.participant.eye_m)
    args = [col[k][:n] for k in ("state", "xy", "heading_rad", "gesture")]
    whole = AgentStream(tl.scenario, tl.cues, sk, rm, tl.fps).push(*args, eye)
    stream = AgentStream(tl.scenario, tl.cues, sk, rm, tl.fps)
    sizes = np.random.default_rng(3).integers(1, 9, n)
    rots, roots, k = [], [], 0
    for size in sizes.tolist():
        if k >= n:
            break
        c = stream.push(*[a[k:k + size] for a in args], eye)
        assert c.first == k
        rots.append(c.rotations)
        roots.append(c.root)
        k += size
    got = np.concatenate(rots)
    assert got.shape == whole.rotations.shape
    assert np.degrees(rot.angle_between(got, whole.rotations)).max() < 1e-3
    assert np.abs(np.concatenate(roots) - whole.root).max() < 1e-9
    walking = col["speed_m_s"][:n] > 0.5
    assert walking.any() and np.abs(np.diff(whole.root[:, 0])).max() > 0   # it did walk in this window


def test_gaze_frame_by_frame_equals_one_call():
    base = idle.idle(2.0, heading_rad=0.3)
    t = np.arange(base.n_frames) / base.fps
    cam = np.c_[1.2 * np.sin(1.5 * t), -1.3 + 0 * t, 1.2 + 0.3 * np.cos(2 * t)]
    xi = (t % 1.2) < 0.8
    hips = gaze.rig_geometry().hips_world(base)
    whole, trace = gaze.apply_gaze(base, cam, xi, start="base", hips_world_m=hips)
    state, frames = gaze.GazeState("base"), []
    for k in range(base.n_frames):
        one = replace(base, world_rotations=base.world_rotations[k:k + 1], hips_positions=base.hips_positions[k:k + 1])
        out, tr = gaze.apply_gaze(one, cam[k], xi[k:k + 1], hips_world_m=hips[k:k + 1], state=state)
        assert tr.error_rad[0] == pytest.approx(trace.error_rad[k], abs=1e-9)
        frames.append(out.world_rotations)
    assert np.degrees(rot.angle_between(np.concatenate(frames), whole.world_rotations)).max() < 1e-3


def test_live_commands_replay_offline_to_the_same_steps():
    prep = prepare(AR_LAB, "fva", n_tasks=2)
    live = Simulator(prep.scenario, prep.cues, record_steps=3000, commands="live")
    issued = []
    for k in range(2400):
        if k in (200, 1100):                    # the operator presses "next task" at these steps
            issued.append(live.command())
        live.step()
        if live.finished():
            break
    assert [i for i, _ in issued] == [0, 1]
    offline = simulate(prep.scenario, prep.cues, commands=[t for _, t in issued], max_steps=live.k)
    rec = live.record.trim(live.k)
    assert np.array_equal(offline.record.state, rec.state)
    assert np.abs(offline.record.xy - rec.xy).max() == 0.0
    assert live.command() is None               # every task's command was issued


def test_read_commands_of_a_session_log(tmp_path):
    log = tmp_path / "session.jsonl"
    lines = [{"type": "session", "format": LOG_FORMAT}, {"type": "state", "t_s": 0.0},
             {"type": "command", "t_s": 6.5, "task": "A1"}, {"type": "command", "t_s": 40.0, "task": "A2"}]
    log.write_text("\n".join(json.dumps(x) for x in lines) + "\n{\"type\": \"head\", \"t_s")   # cut off mid-line
    assert read_commands(log) == [6.5, 40.0]
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps(lines[0]) + "\n" + json.dumps({"type": "command", "t_s": "soon"}) + "\n{}\n")
    with pytest.raises(SceneError, match="line 2: a command needs a finite 't_s'"):
        read_commands(bad)
    other = tmp_path / "other.jsonl"
    other.write_text(json.dumps(lines[2]) + "\n")
    with pytest.raises(SceneError, match="not a live session log"):
        read_commands(other)


def test_a_log_holding_two_sessions_is_refused(tmp_path):
    """The live server appends to --log: two runs on one file used to replay as one (the second
    run's commands out of order after the first's, or silently merged with them)."""
    one = [{"type": "session", "format": LOG_FORMAT}, {"type": "command", "t_s": 6.5, "task": "A1"}]
    log = tmp_path / "session.jsonl"
    for second in ([{"type": "command", "t_s": 3.0, "task": "A1"}], [{"type": "command", "t_s": 9.0, "task": "A1"}]):
        log.write_text("\n".join(json.dumps(x) for x in one + one[:1] + second) + "\n")
        with pytest.raises(SceneError, match=r"session\.jsonl: line 3: a second session starts here \(the log "
                                             r"holds several sessions\); give each session its own --log file, "
                                             r"or keep only one session's lines"):
            read_commands(log)
    log.write_text("\n".join(json.dumps(x) for x in one) + "\n")
    assert read_commands(log) == [6.5]                                 # one session: as before


@pytest.mark.parametrize("rig", ["default", "default-b"])
def test_feet_stay_on_the_floor_while_the_agent_starts_and_stops(rig):
    """The idle/stride blend alone dipped a foot 2.5-2.9 cm below the floor for ~13 frames at each
    start and stop of ar_lab's first task; the stream lifts those frames and lets go smoothly."""
    from fva_blender.retarget.solve import foot_clearance
    from fva_blender.sim.stream import LIFT_RELEASE_M_S, agent_motion

    tl = run_scenario(AR_LAB, "fva", rig=rig, n_tasks=1)
    sk, rm = rig_skeleton(rig)
    motion, facts = agent_motion(tl, sk, rm)
    clearance = foot_clearance(motion, rm.resolve(sk))
    walking = tl.columns[0]["speed_m_s"] > 0.5
    assert walking.any() and not walking.all()                    # it starts and stops in this clip
    assert clearance.min() > -1e-6
    standing = np.median(clearance[~walking])
    assert standing < 0.01                                        # no floating feet at rest either
    # letting go: the body never drops faster than the release rate plus the walk's own bounce
    drop = -np.diff(motion.root_positions[:, 2])
    assert drop.max() < LIFT_RELEASE_M_S / tl.fps + 0.025
