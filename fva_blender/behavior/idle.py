"""A standing idle clip on the canonical humanoid, so gestures and gaze can be shown without a gait.

Arms hang at the sides with slightly bent elbows; the chest rises with slow breathing; the weight
shifts from foot to foot with the feet planted (the legs tilt so the ankles stay put) and the upper
body stays upright. Everything is deterministic: the same arguments give the same clip.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from fva_blender.behavior.gestures import arm_world, ArmShape, mirror_x
from fva_blender.behavior.timing import check_positive, frame_times
from fva_blender.core import rotations as rot
from fva_blender.retarget.humanoid import CANONICAL_INDEX, CANONICAL_JOINTS, CanonicalMotion

# Right arm hanging, elbow bent ~10 degrees forward, palm facing the thigh.
_ARM_DOWN = ArmShape((-0.10, 0.03, -1.0), (-0.05, -0.14, -1.0), (-0.04, -0.10, -1.0), (1.0, 0.0, 0.0))
# Standing hips height in leg lengths (thigh + shin), as on a Mixamo-proportioned figure; the
# retargeting puts the feet on the floor, so this only needs to be about right.
STANDING_HIPS_LEG_LENGTHS = 1.17


def idle(duration_s: float = 4.0, fps: float = 30.0, *, heading_rad: float = 0.0, breathing_period_s: float = 4.0,
         breathing_deg: float = 1.2, sway_period_s: float = 7.0, sway_m: float = 0.012,
         leg_length_m: float = 0.89) -> CanonicalMotion:
    """Standing idle.

    duration_s, fps : clip length and rate (frames = floor(duration_s * fps) + 1).
    heading_rad : facing direction, a rotation about +Z from the canonical -Y (pi/2 faces +X).
    breathing_deg : peak chest extension per breath; sway_m : peak sideways hips shift (metres).
    leg_length_m : the figure's thigh + shin, used to turn the hips shift into leg tilt.
    Returns a CanonicalMotion with hips positions in leg lengths.
    """
    fps = check_positive("fps", fps)
    n = int(math.floor(check_positive("duration_s", duration_s) * fps + 1e-9)) + 1
    return idle_at(frame_times(n, fps), fps, heading_rad=heading_rad, breathing_period_s=breathing_period_s,
                   breathing_deg=breathing_deg, sway_period_s=sway_period_s, sway_m=sway_m, leg_length_m=leg_length_m)


@functools.lru_cache(maxsize=1)
def _arm_down() -> np.ndarray:
    """(4, 4) world rotations of the hanging right arm (shoulder, arm, forearm, hand) before breathing."""
    still = np.zeros(1)
    return np.stack([q[0] for q in arm_world(_ARM_DOWN, still, still)])


def idle_at(t_s: np.ndarray, fps: float = 30.0, *, heading_rad: float = 0.0, breathing_period_s: float = 4.0,
            breathing_deg: float = 1.2, sway_period_s: float = 7.0, sway_m: float = 0.012,
            leg_length_m: float = 0.89) -> CanonicalMotion:
    """The idle of :func:`idle` at the times ``t_s (n,)`` (seconds from its start), any n >= 1.

    The pose is a function of time alone, so a live runtime evaluates it frame by frame and gets
    exactly the frames of the whole clip.
    """
    t = np.asarray(t_s, float).reshape(-1)
    n = len(t)
    breath = np.sin(2.0 * math.pi * t / check_positive("breathing_period_s", breathing_period_s))
    sway = check_positive("sway_m", sway_m, allow_zero=True) * np.sin(
        2.0 * math.pi * t / check_positive("sway_period_s", sway_period_s))
    leg = check_positive("leg_length_m", leg_length_m)
    tilt = np.arcsin(np.clip(sway / leg, -1.0, 1.0))

    world = rot.identity((n, len(CANONICAL_JOINTS)))
    x_axis, y_axis = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    chest = rot.from_axis_angle(x_axis, -np.radians(breathing_deg) * 0.5 * (1.0 + breath))
    half_chest = rot.slerp(rot.identity((n,)), chest, 0.5)
    world[:, _SPINE1] = half_chest
    world[:, _SPINE2] = chest
    world[:, _NECK] = half_chest
    # Legs lean towards the planted ankles as the hips move sideways; feet stay flat.
    world[:, _LEGS] = rot.from_axis_angle(y_axis, tilt)[:, None]
    right = np.broadcast_to(_arm_down(), (n, 4, 4)).copy()
    shoulder_lift = np.radians(0.6) * 0.5 * (1.0 + breath)   # shoulders rise a little on the in-breath
    right[:, 0] = rot.from_axis_angle(y_axis, shoulder_lift)
    world[:, _RIGHT_ARM] = rot.mul(chest[:, None], right)
    world[:, _LEFT_ARM] = rot.mul(chest[:, None], mirror_x(right))

    heading = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.full(n, float(heading_rad)))
    world = rot.mul(heading[:, None], world)
    drop = leg * (1.0 - np.cos(tilt))
    local_hips = np.stack([sway, np.zeros(n), STANDING_HIPS_LEG_LENGTHS * leg - drop], axis=1)
    hips = rot.rotate(heading, local_hips) / leg
    meta = {"source": "procedural idle", "heading_rad": float(heading_rad), "sway_m": sway_m,
            "breathing_deg": breathing_deg}
    return CanonicalMotion(rot.make_continuous(world), hips, float(fps), leg, np.ones(len(CANONICAL_JOINTS), bool),
                           meta)


_SPINE1, _SPINE2, _NECK = (CANONICAL_INDEX[n] for n in ("spine1", "spine2", "neck"))
_LEGS = [CANONICAL_INDEX[f"{s}_{p}"] for s in ("left", "right") for p in ("upleg", "leg")]
_RIGHT_ARM = [CANONICAL_INDEX[f"right_{p}"] for p in ("shoulder", "arm", "forearm", "hand")]
_LEFT_ARM = [CANONICAL_INDEX[f"left_{p}"] for p in ("shoulder", "arm", "forearm", "hand")]
