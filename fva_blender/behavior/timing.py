"""BML-like timing of a gesture and the smooth envelopes that blend it in and out.

A gesture runs through five synchronisation points (the Behavior Markup Language's gesture phases):

    start --preparation--> ready --stroke phase (repeats x period)--> relax --retraction--> end

``stroke`` is the first stroke's peak, a quarter period after ``ready``. The blend weight rises from
0 at ``start`` to 1 at ``ready`` and falls back to 0 between ``relax`` and ``end`` with a C2
"smootherstep", so a layered gesture has no jump in position, velocity or acceleration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fva_blender.errors import FVAError


class GestureError(FVAError, ValueError):
    """A gesture parameter that is out of range (the message names the parameter)."""


def smootherstep(x: np.ndarray) -> np.ndarray:
    """Perlin's C2 ramp ``6x^5 - 15x^4 + 10x^3`` of ``x`` clipped to [0, 1]."""
    x = np.clip(np.asarray(x, float), 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """``value`` as a float if finite and > 0 (or >= 0), else a ``GestureError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GestureError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise GestureError(f"{name} must be a finite number {expected}, got {value!r}")
    return v


def frame_times(n_frames: int, fps: float) -> np.ndarray:
    """(F,) times in seconds of 0-based frames ``k / fps``."""
    return np.arange(int(n_frames)) / float(fps)


@dataclass(frozen=True)
class Timing:
    """The synchronisation points of one gesture, in seconds from the clip's frame 0."""

    start_s: float
    ready_s: float
    stroke_s: float
    relax_s: float
    end_s: float

    def __post_init__(self):
        names = ("start_s", "ready_s", "stroke_s", "relax_s", "end_s")
        values = [getattr(self, n) for n in names]
        for n, v in zip(names, values):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise GestureError(f"timing.{n} must be a finite number of seconds, got {v!r}")
        if values[0] < 0:
            raise GestureError(f"timing.start_s must be >= 0, got {values[0]!r}")
        for (n0, v0), (n1, v1) in zip(zip(names, values), zip(names[1:], values[1:])):
            if v1 < v0:
                raise GestureError(f"timing.{n1} ({v1:g} s) must not come before timing.{n0} ({v0:g} s)")

    @classmethod
    def for_strokes(cls, *, start_s: float = 0.0, preparation_s: float, repeats: int, period_s: float,
                    retraction_s: float) -> "Timing":
        """Timing of ``repeats`` strokes of ``period_s`` between a preparation and a retraction."""
        if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
            raise GestureError(f"repeats must be a whole number >= 1, got {repeats!r}")
        start_s = check_positive("start_s", start_s, allow_zero=True)
        period_s = check_positive("period_s", period_s)
        ready = start_s + check_positive("preparation_s", preparation_s, allow_zero=True)
        relax = ready + int(repeats) * period_s
        end = relax + check_positive("retraction_s", retraction_s, allow_zero=True)
        return cls(start_s, ready, ready + 0.25 * period_s, relax, end)

    @property
    def duration_s(self) -> float:
        return self.end_s

    def n_frames(self, fps: float) -> int:
        """Frames needed to show the whole gesture (through ``end``) at ``fps``."""
        return int(math.floor(self.end_s * fps + 1e-9)) + 1

    def envelope(self, t_s: np.ndarray) -> np.ndarray:
        """(F,) blend weight in [0, 1] at times ``t_s (F,)``: 0 -> 1 over preparation, 1 -> 0 over retraction."""
        t = np.asarray(t_s, float)
        rise = _ramp(t, self.start_s, self.ready_s)
        fall = 1.0 - _ramp(t, self.relax_s, self.end_s)
        return np.minimum(rise, fall)


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smootherstep from 0 at ``t0`` to 1 at ``t1``; a step at ``t0`` when the span is empty."""
    if t1 <= t0:
        return (t >= t0).astype(float)
    return smootherstep((t - t0) / (t1 - t0))
