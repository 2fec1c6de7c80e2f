"""``synthesize_gait``: a procedural walk on the CMU MotionBuilder-friendly skeleton.

The legs are driven by where the feet must be: footprints are laid on the ground one stride apart,
each stance foot is held on its footprint (rolling over heel and ball), and analytic two-bone IK
gives the hip and knee so the ankle lands exactly there. The pelvis advances at the walking speed,
bounces, sways, turns and lists; its height is the highest that lets the leading leg reach the
ground. The trunk counter-rotates, arms swing in counter-phase to the legs with elbow bend, and the
head holds the style's pitch. Randomness (start phase, footprint scatter, slow wobbles) comes only
from the generator built from ``seed``.
"""
from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.errors import FVAError
from fva_blender.synth.body import (
    X_AXIS, Y_AXIS, Z_AXIS, PelvisPath, axis_rot, slerp_from, smooth_noise, soft_reach, two_bone_ik,
)
from fva_blender.synth.feet import REACH_FREE_AFTER, FootSchedule, flat_ankles, foot_track
from fva_blender.synth.skeleton import (
    HEEL_OFFSET_M, HIP_HALF_WIDTH_M, PELVIS_HEIGHT_M, PELVIS_TO_HIP_M, SHIN_M, SPINE_SEGMENTS_M, THIGH_M,
    UNIT_M, walker_skeleton,
)
from fva_blender.synth.style import LEG_LENGTH_M, GaitStyle

REACH_FRACTION = 0.995      # stance knee never straighter than ~11 degrees of flexion
TOE_OFF_REACH_FRACTION = 0.985  # knee already bending (~20 degrees) at toe-off, as in pre-swing
HEEL_AHEAD_OF_HIP = 0.45   # at heel strike the flat-foot ankle is this many steps ahead of the pelvis
SWING_EASE_FROM = 0.985     # a swing leg reaching further than this (x leg length) eases into extension
TOE_OUT_DEG = 6.0
NOMINAL_STEP_M = 0.69       # the neutral style's step; foot angles and swing lift scale with step / this
SIDES = {"left": 1.0, "right": -1.0}


def duty_factor(speed_m_s: float) -> float:
    """Fraction of the gait cycle a foot is on the ground: ~0.64 when slow, ~0.59 when brisk."""
    return float(np.clip(0.68 - 0.055 * speed_m_s, 0.56, 0.66))


def _hip_fn(pelvis: PelvisPath, side: float):
    offset = np.array([side * HIP_HALF_WIDTH_M, -PELVIS_TO_HIP_M, 0.0])

    def hip_at(times_s: np.ndarray) -> np.ndarray:
        pos, q = pelvis.at(times_s)
        return pos + rot.rotate(q, np.broadcast_to(offset, pos.shape))
    return hip_at


def _schedule(style: GaitStyle, side: float, phase0: float, duration_s: float,
              rng: np.random.Generator) -> FootSchedule:
    """Footprints one stride apart, the right foot half a cycle after the left."""
    period = style.stride_period_s
    step = 0.5 * style.stride_m
    first = -phase0 + (0.0 if side > 0 else 0.5) - 2.0
    k = np.arange(int(np.ceil(duration_s / period)) + 5)
    times = (first + k) * period
    n = len(times)
    heels = np.zeros((n, 3))
    heels[:, 0] = side * 0.5 * style.step_width_m + rng.normal(0.0, 0.008, n)
    heels[:, 2] = style.speed_m_s * times + HEEL_AHEAD_OF_HIP * step + HEEL_OFFSET_M[2] + rng.normal(0.0, 0.01, n)
    rel_step = step / NOMINAL_STEP_M
    return FootSchedule(
        strike_times_s=times, heel_points_m=heels, stance_s=duty_factor(style.speed_m_s) * period,
        yaw_rad=side * np.radians(TOE_OUT_DEG),
        heel_strike_pitch_rad=np.radians(np.clip(17.0 * rel_step, 4.0, 24.0)),
        toe_off_pitch_rad=-np.radians(np.clip(28.0 * rel_step, 10.0, 40.0)),
        reach_m=REACH_FRACTION * LEG_LENGTH_M, toe_off_reach_m=TOE_OFF_REACH_FRACTION * LEG_LENGTH_M)


def _pelvis_height(pelvis: PelvisPath, schedules: dict, times_s: np.ndarray) -> float:
    """The highest mean pelvis height at which every early-stance leg still reaches its footprint."""
    limits = [PELVIS_HEIGHT_M - 0.5 * pelvis.style.bounce_m - 0.003]
    for side, sched in schedules.items():
        k = np.searchsorted(sched.strike_times_s, times_s, side="right") - 1
        s = (times_s - sched.strike_times_s[k]) / sched.stance_s
        early = s <= REACH_FREE_AFTER
        if not np.any(early):
            continue
        ankle = flat_ankles(sched, k[early], s[early])
        hip = _hip_fn(pelvis, SIDES[side])(times_s[early])       # with height_m = 0
        horiz2 = (hip[:, 0] - ankle[:, 0]) ** 2 + (hip[:, 2] - ankle[:, 2]) ** 2
        room = sched.reach_m ** 2 - horiz2
        if np.any(room <= 0):
            raise FVAError(f"gait style stride_m = {pelvis.style.stride_m} is too long for the walker's "
                           f"{LEG_LENGTH_M:.2f} m legs")
        limits.append(float(np.min(ankle[:, 1] - hip[:, 1] + np.sqrt(room))))
    return min(limits)


def _legs(pelvis: PelvisPath, schedules: dict, times_s: np.ndarray, style: GaitStyle) -> dict:
    """Local rotations ``(F, 4)`` of the leg joints, keyed by joint name."""
    _, pelvis_q = pelvis.at(times_s)
    clearance = 0.025 + 0.02 * 0.5 * style.stride_m / NOMINAL_STEP_M   # longer steps lift the foot more
    out = {}
    for side, sched in schedules.items():
        hip_at = _hip_fn(pelvis, SIDES[side])
        ankle, pitch, toe_rel, stance = foot_track(sched, times_s, hip_at, clearance)
        hips = hip_at(times_s)
        # Only the swing foot is eased: a stance foot must stay exactly on its footprint.
        ankle[~stance] = soft_reach(hips[~stance], ankle[~stance], SWING_EASE_FROM * LEG_LENGTH_M,
                                    0.9995 * LEG_LENGTH_M)
        yaw = axis_rot(Y_AXIS, np.full(len(times_s), sched.yaw_rad))
        foot_world = rot.mul(yaw, axis_rot(X_AXIS, -pitch))
        pole = rot.rotate(yaw, np.broadcast_to(Z_AXIS, ankle.shape))
        thigh, flexion = two_bone_ik(hips, ankle, pole, THIGH_M, SHIN_M)
        knee = axis_rot(X_AXIS, flexion)
        shin = rot.mul(thigh, knee)
        names = ("LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase") if side == "left" else \
            ("RHipJoint", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase")
        out[names[0]] = rot.identity((len(times_s),))
        out[names[1]] = rot.mul(rot.conj(pelvis_q), thigh)
        out[names[2]] = knee
        out[names[3]] = rot.mul(rot.conj(shin), foot_world)
        out[names[4]] = axis_rot(X_AXIS, -toe_rel)
    return out


# The lumbar and mid-spine segments take 35% and 70% of the chest's rotation; the hips -> neck line
# (what ``torso_lean_deg`` means) therefore leans by this length-weighted share of the chest's lean.
SPINE_SHARES = (0.35, 0.7, 1.0)
LEAN_SHARE = float(np.dot(SPINE_SHARES, SPINE_SEGMENTS_M) / np.sum(SPINE_SEGMENTS_M))


def _trunk_and_head(style: GaitStyle, pelvis_q: np.ndarray, phase: np.ndarray, times_s: np.ndarray,
                    rng: np.random.Generator) -> tuple[dict, np.ndarray]:
    """Local rotations of the spine, neck and head, and the chest's world orientation ``(F, 4)``."""
    ph = 2 * np.pi * phase
    turn = 0.4 * np.radians(style.pelvis_rotation_deg) * np.cos(ph) + smooth_noise(rng, times_s, np.radians(1.0))
    lean = np.radians(style.torso_lean_deg) / LEAN_SHARE + np.radians(0.7) * np.cos(2 * ph) \
        + smooth_noise(rng, times_s, np.radians(0.6))
    side_bend = -np.radians(1.5) * np.cos(ph - 2 * np.pi * 0.2)
    chest = rot.mul(rot.mul(axis_rot(Y_AXIS, turn), axis_rot(Z_AXIS, side_bend)), axis_rot(X_AXIS, lean))
    lower = slerp_from(pelvis_q, chest, SPINE_SHARES[0])
    mid = slerp_from(pelvis_q, chest, SPINE_SHARES[1])
    head_turn = 0.15 * turn + smooth_noise(rng, times_s, np.radians(2.0), max_hz=0.4)
    head_pitch = np.radians(style.head_pitch_deg) + smooth_noise(rng, times_s, np.radians(1.5), max_hz=0.4)
    head = rot.mul(axis_rot(Y_AXIS, head_turn), axis_rot(X_AXIS, -head_pitch))
    neck = slerp_from(chest, head, 0.35)
    neck1 = slerp_from(chest, head, 0.7)
    local = {
        "LowerBack": rot.mul(rot.conj(pelvis_q), lower),
        "Spine": rot.mul(rot.conj(lower), mid),
        "Spine1": rot.mul(rot.conj(mid), chest),
        "Neck": rot.mul(rot.conj(chest), neck),
        "Neck1": rot.mul(rot.conj(neck), neck1),
        "Head": rot.mul(rot.conj(neck1), head),
    }
    return local, chest


def _arms(style: GaitStyle, chest: np.ndarray, phase: np.ndarray, times_s: np.ndarray,
          rng: np.random.Generator) -> dict:
    """Local rotations of shoulders, arms, forearms, hands and fingers.

    Each arm hangs a little away from the body and swings about the lateral axis in counter-phase
    to its own leg (the left arm is forward when the right heel strikes), slightly lagging it; the
    elbow bends more as the arm comes forward.
    """
    n = len(times_s)
    ph = 2 * np.pi * phase
    amp = 0.5 * np.radians(style.arm_swing_deg) * (1.0 + smooth_noise(rng, times_s, 0.04))
    offset = -0.1 * np.radians(style.arm_swing_deg)
    slump = np.radians(style.shoulder_slump_deg)
    carry = 0.3 * np.radians(style.torso_lean_deg)
    out = {}
    for side, sign, names in (
        ("left", 1.0, ("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase",
                       "LeftHandIndex1", "LThumb")),
        ("right", -1.0, ("RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightFingerBase",
                         "RightHandIndex1", "RThumb")),
    ):
        swing = offset + amp * np.cos(ph - (np.pi if side == "left" else 0.0) - 2 * np.pi * 0.04)
        shoulder = rot.mul(axis_rot(Y_AXIS, np.full(n, -sign * slump)),
                           axis_rot(Z_AXIS, np.full(n, -sign * 0.5 * slump)))
        shoulder_world = rot.mul(chest, shoulder)
        abduction = np.radians(9.0) + 0.2 * slump
        hang = axis_rot(Z_AXIS, np.full(n, -sign * (np.pi / 2 - abduction)))
        arm_world = rot.mul(rot.mul(axis_rot(Y_AXIS, rot.to_euler(chest, "YXZ")[:, 0]),
                                    axis_rot(X_AXIS, -(swing + carry))), hang)
        flex = np.maximum(np.radians(style.elbow_flexion_deg) + 0.35 * (swing - offset), np.radians(2.0))
        out[names[0]] = shoulder
        out[names[1]] = rot.mul(rot.conj(shoulder_world), arm_world)
        out[names[2]] = axis_rot(Y_AXIS, -sign * flex)
        out[names[3]] = axis_rot(Z_AXIS, np.full(n, -sign * np.radians(8.0)))
        out[names[4]] = axis_rot(Z_AXIS, np.full(n, -sign * np.radians(20.0)))
        out[names[5]] = axis_rot(Z_AXIS, np.full(n, -sign * np.radians(25.0)))
        out[names[6]] = rot.identity((n,))
    return out


def _generator(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def synthesize_gait(style: GaitStyle, *, duration_s: float, fps: float = 120.0, seed) -> Motion:
    """A straight walk along +Z in the CMU MB layout (BVH axes, file units of 0.056444 m).

    style : how to walk (validated; ``FVAError`` names a bad field).
    duration_s : clip length; ``round(duration_s * fps)`` frames.
    seed : int or ``numpy.random.Generator``; the same seed gives the same motion.
    Returns a ``Motion`` with rotations ``(F, 31, 4)`` and root positions ``(F, 3)`` in file units,
    starting at z = 0 at the walking speed, feet on the floor (y = 0).
    """
    style = style.validate()
    if not (0.25 <= duration_s <= 600.0) or not (10.0 <= fps <= 1000.0):
        raise FVAError(f"duration_s must be 0.25-600 and fps 10-1000; got {duration_s} s at {fps} fps")
    rng = _generator(seed)
    n = int(round(duration_s * fps))
    times = np.arange(n) / fps
    phase0 = float(rng.uniform(0.0, 1.0))
    pelvis = PelvisPath(style, phase0)
    schedules = {side: _schedule(style, s, phase0, duration_s, rng) for side, s in SIDES.items()}
    pelvis = replace(pelvis, height_m=_pelvis_height(pelvis, schedules, times))
    pelvis_pos, pelvis_q = pelvis.at(times)
    phase = pelvis.phase(times)
    local = _legs(pelvis, schedules, times, style)
    trunk, chest = _trunk_and_head(style, pelvis_q, phase, times, rng)
    local.update(trunk)
    local.update(_arms(style, chest, phase, times, rng))
    skeleton = walker_skeleton()
    local["Hips"] = pelvis_q
    rotations = np.stack([local[name] for name in skeleton.names], axis=1)
    meta = {"generator": "fva_blender.synth", "style": asdict(style), "seed": None if isinstance(
        seed, np.random.Generator) else int(seed), "pelvis_height_m": pelvis.height_m}
    return Motion(skeleton, rot.make_continuous(rot.normalize(rotations)), pelvis_pos / UNIT_M, float(fps),
                  meta=meta)
