"""Gait features of any humanoid motion, from forward kinematics in world metres (Z up).

``gait_features(motion)`` returns, as plain floats:

- ``speed_m_s`` — walking speed: the hips' horizontal displacement over every 1 s window (the whole
  clip when shorter), averaged over windows. Windows of a second average out the pelvis's
  side-to-side sway without flattening a curved path.
- ``cadence_steps_s`` — steps per second, ``2 / T`` for the stride period ``T``: the lag of the
  first autocorrelation peak (after the first zero crossing, between 0.6 and 2.6 s, refined by a
  parabola) of the left-minus-right ankle distance along the direction of travel, a signal that
  repeats once per stride. NaN when the clip holds less than ~1.5 strides or no rhythm.
- ``stride_norm`` — stride length over leg length: ``speed_m_s * T / leg_length_m``, the leg
  length being the rest thigh + shin (hip to ankle joint centres).
- ``arm_swing_deg`` — peak-to-peak (5th to 95th percentile) forward/backward swing of the upper
  arm (shoulder joint -> elbow), as the angle from hanging straight down measured in the body's
  sagittal plane, averaged over both arms.
- ``head_pitch_deg`` — mean elevation of the head's facing direction (the rest facing rotated by
  the head joint's change from rest), + = looking up.
- ``torso_lean_deg`` — mean angle of the hips -> neck segment from vertical in the sagittal plane,
  + = leaning forward.

The body's forward direction, frame by frame, is horizontal and perpendicular to the line between
the hip joints (left minus right, crossed with up); the sagittal plane is spanned by it and up.
"""
from __future__ import annotations

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.retarget.contacts import WorldFK, world_fk
from fva_blender.retarget.maps import RigMap

UP = np.array([0.0, 0.0, 1.0])
REST_FACING = np.array([0.0, -1.0, 0.0])   # a figure at rest faces -Y (core conventions)
SPEED_WINDOW_S = 1.0
STRIDE_PERIOD_RANGE_S = (0.6, 2.6)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def body_forward(fk: WorldFK) -> np.ndarray:
    """(F, 3) horizontal unit forward direction of the pelvis on each frame."""
    p = fk.positions_m
    lateral = p[:, fk.found["left_upleg"]] - p[:, fk.found["right_upleg"]]
    return _unit(np.cross(lateral, UP))


def walking_speed_m_s(hips_m: np.ndarray, fps: float) -> float:
    """Mean horizontal displacement of ``hips_m (F, 3)`` over 1 s windows, per second."""
    n = len(hips_m)
    w = min(int(round(SPEED_WINDOW_S * fps)), n - 1)
    if w < 1:
        return float("nan")
    disp = np.linalg.norm(hips_m[w:, :2] - hips_m[:-w, :2], axis=1)
    return float(disp.mean() * fps / w)


def stride_period_s(signal: np.ndarray, fps: float) -> float:
    """Period in seconds of a once-per-stride signal ``(F,)`` by autocorrelation; NaN if none."""
    x = signal - signal.mean()
    n = len(x)
    lo, hi = (int(round(t * fps)) for t in STRIDE_PERIOD_RANGE_S)
    hi = min(hi, int(n / 1.5))
    if hi <= lo or not np.any(x):
        return float("nan")
    spectrum = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    ac = ac / (ac[0] * (n - np.arange(n)) / n)            # unbiased, 1 at lag 0
    below = np.flatnonzero(ac[:hi] < 0)
    if len(below) == 0:
        return float("nan")
    start = max(lo, below[0])
    seg = ac[start:hi + 1]
    peaks = np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:]) & (seg[1:-1] > 0.3)) + 1
    if len(peaks) == 0:
        return float("nan")
    k = start + peaks[0]
    a, b, c = ac[k - 1], ac[k], ac[k + 1]
    denom = a - 2 * b + c
    shift = 0.5 * (a - c) / denom if denom != 0 else 0.0
    return float((k + np.clip(shift, -0.5, 0.5)) / fps)


def _sagittal_angle_deg(v: np.ndarray, forward: np.ndarray, *, from_down: bool) -> np.ndarray:
    """(F,) angle of ``v`` in the sagittal plane, from straight down (or up), + = forward."""
    f = np.sum(v * forward, axis=1)
    u = v @ UP
    return np.degrees(np.arctan2(f, -u if from_down else u))


def gait_features(motion: Motion, rig_map: RigMap | None = None) -> dict[str, float]:
    """The six gait features of ``motion`` (see the module doc for units and definitions)."""
    fk = world_fk(motion, rig_map)
    p, q, found = fk.positions_m, fk.orientations, fk.found
    forward = body_forward(fk)
    hips = p[:, found["hips"]]
    speed = walking_speed_m_s(hips, fk.fps)
    travel = hips[-1] - hips[0]
    travel[2] = 0.0
    heading = _unit(travel) if np.linalg.norm(travel) > 0.1 else _unit(forward.mean(axis=0))
    ankles = p[:, found["left_foot"]] - p[:, found["right_foot"]]
    period = stride_period_s(ankles @ heading, fk.fps)
    swings = []
    for side in ("left", "right"):
        upper = p[:, found[f"{side}_forearm"]] - p[:, found[f"{side}_arm"]]
        angle = _sagittal_angle_deg(upper, forward, from_down=True)
        swings.append(np.percentile(angle, 95) - np.percentile(angle, 5))
    head = found["head"]
    change = rot.mul(q[:, head], rot.conj(fk.rest_orientations[head])[None])
    facing = rot.rotate(change, np.broadcast_to(REST_FACING, (len(q), 3)))
    head_pitch = np.degrees(np.arcsin(np.clip(facing @ UP, -1.0, 1.0)))
    trunk = p[:, found["neck"]] - hips
    lean = _sagittal_angle_deg(trunk, forward, from_down=False)
    return {
        "speed_m_s": speed,
        "cadence_steps_s": 2.0 / period,
        "stride_norm": speed * period / fk.leg_length_m,
        "arm_swing_deg": float(np.mean(swings)),
        "head_pitch_deg": float(head_pitch.mean()),
        "torso_lean_deg": float(lean.mean()),
    }
