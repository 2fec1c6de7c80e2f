"""Where each foot is: footprints on the ground, the roll over heel and ball, and the swing between.

Everything here is in metres in BVH axes (Y up, walking along +Z, left = +X). A foot's stance is
one footprint held still: it lands on the heel with the toes up (heel rocker), lies flat, then
rolls over the ball joint while the heel rises (toe rocker). The heel rises as late as the leg
allows: once the hip has moved too far ahead for the leg to reach a flat foot, the foot pitches
exactly as much as needed, which is what makes a real heel come up. Between stances the ankle
follows a cubic Hermite curve whose end velocities match the stance's, plus a lift for clearance.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.synth.skeleton import BALL_OFFSET_M, HEEL_OFFSET_M, TOE_TIP_M

X_AXIS = np.array([1.0, 0.0, 0.0])

HEEL_ROCKER_END = 0.12   # fraction of stance when the forefoot comes down
REACH_FREE_AFTER = 0.30  # from here on the heel may rise when the leg cannot reach a flat foot
HEEL_OFF_SCHEDULED = 0.55  # the heel rises from here on even when the leg could still reach
MAX_HEEL_RISE_RAD = np.radians(85.0)
PRE_SWING_FROM = 0.75    # from here on the stance knee starts to bend towards toe-off
SWING_PITCH_DONE = 0.75  # fraction of swing by which the foot has its landing pitch
SWING_TOE_RELAX = 0.40   # fraction of swing by which the toes are back in line with the foot
RUN_OUT_S = 0.02         # time constant over which the foot's toe-off rotation dies out in swing
RUN_OUT_MAX_RAD = np.radians(8.0)   # ...and the most it may add to the pitch
TOE_CLEARANCE_M = 0.012  # the swing toes pass at least this far above their stance height

FLAT_BALL_HEIGHT_M = -HEEL_OFFSET_M[1] + BALL_OFFSET_M[1]   # ball joint height on a flat foot

HipFn = Callable[[np.ndarray], np.ndarray]  # times (N,) s -> hip joint positions (N, 3) m


@dataclass(frozen=True)
class FootSchedule:
    """The footprints of one foot.

    strike_times_s : (K,) heel-strike times, increasing.
    heel_points_m : (K, 3) where the heel touches the floor at each strike (y = 0).
    stance_s : duration of each stance.
    yaw_rad : toe-out angle about +Y (+ turns the toes towards +X).
    heel_strike_pitch_rad : foot pitch at heel strike (+ = toes up).
    toe_off_pitch_rad : scheduled foot pitch at toe-off (negative = heel up).
    reach_m : the longest hip-to-ankle distance the stance leg may take (mid-stance).
    toe_off_reach_m : the same at toe-off: shorter, so the knee is already bending (pre-swing).
    """

    strike_times_s: np.ndarray
    heel_points_m: np.ndarray
    stance_s: float
    yaw_rad: float
    heel_strike_pitch_rad: float
    toe_off_pitch_rad: float
    reach_m: float
    toe_off_reach_m: float

    def reach_at(self, s: np.ndarray) -> np.ndarray:
        """(N,) allowed hip-to-ankle distance at stance fraction ``s``: shortening in pre-swing."""
        w = _smoothstep((np.asarray(s, float) - PRE_SWING_FROM) / (1.0 - PRE_SWING_FROM))
        return self.reach_m + (self.toe_off_reach_m - self.reach_m) * w

    def yaw_matrix(self) -> np.ndarray:
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pitch_matrices(pitch_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about +X by ``-pitch`` (so + pitch lifts the toes, which point +Z)."""
    return rot.to_matrix(rot.from_axis_angle(X_AXIS, -np.asarray(pitch_rad, float)))


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _ball_points(sched: FootSchedule, k: np.ndarray) -> np.ndarray:
    """(N, 3) ball-joint positions while footprint ``k`` lies flat."""
    return sched.heel_points_m[k] + (BALL_OFFSET_M - HEEL_OFFSET_M) @ sched.yaw_matrix().T


def flat_ankles(sched: FootSchedule, k: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 3) ankle positions for stance fraction ``s`` while the heel is down (no heel rise)."""
    yaw = sched.yaw_matrix()
    u = np.clip(s / HEEL_ROCKER_END, 0.0, 1.0)
    pitch = sched.heel_strike_pitch_rad * (1.0 - _smoothstep(u))
    from_heel = np.einsum("ij,njk,k->ni", yaw, _pitch_matrices(pitch), -HEEL_OFFSET_M)
    return sched.heel_points_m[k] + from_heel


def _ankle_about_ball(sched: FootSchedule, ball: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    return ball + np.einsum("ij,njk,k->ni", sched.yaw_matrix(), _pitch_matrices(pitch), -BALL_OFFSET_M)


def _reach_pitch(sched: FootSchedule, ball: np.ndarray, hips: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(N,) the least heel rise (pitch <= 0) that brings the ankle within reach of the hip.

    Lifting the heel moves the ankle up and forward towards a hip that is ahead of the foot, so the
    hip-ankle distance falls monotonically with the heel rise and bisection finds it.
    """
    lo = np.zeros(len(ball))                 # heel-rise angle known to be too small (or enough)
    hi = np.full(len(ball), MAX_HEEL_RISE_RAD)
    need = np.linalg.norm(_ankle_about_ball(sched, ball, -lo) - hips, axis=1) > reach
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        far = np.linalg.norm(_ankle_about_ball(sched, ball, -mid) - hips, axis=1) > reach
        lo = np.where(far, mid, lo)
        hi = np.where(far, hi, mid)
    return np.where(need, -hi, 0.0)


def stance_state(sched: FootSchedule, k: np.ndarray, s: np.ndarray, hips: np.ndarray):
    """Ankle ``(N, 3)``, foot pitch ``(N,)`` and toe pitch relative to the foot ``(N,)`` in stance.

    k : (N,) footprint index; s : (N,) fraction of the stance in [0, 1]; hips : (N, 3) hip joint.
    """
    heel_down = flat_ankles(sched, k, s)
    u = np.clip(s / HEEL_ROCKER_END, 0.0, 1.0)
    heel_pitch = sched.heel_strike_pitch_rad * (1.0 - _smoothstep(u))
    w = np.clip((s - HEEL_OFF_SCHEDULED) / (1.0 - HEEL_OFF_SCHEDULED), 0.0, 1.0)
    scheduled = sched.toe_off_pitch_rad * w ** 1.5
    ball = _ball_points(sched, k)
    by_reach = np.where(s >= REACH_FREE_AFTER, _reach_pitch(sched, ball, hips, sched.reach_at(s)), 0.0)
    rise = np.minimum(scheduled, by_reach)   # both <= 0; the larger heel rise wins
    rolling = (s >= HEEL_ROCKER_END) & (rise < 0.0)
    pitch = np.where(rolling, rise, heel_pitch)
    ankle = np.where(rolling[:, None], _ankle_about_ball(sched, ball, pitch), heel_down)
    toe_rel = np.maximum(-pitch, 0.0)   # toes stay flat on the floor while the heel is up
    return ankle, pitch, toe_rel


def _stance_at_times(sched: FootSchedule, k: np.ndarray, t: np.ndarray, hip_at: HipFn):
    s = np.clip((t - sched.strike_times_s[k]) / sched.stance_s, 0.0, 1.0)
    return stance_state(sched, k, s, hip_at(t))


def foot_track(sched: FootSchedule, times_s: np.ndarray, hip_at: HipFn, clearance_m: float):
    """The foot over ``times_s (F,)``.

    Returns ankle positions ``(F, 3)``, foot pitch ``(F,)`` (+ = toes up), toe pitch relative to
    the foot ``(F,)`` (+ = toes bent up) and a stance flag ``(F,)``. ``times_s`` must lie after
    the first strike and before the last.
    """
    t = np.asarray(times_s, float)
    k = np.searchsorted(sched.strike_times_s, t, side="right") - 1
    if np.any(k < 0) or np.any(k >= len(sched.strike_times_s) - 1):
        raise ValueError("times outside the footprint schedule")
    s = (t - sched.strike_times_s[k]) / sched.stance_s
    stance = s < 1.0
    ankle, pitch, toe_rel = _stance_at_times(sched, k, t, hip_at)
    swing = ~stance
    if np.any(swing):
        a, p, tr = _swing(sched, k[swing], t[swing], hip_at, clearance_m)
        ankle[swing], pitch[swing], toe_rel[swing] = a, p, tr
    return ankle, pitch, toe_rel, stance


def _swing(sched: FootSchedule, k: np.ndarray, t: np.ndarray, hip_at: HipFn, clearance_m: float):
    """Swing from the toe-off of footprint ``k`` to the heel strike of footprint ``k + 1``."""
    dt = 1e-3
    t0 = sched.strike_times_s[k] + sched.stance_s
    t1 = sched.strike_times_s[k + 1]
    a0, p0, tr0 = _stance_at_times(sched, k, t0, hip_at)
    a_before, p_before, _ = _stance_at_times(sched, k, t0 - dt, hip_at)
    v0, pitch_rate0 = (a0 - a_before) / dt, (p0 - p_before) / dt
    a1, p1, _ = _stance_at_times(sched, k + 1, t1, hip_at)
    v1 = (_stance_at_times(sched, k + 1, t1 + dt, hip_at)[0] - a1) / dt
    d = (t1 - t0)[:, None]
    s = ((t - t0) / (t1 - t0))[:, None]
    ankle = _hermite(s, a0, d * v0, a1, d * v1)
    # Lift peaking at 40% of the swing (s^2 (1-s)^3 is flat at both ends, so velocities still match).
    ankle[:, 1] += clearance_m * (s[:, 0] ** 2 * (1 - s[:, 0]) ** 3) / (0.4**2 * 0.6**3)
    sw = s[:, 0]
    # The foot keeps rotating as it leaves the floor, its rate dying out over RUN_OUT_S, while it
    # blends to the landing pitch; the toes, flat on the floor at toe-off, straighten relative to
    # the foot the same way. Both start at the stance's end rates, so nothing snaps at toe-off.
    run_out = np.clip(pitch_rate0 * RUN_OUT_S, -RUN_OUT_MAX_RAD, RUN_OUT_MAX_RAD) \
        * (1.0 - np.exp(-(t - t0) / RUN_OUT_S))
    blend = _smoothstep(sw / SWING_PITCH_DONE)
    pitch = p0 + (p1 - p0) * blend + run_out * (1.0 - blend)
    relax = _smoothstep(sw / SWING_TOE_RELAX)
    toe_rel = np.maximum((tr0 - run_out) * (1.0 - relax), 0.0)
    ankle[:, 1] += _toe_lift(sched, ankle, pitch, toe_rel, sw)
    return ankle, pitch, toe_rel


def _hermite(s, p0, m0, p1, m1):
    """Cubic Hermite curve at ``s`` in [0, 1] from ``p0`` (tangent ``m0``) to ``p1`` (tangent ``m1``)."""
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _toe_lift(sched: FootSchedule, ankle: np.ndarray, pitch: np.ndarray, toe_rel: np.ndarray,
              s: np.ndarray) -> np.ndarray:
    """(N,) extra ankle height that keeps the ball and toe tip clear of the floor in swing.

    Just after toe-off the foot turns from heel-up towards its landing pitch, which swings the
    toes down about the ankle; without this lift they would dip through the floor. The required
    clearance is zero at both ends of the swing (sin shape), so the foot still lifts off and lands
    where the stance puts it.
    """
    yaw = sched.yaw_matrix()
    ball = ankle + np.einsum("ij,njk,k->ni", yaw, _pitch_matrices(pitch), BALL_OFFSET_M)
    tip = ball + np.einsum("ij,njk,k->ni", yaw, _pitch_matrices(pitch + toe_rel), TOE_TIP_M)
    floor = FLAT_BALL_HEIGHT_M + TOE_CLEARANCE_M * np.sin(np.pi * s)
    return np.maximum(0.0, np.maximum(floor - ball[:, 1], floor - tip[:, 1]))
