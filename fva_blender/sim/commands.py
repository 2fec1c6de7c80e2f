"""The operator's commands of a live session, read back from its log for an offline replay.

``fva scenario live --log session.jsonl`` writes one JSON object per line (``fva_blender.live.log``);
the lines that matter for a replay are the commands::

    {"type": "command", "t_s": 12.366666666666667, "task": "A1", "index": 0, ...}

``t_s`` is simulation time (steps / fps: a pause stops it), the time at which the command arrived
in the simulation. ``fva scenario simulate SCENE --commands session.jsonl`` replays those times, so
the offline run takes each command at the same step as the live one did. The log's first line
records what the session ran (scenario, variant, rig, fps, number of tasks); :func:`replay_settings`
takes those for the replay and refuses a replay that asks for something else, since the same command
times on another variant, rig or task list would not give the same steps.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.errors import SceneError

LOG_FORMAT = "fva-live-log/1"
COMMAND = "command"


@dataclass(frozen=True)
class LoggedSession:
    """What a live session's log says: its first line (``header``) and the command times."""

    path: Path
    header: dict = field(default_factory=dict)
    times: list[float] = field(default_factory=list)


def read_commands(path: str | Path) -> list[float]:
    """The command times (seconds of simulation time, in order) logged in ``path``."""
    return read_session(path).times


def read_session(path: str | Path) -> LoggedSession:
    """The header and the command times (seconds of simulation time, in order) logged in ``path``.

    Raises ``SceneError`` naming the file and line for a line that is not JSON, a command without a
    finite ``t_s``, commands out of order, a second ``session`` line (two sessions appended to one
    log), or a file that is not a live session log.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read the session log: {exc}", path=path) from None
    times: list[float] = []
    header: dict | None = None
    session_seen = False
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
            # the live server appends: a second run on the same --log adds a second session, whose
            # commands are not this session's (taken together they are out of order, or merged)
            if session_seen:
                raise SceneError(f"line {no}: a second session starts here (the log holds several sessions); "
                                 "give each session its own --log file, or keep only one session's lines", path=path)
            session_seen = True
            if rec.get("format") == LOG_FORMAT:
                header = rec
        if rec.get("type") != COMMAND:
            continue
        t = rec.get("t_s")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
            raise SceneError(f"line {no}: a command needs a finite 't_s' >= 0, got {t!r}", path=path)
        if times and t < times[-1]:
            raise SceneError(f"line {no}: command at {t:g} s comes before the previous one ({times[-1]:g} s)",
                             path=path)
        times.append(float(t))
    if header is None:
        raise SceneError(f"not a live session log (no first line with \"format\": \"{LOG_FORMAT}\")", path=path)
    return LoggedSession(path, header, times)


# option name, header key: what a replay must share with the session it replays
REPLAYED = (("--variant", "variant"), ("--rig", "rig"), ("--tasks", "n_tasks"))


def _same_rig(a: str, b: str) -> bool:
    """A built-in name must match exactly; a file may be named from another folder (the log keeps the
    path as the operator typed it), so two paths to files of the same name count as the same rig."""
    return a == b or (("/" in a or "." in a) and ("/" in b or "." in b) and Path(a).name == Path(b).name)


def replay_settings(session: LoggedSession, scenario, asked: dict[str, object], given: set[str]) -> dict[str, object]:
    """The variant, rig and number of tasks to replay ``session`` with: the log's, unless the logged
    session predates them being logged. ``asked`` maps each option of :data:`REPLAYED` to its value on
    the command line, ``given`` names those the user typed. Raises ``SceneError`` (the log, line 1)
    when a typed option or ``scenario`` (its name, its fps) differs from what the session ran."""
    head = session.header

    def refuse(what: str) -> SceneError:
        return SceneError(f"line 1: {what}; the replay would not take the same steps", path=session.path)

    if "scenario" in head and head["scenario"] != scenario.name:
        raise refuse(f"the session ran scenario {head['scenario']!r}, this scene file is {scenario.name!r}")
    fps = head.get("fps")
    if isinstance(fps, (int, float)) and not isinstance(fps, bool) and fps != scenario.simulation.fps:
        raise refuse(f"the session ran at {fps:g} steps/s, this scene file at {scenario.simulation.fps:g}")
    chosen = dict(asked)
    for option, key in REPLAYED:
        if key not in head:
            continue
        logged = head[key]
        if key == "n_tasks":
            tasks = len(scenario.script.tasks) if scenario.script else 0
            if not isinstance(logged, int) or isinstance(logged, bool) or not 0 <= logged <= tasks:
                raise SceneError(f"line 1: 'n_tasks' must be a whole number in 0..{tasks} (this scene's tasks), "
                                 f"got {logged!r}", path=session.path)
            same = asked[option] == logged or (asked[option] is None and logged == tasks)
        elif not isinstance(logged, str):
            raise SceneError(f"line 1: {key!r} must be a string, got {logged!r}", path=session.path)
        else:
            same = _same_rig(str(asked[option]), logged) if key == "rig" else asked[option] == logged
        if option in given and not same:
            raise refuse(f"the session ran {option} {logged!r}, this replay asks for {asked[option]!r} "
                         f"(leave {option} out to take the log's)")
        if option not in given:
            chosen[option] = None if key == "n_tasks" and logged == tasks else logged
    return chosen
