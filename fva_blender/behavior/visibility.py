"""Line of sight between an agent's eyes and the user's eye past static obstacles.

Obstacles are footprints in the ground plane (axis-aligned boxes or circles, metres, Z-up) extruded
from the floor up to ``height_m`` (default: infinitely tall walls/pillars). A sight line is blocked
when the 3D segment eye -> user passes through an obstacle's volume: its ground-plane projection
crosses the footprint while the segment is still below the obstacle's top there.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from fva_blender.behavior.timing import GestureError


@dataclass(frozen=True)
class Box:
    """Axis-aligned footprint ``[x_min, x_max] x [y_min, y_max]`` (metres), ``height_m`` tall."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float
    height_m: float = math.inf

    def __post_init__(self):
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise GestureError(f"box obstacle needs x_min < x_max and y_min < y_max, got {self}")
        if not self.height_m > 0:
            raise GestureError(f"obstacle height_m must be > 0, got {self.height_m!r}")

    def crossing(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interval ``[t0, t1]`` (each (F,)) of segment parameters inside the footprint (slab method)."""
        d = b - a
        t0 = np.zeros(a.shape[0])
        t1 = np.ones(a.shape[0])
        for k, (lo, hi) in enumerate(((self.x_min, self.x_max), (self.y_min, self.y_max))):
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (lo - a[:, k]) / d[:, k]
                tb = (hi - a[:, k]) / d[:, k]
            parallel = np.abs(d[:, k]) < 1e-12
            inside = (a[:, k] >= lo) & (a[:, k] <= hi)
            near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
            far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
            t0 = np.maximum(t0, near)
            t1 = np.minimum(t1, far)
        return t0, t1


@dataclass(frozen=True)
class Circle:
    """Circular footprint of ``radius_m`` around ``(x, y)`` (metres), ``height_m`` tall."""

    x: float
    y: float
    radius_m: float
    height_m: float = math.inf

    def __post_init__(self):
        if not self.radius_m > 0:
            raise GestureError(f"circle obstacle radius_m must be > 0, got {self.radius_m!r}")
        if not self.height_m > 0:
            raise GestureError(f"obstacle height_m must be > 0, got {self.height_m!r}")

    def crossing(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interval ``[t0, t1]`` of segment parameters within the circle (empty when t0 > t1)."""
        d = b[:, :2] - a[:, :2]
        m = a[:, :2] - np.array([self.x, self.y])
        qa = np.sum(d * d, axis=1)
        qb = 2.0 * np.sum(m * d, axis=1)
        qc = np.sum(m * m, axis=1) - self.radius_m ** 2
        disc = qb * qb - 4.0 * qa * qc
        ok = (disc >= 0) & (qa > 1e-18)
        root = np.sqrt(np.where(ok, disc, 0.0))
        qa_safe = np.where(qa > 1e-18, qa, 1.0)
        t0 = np.where(ok, (-qb - root) / (2 * qa_safe), np.where(qc <= 0, 0.0, np.inf))
        t1 = np.where(ok, (-qb + root) / (2 * qa_safe), np.where(qc <= 0, 1.0, -np.inf))
        return np.maximum(t0, 0.0), np.minimum(t1, 1.0)


Obstacle = Box | Circle


@functools.lru_cache(maxsize=32)
def _box_arrays(boxes: tuple[Box, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower and upper corners (2, 1, B) and heights (B,) of ``boxes`` (a scene's are fixed)."""
    lo = np.array([[bx.x_min, bx.y_min] for bx in boxes]).T[:, None]
    hi = np.array([[bx.x_max, bx.y_max] for bx in boxes]).T[:, None]
    return lo, hi, np.array([bx.height_m for bx in boxes])


def _boxes_blocking(a: np.ndarray, b: np.ndarray, boxes: tuple[Box, ...]) -> np.ndarray:
    """(F,) True where a box blocks the segment: :meth:`Box.crossing` for all boxes at once (F, B)."""
    lo, hi, height = _box_arrays(boxes)
    a2, d = a[:, :2].T[:, :, None], (b - a)[:, :2].T[:, :, None]          # (2, F, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - a2) / d
        tb = (hi - a2) / d
    parallel = np.abs(d) < 1e-12
    inside = (a2 >= lo) & (a2 <= hi)
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
    t0 = np.maximum(0.0, near.max(axis=0))
    t1 = np.minimum(1.0, far.min(axis=0))
    dz = (b[:, 2] - a[:, 2])[:, None]
    z_low = a[:, 2, None] + np.minimum(np.clip(t0, 0, 1) * dz, np.clip(t1, 0, 1) * dz)
    return np.any((t0 <= t1) & (z_low < height), axis=1)


def line_of_sight(eye_m: np.ndarray, target_m: np.ndarray, obstacles: tuple[Obstacle, ...] | list = ()) -> np.ndarray:
    """(F,) True where the segment ``eye_m (F, 3) -> target_m (F, 3) or (3,)`` is unobstructed."""
    a = np.atleast_2d(np.asarray(eye_m, float))
    b = np.broadcast_to(np.asarray(target_m, float), a.shape)
    visible = np.ones(a.shape[0], bool)
    boxes = tuple(ob for ob in obstacles if isinstance(ob, Box))
    if boxes:       # all boxes in one block of arrays (a room has a dozen; one at a time is slow per frame)
        visible &= ~_boxes_blocking(a, b, boxes)
    for ob in obstacles:
        if isinstance(ob, Box):
            continue
        if not isinstance(ob, Circle):
            raise GestureError(f"obstacles must be Box or Circle, got {type(ob).__name__}")
        t0, t1 = ob.crossing(a, b)
        hit = t0 <= t1
        # the segment's height is linear in t, so its lowest point over [t0, t1] is at an end
        z_low = np.minimum(a[:, 2] + np.clip(t0, 0, 1) * (b[:, 2] - a[:, 2]),
                           a[:, 2] + np.clip(t1, 0, 1) * (b[:, 2] - a[:, 2]))
        visible &= ~(hit & (z_low < ob.height_m))
    return visible
