"""The footskate cleanup's stage 2: which frames each foot stands on (``footskate`` module doc).

Heel and toe of each foot touch when their sole height and horizontal speed are small in units of
the leg length (enter below ``HEIGHT_ON``/``SPEED_ON``, leave above ``HEIGHT_OFF``/``SPEED_OFF``:
hysteresis). A foot is in stance while heel or toe touches; gaps shorter than ``MAX_GAP_S`` are
closed, stances shorter than ``MIN_STANCE_S`` dropped (unless the clip cuts them), and a walk's
moments with neither foot down (``MAX_FLIGHT_S`` at most: detection misses the first frames of a
heel strike) join the next foot's stance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from fva_blender.retarget.stances import SIDES, runs

# Contact thresholds, in leg lengths (thigh + shin) and leg lengths per second.
HEIGHT_ON, HEIGHT_OFF = 0.05, 0.08
SPEED_ON, SPEED_OFF = 0.6, 1.0
MIN_STANCE_S = 0.1
MAX_GAP_S = 0.05
MAX_FLIGHT_S = 0.15
SMOOTH_S = 0.1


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
            cache[side] = [(int(a), int(b)) for a, b in runs(self.stance[side])]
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
    spans = runs(mask)
    merged = spans[:1]
    for a, b in spans[1:]:           # the gaps inside the clip lie between consecutive runs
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
    for a, b in runs(~(left | right)):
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
