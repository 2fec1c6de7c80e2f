"""The operator's commands of a live session, read back from its log for an offline replay.

``fva scenario live --log session.jsonl`` writes one JSON object per line (``fva_blender.live.log``);
the lines that matter for a replay are the commands::

    {"type": "command", "t_s": 12.366666666666667, "task": "A1", "index": 0, ...}

``t_s`` is simulation time (steps / fps: a pause stops it), the time at which the command arrived
in the simulation. ``fva scenario simulate SCENE --commands session.jsonl`` replays those times, so
the offline run takes each command at the same step as the live one did.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from fva_blender.errors import SceneError

LOG_FORMAT = "fva-live-log/1"
COMMAND = "command"


def read_commands(path: str | Path) -> list[float]:
    """The command times (seconds of simulation time, in order) logged in ``path``.

    Raises ``SceneError`` naming the file and line for a line that is not JSON, a command without a
    finite ``t_s``, commands out of order, or a file that is not a live session log.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read the session log: {exc}", path=path) from None
    times: list[float] = []
    header = False
    for no, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            # A session cut off mid-write leaves a partial last line: the commands before it count.
            if no == len(lines):
                break
            raise SceneError(f"line {no}: not JSON ({exc.msg})", path=path) from None
        if not isinstance(rec, dict):
            raise SceneError(f"line {no}: expected a JSON object", path=path)
        if rec.get("type") == "session":
            header = rec.get("format") == LOG_FORMAT
        if rec.get("type") != COMMAND:
            continue
        t = rec.get("t_s")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
            raise SceneError(f"line {no}: a command needs a finite 't_s' >= 0, got {t!r}", path=path)
        if times and t < times[-1]:
            raise SceneError(f"line {no}: command at {t:g} s comes before the previous one ({times[-1]:g} s)",
                             path=path)
        times.append(float(t))
    if not header:
        raise SceneError(f"not a live session log (no first line with \"format\": \"{LOG_FORMAT}\")", path=path)
    return times
