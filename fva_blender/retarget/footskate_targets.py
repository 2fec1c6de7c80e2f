"""The footskate cleanup's stage 3: where each ankle goes, and how far the hips come down (``footskate``).

In stance the foot's lowest sole point is put on z = 0 (``floor`` and ``lock``). ``lock`` also pins
it: the foot keeps the yaw it had when the contact began, and the pivot (the lowest sole point)
stays where it landed, the foot rolling on the floor without slipping; at a pivot change the new
pivot is pinned where it is then, so nothing jumps. Targets blend in over ``BLEND_S`` before a
stance and out after it (smoothstep). ``plan`` also gives the smooth drop of the hips that lets a
planted leg reach its target without straightening past ``legik.MIN_KNEE_DEG``.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from fva_blender.core import rotations as rot
from fva_blender.retarget import legik
from fva_blender.retarget.footskate_contacts import Contacts
from fva_blender.retarget.footskate_legs import Group, Leg, Side
from fva_blender.retarget.stances import SIDES

BLEND_S = 0.1
HIPS_SMOOTH_S = 0.25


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


def _candidate_offsets(leg: Leg, q_foot: np.ndarray, q_toe: np.ndarray | None, frames: np.ndarray,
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


def _foot_targets(legs: list[Leg], contacts: Contacts, names: list[str], q_ends: np.ndarray, ankle: np.ndarray,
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


def _smooth_drop(drop: np.ndarray, fps: float) -> np.ndarray:
    """A smooth curve at or above ``drop (F,)`` (max filter, then a box average of the same width)."""
    size = max(1, int(round(HIPS_SMOOTH_S * fps)) | 1)
    top = maximum_filter1d(drop, size=size, output=np.empty_like(drop), mode="nearest")
    return uniform_filter1d(top, size=size, output=np.empty_like(top), mode="nearest")


def plan(groups: list[Group], sides: dict[str, Side], contacts: Contacts, mode: str,
         fps: float, limit_m: float) -> tuple[list, np.ndarray, np.ndarray]:
    """Per group of legs the stacked ankle targets (before the hips come down) and foot/toe rotations
    (set in ``q``), the smooth drop of the hips ``(F,)`` that lets planted legs reach, at most
    ``limit_m``, and the frames ``(F,)`` where that limit held the hips up (there a pin gives
    way: ``footskate_legs.lower_and_solve``)."""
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
    wanted = _smooth_drop(drop, fps)
    return targets, np.minimum(wanted, limit_m), wanted > limit_m
