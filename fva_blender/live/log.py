"""The session log: JSON lines, written and flushed as they happen (a crash loses at most a line).

Every line has ``type``, ``t_s`` (simulation time: steps / fps, stopped while paused) and ``wall_s``
(seconds since the session started, monotonic). Types: ``session`` (first line: format, scenario,
variant, rig, fps, start time), ``state`` (a BFSM state change), ``command`` (the operator's "next
task": the step it arrived at, which ``fva scenario simulate --commands`` replays), ``caption``
(text shown, or null when it is cleared), ``step`` (every simulation step: position, heading,
state, the viewer's head used for gaze, the gaze error and whether eye contact was sought),
``pause``, ``client`` (a page connected or left), ``finished``, ``error`` (a step failed: the
session stopped there).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from fva_blender.sim.commands import LOG_FORMAT


def _clean(x):
    """JSON-safe: non-finite floats become null (JSON has no Infinity)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


class SessionLog:
    """Appends one JSON object per line to ``path`` (None: keep nothing), flushed each line."""

    def __init__(self, path: str | Path | None, header: dict):
        self.t0 = time.monotonic()
        self.path = None if path is None else Path(path)
        self._f = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = self.path.open("a", encoding="utf-8")
        self.write("session", 0.0, format=LOG_FORMAT, started=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **header)

    def write(self, kind: str, t_s: float, **fields) -> None:
        if self._f is None:
            return
        rec = {"type": kind, "t_s": t_s, "wall_s": round(time.monotonic() - self.t0, 4), **fields}
        self._f.write(json.dumps(_clean(rec), separators=(",", ":")) + "\n")
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
