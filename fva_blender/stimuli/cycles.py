"""Gait cycles trimmed or looped to a common length (skeleton studies: every video equally long).

A walk longer than the target is cut; a shorter one is looped whole strides at a time: the loop
length is the stride period (from the gait's cadence) nudged to the frame whose pose best matches
the first frame, and each repeat continues the hips' travel where the previous one ended, so the
figure keeps walking instead of jumping back. Pure numpy on ``Motion`` arrays; inputs unchanged.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from fva_blender.core.motion import Motion


def stride_period_frames(cadence_steps_s: float, fps: float) -> int | None:
    """Frames per stride (two steps) at ``fps``; None when the cadence is unknown (NaN or <= 0)."""
    if not (math.isfinite(cadence_steps_s) and cadence_steps_s > 0):
        return None
    return max(2, int(round(2.0 / cadence_steps_s * fps)))


def best_loop_length(rotations: np.ndarray, period: int, slack: float = 0.15) -> int:
    """The loop length near ``period`` (±``slack``) whose pose is closest to frame 0's.

    rotations : (F, J, 4) wxyz. Closeness is the sum over joints of 1 - |q_0 . q_k|.
    """
    n = rotations.shape[0]
    lo = max(2, int(period * (1 - slack)))
    hi = min(n - 1, int(math.ceil(period * (1 + slack))))
    if hi < lo:
        return min(period, n)
    ks = np.arange(lo, hi + 1)
    dots = np.abs(np.einsum("kjc,jc->kj", rotations[ks], rotations[0]))
    return int(ks[np.argmin((1.0 - dots).sum(axis=1))])


def fit_length(motion: Motion, n_frames: int, period: int | None = None) -> Motion:
    """``motion`` cut or looped to exactly ``n_frames`` frames (see the module doc).

    period : stride length in frames, used to pick the loop; None loops the whole clip.
    """
    if n_frames < 1:
        raise ValueError("n_frames must be at least 1")
    if motion.n_frames >= n_frames:
        return motion.slice(0, n_frames)
    k = motion.n_frames if period is None else best_loop_length(motion.rotations, min(period, motion.n_frames))
    idx = np.arange(n_frames)
    laps, within = idx // k, idx % k
    root = motion.root_positions
    step = root[k % motion.n_frames] - root[0] if k < motion.n_frames else root[-1] - root[0] + (root[-1] - root[-2])
    step = np.array([step[0], step[1], 0.0])               # travel continues; height does not drift
    positions = root[within] + laps[:, None] * step[None]
    tr = None if motion.translations is None else motion.translations[within]
    meta = dict(motion.meta, looped={"loop_frames": int(k), "laps": int(laps[-1]) + 1, "frames": int(n_frames)})
    return replace(motion, rotations=motion.rotations[within], root_positions=positions, translations=tr, meta=meta)


def face_heading(canon, heading_deg: float = 0.0, min_travel: float = 0.3):
    """``canon`` (a CanonicalMotion) turned about +Z so that it travels along -Y rotated by
    ``heading_deg``: every gait of a set then walks the same way past the same camera.

    A clip that travels less than ``min_travel`` leg lengths is returned unchanged.
    """
    from fva_blender.core import rotations as rot

    travel = canon.hips_positions[-1, :2] - canon.hips_positions[0, :2]
    if float(np.hypot(*travel)) < min_travel:
        return canon
    want = math.radians(heading_deg) - math.pi / 2           # -Y is at -90 degrees from +X
    yaw = want - math.atan2(travel[1], travel[0])
    q = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(yaw))
    world = rot.mul(np.broadcast_to(q, canon.world_rotations.shape), canon.world_rotations)
    hips = rot.rotate(np.broadcast_to(q, canon.hips_positions.shape[:1] + (4,)), canon.hips_positions)
    return replace(canon, world_rotations=world, hips_positions=hips,
                   meta=dict(canon.meta, turned_deg=round(math.degrees(yaw), 3)))
