"""The timeline as motion, step by step: the one synthesis behind ``scenario render|export`` and ``live``.

:class:`AgentStream` turns an agent's timeline steps (state, position, heading, gesture) into bone
rotations on a rig. Every pass is causal and carries its state from one call to the next, so
pushing the steps one at a time (``fva scenario live``, where the next step does not exist yet)
gives the frames that pushing the whole timeline at once gives (:func:`agent_motion`, offline):

1. **Locomotion**: the chosen gait's seamless stride (``synthesis.gait_cycle``) played by the
   distance walked (no ice-skating at any speed), blended with the standing idle by speed (a
   one-pole low-pass of the step speed), the whole body turned to the timeline's heading. Standing
   steps keep the most recent gait's phase; before the first walk, the first walking state's gait.
2. **Gestures** (nod, wave) are layered from the step where the gesture column starts them.
3. **Gaze** (Eq 6-7, ``behavior.gaze.apply_gaze`` with a carried ``GazeState``) towards the eye
   target of each step -- the scenario's seated eye offline, the participant's tracked head live --
   where xi = 1 and the line of sight is clear; then retargeted (``from_canonical``) and the
   **eyes** (``behavior.eyes.aim_eyes``) aimed at the same target.

The feet: the clip is lifted once by a constant measured at the start on the idle and the gait
strides (the lowest foot contact on z = 0), not by the minimum over the whole clip, which a live
runtime cannot know; a frame whose blend of idle and stride would still put a foot below the
floor is lifted by that much (frame by frame, so still causal).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from fva_blender.behavior import eyes, gestures, idle, layering, timing
from fva_blender.behavior.gaze import GazeState, GazeTrace, HeadGeometry, apply_gaze
from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, resample
from fva_blender.errors import FVAError
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, CanonicalMotion
from fva_blender.retarget.rest import leg_length
from fva_blender.retarget.solve import foot_clearance, from_canonical
from fva_blender.sim import synthesis
from fva_blender.sim.scenario import GESTURES

_Z = np.array([0.0, 0.0, 1.0])
SPEED_TAU_FRAMES = 2.0        # the blend's speed: one-pole low-pass, time constant in steps
LIFT_RELEASE_M_S = 0.3         # a blend's floor lift gives way this fast (1 cm a frame at 30 fps)
# Gaze re-solves with the eyes where the turned head puts them. On ar_lab (FVA, model A) 2 passes
# leave a mean error of 0.10 degrees (max 0.92) against 0.05 (max 1.00) for apply_gaze's default 3,
# and cost a sixth less per frame, which a live runtime pays 30 times a second.
GAZE_ITERATIONS = 2


@dataclass(frozen=True)
class Chunk:
    """Frames ``first .. first + n - 1`` of the stream.

    rotations : (n, J, 4) Blender basis quaternions of the rig; root : (n, 3) hips in world metres;
    trace : the gaze layer's record (None without gaze); started : gestures started in these frames.
    """

    first: int
    rotations: np.ndarray
    root: np.ndarray
    trace: GazeTrace | None
    started: list


class AgentStream:
    """One agent's motion on ``skeleton``, produced by :meth:`push` as the timeline grows.

    scenario, cues : as simulated (``sim.pipeline.Prepared``); fps : the timeline's step rate.
    """

    def __init__(self, scenario, cues, skeleton, rig_map, fps: float):
        self.scenario, self.cues, self.skeleton, self.rig_map = scenario, cues, skeleton, rig_map
        self.fps = float(fps)
        found = rig_map.resolve(skeleton)
        self.legs = leg_length(skeleton, found, skeleton.rest_world()[0])
        states = scenario.bfsm.states
        self.walking = np.array([s.locomotion == "walk" for s in states])
        walk_gaits = [cues.gait_file[s] for s in range(len(states)) if self.walking[s] and cues.gait_file[s]]
        if not walk_gaits:
            raise FVAError("no walking state has a gait clip, so the agent cannot be animated", path=scenario.path)
        self.cycles = {p: synthesis.gait_cycle(p, self.fps) for p in dict.fromkeys(walk_gaits)}
        self.gait = walk_gaits[0]
        self.gaze = scenario.participant is not None and bool(np.asarray(cues.xi).any())
        self.geometry = HeadGeometry.from_rig(skeleton, rig_map) if self.gaze else None
        self.obstacles = synthesis.sight_obstacles(scenario)
        self.found = found
        self.lift = self._floor_lift(found)
        self.alpha = 1.0 - math.exp(-1.0 / SPEED_TAU_FRAMES)
        # carried from one push to the next
        self.frame, self.xy, self.dist, self.speed, self.heading = 0, None, 0.0, 0.0, None
        self.gesture, self.layers, self.started = 0, [], []
        self.gaze_state, self.eye_state = GazeState("base", GAZE_ITERATIONS), eyes.EyeState()
        self.dip_lift = 0.0
        self.last = None
        self.used: dict[str, dict] = {}
        self.walk_frames = 0

    def _floor_lift(self, found) -> float:
        """Height that puts the lowest foot contact of the idle and of every stride on z = 0.

        Not the blends between them: on ``ar_lab`` that would float the standing feet ~5 cm to
        spare 13 of 1056 frames a 1-3 cm dip while the agent starts or stops (``push`` lifts
        those frames alone).
        """
        stand = idle.idle(1.0, self.fps, leg_length_m=self.legs)
        world = [stand.world_rotations] + [c.world_rotations for c in self.cycles.values()]
        hips = [stand.hips_positions] + [c.offsets for c in self.cycles.values()]
        canon = CanonicalMotion(np.concatenate(world), np.concatenate(hips), self.fps, self.legs,
                                np.ones(len(CANONICAL_JOINTS), bool), {})
        m = from_canonical(canon, self.skeleton, self.rig_map, floor=False)
        return -float(foot_clearance(m, found).min())

    # ------------------------------------------------------------------ the passes
    def _locomotion(self, state: np.ndarray, xy: np.ndarray, heading: np.ndarray) -> CanonicalMotion:
        n = len(xy)
        prev = xy[:1] if self.xy is None else self.xy[None]
        step = np.linalg.norm(np.diff(np.concatenate([prev, xy]), axis=0), axis=1)
        speed = np.empty(n)
        s = self.speed
        for i, v in enumerate((step * self.fps).tolist()):      # one-pole low-pass, causal
            s += self.alpha * (v - s)
            speed[i] = s
        dist = self.dist + np.cumsum(step)
        ref = heading[:1] if self.heading is None else np.array([self.heading])
        head = np.unwrap(np.concatenate([ref, heading]))[1:]
        gait = []
        for st in state.tolist():                               # standing keeps the latest gait
            if self.walking[st] and self.cues.gait_file[st]:
                self.gait = self.cues.gait_file[st]
            gait.append(self.gait)
        gait = np.array(gait, object)
        frames = self.frame + np.arange(n)
        stand = idle.idle_at(frames / self.fps, self.fps, leg_length_m=self.legs)
        world, hips = stand.world_rotations.copy(), stand.hips_positions.copy()
        w = timing.smootherstep(np.clip(speed / synthesis.WALK_BLEND_M_S, 0.0, 1.0))
        for path in dict.fromkeys(gait.tolist()):
            cycle = self.cycles[path]
            sel = gait == path
            q, off = synthesis.sample_cycle(cycle, dist[sel] / (cycle.stride_legs * self.legs))
            ww = w[sel]
            world[sel] = rot.slerp(world[sel], q, np.broadcast_to(ww[:, None], q.shape[:2]))
            hips[sel] = hips[sel] * (1 - ww[:, None]) + off * ww[:, None]
            self.used.setdefault(cycle.name, synthesis.cycle_facts(cycle, self.legs))
        turn = rot.from_axis_angle(np.broadcast_to(_Z, (n, 3)), head)
        world = rot.mul(turn[:, None], world)
        hips = rot.rotate(turn, hips)
        hips[:, :2] += xy / self.legs
        self.xy, self.dist, self.speed, self.heading = xy[-1].copy(), float(dist[-1]), s, float(head[-1])
        self.walk_frames += int((w > 0.5).sum())
        return CanonicalMotion(world, hips, self.fps, self.legs, np.ones(len(CANONICAL_JOINTS), bool),
                               {"source": "scenario timeline"})

    def _gestures(self, canon: CanonicalMotion, state: np.ndarray, gesture: np.ndarray) -> CanonicalMotion:
        prev = np.r_[self.gesture, gesture[:-1]]
        for i in np.flatnonzero((gesture > 0) & (prev != gesture)).tolist():
            kind, k = GESTURES[int(gesture[i])], self.frame + i
            clip = _clip(kind, self.cues.wave_openness[int(state[i])], self.fps)
            self.layers.append((clip, k))
            self.started.append({"gesture": clip.name, "start_frame": k, "start_s": round(k / self.fps, 3)})
        self.gesture = int(gesture[-1])
        self.layers = [(c, k) for c, k in self.layers if k + c.n_frames > self.frame]
        if not self.layers:
            return canon
        return layering.layer_all(canon, self.layers, first_frame=self.frame)

    def push(self, state, xy, heading, gesture, eye_target) -> Chunk:
        """The next ``n`` frames from the next ``n`` timeline steps.

        state : (n,) BFSM state indices; xy : (n, 2) metres; heading : (n,) rad (project convention);
        gesture : (n,) GESTURES indices; eye_target : (3,) or (n, 3) world metres, where the
        participant's eye is at each step (gaze and eyes aim there).
        """
        state = np.asarray(state, int).reshape(-1)
        n = len(state)
        xy = np.asarray(xy, float).reshape(n, 2)
        heading = np.asarray(heading, float).reshape(n)
        gesture = np.asarray(gesture, int).reshape(n)
        target = np.broadcast_to(np.asarray(eye_target, float), (n, 3))
        n_started = len(self.started)
        canon = self._gestures(self._locomotion(state, xy, heading), state, gesture)
        hips_world = canon.hips_positions * self.legs
        hips_world[:, 2] += self.lift
        trace = None
        if self.gaze:
            xi = np.asarray(self.cues.xi, bool)[state]
            canon, trace = apply_gaze(canon, target, xi, geometry=self.geometry, obstacles=self.obstacles,
                                      hips_world_m=hips_world, state=self.gaze_state)
        motion = from_canonical(canon, self.skeleton, self.rig_map, floor=False)
        motion = Motion(self.skeleton, motion.rotations, hips_world, self.fps)
        # A blend between idle and stride can reach below the strides' own lowest contact (1-3 cm
        # for a few frames as the agent starts or stops): lift those frames, frame by frame.
        # The lift rises at once (no foot goes through the floor) and gives way at
        # LIFT_RELEASE_M_S (no drop of the body in one frame when the blend is done).
        dip = -foot_clearance(motion, self.found)
        if (dip > 0).any() or self.dip_lift > 0:
            release, held = LIFT_RELEASE_M_S / self.fps, self.dip_lift
            lift = np.empty(n)
            for i, d in enumerate(dip.tolist()):
                held = max(d, held - release, 0.0)
                lift[i] = held
            self.dip_lift = held
            hips_world = hips_world.copy()
            hips_world[:, 2] += lift
            motion = Motion(self.skeleton, motion.rotations, hips_world, self.fps)
        if trace is not None:
            motion, _ = eyes.aim_eyes(motion, self.rig_map, target, trace.active, state=self.eye_state)
        rotations = rot.make_continuous(motion.rotations, before=self.last)
        self.last = rotations[-1].copy()
        chunk = Chunk(self.frame, rotations, hips_world, trace, self.started[n_started:])
        self.frame += n
        return chunk


@functools.lru_cache(maxsize=16)
def _clip(kind: str, openness: str, fps: float) -> gestures.GestureClip:
    """``gestures.clip``, made once per kind, openness and rate (a live session starts many)."""
    return gestures.clip(kind, openness=openness, fps=fps)


def agent_motion(timeline, skeleton, rig_map, *, agent: int = 0, fps: float | None = None) -> tuple[Motion, dict]:
    """The whole scenario of ``agent`` as a Motion on ``skeleton`` (world metres) and facts.

    fps : output rate (default: the timeline's); the motion is synthesised at the timeline's rate
    (the whole timeline pushed through :class:`AgentStream` at once) and resampled.
    """
    col = timeline.columns[agent]
    sc = timeline.scenario
    stream = AgentStream(sc, timeline.cues, skeleton, rig_map, timeline.fps)
    eye = np.asarray(sc.participant.eye_m) if sc.participant is not None else np.array([0.0, 0.0, 1.6])
    chunk = stream.push(col["state"], col["xy"], col["heading_rad"], col["gesture"], eye)
    motion = Motion(skeleton, chunk.rotations, chunk.root, timeline.fps,
                    meta={"source": "scenario timeline", "gaits": stream.used})
    if fps is not None and abs(fps - timeline.fps) > 1e-9:
        motion = resample(motion, fps)
    facts = {"gaits": stream.used, "walk_frames": stream.walk_frames, "gestures": chunk.started,
             "gaze": chunk.trace.summary(0.8, timeline.fps) if chunk.trace is not None else None,
             "floor_lift_m": round(stream.lift, 4), "leg_length_m": round(stream.legs, 4),
             "frames": motion.n_frames, "fps": motion.fps}
    return motion, facts
