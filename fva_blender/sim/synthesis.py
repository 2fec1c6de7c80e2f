"""The pieces of motion synthesis from a timeline (numpy only); ``sim.stream`` plays them.

- **Gait cycle** (:func:`gait_cycle`): the chosen gait BVH on the canonical humanoid, turned to
  walk along -Y, one stride picked where the pose at its end best matches its start, the
  remaining mismatch spread over the stride (a seamless loop), the forward travel removed;
  :func:`sample_cycle` reads it at a phase (distance walked / stride length: no ice-skating).
- The gait's walking speed on a rig (:func:`gait_speed_m_s`: the simulation's preferred speed),
  the line-of-sight boxes of a scenario, and the foot-slide report of a synthesised motion.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, resample
from fva_blender.errors import FVAError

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


def sample_cycle(cycle: GaitCycle, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, C, 4) and hips offsets (T, 3) at cycle phases (strides; wraps at 1)."""
    n = cycle.world_rotations.shape[0]
    x = (phase % 1.0) * n
    i0 = np.floor(x).astype(int) % n
    i1 = (i0 + 1) % n
    f = x - np.floor(x)
    q0 = cycle.world_rotations[i0]
    q1 = cycle.world_rotations[i1]
    q = rot.slerp(q0, q1, np.broadcast_to(f[:, None], q0.shape[:2]))
    return q, cycle.offsets[i0] * (1 - f[:, None]) + cycle.offsets[i1] * f[:, None]


def cycle_facts(cycle: GaitCycle, leg_length_m: float) -> dict:
    """A gait cycle's period, stride and speed on a figure of ``leg_length_m`` (JSON-ready)."""
    return {"period_s": round(cycle.period_s, 4), "stride_m": round(cycle.stride_legs * leg_length_m, 4),
            "speed_m_s": round(cycle.speed_m_s(leg_length_m), 4), "loop_error_deg": round(cycle.loop_error_deg, 3)}


def sight_obstacles(scenario) -> tuple:
    """The static obstacles as line-of-sight boxes (walls hide the participant from the agent)."""
    from fva_blender.behavior.visibility import Box

    return tuple(Box(b.x0, b.y0, b.x1, b.y1, b.height_m) for b in scenario.obstacles)


def foot_slide_report(motion: Motion, rig_map) -> dict:
    """Foot slide of the synthesised motion (``retarget.contacts.foot_slide``), JSON-ready."""
    from fva_blender.retarget.contacts import foot_slide

    rep = foot_slide(motion, rig_map).as_dict()
    return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v) for k, v in rep.items()}
