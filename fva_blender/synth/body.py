"""Pelvis, leg IK and upper body of the synthetic walker (metres, BVH axes: Y up, +Z forward, +X left).

Angles follow one rule: rotations are built from world-axis rotations ``R_axis(angle)``; about +X a
positive angle tips +Y towards +Z (forward lean, toes down), about +Y it turns +Z towards +X, about
+Z it raises +X. Orientation arrays are wxyz quaternions ``(F, 4)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.synth.style import GaitStyle

X_AXIS = np.array([1.0, 0.0, 0.0])
Y_AXIS = np.array([0.0, 1.0, 0.0])
Z_AXIS = np.array([0.0, 0.0, 1.0])


def axis_rot(axis: np.ndarray, angle_rad) -> np.ndarray:
    """``(..., 4)`` rotations about a fixed world axis."""
    return rot.from_axis_angle(axis, np.asarray(angle_rad, float))


def slerp_from(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    return rot.slerp(q0, q1, np.full(q0.shape[:-1], t))


def smooth_noise(rng: np.random.Generator, times_s: np.ndarray, sd: float, max_hz: float = 0.6) -> np.ndarray:
    """A slow random wobble ``(F,)`` with standard deviation ~``sd``: four random low sinusoids."""
    freqs = rng.uniform(0.1, max_hz, size=4)
    phases = rng.uniform(0.0, 2 * np.pi, size=4)
    waves = np.sin(2 * np.pi * freqs[None] * np.asarray(times_s)[:, None] + phases[None])
    return sd * waves.sum(axis=1) / np.sqrt(2.0)  # each sine has variance 1/2


@dataclass(frozen=True)
class PelvisPath:
    """The pelvis as a function of time: forward travel, sway, bounce, turn, list and tilt.

    phase0 : left-foot gait phase at t = 0 (0 = left heel strike). height_m : mean pelvis height.
    """

    style: GaitStyle
    phase0: float
    height_m: float = 0.0

    def phase(self, times_s: np.ndarray) -> np.ndarray:
        """Left-foot gait phase in cycles (unwrapped)."""
        return self.phase0 + np.asarray(times_s, float) / self.style.stride_period_s

    def at(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pelvis positions ``(N, 3)`` m and orientations ``(N, 4)``.

        The pelvis is highest at mid-stance (30% and 80% of the left cycle), lowest just after each
        heel strike; it shifts over the stance foot; it turns the leading leg's hip forward; the
        swing side drops (list) early in single support.
        """
        st = self.style
        ph = 2 * np.pi * self.phase(times_s)
        t = np.asarray(times_s, float)
        sway = 0.18 * st.step_width_m + 0.004
        pos = np.stack([
            sway * np.cos(ph - 2 * np.pi * 0.3),
            self.height_m + 0.5 * st.bounce_m * np.cos(2 * (ph - 2 * np.pi * 0.3)),
            st.speed_m_s * t,
        ], axis=1)
        turn = -0.5 * np.radians(st.pelvis_rotation_deg) * np.cos(ph)
        list_ = np.radians(3.5) * (st.bounce_m / 0.045) ** 0.5 * np.cos(ph - 2 * np.pi * 0.2)
        tilt = np.radians(1.5) * np.cos(2 * ph)
        q = rot.mul(rot.mul(axis_rot(Y_AXIS, turn), axis_rot(Z_AXIS, list_)), axis_rot(X_AXIS, tilt))
        return pos, q


def soft_reach(hip: np.ndarray, target: np.ndarray, start_m: float, limit_m: float) -> np.ndarray:
    """``target (N, 3)`` pulled towards ``hip`` so its distance eases into ``limit_m``.

    Distances up to ``start_m`` are kept; beyond, ``start + (limit - start) * tanh(excess / (limit -
    start))``, which is smooth, so a swing leg reaching forward decelerates into full extension
    instead of snapping straight against the IK's hard limit.
    """
    v = target - hip
    d = np.linalg.norm(v, axis=1)
    span = limit_m - start_m
    eased = np.where(d > start_m, start_m + span * np.tanh((d - start_m) / span), d)
    return hip + v * (eased / np.maximum(d, 1e-12))[:, None]


def two_bone_ik(hip: np.ndarray, ankle: np.ndarray, pole: np.ndarray, thigh_m: float, shin_m: float):
    """Analytic leg IK: world thigh orientation ``(N, 4)`` and knee flexion ``(N,)`` rad.

    The knee bends towards ``pole (N, 3)`` (where the knee points, i.e. the foot's forward
    direction). The leg's rest frame has the bone along -Y, forward +Z and the knee hinge along +X;
    the returned thigh orientation maps that frame so the ankle lands on ``ankle``, and the shin is
    the thigh rotated by +flexion about the thigh's X (which swings the foot backwards). Targets
    beyond reach are clamped to a 99.95% extended leg.
    """
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=1)
    d_c = np.clip(d, abs(thigh_m - shin_m) + 1e-6, 0.9995 * (thigh_m + shin_m))
    e = d_vec / d[:, None]
    w = pole - np.sum(pole * e, axis=1, keepdims=True) * e
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    cos_a = (thigh_m**2 + d_c**2 - shin_m**2) / (2 * thigh_m * d_c)
    alpha = np.arccos(np.clip(cos_a, -1.0, 1.0))
    thigh_dir = np.cos(alpha)[:, None] * e + np.sin(alpha)[:, None] * w
    cos_k = (thigh_m**2 + shin_m**2 - d_c**2) / (2 * thigh_m * shin_m)
    flexion = np.pi - np.arccos(np.clip(cos_k, -1.0, 1.0))
    y = -thigh_dir
    z = w - np.sum(w * thigh_dir, axis=1, keepdims=True) * thigh_dir
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(y, z)
    return rot.from_matrix(np.stack([x, y, z], axis=2)), flexion
