"""One live run of a scenario: the offline stepper, stepped one step per tick.

:class:`LiveSession` holds the same objects ``scenario simulate``/``render`` use -- the prepared
scenario and cues (``sim.pipeline.prepare``), the ``Simulator`` (with ``commands="live"``: each
command arrives when the operator presses "next task") and the ``AgentStream`` -- and differs from
the offline run only in what comes from outside: the command times and, for the gaze and the eyes,
where the participant's head is (the page sends it every frame; before the first pose, the
scenario's seated eye). Everything the page needs to come back after a reload (the tasks with
what was said, the current state and caption) is kept here, not in the page.
"""
from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fva_blender.errors import FVAError
from fva_blender.live.log import SessionLog
from fva_blender.sim.pipeline import prepare
from fva_blender.sim.simulate import Simulator
from fva_blender.sim.stream import AgentStream
from fva_blender.sim.timeline import caption_texts

HEAD_LIMIT_M = 50.0           # a head pose further than this from the room's origin is a bad message


@dataclass
class Frame:
    """One step for the page: the pose and what happened (JSON-ready events)."""

    k: int
    t_s: float
    root: np.ndarray              # (3,) hips, world metres (Z-up)
    rotations: np.ndarray         # (J, 4) Blender basis quaternions, wxyz
    head_seq: int                 # the head pose the gaze used
    events: list = field(default_factory=list)

    def encode(self) -> bytes:
        """Little-endian float64: k, t_s, head_seq, root (3), rotations (J x 4)."""
        head = np.array([self.k, self.t_s, self.head_seq], float)
        return np.concatenate([head, self.root, self.rotations.ravel()]).astype("<f8").tobytes()


class LiveSession:
    """The scenario ``variant`` on ``skeleton`` run live; see the module docstring."""

    def __init__(self, scene: str | Path, variant: str, *, rig: str = "default", skeleton, rig_map,
                 library: str | Path | None = None, n_tasks: int | None = None, log: str | Path | None = None):
        prep = self.prep = prepare(scene, variant, rig=rig, library=library, skeleton=skeleton, rig_map=rig_map,
                                   n_tasks=n_tasks)
        sc = self.scenario = prep.scenario
        if sc.participant is None:
            raise FVAError("a live session needs a [participant] (the viewer)", path=sc.path)
        self.sim = Simulator(sc, prep.cues, commands="live")
        self.stream = AgentStream(sc, prep.cues, skeleton, rig_map, sc.simulation.fps)
        self.skeleton, self.fps = skeleton, sc.simulation.fps
        self.head = np.asarray(sc.participant.eye_m, float)
        self.head_seq = 0
        self.paused, self.finished = False, False
        self.state, self.caption, self.task = None, None, -1
        self.history: list[dict] = []          # what was said and done, in order
        self.commands: list[dict] = []
        self.last_frame: Frame | None = None
        self.tick_s: collections.deque = collections.deque(maxlen=900)   # CPU per step, the last 30 s
        self.log = SessionLog(log, {"scenario": sc.name, "scene_file": str(sc.path), "variant": variant,
                                    "rig": str(rig), "fps": self.fps, "n_tasks": len(self.tasks)})

    @property
    def tasks(self):
        return self.scenario.script.tasks if self.scenario.script else ()

    @property
    def t_s(self) -> float:
        return self.sim.k / self.fps

    # ------------------------------------------------------------------ inputs
    def set_head(self, position, quaternion=None, seq: int | None = None) -> bool:
        """The viewer's eye in room coordinates (metres, Z-up); False, and nothing changed, for a
        malformed pose (a page's bad message is ignored, never the end of its connection)."""
        try:
            p = np.asarray(position, float).reshape(3)
            # the gaze needs only the eye; a quaternion, when sent, must still be one
            q = None if quaternion is None else np.asarray(quaternion, float).reshape(4)
            new_seq = int(seq) if isinstance(seq, (int, float)) and math.isfinite(seq) else self.head_seq + 1
        except (TypeError, ValueError, OverflowError):     # OverflowError: an integer beyond float
            return False
        if not np.all(np.isfinite(p)) or np.abs(p).max() > HEAD_LIMIT_M:
            return False
        if q is not None and not np.all(np.isfinite(q)):
            return False
        self.head, self.head_seq = p, new_seq
        return True

    def command(self, client: str | None = None) -> dict | None:
        """The operator's "next task": the next task's command arrives at the next step."""
        got = self.sim.command()
        if got is None:
            return None
        index, t = got
        task = self.tasks[index]
        rec = {"index": index, "task": task.id, "text": task.command, "t_s": t, "k": self.sim.k}
        self.commands.append(rec)
        self.history.append({"kind": "command", **rec})
        self.log.write("command", t, k=self.sim.k, index=index, task=task.id, text=task.command, client=client)
        return rec

    def set_paused(self, paused: bool, client: str | None = None) -> None:
        if bool(paused) != self.paused:
            self.paused = bool(paused)
            self.log.write("pause", self.t_s, k=self.sim.k, paused=self.paused, client=client)

    # ------------------------------------------------------------------ one step
    def tick(self) -> Frame:
        """One simulation step and its frame (the caller keeps the real-time pace)."""
        c0 = time.process_time()
        sim = self.sim
        sim.step()
        s = sim.sample
        st, task = int(s.state[0]), int(s.task[0])
        events = []
        if st != self.state:
            name = self.scenario.bfsm.names[st]
            self.state = st
            events.append({"type": "state", "state": name, "task": self._task_id(task)})
            self.log.write("state", s.t_s, k=s.k, state=name, task=self._task_id(task))
        self.task = task
        text = caption_texts(self.scenario, s.state[:1], s.task[:1])[0]
        if text != self.caption:
            self.caption = text
            say = self.scenario.bfsm.states[st].say if text is not None else None
            # the introduction and "Bye Bye" belong to no task (the task index stays on the last one)
            tid = self._task_id(task) if say in ("acceptance", "completion") else None
            events.append({"type": "caption", "text": text, "task": tid, "say": say})
            self.log.write("caption", s.t_s, k=s.k, text=text, task=tid, say=say)
            if text is not None:
                self.history.append({"kind": "said", "text": text, "task": tid, "say": say, "t_s": s.t_s})
        chunk = self.stream.push(s.state[:1], s.xy[:1], s.heading_rad[:1], s.gesture[:1], self.head)
        err, seeking = None, False
        if chunk.trace is not None:
            seeking = bool(chunk.trace.active[0])
            err = round(math.degrees(float(chunk.trace.error_rad[0])), 3)
        self.log.write("step", s.t_s, k=s.k, state=self.scenario.bfsm.names[st],
                       xy=[round(float(v), 5) for v in s.xy[0]], heading_deg=round(math.degrees(s.heading_rad[0]), 3),
                       head=[round(float(v), 4) for v in self.head], head_seq=self.head_seq, eye_contact=seeking,
                       gaze_error_deg=err)
        if not self.finished and sim.finished():
            self.finished = True
            events.append({"type": "finished"})
            self.log.write("finished", s.t_s, k=s.k)
        frame = Frame(s.k, s.t_s, chunk.root[0], chunk.rotations[0], self.head_seq, events)
        self.last_frame = frame
        self.tick_s.append(time.process_time() - c0)
        return frame

    def _task_id(self, task: int) -> str | None:
        return self.tasks[task].id if task >= 0 else None

    # ------------------------------------------------------------------ for a (re)connecting page
    def hello(self) -> dict:
        """Everything a page needs to show the session as it is now."""
        sc, sk = self.scenario, self.skeleton
        part = sc.participant
        done = {c["task"] for c in self.commands}
        return {"type": "hello", "scenario": sc.name, "variant": self.prep.variant.name,
                "description": self.prep.variant.description, "fps": self.fps, "k": self.sim.k, "t_s": self.t_s,
                "paused": self.paused, "finished": self.finished,
                "state": None if self.state is None else sc.bfsm.names[self.state], "caption": self.caption,
                "task": self._task_id(self.task),
                "tasks": [{"id": t.id, "description": t.description, "command": t.command,
                           "acceptance": t.acceptance, "completion": t.completion, "issued": t.id in done}
                          for t in self.tasks],
                "history": self.history,
                "skeleton": {"names": list(sk.names), "parents": sk.parents.tolist(),
                             "offsets": sk.offsets.tolist(), "rest_rotations": sk.rest_rotations.tolist()},
                "participant": {"position": [part.x, part.y], "facing_deg": part.facing_deg,
                                "eye_m": list(part.eye_m)},
                "room": {"floor": [_box(b) for b in sc.floor], "obstacles": [_box(b) for b in sc.obstacles],
                         "doors": [_box(b) for b in sc.doors]}}

    def close(self) -> None:
        self.log.close()


def _box(b) -> dict:
    return {"name": b.name, "kind": getattr(b, "kind", ""), "min": [b.x0, b.y0], "max": [b.x1, b.y1],
            "height_m": getattr(b, "height_m", 0.0)}
