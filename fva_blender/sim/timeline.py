"""The timeline: what happens when, per step, plus a summary; and its JSON form.

``build_timeline`` turns a simulation's record into per-step columns for each agent (time, BFSM
state, position, heading, speed, gait, gesture, xi, the Eq 6-7 gaze angles towards the
participant's eye, caption, task) and a summary: the states visited in order with their
durations, each task's phases and durations (did the walk reach the adjacent room and come back,
how long the agent stood facing away), and the minimum clearances to obstacles and people.
Headings follow the project convention (degrees about +Z from -Y: 0 faces -Y, 90 faces +X).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from fva_blender.sim.cues import StateCues
from fva_blender.sim.scenario import GESTURES, Scenario, Variant
from fva_blender.sim.simulate import Record, SimResult, wrap

FORMAT = "fva-scenario-timeline/1"
FACING_AWAY_TOL_DEG = 10.0


@dataclass(frozen=True)
class Timeline:
    """Per-step columns (``columns[agent][name] -> (T,) array or list``) and the summary dict."""

    scenario: Scenario
    variant: Variant
    rig: str
    fps: float
    record: Record
    cues: StateCues
    eye_height_m: float
    columns: list[dict]
    summary: dict
    meta: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.record.t_s.shape[0])


def caption_texts(scenario: Scenario, state: np.ndarray, task: np.ndarray) -> list[str | None]:
    script, states = scenario.script, scenario.bfsm.states
    out: list[str | None] = []
    for s, k in zip(state.tolist(), task.tolist()):
        say = states[s].say
        if say is None or script is None:
            out.append(None)
        elif say == "introduction":
            out.append(script.introduction)
        elif say == "bye":
            out.append(script.bye)
        else:
            out.append(getattr(script.tasks[k], say) if k >= 0 else None)
    return out


def _room_of(scenario: Scenario, xy: np.ndarray) -> list[str | None]:
    """Name of the largest floor box containing each point (None: none does)."""
    floors = sorted(scenario.floor, key=lambda b: -(b.x1 - b.x0) * (b.y1 - b.y0))
    out = []
    for x, y in np.asarray(xy).reshape(-1, 2).tolist():
        out.append(next((b.name for b in floors if b.x0 <= x <= b.x1 and b.y0 <= y <= b.y1), None))
    return out


def gaze_angles(scenario: Scenario, xy: np.ndarray, heading_rad: np.ndarray, eye_height_m: float):
    """Eq 6-7 ``(theta_f_deg, theta_r_deg)`` (T,) of the participant's eye from the agent's eye."""
    from fva_blender.behavior.gaze import eq67_angles, heading_rotation

    if scenario.participant is None:
        nan = np.full(len(xy), np.nan)
        return nan, nan
    eye = np.c_[xy, np.full(len(xy), eye_height_m)]
    f, r = eq67_angles(np.asarray(scenario.participant.eye_m), eye, heading_rotation(heading_rad))
    return np.degrees(f), np.degrees(r)


def build_timeline(scenario: Scenario, variant: Variant, cues: StateCues, result: SimResult, *, rig: str = "default",
                   eye_height_m: float = 1.6) -> Timeline:
    """Columns and summary from a recorded simulation (``simulate(..., record=True)``)."""
    rec = result.record
    if rec is None:
        raise ValueError("the simulation was run without recording")
    columns = []
    for a in range(len(scenario.agents)):
        st = rec.state[a].astype(int)
        theta_f, theta_r = gaze_angles(scenario, rec.xy[a], rec.heading_rad[a], eye_height_m)
        walking = np.array([scenario.bfsm.states[s].locomotion == "walk" for s in range(len(scenario.bfsm.states))])
        gait = np.where(walking[st], np.array(cues.gait, object)[st], "idle")
        columns.append({"state": st, "xy": rec.xy[a], "heading_rad": rec.heading_rad[a], "speed_m_s": rec.speed_m_s[a],
                        "gait": gait.tolist(), "gesture": rec.gesture[a].astype(int), "xi": cues.xi[st],
                        "theta_f_deg": theta_f, "theta_r_deg": theta_r, "task": rec.task[a].astype(int),
                        "caption": caption_texts(scenario, st, rec.task[a]),
                        "static_clearance_m": rec.static_clearance_m[a],
                        "dynamic_clearance_m": rec.dynamic_clearance_m[a]})
    summary = summarise(scenario, rec, result, columns)
    return Timeline(scenario, variant, rig, scenario.simulation.fps, rec, cues, eye_height_m, columns, summary)


def _visits(names: tuple[str, ...], st: np.ndarray, t: np.ndarray, dt: float) -> list[dict]:
    change = np.flatnonzero(np.r_[True, st[1:] != st[:-1]])
    ends = np.r_[change[1:], len(st)]
    return [{"state": names[st[a]], "start_s": round(float(t[a]), 3), "duration_s": round(float((b - a) * dt), 3)}
            for a, b in zip(change.tolist(), ends.tolist())]


def summarise(scenario: Scenario, rec: Record, result: SimResult, columns: list[dict]) -> dict:
    """States visited, per-task phases and durations, clearances (agent 0 for the task parts)."""
    dt = 1.0 / scenario.simulation.fps
    names = scenario.bfsm.names
    c0 = columns[0]
    visits = _visits(names, c0["state"], rec.t_s, dt)
    tasks = _tasks(scenario, rec, c0, dt) if scenario.script else []
    return {"steps": int(rec.t_s.shape[0]), "duration_s": round(float(rec.t_s.shape[0] * dt), 3),
            "finished": result.finished, "states_visited": [v["state"] for v in visits], "visits": visits,
            "tasks": tasks,
            "min_clearance_m": {"static": _r(result.min_static_clearance_m),
                                "people": _r(result.min_dynamic_clearance_m)},
            "overlap": bool(min(result.min_static_clearance_m, result.min_dynamic_clearance_m) < 0.0),
            "notes": _notes(scenario, result)}


def _notes(scenario: Scenario, result: SimResult) -> list[str]:
    """Why a value of the JSON is null (JSON has no Infinity or NaN: a missing value is null and said why)."""
    notes = []
    no_static, no_people = (not math.isfinite(result.min_static_clearance_m),
                            not math.isfinite(result.min_dynamic_clearance_m))
    if no_static:
        notes.append("min_clearance_m.static is null: the scenario has no obstacles")
    if no_people:
        notes.append("min_clearance_m.people is null: no participant, no people and no other agent to keep "
                     "clear of")
    if no_static and no_people:
        notes.append("each step's clearance_m is null: there is nothing to keep clear of")
    if scenario.participant is None:
        notes.append("theta_f_deg and theta_r_deg are null: the scenario has no participant to look at")
    return notes


def _tasks(scenario: Scenario, rec: Record, col: dict, dt: float) -> list[dict]:
    out = []
    states = scenario.bfsm.states
    part = scenario.participant
    for k, task in enumerate(scenario.script.tasks):
        frames = np.flatnonzero(col["task"] == k)
        if len(frames) == 0:
            out.append({"id": task.id, "command_at_s": task.command_at_s, "done": False})
            continue
        st, t = col["state"][frames], rec.t_s[frames]
        xy, heading = rec.xy[0, frames], rec.heading_rad[0, frames]
        rooms = [r for r in _room_of(scenario, xy) if r is not None]
        phases = {}
        for v in _visits(scenario.bfsm.names, st, t, dt):
            phases.setdefault(v["state"], 0.0)
            phases[v["state"]] = round(phases[v["state"]] + v["duration_s"], 3)
        done = [i for i in range(len(st)) if states[st[i]].completes_task]
        away = np.zeros(len(frames), bool)
        if part is not None:
            to_part = np.arctan2(part.x - xy[:, 0], -(part.y - xy[:, 1]))
            err = np.degrees(np.abs(wrap(heading - (to_part + math.pi))))
            away = (err <= FACING_AWAY_TOL_DEG) & (rec.speed_m_s[0, frames] < 0.15)
        runs = np.diff(np.r_[0, away.astype(int), 0])
        starts, stops = np.flatnonzero(runs == 1), np.flatnonzero(runs == -1)
        longest = float((stops - starts).max() * dt) if len(starts) else 0.0
        out.append({"id": task.id, "description": task.description, "command_at_s": task.command_at_s,
                    "accepted_at_s": round(float(t[0]), 3),
                    "completed_at_s": round(float(t[done[0]]), 3) if done else None,
                    "duration_s": round(float(t[done[0]] - task.command_at_s), 3) if done else None,
                    "phases_s": phases, "rooms": list(dict.fromkeys(rooms)),
                    "returned": bool(done) and rooms[-1] == rooms[0],
                    "facing_away_s": round(longest, 3), "done": bool(done)})
    return out


def _r(x, nd=4):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else round(float(x), nd)


def to_dict(tl: Timeline) -> dict:
    """The JSON document: header, cues, per-agent steps, summary."""
    sc, rec = tl.scenario, tl.record
    agents = []
    for a, col in enumerate(tl.columns):
        steps = []
        for k in range(tl.n_steps):
            task = int(col["task"][k])
            steps.append({"t": _r(rec.t_s[k], 4), "state": sc.bfsm.names[col["state"][k]],
                          "position": [_r(col["xy"][k, 0]), _r(col["xy"][k, 1])],
                          "heading_deg": _r(math.degrees(col["heading_rad"][k]), 2), "speed_m_s": _r(col["speed_m_s"][k], 3),
                          "gait": col["gait"][k], "gesture": GESTURES[col["gesture"][k]], "xi": int(col["xi"][k]),
                          "theta_f_deg": _r(col["theta_f_deg"][k], 2), "theta_r_deg": _r(col["theta_r_deg"][k], 2),
                          "caption": col["caption"][k], "task": sc.script.tasks[task].id if task >= 0 else None,
                          "clearance_m": _r(min(col["static_clearance_m"][k], col["dynamic_clearance_m"][k]), 3)})
        agents.append({"name": sc.agents[a].name, "radius_m": sc.agents[a].radius_m, "steps": steps})
    people = [{"name": p.name, "radius_m": p.radius_m, "positions": np.round(rec.people_xy[i], 3).tolist()}
              for i, p in enumerate(sc.people)]
    cues = {"states": {s.name: {"gait": tl.cues.gait[i], "gesture": GESTURES[tl.cues.gesture[i]],
                                "xi": int(tl.cues.xi[i]), "xi_bfsm": int(s.gaze),
                                "decision": d.to_dict() if (d := tl.cues.decisions[i]) is not None else None}
                       for i, s in enumerate(sc.bfsm.states)}}
    return {"format": FORMAT, "scenario": {"name": sc.name, "file": str(sc.path) if sc.path else None},
            "variant": {"name": tl.variant.name, "f": tl.variant.f, "gestures": tl.variant.gestures,
                        "gaze": tl.variant.gaze, "description": tl.variant.description},
            "rig": tl.rig, "fps": tl.fps, "dt_s": 1.0 / tl.fps, "eye_height_m": tl.eye_height_m,
            "conventions": "metres, Z up; heading_deg about +Z from -Y (0 faces -Y, 90 faces +X); "
                           "theta_f/theta_r: Eq 6-7 towards the participant's eye in the agent's frame",
            "participant": None if sc.participant is None else {"position": [sc.participant.x, sc.participant.y],
                                                                "eye_m": list(sc.participant.eye_m)},
            "cues": cues, "agents": agents, "people": people, "summary": tl.summary, **tl.meta}


def to_json(tl: Timeline) -> str:
    """Strict JSON: a non-finite number anywhere is a bug (``allow_nan=False`` raises), never ``Infinity``."""
    return json.dumps(to_dict(tl), indent=1, allow_nan=False)
