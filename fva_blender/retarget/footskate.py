"""Footskate cleanup of a retargeted motion: feet that meet the floor and stay where they land.

``clean_feet(motion, found, sole, mode)`` works on a motion already on the target skeleton
(world metres, Z up, as ``solve.from_canonical`` returns it) and changes only the legs and the
hips' height:

1. **Floor level.** Sole heights come from the character's :class:`~soles.SoleModel` (the lowest
   shoe point carried by the foot bone = heel, by the toe bone = toe). Captures stand on floors that
   are not quite level (CMU 02_01's rises 4 cm): a running 5th percentile (1.5 s) of the lower foot,
   smoothed, is taken off the hips' height, so the floor is z = 0 throughout.
2. **Contacts** (``detect_contacts``): heel and toe of each foot touch when their sole height and
   horizontal speed are small in units of the leg length (enter below ``HEIGHT_ON``/``SPEED_ON``,
   leave above ``HEIGHT_OFF``/``SPEED_OFF``: hysteresis). A foot is in stance while heel or toe
   touches; gaps shorter than ``MAX_GAP_S`` are closed, stances shorter than ``MIN_STANCE_S`` dropped
   (unless the clip cuts them), and a walk's moments with neither foot down (``MAX_FLIGHT_S`` at
   most: detection misses the first frames of a heel strike) join the next foot's stance.
3. **Targets.** In stance the foot's lowest sole point is put on z = 0 (``floor`` and ``lock``).
   ``lock`` also pins it: the foot keeps the yaw it had when the contact began, and the pivot (the
   sole under the ankle while the heel touches, under the ball once only the toe does) stays where
   it landed; at a pivot change the new pivot is pinned where it is then, so nothing jumps.
   Targets blend in over ``BLEND_S`` before a stance and out after it (smoothstep). On every frame
   the foot is kept out of the floor.
4. **Legs.** Hips are lowered (smoothly) where a leg could not reach its target without straightening
   past ``legik.MIN_KNEE_DEG``; then each leg is solved with analytic two-bone IK, the knee bending in
   the plane the source knee bends in. Thigh and shin turn by the shortest arc from their source
   directions (twist kept); foot and toe take their target orientations.

Every bone outside the legs keeps its source rotation, so mapped segments outside the legs keep
their source directions exactly; ``mode="off"`` returns the motion unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from scipy.ndimage import maximum_filter1d, percentile_filter, uniform_filter1d

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import FVAError, RigError
from fva_blender.retarget.contacts import SIDES, _runs
from fva_blender.retarget import legik
from fva_blender.retarget.soles import SoleModel

MODES = ("off", "floor", "lock")
# Contact thresholds, in leg lengths (thigh + shin) and leg lengths per second.
HEIGHT_ON, HEIGHT_OFF = 0.05, 0.08
SPEED_ON, SPEED_OFF = 0.6, 1.0
MIN_STANCE_S = 0.1
MAX_GAP_S = 0.05
MAX_FLIGHT_S = 0.15
BLEND_S = 0.1
SMOOTH_S = 0.1
FLOOR_WINDOW_S = 1.5
FLOOR_PERCENTILE = 50
HIPS_SMOOTH_S = 0.25
LEG_PARTS = ("upleg", "leg", "foot", "toe")


def check_mode(mode: str) -> str:
    """``mode`` if it is one of ``MODES``, else ``FVAError`` naming the choices."""
    if mode not in MODES:
        raise FVAError(f"unknown feet mode '{mode}'; expected one of {', '.join(MODES)}")
    return mode


@dataclass(frozen=True)
class Contacts:
    """touching : {side: (F, 2) bool} heel, toe. stance : {side: (F,) bool}. fps : frames per second."""

    touching: dict[str, np.ndarray]
    stance: dict[str, np.ndarray]
    fps: float

    def stances(self, side: str) -> list[tuple[int, int]]:
        """[(first frame, stop frame)) of each stance of ``side``."""
        cache = self.__dict__.setdefault("_runs", {})
        if side not in cache:
            cache[side] = [(int(a), int(b)) for a, b in _runs(self.stance[side])]
        return cache[side]

    def as_dict(self) -> dict:
        return {side: [list(r) for r in self.stances(side)] for side in SIDES}


def hysteresis(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """(F, ...) bool: on from a frame where ``enter`` holds until ``stay`` first fails."""
    enter, stay = enter.T, stay.T       # frames last: long rows
    stay = stay | enter
    idx = np.arange(stay.shape[-1])
    starts = stay.copy()
    starts[..., 1:] &= ~stay[..., :-1]
    run_start = np.maximum.accumulate(np.where(starts, idx, 0), axis=-1)
    last_enter = np.maximum.accumulate(np.where(enter, idx, -1), axis=-1)
    return (stay & (last_enter >= run_start)).T


def _close_gaps(mask: np.ndarray, max_gap: int, min_len: int) -> np.ndarray:
    runs = _runs(mask)
    merged = runs[:1]
    for a, b in runs[1:]:           # the gaps inside the clip lie between consecutive runs
        if a - merged[-1][1] <= max_gap:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    mask = np.zeros(len(mask), bool)
    for a, b in merged:
        if not (b - a < min_len and 0 < a and b < len(mask)):     # a clip may cut a stance short
            mask[a:b] = True
    return mask


def _close_flights(stance: dict[str, np.ndarray], max_gap: int) -> None:
    """A walk always has a foot down: frames where neither foot is in stance, for at most ``max_gap``
    frames, join the stance of the foot that lands next (in place)."""
    left, right = stance["left"], stance["right"]
    n = len(left)
    for a, b in _runs(~(left | right)):
        if 0 < a and b < n and b - a <= max_gap:
            for mask in (left, right):
                if mask[b]:
                    mask[a:b] = True


def detect_contacts(heights_m: dict[str, np.ndarray], points_m: dict[str, np.ndarray], fps: float,
                    leg_m: float) -> Contacts:
    """Stances from sole heights ``{side: (F, 2)}`` (heel, toe above the floor) and the horizontal
    paths ``{side: (F, 2, 2+)}`` (x, y, ...) of the same points (see the module doc for the thresholds)."""
    size = max(1, int(round(SMOOTH_S * fps)) | 1)
    n_pts = heights_m[SIDES[0]].shape[1]
    # Both feet at once, a row per side and point (x and y rows alternating): numpy runs a few long
    # rows much faster than many short ones.
    rows = np.array([points_m[s][:, k, c] for s in SIDES for k in range(n_pts) for c in (0, 1)]
                    + [heights_m[s][:, k] for s in SIDES for k in range(n_pts)])
    # (scipy's filters are given their output arrays: working out a new one's dtype costs them more
    # than filtering a clip's few rows)
    rows = uniform_filter1d(rows, size=size, axis=1, output=np.empty_like(rows), mode="nearest")
    xy, h = rows[:4 * n_pts], rows[4 * n_pts:]
    dp = xy[:, 1:] - xy[:, :-1]
    step = np.sqrt(dp[0::2] ** 2 + dp[1::2] ** 2)
    speed = np.concatenate([step[:, :1], 0.5 * (step[:, 1:] + step[:, :-1]), step[:, -1:]], axis=1) * (fps / leg_m)
    touch = hysteresis(((h < HEIGHT_ON * leg_m) & (speed < SPEED_ON)).T,
                       ((h < HEIGHT_OFF * leg_m) & (speed < SPEED_OFF)).T)      # (F, sides x points)
    touching = {s: touch[:, k * n_pts:(k + 1) * n_pts] for k, s in enumerate(SIDES)}
    max_gap, min_len = int(round(MAX_GAP_S * fps)), max(1, int(round(MIN_STANCE_S * fps)))
    stance = {s: _close_gaps(np.logical_or.reduce(t.T), max_gap, min_len) for s, t in touching.items()}
    _close_flights(stance, int(round(MAX_FLIGHT_S * fps)))
    touching = {s: t & stance[s][:, None] for s, t in touching.items()}
    return Contacts(touching, stance, float(fps))


@dataclass(frozen=True)
class _Leg:
    """Joint indices of one leg and its sole geometry in the foot's and toe's local frames."""

    upleg: int
    leg: int
    foot: int
    toe: int | None
    foot_local: np.ndarray      # (N, 3) sole points, foot frame
    toe_local: np.ndarray       # (M, 3) sole points, toe frame
    pivots_local: np.ndarray    # (2, 3) heel and ball pivots, foot frame
    toe_offset: np.ndarray      # (3,) toe joint in the foot frame
    thigh_front: np.ndarray     # (3,) the body's forward (-Y) at rest, thigh frame
    foot_rest: np.ndarray       # (4,) the foot's rest world rotation
    thigh_m: float
    shin_m: float

    @cached_property
    def carried(self) -> tuple[np.ndarray, np.ndarray]:
        """(N + M, 3) twice: each sole point's part carried by the foot bone (the point, or the toe
        joint for a toe point) and by the toe bone (zero, or the point), in their bones' frames."""
        m = len(self.toe_local)
        return (np.concatenate([self.foot_local, np.repeat(self.toe_offset[None], m, axis=0)]),
                np.concatenate([np.zeros_like(self.foot_local), self.toe_local]))


_LEGS_CACHE: dict = {}


def _cached_legs(sk: Skeleton, found: dict[str, int], sole: SoleModel) -> dict[str, _Leg]:
    """``_legs``, remembered for the last few (skeleton, sole) pairs: a batch of jobs retargets many
    clips onto one character. Entries hold their objects, so an id is never reused while cached."""
    key = (id(sk), id(sole), tuple(sorted(found.items())))
    hit = _LEGS_CACHE.get(key)
    if hit is not None and hit[0] is sk and hit[1] is sole:
        return hit[2]
    if len(_LEGS_CACHE) >= 8:
        _LEGS_CACHE.pop(next(iter(_LEGS_CACHE)))
    legs = _legs(sk, found, sole)
    _LEGS_CACHE[key] = (sk, sole, legs)
    return legs


def _legs(sk: Skeleton, found: dict[str, int], sole: SoleModel) -> dict[str, _Leg]:
    """Each leg's joints, segment lengths and sole geometry in its bones' frames."""
    rest_pos, rest_q = sk.rest_world()
    legs = {}
    for side in SIDES:
        j = {p: found.get(f"{side}_{p}") for p in LEG_PARTS}
        chain = [j["upleg"], j["leg"], j["foot"]] + ([j["toe"]] if j["toe"] is not None else [])
        if any(sk.parents[c] != p for p, c in zip(chain, chain[1:])):
            raise RigError(f"the {side} leg's bones must be parent and child (thigh, shin, foot, toe) for "
                           "the feet cleanup")
        qf = rot.conj(rest_q[j["foot"]])
        depth = sole.heights_m()[side]
        if j["toe"] is not None:
            toe_rel = rest_pos[j["toe"]] - rest_pos[j["foot"]]
            ball = toe_rel + [0.0, 0.0, -(depth["toe"] if np.isfinite(depth["toe"]) else depth["ankle"] + toe_rel[2])]
            toe_local = rot.rotate(rot.conj(rest_q[j["toe"]]), sole.toe_points[side])
        else:
            toe_rel = np.zeros(3)
            front = sole.foot_points[side][np.argmin(sole.foot_points[side][:, 1])]
            ball = np.array([front[0], front[1], -depth["ankle"]])
            toe_local = np.zeros((0, 3))
        pivots = np.stack([[0.0, 0.0, -depth["ankle"]], ball])
        legs[side] = _Leg(j["upleg"], j["leg"], j["foot"], j["toe"], rot.rotate(qf, sole.foot_points[side]),
                          toe_local, rot.rotate(qf, pivots), rot.rotate(qf, toe_rel),
                          rot.rotate(rot.conj(rest_q[j["upleg"]]), np.array([0.0, -1.0, 0.0])), rest_q[j["foot"]],
                          float(np.linalg.norm(sk.offsets[j["leg"]])), float(np.linalg.norm(sk.offsets[j["foot"]])))
    return legs


def _z_row(q: np.ndarray) -> np.ndarray:
    """(..., 3) bottom row of the rotation matrices of ``q (..., 4)``: ``z of rotate(q, v) = row . v``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0], out[..., 1], out[..., 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return out


def _sole_z(leg: _Leg, q_foot: np.ndarray, q_toe: np.ndarray | None) -> np.ndarray:
    """(F, N + M) heights of the sole points (foot's, then toe's) relative to the ankle joint.

    Turning a foot about the vertical changes none of them, so a yaw lock keeps them.
    """
    zf = _z_row(q_foot)
    heel = zf @ leg.foot_local.T
    if q_toe is None or len(leg.toe_local) == 0:
        return heel
    return np.concatenate([heel, (zf @ leg.toe_offset)[:, None] + _z_row(q_toe) @ leg.toe_local.T], axis=1)


def _matrices(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of unit ``q (..., 4)`` (``rot.to_matrix`` without its normalizing)."""
    w, x, y, z = np.ascontiguousarray(q.transpose((q.ndim - 1,) + tuple(range(q.ndim - 1))))   # contiguous components
    x2, y2, z2 = 2 * x, 2 * y, 2 * z
    xx, yy, zz, xy, xz, yz = x * x2, y * y2, z * z2, x * y2, x * z2, y * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = 1 - (yy + zz), xy - wz, xz + wy
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = xy + wz, 1 - (xx + zz), yz - wx
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = xz - wy, yz + wx, 1 - (xx + yy)
    return m


def _times_points(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(F, K, 3) points ``(K, 3)`` turned by each of the matrices ``m (F, 3, 3)`` (one 2-D product:
    numpy's stacked matmul is several times slower on 3 x 3 blocks)."""
    return (m.reshape(-1, 3) @ points.T).reshape(len(m), 3, len(points)).swapaxes(1, 2)


def _sole_frames(leg: _Leg, m_foot: np.ndarray, m_toe: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``_sole_z`` ``(F, N + M)`` and the heel and ball pivots' offsets from the ankle ``(F, 2, 3)``,
    from the foot's and toe's rotation matrices ``(F, 3, 3)``."""
    n, zf = len(leg.foot_local), m_foot[:, 2]
    pivots = _times_points(m_foot, leg.pivots_local)
    if m_toe is None or len(leg.toe_local) == 0:
        return zf @ leg.foot_local.T, pivots
    z = np.empty((len(zf), n + len(leg.toe_local)))
    z[:, :n] = zf @ leg.foot_local.T
    z[:, n:] = (zf @ leg.toe_offset)[:, None] + m_toe[:, 2] @ leg.toe_local.T
    return z, pivots


def _heel_toe(leg: _Leg, z: np.ndarray) -> np.ndarray:
    """(F, 2) lowest of the foot's and of the toe's sole points in ``_sole_z`` heights."""
    n = len(leg.foot_local)
    z = z.T.copy()          # numpy takes minima down long columns far faster than along short rows
    out = np.empty((2, z.shape[1]))         # stored as rows, for the same reason
    out[0] = np.minimum.reduce(z[:n])
    out[1] = np.minimum.reduce(z[n:]) if len(z) > n else out[0]
    return out.T


def _yaw_angle(q: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(F,) heading in radians of a bone turned by ``q (F, 4)`` from its ``rest (4,)`` world rotation:
    the twist about world Z of the change from rest (swing-twist decomposition). Taken on the change,
    not on ``q`` itself, so a bone whose rest frame lies on its side is not near the singularity."""
    rw, rx, ry, rz = rest       # w and z of rot.mul(q, rot.conj(rest)), as two dot products
    d = q @ np.array([[rw, rz], [-rx, ry], [-ry, -rx], [-rz, rw]])
    return 2.0 * np.arctan2(d[:, 1], d[:, 0])


_TURN_SIGNS = np.array([-1.0, -1.0, 1.0, 1.0])[:, None, None]


def _turned(c: np.ndarray, s: np.ndarray, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``Rz(theta) * q`` for ``c, s = cos(theta / 2), sin(theta / 2)`` ``(F,)`` and ``q (F, K, 4)``,
    into ``out`` when given (which may be ``q`` itself)."""
    rows = q.transpose(2, 1, 0)        # (4, K, F): w, x, y, z rows
    turned = c * rows + s * (rows.take([3, 2, 1, 0], axis=0) * _TURN_SIGNS)       # c q + s (-z, -y, x, w)
    out = np.empty(q.shape) if out is None else out
    out[...] = turned.transpose(2, 1, 0)
    return out


def _ownership(stances: list[tuple[int, int]], n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Blend weight ``(F,)`` and, per frame, the first frame of the stance that owns it.

    A stance owns its frames and ``k`` frames either side, weighted by a smoothstep ramp (1 inside);
    where two ramps overlap the larger weight wins. Frames of no stance get weight 0.
    """
    if not stances:
        return np.zeros(n), np.zeros(n, int)
    return _ownership_at(np.array(stances).T, np.arange(n), k)


def _ownership_at(stances: np.ndarray, f: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``_ownership`` of sorted, disjoint ``stances (2, S)`` (first, stop frames) on frames ``f``."""
    far = int(f[-1]) + 2 * k + 2 if len(f) else 0       # stances this far out have no ramp on f
    a, b = (np.concatenate([[-far], row, [2 * far]]) for row in stances)
    # Of the stances begun by frame f the last has the highest ramp (1 inside it, then ramping
    # out), and of those to come the next one (ramping in): only these two compete, the earlier
    # winning a tie as the first of equal weights should. Ramps are counted in steps of 1 / (k + 1),
    # at most k + 1. The stances added at both ends make "last" and "next" always exist.
    nxt = a.searchsorted(f, side="right")
    last = nxt - 1
    out = np.minimum(np.maximum(b.take(last) + k - f, 0), k + 1)
    into = np.maximum(f - a.take(nxt) + (k + 1), 0)
    take_next = into > out
    t = np.where(take_next, into, out) / (k + 1)
    w = t * t * (3 - 2 * t)
    return w, np.where(w > 0, a.take(np.where(take_next, nxt, last)), 0)


def _legs_ownership(runs: list[list[tuple[int, int]]], n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``_ownership`` of several legs at once, their ``n`` frames stacked (leg i on rows i*n to
    (i+1)*n): weights ``(L*n,)`` and the stacked row of each owning stance's first frame (leg i's
    own row i*n where none owns it). The legs are laid out far enough apart that no ramp reaches
    another leg's frames."""
    gap = n + 2 * k + 2
    spaced = [(a + i * gap, b + i * gap) for i, leg_runs in enumerate(runs) for a, b in leg_runs]
    rows = np.arange(len(runs) * n)
    leg = rows // n
    if not spaced:
        return np.zeros(len(leg)), leg * n
    w, first = _ownership_at(np.array(spaced).T, rows + leg * (gap - n), k)
    return w, np.where(w > 0, first - leg * (gap - n), leg * n)


def _candidate_offsets(leg: _Leg, q_foot: np.ndarray, q_toe: np.ndarray | None, frames: np.ndarray,
                       idx: np.ndarray) -> np.ndarray:
    """(n, 3) offsets from the ankle of sole points ``idx`` (foot points, then toe points) at ``frames``."""
    n_foot = len(leg.foot_local)
    on_toe = idx >= n_foot
    local = np.where(on_toe[:, None], leg.toe_offset, leg.foot_local[np.minimum(idx, n_foot - 1)])
    out = rot.rotate(q_foot[frames], local)
    if on_toe.any():
        out[on_toe] += rot.rotate(q_toe[frames[on_toe]], leg.toe_local[idx[on_toe] - n_foot])
    return out


def _turn_xy(cs: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(2, n) x and y rows of the horizontal vectors with x and y rows ``v (2, n)`` turned about Z by
    the angles whose cosines and sines are the rows of ``cs (2, n)``."""
    c, s = cs
    x, y = v
    out = np.empty((2, len(x)))
    out[0], out[1] = c * x - s * y, s * x + c * y
    return out


def _pinned_ankle_xy(at, turn: np.ndarray, ankle_xy: np.ndarray, first: np.ndarray,
                     owned: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(2, F) x and y rows of the ankle positions with the foot rolling on the floor without slipping.

    at : ``at(frames, idx)`` the x and y rows ``(2, n)`` of the offsets from the ankle of sole points
    ``idx`` at ``frames`` (``None``: every frame).
    pivot : (F,) index of the lowest sole point on each frame (foot points, then toe points). From
    one frame to the next the foot turns about that point, which stays where it is, so the ankle
    moves by the change of the pivot's offset. A stance starts from the source ankle on its first
    frame and accumulates these moves both ways (its ramps included). ``turn`` : (2, F) cosine and
    sine of the yaw turn applied to the foot. ``ankle_xy`` : (2, F) x and y rows. (Rows, not (F, 2)
    columns: numpy runs long rows much faster.)
    """
    n = ankle_xy.shape[1]
    inside = owned[1:] & owned[:-1] & (first[1:] == first[:-1])        # steps k-1 -> k inside a stance
    if not np.logical_or.reduce(inside):
        return ankle_xy.copy()
    current = _turn_xy(turn, at(None, pivot))            # each frame's pivot, on that frame
    step = current[:, :-1] - current[:, 1:]
    h = (inside & (pivot[1:] != pivot[:-1])).nonzero()[0] + 1        # ... where the pivot changes
    if len(h):
        # Where the pivot changes, the foot rolls about whichever of the old and the new pivot moves
        # less in the foot's frame over the step: a flat foot whose toe bone glitches for a frame
        # (xia_old_13_000 flips its toe 178 deg) must not be dragged by the glitching point.
        frames = np.concatenate([h - 1, h])
        other = _turn_xy(turn.take(frames, axis=1), at(frames, np.concatenate([pivot[h], pivot[h - 1]])))
        new = other[:, :len(h)] - current.take(h, axis=1)
        old = current.take(h - 1, axis=1) - other[:, len(h):]
        keep_old = old[0] * old[0] + old[1] * old[1] < new[0] * new[0] + new[1] * new[1]
        step[:, h - 1] = np.where(keep_old, old, new)
    total = np.zeros((2, n))
    np.where(inside, step, 0.0).cumsum(axis=1, out=total[:, 1:])
    return np.where(owned, ankle_xy.take(first, axis=1) + total - total.take(first, axis=1), ankle_xy)


def _foot_targets(legs: list[_Leg], contacts: Contacts, names: list[str], q_ends: np.ndarray, ankle: np.ndarray,
                  pivot: np.ndarray, at, mode: str):
    """Blended ankle x and y rows ``(2, L*F)`` and the blend weight ``(L*F,)`` of the legs ``names``
    stacked along the first axis (F frames each); their foot and toe world rotations ``q_ends
    (L*F, 2, 4)`` are turned in place.

    Locking turns the foot about the vertical by ``w`` times the yaw it gained since its stance
    began (``w`` the blend weight), which is the slerp between the source and the locked foot.
    """
    n = len(ankle) // len(legs)
    w, first = _legs_ownership([contacts.stances(s) for s in names], n, max(1, int(round(BLEND_S * contacts.fps))))
    ankle_xy = ankle[:, :2].T
    if mode != "lock":
        return ankle_xy, w
    yaw = np.concatenate([_yaw_angle(q_ends[k * n:(k + 1) * n, 0], g.foot_rest) for k, g in enumerate(legs)])
    theta = w * (np.mod(yaw.take(first) - yaw + np.pi, 2 * np.pi) - np.pi)
    c, s = np.cos(0.5 * theta), np.sin(0.5 * theta)
    _turned(c, s, q_ends, out=q_ends)        # foot and toe
    turn = np.array([c * c - s * s, 2 * c * s])        # cos, sin of theta
    pinned = _pinned_ankle_xy(at, turn, ankle_xy, first, w > 0, pivot)
    return ankle_xy + w * (pinned - ankle_xy), w


def _padding(k_own: int, k: int) -> list[int]:
    """Indices of ``k_own`` sole points followed by copies of point 0 up to ``k`` (the pivots index
    each leg's own points, so the copies only let legs with different point counts be stacked)."""
    return [*range(k_own)] + [0] * (k - k_own)


def _sole_points_at(ds: list, m_ends: np.ndarray, k: int):
    """``at(rows, idx)`` for the legs ``ds`` stacked along the frame axis (padded to ``k`` points):
    x and y rows ``(2, n)`` of the offsets from the ankle of sole points ``idx`` on stacked ``rows``
    (``None``: every row), from the legs' stacked foot (, toe) matrices ``m_ends`` (as
    ``_candidate_offsets``)."""
    n = len(ds[0].m_ends)
    m_foot = m_ends[:, 0, :2].transpose(1, 2, 0)     # (x and y rows, column, frame): only x, y are asked for
    m_toe = m_ends[:, 1, :2].transpose(1, 2, 0) if m_ends.shape[1] > 1 else None
    pads = [_padding(d.sole_z.shape[1], k) for d in ds]
    # (legs * k, 3) tables: row leg * k + idx is point idx of that leg
    foot_part = np.concatenate([d.leg.carried[0][pad] for d, pad in zip(ds, pads)])
    toe_part = np.concatenate([d.leg.carried[1][pad] for d, pad in zip(ds, pads)])
    first_point = (np.arange(len(ds)) * k).repeat(n)

    def at(rows: np.ndarray | None, idx: np.ndarray) -> np.ndarray:
        key = (first_point if rows is None else first_point[rows]) + idx
        out = _times_rows(m_foot if rows is None else m_foot[..., rows], foot_part.take(key, axis=0).T)
        if m_toe is not None:
            out += _times_rows(m_toe if rows is None else m_toe[..., rows], toe_part.take(key, axis=0).T)
        return out
    return at


def _times_rows(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(R, n)`` products of matrices ``m (R, 3, n)`` and vectors ``v (3, n)``, frame by frame, summed
    in the order ``np.einsum`` sums three products (x, z, then y; see ``legik.dot_cols``)."""
    return (m[:, 0] * v[0] + m[:, 2] * v[2]) + m[:, 1] * v[1]


def _floor_level(lowest_m: np.ndarray, fps: float) -> np.ndarray:
    """(F,) smooth floor height under a walk from the lower foot's sole height per frame."""
    window = max(3, int(round(FLOOR_WINDOW_S * fps)))
    level = percentile_filter(lowest_m, FLOOR_PERCENTILE, size=window, output=np.empty_like(lowest_m), mode="nearest")
    return uniform_filter1d(level, size=window, output=np.empty_like(level), mode="nearest")


def _smooth_drop(drop: np.ndarray, fps: float) -> np.ndarray:
    """A smooth curve at or above ``drop (F,)`` (max filter, then a box average of the same width)."""
    size = max(1, int(round(HIPS_SMOOTH_S * fps)) | 1)
    top = maximum_filter1d(drop, size=size, output=np.empty_like(drop), mode="nearest")
    return uniform_filter1d(top, size=size, output=np.empty_like(top), mode="nearest")


def _arc_times(u: np.ndarray, v: np.ndarray, q: np.ndarray) -> None:
    """``q (F, 4)`` := ``rot.mul(a, q)`` (in place) where ``a`` is the shortest arc taking ``u`` onto
    ``v`` (columns of ``(3, F)``, any lengths, never opposite here), written out (np.cross, a
    concatenation and the broadcasting product cost more than the arithmetic on a clip's frames)."""
    ux, uy, uz = u
    vx, vy, vz = v
    a = np.array([np.sqrt(legik.dot_cols(u, u) * legik.dot_cols(v, v)) + legik.dot_cols(u, v),
                  uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx])
    aw, ax, ay, az = a * (1.0 / np.sqrt(np.add.reduce(a * a)))       # summed row by row, w first
    bw, bx, by, bz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                                          aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _solve_legs(legs: list[_Leg], q: np.ndarray, p: np.ndarray, target: np.ndarray) -> None:
    """Thigh and shin world rotations ``q[:, 0:2]`` (in place) that put the ankles on ``target``.

    The legs are stacked along the first axis (F frames each): q : (L*F, 2+, 4) world rotations of
    thigh, shin, ...; p : (L*F, 3, 3) hip, knee, ankle positions; target : (3, L*F) its columns
    the targets. Vectors are worked on as columns of (3, L*F) arrays (``legik.solve_two_bone_cols``).
    """
    n = len(p) // len(legs)
    thigh_m, shin_m = ((getattr(legs[0], k) if all(getattr(g, k) == getattr(legs[0], k) for g in legs)
                        else np.repeat([getattr(g, k) for g in legs], n)) for k in ("thigh_m", "shin_m"))
    hip, knee_src, ankle_src = np.ascontiguousarray(p.transpose(1, 2, 0))
    reach, thigh = ankle_src - hip, knee_src - hip
    perp = thigh - (legik.dot_cols(thigh, reach) / np.maximum(legik.dot_cols(reach, reach), 1e-12)) * reach
    # the body's forward at rest turned with each thigh (one vector a leg, broadcast over its frames)
    front = rot.rotate(q[:, 0].reshape(len(legs), n, 4), np.array([g.thigh_front for g in legs])[:, None])
    front = front.reshape(-1, 3).T
    forward_bend = legik.dot_cols(perp, front) > 0
    pole = np.where(forward_bend, perp, 0.0) + 0.05 * np.asarray(thigh_m) * front
    knee, ankle = legik.solve_two_bone_cols(hip, target, pole, thigh_m, shin_m)
    m = len(q)
    both = np.concatenate([q[:, 0], q[:, 1]])           # thighs, then shins: one pass for both bones
    _arc_times(np.concatenate([thigh, ankle_src - knee_src], axis=1), np.concatenate([knee - hip, ankle - knee], axis=1),
               both)
    q[:, 0], q[:, 1] = both[:m], both[m:]


def _feet_report(mode: str, contacts: Contacts, leg_m: float, floor: np.ndarray, drop: np.ndarray,
                 sole: SoleModel) -> dict:
    return {"mode": mode, "contacts": contacts.as_dict(), "leg_length_m": round(leg_m, 4),
            "floor_level_m": [round(float(floor.min()), 4), round(float(floor.max()), 4)],
            "hips_lowered_max_m": round(float(drop.max()), 4), "sole": sole.as_dict()}


@dataclass
class _Group:
    """Legs with the same bones, stacked along the frame axis (leg k on rows k*F to (k+1)*F): world
    rotations ``q (L*F, J, 4)`` of thigh, shin, foot (, toe), positions ``p (L*F, 3, 3)`` of hip, knee,
    ankle and the foot's (, toe's) rotation matrices ``m_ends (L*F, J-2, 3, 3)``. The legs' ``_Side``
    arrays are views of these, so batched work needs no concatenation."""

    names: list[str]
    q: np.ndarray
    p: np.ndarray
    m_ends: np.ndarray


def _stacked(a: np.ndarray, joints: list[list[int]]) -> np.ndarray:
    """``a[:, joints[k]]`` ``(F, J, ...)`` of each leg k stacked along the frame axis: ``(L*F, J, ...)``,
    stored joint by joint (a joint's rows adjacent: the layout the per-joint arithmetic runs fastest on)."""
    n_legs, n_joints = len(joints), len(joints[0])
    # Fancy indexing along axis 1 stores the picked joints outermost, so the reshape is a view.
    picked = a[:, [joints[k][j] for j in range(n_joints) for k in range(n_legs)]]
    axes = (1, 0) + tuple(range(2, a.ndim))
    return picked.transpose(axes).reshape((n_joints, n_legs * a.shape[0]) + a.shape[2:]).transpose(axes)


def _groups(legs: dict[str, _Leg], world: np.ndarray, positions: np.ndarray) -> tuple[list[_Group], dict]:
    """The legs batched in groups of equal bones (both legs together unless only one has a toe) and
    each leg's ``_Side`` (views into its group's arrays)."""
    js = {s: [j for j in (g.upleg, g.leg, g.foot, g.toe) if j is not None] for s, g in legs.items()}
    order = list(legs)
    names = [order] if len({len(j) for j in js.values()}) == 1 else [[s] for s in order]
    groups, sides, n = [], {}, len(world)
    for group in names:
        q = _stacked(world, [js[s] for s in group])
        p = _stacked(positions, [js[s][:3] for s in group])
        m_ends = _matrices(q[:, 2:])
        groups.append(_Group(group, q, p, m_ends))
        for k, s in enumerate(group):
            rows, g = slice(k * n, (k + 1) * n), legs[s]
            m = m_ends[rows]
            sole_z, pivots = _sole_frames(g, m[:, 0], m[:, 1] if m.shape[1] > 1 else None)
            sides[s] = _Side(g, js[s], q[rows], p[rows], sole_z, pivots, m, _heel_toe(g, sole_z))
    return groups, sides


@dataclass
class _Side:
    """One leg's working arrays: world rotations ``q (F, 3|4, 4)`` of thigh, shin, foot (, toe),
    positions ``p (F, 3, 3)`` of hip, knee, ankle, the sole points' heights ``sole_z (F, N+M)``, the
    heel and ball pivots' offsets ``pivots (F, 2, 3)``, the foot's (, toe's) ``m_ends (F, 1|2, 3, 3)`` and
    ``heel_toe (F, 2)``, the lowest of the foot's and of the toe's points in ``sole_z``."""

    leg: _Leg
    joints: list[int]
    q: np.ndarray
    p: np.ndarray
    sole_z: np.ndarray
    pivots: np.ndarray
    m_ends: np.ndarray
    heel_toe: np.ndarray

    @property
    def q_toe(self) -> np.ndarray | None:
        return self.q[:, 3] if len(self.joints) > 3 else None


def _level_and_detect(sides: dict[str, _Side], fps: float, leg_m: float) -> tuple[np.ndarray, Contacts]:
    """Take the floor level off the legs' heights (in place); the floor level ``(F,)`` and the contacts."""
    heights = {s: d.p[:, 2, 2] + d.heel_toe.T for s, d in sides.items()}         # (2, F) rows
    lowest = [np.minimum(h[0], h[1]) for h in heights.values()]
    floor = _floor_level(lowest[0] if len(lowest) == 1 else np.minimum(*lowest), fps)
    points = {}
    for s, d in sides.items():
        d.p[..., 2] -= floor[:, None]
        # (F, pivot, xy) views of (pivot, xy, F) rows, which the detection reads row by row
        points[s] = (d.pivots[..., :2].transpose(1, 2, 0) + d.p[:, 2, :2].T).transpose(2, 0, 1)
    return floor, detect_contacts({s: (h - floor).T for s, h in heights.items()}, points, fps, leg_m)


def _plan(groups: list[_Group], sides: dict[str, _Side], contacts: Contacts, mode: str,
          fps: float) -> tuple[list, np.ndarray]:
    """Per group of legs the stacked ankle targets (before the hips come down) and foot/toe rotations
    (set in ``q``), and the smooth drop of the hips ``(F,)`` that lets planted legs reach."""
    n = len(contacts.stance[SIDES[0]])
    targets, drop = [], np.zeros(n)
    for gr in groups:
        group, ds, p = gr.names, [sides[s] for s in gr.names], gr.p
        k_pts = max(d.sole_z.shape[1] for d in ds)
        # the yaw lock leaves the sole heights as they were: lowest point and its depth per frame
        pivot = np.concatenate([d.sole_z.argmin(axis=1) for d in ds])
        lock_z = -np.concatenate([np.minimum(d.heel_toe[:, 0], d.heel_toe[:, 1]) for d in ds])    # at the pivot
        xy, w = _foot_targets([d.leg for d in ds], contacts, group, gr.q[:, 2:], p[:, 2], pivot,
                                      _sole_points_at(ds, gr.m_ends, k_pts), mode)
        planted = np.array([xy[0], xy[1], p[:, 2, 2] + w * (lock_z - p[:, 2, 2])]).T
        reach = [legik.max_reach(d.leg.thigh_m, d.leg.shin_m) for d in ds]
        reach = reach[0] if all(r == reach[0] for r in reach) else np.repeat(reach, n)
        need = np.where(w > 0, legik.hips_drop_m(p[:, 0], planted, reach), 0.0)
        drop = np.maximum(drop, np.maximum.reduce(need.reshape(len(ds), n)))
        targets.append((xy, w, lock_z))
    return targets, _smooth_drop(drop, fps)


def _solve(groups: list[_Group], legs: dict[str, _Leg], targets: list, drop: np.ndarray) -> None:
    """Lower the hips by ``drop`` and solve the legs onto their targets (``q`` in place)."""
    for gr, (xy, w, lock_z) in zip(groups, targets):
        p = gr.p
        p[..., 2] -= np.concatenate([drop] * len(gr.names))[:, None]
        z = p[:, 2, 2]
        _solve_legs([legs[s] for s in gr.names], gr.q, p,
                    np.array([xy[0], xy[1], np.maximum(z + w * (lock_z - z), lock_z)]))


def report_for_frames(report: dict, n_frames: int) -> dict:
    """``report`` (``meta["feet"]``) with its stances cut to the first ``n_frames`` frames."""
    if "contacts" not in report:
        return report
    cut = {s: [[a, min(b, n_frames)] for a, b in runs if a < n_frames] for s, runs in report["contacts"].items()}
    return dict(report, contacts=cut)


def clean_world(skeleton: Skeleton, world: np.ndarray, positions: np.ndarray, root: np.ndarray, fps: float,
                found: dict[str, int], sole: SoleModel, mode: str = "lock", *,
                in_place: bool = False) -> tuple[np.ndarray, np.ndarray, dict]:
    """The cleanup on FK arrays: world rotations ``(F, J, 4)`` and positions ``(F, J, 3)`` (metres,
    Z up) of a motion on ``skeleton`` and its root path ``(F, 3)``.

    Returns new world rotations (only the legs' joints differ), the new root path and the report
    (mode, stances as frame ranges, floor level taken off, hips lowered, sole facts).
    ``in_place``: the legs' new rotations are written into ``world`` itself, which is returned
    (for a caller whose ``world`` is its own temporary: it saves copying the whole array).
    """
    check_mode(mode)
    legs = _cached_legs(skeleton, found, sole)
    leg_m = sum(g.thigh_m + g.shin_m for g in legs.values()) / len(legs)
    groups, sides = _groups(legs, world, positions)
    floor, contacts = _level_and_detect(sides, fps, leg_m)
    targets, drop = _plan(groups, sides, contacts, mode, fps)
    _solve(groups, legs, targets, drop)
    out = world if in_place else world.copy()
    for d in sides.values():
        out[:, d.joints] = d.q
    root = root.copy()
    root[:, 2] -= floor + drop
    return out, root, _feet_report(mode, contacts, leg_m, floor, drop, sole)


def clean_feet(motion: Motion, found: dict[str, int], sole: SoleModel, mode: str = "lock") -> Motion:
    """``motion`` (target skeleton, basis rotations, root in world metres, Z up) with its feet on the
    floor (``floor``) and planted (``lock``); see the module doc. ``meta["feet"]`` holds the report."""
    check_mode(mode)
    if mode == "off":
        return replace(motion, meta=dict(motion.meta, feet={"mode": "off"}))
    positions, world = motion.fk()
    world_new, root, feet = clean_world(motion.skeleton, world, positions, motion.root_positions, motion.fps,
                                        found, sole, mode)
    sk = motion.skeleton
    js = [j for s in SIDES for j in (found[f"{s}_{p}"] for p in LEG_PARTS if f"{s}_{p}" in found)]
    local = rot.mul(rot.conj(world_new[:, sk.parents[js]]), world_new[:, js])
    basis = motion.rotations.copy()
    basis[:, js] = rot.make_continuous(rot.mul(rot.conj(sk.rest_rotations[js])[None], local))
    return replace(motion, rotations=basis, root_positions=root, meta=dict(motion.meta, feet=feet))
