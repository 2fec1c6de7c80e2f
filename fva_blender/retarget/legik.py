"""Analytic two-bone IK for legs (hip -> knee -> ankle), batched over frames.

The knee stays in the plane the source knee bends in (``pole``), and never straightens past
``min_knee_deg`` of flexion: a target further away than that leg can reach is met as closely as
the straight-but-bent leg allows (callers lower the hips first so this is rare). Angles in
degrees, lengths in metres, arrays batched over the leading (frame) axis.
"""
from __future__ import annotations

import numpy as np

MIN_KNEE_DEG = 3.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def max_reach(thigh_m, shin_m, min_knee_deg: float = MIN_KNEE_DEG):
    """Hip-to-ankle distance of a leg flexed by exactly ``min_knee_deg`` (lengths: floats or ``(F,)``)."""
    c = np.cos(np.radians(min_knee_deg))
    return np.sqrt(thigh_m ** 2 + shin_m ** 2 + 2 * thigh_m * shin_m * c)


def knee_angle_deg(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """(...,) flexion of the knee: the angle between thigh and shin directions (0 = straight)."""
    a, b = _unit(knee - hip), _unit(ankle - knee)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def dot_cols(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F,) dot products of the columns of ``a, b (3, F)``, summed in the order ``np.einsum`` sums
    three products (x, z, then y), so results match the row-vector code to the last bit."""
    ab = a * b
    return (ab[0] + ab[2]) + ab[1]


def solve_two_bone(hip: np.ndarray, ankle_target: np.ndarray, pole: np.ndarray, thigh_m, shin_m,
                   min_knee_deg: float = MIN_KNEE_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Knee and reached ankle positions ``(F, 3)`` for hips ``(F, 3)`` and targets ``(F, 3)``.

    thigh_m, shin_m : segment lengths, floats or ``(F,)`` (several legs batched along F).
    pole : (F, 3) direction the knee should point to (any length, not along hip -> target).
    The ankle equals the target whenever the distance lies in [|thigh - shin|, max_reach].
    """
    hip, ankle_target, pole = np.broadcast_arrays(hip, ankle_target, pole)
    knee, ankle = solve_two_bone_cols(hip.T, ankle_target.T, pole.T, thigh_m, shin_m, min_knee_deg)
    return knee.T.copy(), ankle.T.copy()


def solve_two_bone_cols(hip: np.ndarray, ankle_target: np.ndarray, pole: np.ndarray, thigh_m, shin_m,
                        min_knee_deg: float = MIN_KNEE_DEG) -> tuple[np.ndarray, np.ndarray]:
    """``solve_two_bone`` on vectors stored as the columns of ``(3, F)`` arrays (returned likewise):
    numpy runs three long rows much faster than F rows of three."""
    reach = ankle_target - hip
    d_raw = np.sqrt(dot_cols(reach, reach))
    d = np.minimum(np.maximum(d_raw, abs(thigh_m - shin_m) + 1e-6), max_reach(thigh_m, shin_m, min_knee_deg))
    u = reach / np.maximum(d_raw, 1e-12)
    v = pole - dot_cols(pole, u) * u
    v /= np.maximum(np.sqrt(dot_cols(v, v)), 1e-12)
    cos_a = np.minimum(np.maximum((thigh_m ** 2 + d ** 2 - shin_m ** 2) / (2 * thigh_m * d), -1.0), 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    knee = hip + (thigh_m * cos_a) * u + (thigh_m * sin_a) * v
    return knee, hip + d * u


def hips_drop_m(hip: np.ndarray, ankle_target: np.ndarray, reach_m: float) -> np.ndarray:
    """(F,) how far the hip must come straight down so ``ankle_target`` is within ``reach_m``.

    Zero when already within reach; a target horizontally beyond reach gets the drop that brings
    the hip level with it (the best a vertical move can do).
    """
    rel_x, rel_y, rel_z = (hip[:, k] - ankle_target[:, k] for k in range(3))
    vertical = np.sqrt(np.maximum(reach_m ** 2 - (rel_x * rel_x + rel_y * rel_y), 0.0))
    return np.maximum(rel_z - vertical, 0.0)
