"""The simulation loop: BFSM, global paths, ORCA, headings and cues, for all agents at once.

One step at time t (``dt = 1 / fps``): the BFSM sees the environment and may change each agent's
state (:mod:`fva_blender.sim.bfsm`); agents whose goal changed get a new path from the roadmap;
walking agents steer to their next waypoint at their gait's speed, slowing to stop at the goal,
with the change of preferred velocity limited to ``accel_m_s2`` (smooth starts, stops and corners)
plus a small seeded jitter (two agents meeting exactly head-on would otherwise stall); ORCA turns
preferred velocities into collision-free ones; the heading follows the velocity while walking
and turns towards the goal's facing when standing there, at most ``turn_rate_deg_s``.
Only the per-agent calls into RVO2 loop in Python; everything else is numpy over the agents.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fva_blender.errors import SceneError
from fva_blender.sim import geometry
from fva_blender.sim.bfsm import Env, Machine
from fva_blender.sim.cues import StateCues, gesture_duration_s
from fva_blender.sim.navigation import Orca, Roadmap
from fva_blender.sim.scenario import GESTURES, Scenario, Variant

WAYPOINT_SWITCH_M = 0.3
FACE_NEAR_M = 0.3
MOVING_M_S = 0.2
ORCA_PADDING_M = 0.05
REPLAN_S = 1.0
ALIGN_COS = math.cos(math.radians(70.0))   # no forward speed while facing further off the path
TAIL_S = 0.5              # steps kept after every agent is in a final state
RECORD_CHUNK = 4096       # steps the record starts with (about 2 min at 30 fps)


def heading_of(v: np.ndarray) -> np.ndarray:
    """Heading (rad, about +Z from -Y) of horizontal vectors ``v (..., 2)``."""
    return np.arctan2(v[..., 0], -v[..., 1])


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass
class Record:
    """Per-step arrays (N agents, P people, T steps), filled while ``record`` is on."""

    t_s: np.ndarray
    state: np.ndarray
    xy: np.ndarray
    heading_rad: np.ndarray
    speed_m_s: np.ndarray
    gesture: np.ndarray
    task: np.ndarray
    people_xy: np.ndarray
    static_clearance_m: np.ndarray
    dynamic_clearance_m: np.ndarray

    @classmethod
    def empty(cls, n: int, p: int, steps: int) -> "Record":
        z = np.zeros
        return cls(z(steps), z((n, steps), np.int16), z((n, steps, 2)), z((n, steps)), z((n, steps)),
                   z((n, steps), np.int8), z((n, steps), np.int16), z((p, steps, 2)), z((n, steps)), z((n, steps)))

    def trim(self, steps: int) -> "Record":
        return Record(**{k: (v[..., :steps] if k in ("t_s",) else v[:, :steps]) for k, v in self.__dict__.items()})

    def grown(self, steps: int) -> "Record":
        """The same record with room for ``steps`` steps (the recorded ones copied)."""
        n, p, old = self.xy.shape[0], self.people_xy.shape[0], len(self.t_s)
        out = Record.empty(n, p, steps)
        out.t_s[:old] = self.t_s
        for k, v in self.__dict__.items():
            if k != "t_s":
                getattr(out, k)[:, :old] = v
        return out


@dataclass(frozen=True)
class Sample:
    """What the motion needs of one step, as the record keeps it: the state after B(t, E) and the
    position before moving. All (N,) arrays (xy (N, 2)); ``k`` the step index, ``t_s = k / fps``.
    """

    t_s: float
    k: int
    state: np.ndarray
    xy: np.ndarray
    heading_rad: np.ndarray
    gesture: np.ndarray
    task: np.ndarray


def command_schedule(tasks, commands, scenario) -> np.ndarray:
    """(n_tasks + 1,) command arrival times (inf: not issued yet), padded with inf."""
    if commands is None:
        times = [t.command_at_s for t in tasks]
    elif isinstance(commands, str):
        if commands != "live":
            raise ValueError(f"commands must be a list of times, None or 'live', got {commands!r}")
        times = [np.inf] * len(tasks)
    else:
        times = [float(c) for c in commands][:len(tasks)]
        if any(not math.isfinite(c) or c < 0 for c in times) or any(b < a for a, b in zip(times, times[1:])):
            raise SceneError("command times must be finite, >= 0 and in order, got "
                             f"{', '.join(f'{c:g}' for c in times)}", path=scenario.path)
        times += [np.inf] * (len(tasks) - len(times))
    return np.array(list(times) + [np.inf], float)


@dataclass
class SimResult:
    """Everything the loop produced: the per-step record (or None), run facts, clearance minima."""

    record: Record | None
    steps: int
    finished: bool
    min_static_clearance_m: float
    min_dynamic_clearance_m: float
    final_xy: np.ndarray
    final_state: np.ndarray
    timings_s: dict


class _Goals:
    """Goal positions ``(S, N, 2)`` (NaN: none) and facings ``(S, N)`` (NaN: keep heading)."""

    def __init__(self, scenario: Scenario):
        states, n = scenario.bfsm.states, len(scenario.agents)
        self.xy = np.full((len(states), n, 2), np.nan)
        self.face = np.full((len(states), n), np.nan)
        part = scenario.participant
        for s, st in enumerate(states):
            if st.goal is None:
                continue
            for a in range(n):
                g = scenario.goal(st.goal, a)
                self.xy[s, a] = (g.x, g.y)
                if g.face_deg is not None:
                    self.face[s, a] = math.radians(g.face_deg)
                elif g.face is not None and part is not None:
                    towards = heading_of(np.array([part.x - g.x, part.y - g.y]))
                    self.face[s, a] = towards if g.face == "participant" else wrap(towards + np.pi)


class _People:
    """People walking their waypoints to and fro at their own speed."""

    def __init__(self, scenario: Scenario):
        self.paths = [np.asarray(p.waypoints, float) for p in scenario.people]
        self.speed = np.array([p.speed_m_s for p in scenario.people])
        self.target = np.ones(len(self.paths), int)
        self.direction = np.ones(len(self.paths), int)

    def start(self) -> np.ndarray:
        return np.array([p[0] for p in self.paths]).reshape(-1, 2)

    def pref(self, xy: np.ndarray) -> np.ndarray:
        out = np.zeros((len(self.paths), 2))
        for i, path in enumerate(self.paths):
            if np.linalg.norm(path[self.target[i]] - xy[i]) < 0.2:
                nxt = self.target[i] + self.direction[i]
                if not 0 <= nxt < len(path):
                    self.direction[i] *= -1
                    nxt = self.target[i] + self.direction[i]
                self.target[i] = nxt
            d = path[self.target[i]] - xy[i]
            out[i] = d / max(float(np.linalg.norm(d)), 1e-9) * self.speed[i]
        return out


class _Paths:
    """Each agent's current waypoints, padded: ``xy (N, K, 2)``, ``n (N,)``, index ``wp (N,)``."""

    def __init__(self, n: int):
        self.xy = np.zeros((n, 1, 2))
        self.n = np.zeros(n, int)
        self.wp = np.zeros(n, int)
        self.suffix = np.zeros((n, 1))      # path length from waypoint k to the end

    def set(self, agents: np.ndarray, paths: list[np.ndarray]) -> None:
        k = max(self.xy.shape[1], max(len(p) for p in paths))
        if k > self.xy.shape[1]:
            pad = k - self.xy.shape[1]
            self.xy = np.concatenate([self.xy, np.repeat(self.xy[:, -1:], pad, axis=1)], axis=1)
            self.suffix = np.concatenate([self.suffix, np.zeros((len(self.n), pad))], axis=1)
        for a, p in zip(agents.tolist(), paths):
            self.xy[a, :len(p)] = p
            self.xy[a, len(p):] = p[-1]
            seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
            suf = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            self.suffix[a] = 0.0
            self.suffix[a, :len(p)] = suf
            self.n[a], self.wp[a] = len(p), 0

    def steer(self, xy: np.ndarray, walking: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit directions ``(N, 2)`` to the current waypoints and remaining path lengths ``(N,)``."""
        rows = np.arange(len(xy))
        d = self.xy[rows, self.wp] - xy
        dist = np.hypot(d[:, 0], d[:, 1])
        advance = walking & (dist < WAYPOINT_SWITCH_M) & (self.wp < self.n - 1)
        self.wp[advance] += 1
        d = self.xy[rows, self.wp] - xy
        dist = np.hypot(d[:, 0], d[:, 1])
        return d / np.maximum(dist, 1e-9)[:, None], dist + self.suffix[rows, self.wp]


class Simulator:
    """The scenario's agents, people and participant, stepped by :meth:`step`."""

    def __init__(self, scenario: Scenario, cues: StateCues, *, record_steps: int = 0, clearance: bool = True,
                 commands: Sequence[float] | str | None = None):
        """commands : when the operator issues each task's command (seconds, in script order);
        None: the script's ``command_at_s`` schedule; ``"live"``: none yet, each comes from
        :meth:`command` while the simulation runs (``fva scenario live``)."""
        import time

        t0 = time.perf_counter()
        sim = self.sim = scenario.simulation
        self.scenario, self.cues, self.dt = scenario, cues, 1.0 / sim.fps
        self.machine = Machine(scenario.bfsm)
        self.goals, self.people = _Goals(scenario), _People(scenario)
        agents = scenario.agents
        n, self.n_people = len(agents), len(scenario.people)
        self.n = n
        self.radii = np.array([a.radius_m for a in agents])
        self.xy = np.array([(a.x, a.y) for a in agents], float)
        self.heading = np.radians([a.heading_deg for a in agents])
        self.state = np.full(n, self.machine.initial)
        self.entered = np.zeros(n)
        self.speed_cmd = np.zeros(n)
        self.speed = np.zeros(n)
        self.next_cmd, self.task, self.completed = np.zeros(n, int), np.full(n, -1), np.zeros(n, int)
        tasks = scenario.script.tasks if scenario.script else ()
        self.n_tasks = len(tasks)
        self.cmd_times = command_schedule(tasks, commands, scenario)
        self.gesture, self.gesture_until = np.zeros(n, int), np.zeros(n)
        self.durations = {(g, o): gesture_duration_s(GESTURES[g], o, sim.fps) for g in set(cues.gesture.tolist())
                          for o in set(cues.wave_openness)}
        self.rng = np.random.default_rng(sim.seed)
        self.boxes = geometry.box_arrays(scenario.obstacles)
        self.roadmaps = {r: Roadmap.build(geometry.free_space(scenario, r)) for r in set(self.radii.tolist())}
        self.paths = _Paths(n)
        part = scenario.participant
        others = [self.people.start()] + ([np.array([[part.x, part.y]])] if part else [])
        self.others_radii = np.array([p.radius_m for p in scenario.people] + ([part.radius_m] if part else []))
        self.all_radii = np.concatenate([self.radii, self.others_radii])
        # ORCA keeps a little personal space beyond the bodies (clearances use the true radii).
        self.orca = Orca(sim, np.vstack([self.xy] + others), self.all_radii + ORCA_PADDING_M,
                         np.concatenate([cues.speed_m_s[self.state], self.people.speed, [0.0] * bool(part)]),
                         self.boxes)
        self.others_xy = np.vstack(others)
        self.clearance = clearance
        self.min_static, self.min_dynamic = np.inf, np.inf
        # The record grows as the run goes (doubling): max_time_s x fps is a limit, not a size to
        # allocate up front (most runs end long before it).
        self.record_steps = record_steps
        self.record = Record.empty(n, self.n_people, min(record_steps, RECORD_CHUNK)) if record_steps else None
        self.k = 0
        self.setup_s = time.perf_counter() - t0
        self.walking = np.array([s.locomotion == "walk" for s in scenario.bfsm.states], bool)
        self._enter(np.arange(n))
        if clearance:
            self._clearances()

    def command(self) -> tuple[int, float] | None:
        """The operator issues the next task's command now: it arrives at this step's time.

        Returns ``(task index, t_s)``, or None when every task's command has been issued.
        The BFSM takes it at the next :meth:`step` (or later, if the agent is busy), exactly as
        a scheduled command at that time would be taken offline.
        """
        waiting = np.flatnonzero(~np.isfinite(self.cmd_times[:self.n_tasks]))
        if not len(waiting):
            return None
        t = self.k * self.dt
        self.cmd_times[waiting[0]] = t
        return int(waiting[0]), t

    def env(self, t: float) -> Env:
        rows = np.arange(self.n)
        goal = self.goals.xy[self.state, rows]
        dist = np.hypot(goal[:, 0] - self.xy[:, 0], goal[:, 1] - self.xy[:, 1])
        dist[np.isnan(dist)] = np.inf
        face = self.goals.face[self.state, rows]
        err = np.degrees(np.abs(wrap(self.heading - np.nan_to_num(face))))
        err[np.isnan(face)] = 0.0
        pending = self.cmd_times[np.minimum(self.next_cmd, self.n_tasks)] <= t + 1e-9
        return Env(t, t - self.entered, dist, err, self.speed, pending, self.completed >= self.n_tasks)

    def _enter(self, agents: np.ndarray) -> None:
        """Bookkeeping for agents entering their current state: paths, speeds, gestures, tasks."""
        t = self.k * self.dt
        states = self.state[agents]
        self.entered[agents] = t
        done = np.array([self.scenario.bfsm.states[s].completes_task for s in states.tolist()], bool)
        self.completed[agents[done]] += 1
        g = self.cues.gesture[states]
        starts = g > 0
        self.gesture[agents[starts]] = g[starts]
        until = [t + self.durations[(int(k), self.cues.wave_openness[s])] for k, s in zip(g[starts], states[starts])]
        self.gesture_until[agents[starts]] = until
        self.orca.set_max_speeds(self.cues.speed_m_s[states], agents)
        # Entering a walking state is where an agent's goal changes: plan its path now.
        self._plan(agents[self.walking[states]])

    def _plan(self, agents: np.ndarray) -> None:
        """New paths for ``agents`` from where they are to their current state's goal."""
        for r in np.unique(self.radii[agents]).tolist():
            who = agents[self.radii[agents] == r]
            self.paths.set(who, self.roadmaps[r].plan(self.xy[who], self.goals.xy[self.state[who], who]))

    def step(self) -> None:
        """B(t, E), then one navigation step; appends to the record when recording."""
        t = self.k * self.dt
        new, took = self.machine.step(self.state, self.env(t))
        changed = np.flatnonzero(new != self.state)
        if len(changed):
            took_ev = changed[took[changed]]
            self.task[took_ev] = self.next_cmd[took_ev]
            self.next_cmd[took_ev] += 1
            self.state = new
            self._enter(changed)
        self.gesture[self.gesture_until <= t] = 0
        # Neighbours can push an agent behind an obstacle corner, out of sight of its waypoint:
        # walking agents re-plan once a second, all in one batched query.
        if self.k % max(1, int(round(REPLAN_S / self.dt))) == 0:
            due = np.flatnonzero(self.walking[self.state])
            if len(due):
                self._plan(due)
        self.sample = Sample(t, self.k, self.state.copy(), self.xy.copy(), self.heading.copy(), self.gesture.copy(),
                             self.task.copy())
        if self.record is not None and self.k < self.record_steps:
            if self.k >= len(self.record.t_s):
                self.record = self.record.grown(min(2 * len(self.record.t_s), self.record_steps))
            self._write(t)
        self._move()
        self.k += 1

    def _move(self) -> None:
        sim, dt = self.sim, self.dt
        walking = self.walking[self.state]
        direction, remaining = self.paths.steer(self.xy, walking)
        # Turn first, then walk: the speed grows as the body comes round to the path (no walking
        # sideways), limited by the acceleration, and falls to stop at the goal.
        cos_off = np.sin(self.heading) * direction[:, 0] - np.cos(self.heading) * direction[:, 1]
        align = np.minimum(np.maximum((cos_off - ALIGN_COS) / (1.0 - ALIGN_COS), 0.0), 1.0)
        v_max = self.cues.speed_m_s[self.state]
        target = np.minimum(v_max * align, np.sqrt(2.0 * sim.accel_m_s2 * np.maximum(remaining - 0.02, 0.0)))
        target = np.where(walking, target, 0.0)
        dv = sim.accel_m_s2 * dt
        self.speed_cmd += np.minimum(np.maximum(target - self.speed_cmd, -dv), dv)
        pref = direction * self.speed_cmd[:, None]
        jitter = self.rng.normal(0.0, sim.jitter_m_s, pref.shape) * (self.speed_cmd > 0.05)[:, None]
        others = self.people.pref(self.others_xy[:self.n_people]) if self.n_people else np.zeros((0, 2))
        tail = np.zeros((len(self.others_xy) - self.n_people, 2))
        pos = self.orca.step(np.vstack([pref + jitter, others, tail]))
        velocity = (pos[:self.n] - self.xy) / dt
        self.xy, self.others_xy = pos[:self.n], pos[self.n:]
        self.speed = np.hypot(velocity[:, 0], velocity[:, 1])
        self._turn(velocity, np.where(walking[:, None], direction, np.nan))
        if self.clearance:
            self._clearances()

    def _turn(self, velocity: np.ndarray, path_direction: np.ndarray) -> None:
        """Heading: along the velocity while moving; slow and walking: towards the path (turn
        before walking off); standing at a goal with a facing: towards it; else unchanged."""
        rows = np.arange(self.n)
        slow = self.speed < MOVING_M_S
        face = self.goals.face[self.state, rows]
        goal = self.goals.xy[self.state, rows]
        near = np.hypot(goal[:, 0] - self.xy[:, 0], goal[:, 1] - self.xy[:, 1]) < FACE_NEAR_M
        target = np.where(slow & ~np.isnan(path_direction[:, 0]), heading_of(path_direction), self.heading)
        target = np.where(slow & near & ~np.isnan(face), face, target)
        target = np.where(slow, target, heading_of(velocity))
        delta = wrap(target - self.heading)
        limit = math.radians(self.sim.turn_rate_deg_s) * self.dt
        self.heading = wrap(self.heading + np.minimum(np.maximum(delta * min(1.0, 8.0 * self.dt), -limit), limit))

    def _clearances(self) -> None:
        self.static_now = geometry.static_clearance(self.xy, self.radii, self.boxes)
        everyone = np.vstack([self.xy, self.others_xy])
        self.dynamic_now = geometry.pairwise_clearance(everyone, self.all_radii)[:self.n]
        self.min_static = min(self.min_static, float(self.static_now.min()))
        self.min_dynamic = min(self.min_dynamic, float(self.dynamic_now.min()))

    def _write(self, t: float) -> None:
        r, k = self.record, self.k
        r.t_s[k] = t
        r.state[:, k], r.xy[:, k], r.heading_rad[:, k], r.speed_m_s[:, k] = self.state, self.xy, self.heading, self.speed
        r.gesture[:, k], r.task[:, k] = self.gesture, self.task
        r.people_xy[:, k] = self.others_xy[:self.n_people]
        if self.clearance:
            r.static_clearance_m[:, k], r.dynamic_clearance_m[:, k] = self.static_now, self.dynamic_now

    def finished(self) -> bool:
        return bool(self.machine.final[self.state].all())


def simulate(scenario: Scenario, cues: StateCues, *, record: bool = True, clearance: bool = True,
             max_steps: int | None = None, commands: Sequence[float] | None = None) -> SimResult:
    """Run ``scenario`` until every agent has been in a final state for ``TAIL_S`` (or the time limit).

    commands : the operator's command times (a live session's log, replayed); default: the script's.
    The live runtime steps the same :class:`Simulator` one step per tick instead.
    """
    import time

    sim = scenario.simulation
    limit = int(round(sim.max_time_s * sim.fps)) + 1 if max_steps is None else int(max_steps)
    s = Simulator(scenario, cues, record_steps=limit if record else 0, clearance=clearance, commands=commands)
    t0 = time.perf_counter()
    done_at = None
    while s.k < limit:
        s.step()
        if done_at is None and s.finished():
            done_at = s.k
        if done_at is not None and s.k - done_at >= int(round(TAIL_S * sim.fps)):
            break
    rec = s.record.trim(s.k) if s.record is not None else None
    return SimResult(rec, s.k, done_at is not None, s.min_static, s.min_dynamic, s.xy.copy(), s.state.copy(),
                     {"setup_s": s.setup_s, "loop_s": time.perf_counter() - t0})
