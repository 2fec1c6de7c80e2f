"""Motion synthesis from a timeline: the whole scenario as one motion on a rig (numpy only).

1. **Gait cycle** (:func:`gait_cycle`): the chosen gait BVH on the canonical humanoid, turned to
   walk along -Y, one stride picked where the pose at its end best matches its start, the
   remaining mismatch spread over the stride (a seamless loop), the forward travel removed.
2. **Played by distance**: the cycle's phase is the distance walked divided by the stride length,
   so the feet move exactly as fast as the ground passes (no ice-skating at any speed).
3. **Idle blend**: below walking speed the standing idle takes over (smoothly, by speed), so
   starts and stops go from and to the idle.
4. **Heading**: the whole body turns with the timeline's heading (already rate-limited).
5. **Gestures** (nod, wave) are layered at the steps where the timeline starts them; **gaze** is
   applied with ``behavior.gaze.apply_gaze`` towards the participant's eye where xi = 1 and the
   line of sight is clear; then ``retarget.from_canonical`` puts it on the rig.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fva_blender.behavior import gestures, idle, layering, timing
from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, resample
from fva_blender.errors import FVAError
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, CanonicalMotion
from fva_blender.sim.scenario import GESTURES

_Z = np.array([0.0, 0.0, 1.0])
WALK_BLEND_M_S = 0.35         # below this speed the idle takes over
LOOP_SEARCH = 2               # frames either side of the measured stride period


@dataclass(frozen=True)
class GaitCycle:
    """One seamless stride, walking along -Y, on the canonical humanoid.

    world_rotations : (n, C, 4); offsets : (n, 3) hips minus the straight-line travel, in leg
    lengths; stride_legs : travel per stride in leg lengths; period_s : stride duration.
    """

    name: str
    world_rotations: np.ndarray
    offsets: np.ndarray
    stride_legs: float
    period_s: float
    fps: float
    loop_error_deg: float

    def speed_m_s(self, leg_length_m: float) -> float:
        return self.stride_legs * leg_length_m / self.period_s


def _pose_distance(world: np.ndarray, a: int, b: int) -> float:
    return float(np.degrees(rot.angle_between(world[a], world[b])).mean())


@functools.lru_cache(maxsize=8)
def gait_cycle(path: str, fps: float = 30.0) -> GaitCycle:
    """The gait in BVH ``path`` as a :class:`GaitCycle` at ``fps``."""
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.features import gait_features
    from fva_blender.retarget.solve import to_canonical

    motion = resample(read_bvh(path), fps)
    period = 2.0 / gait_features(motion)["cadence_steps_s"]
    if not math.isfinite(period):
        raise FVAError("no regular stride found in this gait (needs ~1.5 strides of walking)", path=path)
    canon = to_canonical(motion)
    travel = canon.hips_positions[-1, :2] - canon.hips_positions[0, :2]
    # Turn the clip so it walks along -Y (heading 0), as the timeline's headings assume.
    turn = rot.from_axis_angle(_Z, -math.atan2(travel[0], -travel[1]))
    world = rot.mul(turn, canon.world_rotations)
    hips = rot.rotate(turn, canon.hips_positions)
    n0 = int(round(period * fps))
    skip = min(int(round(0.5 * fps)), max(0, canon.n_frames - n0 - LOOP_SEARCH - 2))
    best = min(((_pose_distance(world, s, s + n), s, n) for n in range(n0 - LOOP_SEARCH, n0 + LOOP_SEARCH + 1)
                for s in range(skip, canon.n_frames - n) if n > 4), default=None)
    if best is None:
        raise FVAError("the gait clip is shorter than one stride", path=path)
    err, s, n = best
    w, h = world[s:s + n + 1], hips[s:s + n + 1]
    u = np.arange(n + 1) / n
    fix = rot.mul(w[0], rot.conj(w[n]))                        # (C, 4): end pose -> start pose
    w = rot.mul(rot.slerp(rot.identity(fix.shape[:-1]), fix[None], np.broadcast_to(u[:, None], w.shape[:2])), w)
    stride = h[n] - h[0]
    offsets = h - h[0] - u[:, None] * stride
    offsets[:, 2] += h[0, 2]
    return GaitCycle(Path(path).stem, rot.make_continuous(w[:n]), offsets[:n], float(np.linalg.norm(stride[:2])),
                     n / fps, float(fps), err)


def gait_speed_m_s(path: Path, leg_length_m: float | None = None, fps: float = 30.0) -> float:
    """Walking speed of the gait in ``path`` for a figure of ``leg_length_m`` (default: the source's)."""
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import to_canonical

    cycle = gait_cycle(str(path), fps)
    if leg_length_m is None:
        leg_length_m = to_canonical(read_bvh(path)).leg_length_m
    return cycle.speed_m_s(leg_length_m)


def _sample_cycle(cycle: GaitCycle, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, C, 4) and hips offsets (T, 3) at cycle phases in [0, 1)."""
    n = cycle.world_rotations.shape[0]
    x = (phase % 1.0) * n
    i0 = np.floor(x).astype(int) % n
    i1 = (i0 + 1) % n
    f = x - np.floor(x)
    q0 = cycle.world_rotations[i0]
    q1 = cycle.world_rotations[i1]
    q = rot.slerp(q0, q1, np.broadcast_to(f[:, None], q0.shape[:2]))
    return q, cycle.offsets[i0] * (1 - f[:, None]) + cycle.offsets[i1] * f[:, None]


def _smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma_frames, axis=0, mode="nearest") if sigma_frames > 0 else x


def locomotion(xy: np.ndarray, heading_rad: np.ndarray, gait_path: np.ndarray, fps: float,
               leg_length_m: float) -> tuple[CanonicalMotion, dict]:
    """The walk-and-stand base motion of one agent (canonical; hips in the rig's leg lengths).

    xy : (T, 2) positions, heading_rad : (T,), gait_path : (T,) gait BVH path per step (None while
    standing: the last gait's cycle keeps its phase so a new start resumes mid-stride smoothly).
    """
    n = len(xy)
    xy = _smooth(np.asarray(xy, float), 1.5)
    heading = _smooth(np.unwrap(np.asarray(heading_rad, float)), 1.5)
    step = np.r_[0.0, np.linalg.norm(np.diff(xy, axis=0), axis=1)]
    speed = _smooth(step * fps, 2.0)
    known = [p for p in gait_path if p is not None]
    if not known:
        raise FVAError("the timeline never walks, so no gait clip is known for it")
    fill = np.array([p if p is not None else None for p in gait_path], object)
    last = known[0]
    for k in range(n):                      # standing steps keep the most recent gait
        last = fill[k] = fill[k] if fill[k] is not None else last
    stand = idle.idle((n - 1) / fps, fps, leg_length_m=leg_length_m)
    world = stand.world_rotations[:n].copy()
    hips = stand.hips_positions[:n].copy()
    w = timing.smootherstep(np.clip(speed / WALK_BLEND_M_S, 0.0, 1.0))
    used = {}
    for path in dict.fromkeys(fill.tolist()):
        cycle = gait_cycle(path, fps)
        sel = fill == path
        phase = np.cumsum(step) / (cycle.stride_legs * leg_length_m)
        q, off = _sample_cycle(cycle, phase[sel])
        ww = w[sel]
        world[sel] = rot.slerp(world[sel], q, np.broadcast_to(ww[:, None], q.shape[:2]))
        hips[sel] = hips[sel] * (1 - ww[:, None]) + off * ww[:, None]
        used[cycle.name] = {"period_s": round(cycle.period_s, 4), "stride_m": round(cycle.stride_legs * leg_length_m, 4),
                            "speed_m_s": round(cycle.speed_m_s(leg_length_m), 4),
                            "loop_error_deg": round(cycle.loop_error_deg, 3)}
    turn = rot.from_axis_angle(np.broadcast_to(_Z, (n, 3)), heading)
    world = rot.mul(turn[:, None], world)
    hips = rot.rotate(turn, hips)
    hips[:, :2] += xy / leg_length_m
    canon = CanonicalMotion(rot.make_continuous(world), hips, float(fps), leg_length_m,
                            np.ones(len(CANONICAL_JOINTS), bool), {"source": "scenario timeline", "gaits": used})
    return canon, {"gaits": used, "walk_frames": int((w > 0.5).sum())}


def gesture_layers(gesture: np.ndarray, openness: list[str], fps: float) -> list[tuple[gestures.GestureClip, int]]:
    """``(clip, start_frame)`` for every step where the timeline's gesture column starts one."""
    starts = np.flatnonzero((gesture > 0) & (np.r_[0, gesture[:-1]] != gesture))
    out = []
    for k in starts.tolist():
        kind = GESTURES[int(gesture[k])]
        clip = {"nod": lambda: gestures.nod(fps=fps), "shake": lambda: gestures.shake(fps=fps),
                "wave": lambda: gestures.wave(openness[k], fps=fps)}[kind]()
        out.append((clip, k))
    return out


def sight_obstacles(scenario) -> tuple:
    """The static obstacles as line-of-sight boxes (walls hide the participant from the agent)."""
    from fva_blender.behavior.visibility import Box

    return tuple(Box(b.x0, b.y0, b.x1, b.y1, b.height_m) for b in scenario.obstacles)


def agent_motion(timeline, skeleton, rig_map, *, agent: int = 0, fps: float | None = None) -> tuple[Motion, dict]:
    """The whole scenario of ``agent`` as a Motion on ``skeleton`` (world metres) and facts.

    fps : output rate (default: the timeline's); the motion is synthesised at the timeline's rate
    and resampled.
    """
    from fva_blender.behavior.gaze import HeadGeometry, apply_gaze
    from fva_blender.retarget.rest import leg_length
    from fva_blender.retarget.solve import from_canonical

    col = timeline.columns[agent]
    sc, cues = timeline.scenario, timeline.cues
    found = rig_map.resolve(skeleton)
    legs = leg_length(skeleton, found, skeleton.rest_world()[0])
    walking = np.array([s.locomotion == "walk" for s in sc.bfsm.states])
    st = col["state"]
    paths = [cues.gait_file[s] if walking[s] else None for s in st.tolist()]
    canon, facts = locomotion(col["xy"], col["heading_rad"], np.array(paths, object), timeline.fps, legs)
    layers = gesture_layers(col["gesture"], [cues.wave_openness[s] for s in st.tolist()], timeline.fps)
    if layers:
        canon = layering.layer_all(canon, layers)
    base = from_canonical(canon, skeleton, rig_map)
    shift = np.r_[canon.hips_positions[0, :2] * legs - base.root_positions[0, :2], 0.0]
    hips_world = base.root_positions + shift
    gaze_facts = None
    if sc.participant is not None and col["xi"].any():
        canon, trace = apply_gaze(canon, np.asarray(sc.participant.eye_m), col["xi"].astype(bool),
                                  geometry=HeadGeometry.from_rig(skeleton, rig_map), obstacles=sight_obstacles(sc),
                                  hips_world_m=hips_world, start="base")
        gaze_facts = trace.summary(0.8, timeline.fps)
    motion = from_canonical(canon, skeleton, rig_map)
    motion = replace(motion, root_positions=motion.root_positions + shift)
    if fps is not None and abs(fps - timeline.fps) > 1e-9:
        motion = resample(motion, fps)
    facts.update(gestures=[{"gesture": c.name, "start_frame": k, "start_s": round(k / timeline.fps, 3)} for c, k in layers],
                 gaze=gaze_facts, leg_length_m=round(legs, 4), frames=motion.n_frames, fps=motion.fps)
    return motion, facts


def foot_slide_report(motion: Motion, rig_map) -> dict:
    """Foot slide of the synthesised motion (``retarget.contacts.foot_slide``), JSON-ready."""
    from fva_blender.retarget.contacts import foot_slide

    rep = foot_slide(motion, rig_map).as_dict()
    return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v) for k, v in rep.items()}
