"""The scenario file (``scenes/*.toml``) read into frozen dataclasses.

A scenario holds the environment (walkable floor, static obstacles with dimensions, doors, the
seated participant, optional walking people), the agents, named goals, the task script with its
command schedule, the variants and the BFSM. The BFSM is declarative in Menge's manner: named
states with a goal, a locomotion, a gesture (GE) and a gaze permission (GA); transitions tried in
file order, each with a condition (``timer``, ``goal_reached``, ``event``, ``tasks_done``, or
``all_of`` / ``any_of`` of those). :func:`load_scenario` parses; :mod:`fva_blender.sim.validate`
checks the whole (unknown states, unreachable states, no final state, goals off the floor).
Every error names the file and the key. Units: metres, seconds, degrees in the file. Layout and
conventions: ``docs/scenario.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.errors import SceneError
from fva_blender.io.checks import INT64_MAX


FORMAT_VERSION = 1
CONDITION_TYPES = ("timer", "goal_reached", "event", "tasks_done", "all_of", "any_of")
EVENTS = ("command",)
LOCOMOTIONS = ("walk", "stand")
GESTURES = ("none", "nod", "shake", "wave")
SAYINGS = ("introduction", "acceptance", "completion", "bye")
FACINGS = ("participant", "away")
OBSTACLE_KINDS = ("wall", "door_frame", "furniture")
# Limits no real scenario reaches (the paper's lab: one agent, a few people, 400 s); beyond them a
# value is a typo, named in the error. The simulation's cost grows with time x agents, so these
# bound what one `fva scenario simulate` can be asked to do.
MAX_COORD_M = 1e4
MAX_RADIUS_M = 5.0
MAX_HEIGHT_M = 100.0
MAX_SPEED_M_S = 10.0
MAX_DEGREES = 3600.0
MAX_TIME_S = 3600.0           # max_time_s, command times, timers
MAX_JITTER_M_S = 1.0          # symmetry-breaking noise on a ~1.3 m/s walk
MAX_AGENTS = 50
MAX_PEOPLE = 200
MAX_ITEMS = 10_000            # floor boxes, obstacles, doors, waypoints, states, tasks, goals


@dataclass(frozen=True)
class Box:
    """An axis-aligned footprint ``[x0, x1] x [y0, y1]`` (metres) extruded to ``height_m``."""

    name: str
    kind: str
    x0: float
    y0: float
    x1: float
    y1: float
    height_m: float = 2.5

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.x0, self.y0, self.x1, self.y1)


@dataclass(frozen=True)
class Goal:
    """A named goal: where to stand and which way to face there (None: keep the arrival heading).

    face : "participant" (turn to the participant), "away" (turn the back to the participant),
    or None; face_deg : an explicit heading instead (project convention: degrees about +Z from -Y).
    """

    name: str
    x: float
    y: float
    face: str | None = None
    face_deg: float | None = None


@dataclass(frozen=True)
class Condition:
    """A transition condition; ``children`` for ``all_of`` / ``any_of``."""

    type: str
    duration_s: float = 0.0
    distance_m: float = 0.1
    facing_tol_deg: float | None = None
    event: str = "command"
    children: tuple["Condition", ...] = ()


@dataclass(frozen=True)
class Transition:
    to: str
    when: Condition


@dataclass(frozen=True)
class State:
    """A BFSM state: goal (None: stay), locomotion, gait friendliness (None: the variant's f),
    gesture (GE), gaze permission (GA: xi_BFSM), caption (``say``), task bookkeeping, transitions."""

    name: str
    goal: str | None = None
    locomotion: str = "stand"
    gait_f: float | None = None
    gesture: str = "none"
    gaze: bool = False
    say: str | None = None
    completes_task: bool = False
    final: bool = False
    transitions: tuple[Transition, ...] = ()


@dataclass(frozen=True)
class Bfsm:
    initial: str
    states: tuple[State, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclass(frozen=True)
class Task:
    """One row of the paper's task table, with the time the operator triggers its command."""

    id: str
    description: str
    command: str
    acceptance: str
    completion: str
    command_at_s: float


@dataclass(frozen=True)
class Script:
    introduction: str
    bye: str
    tasks: tuple[Task, ...]


@dataclass(frozen=True)
class Participant:
    """The seated participant: a dynamic obstacle and the viewer (camera at ``eye_height_m``)."""

    x: float
    y: float
    facing_deg: float
    radius_m: float = 0.35
    eye_height_m: float = 1.2

    @property
    def eye_m(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.eye_height_m)


@dataclass(frozen=True)
class AgentSpec:
    """An agent driven by the BFSM; ``goals`` overrides named goals for this agent only."""

    name: str
    x: float
    y: float
    heading_deg: float = 0.0
    radius_m: float = 0.25
    goals: tuple[Goal, ...] = ()


@dataclass(frozen=True)
class Person:
    """Someone walking a closed loop of waypoints (a dynamic obstacle for the agents)."""

    name: str
    waypoints: tuple[tuple[float, float], ...]
    speed_m_s: float = 1.0
    radius_m: float = 0.25
    height_m: float = 1.75


@dataclass(frozen=True)
class Variant:
    """The paper's agent kinds: gait friendliness f and whether gestures / eye contact are used."""

    name: str
    f: float
    gestures: bool
    gaze: bool
    description: str = ""


@dataclass(frozen=True)
class Simulation:
    """Stepping: rate, time limit, seed (symmetry-breaking jitter), ORCA parameters."""

    fps: float = 30.0
    max_time_s: float = 600.0
    seed: int = 0
    jitter_m_s: float = 0.01
    neighbor_dist_m: float = 3.0
    max_neighbors: int = 10
    time_horizon_s: float = 2.0
    time_horizon_obst_s: float = 0.5
    accel_m_s2: float = 1.5
    turn_rate_deg_s: float = 180.0
    default_speed_m_s: float = 1.3
    clearance_margin_m: float = 0.1


@dataclass(frozen=True)
class Scenario:
    path: Path | None
    name: str
    description: str
    simulation: Simulation
    floor: tuple[Box, ...]
    obstacles: tuple[Box, ...]
    doors: tuple[Box, ...]
    participant: Participant | None
    agents: tuple[AgentSpec, ...]
    people: tuple[Person, ...]
    goals: tuple[Goal, ...]
    bfsm: Bfsm
    script: Script | None
    variants: tuple[Variant, ...]
    meta: dict = field(default_factory=dict)

    def goal(self, name: str, agent: int = 0) -> Goal:
        for g in self.agents[agent].goals:
            if g.name == name:
                return g
        for g in self.goals:
            if g.name == name:
                return g
        raise KeyError(name)

    def variant(self, name: str) -> Variant:
        for v in self.variants:
            if v.name == name:
                return v
        raise SceneError(f"unknown variant '{name}' (have: {', '.join(v.name for v in self.variants)})",
                         path=self.path)


# ---------------------------------------------------------------- reading

class _Reader:
    """Typed access to one TOML table; every error names the file and the dotted key."""

    def __init__(self, table: object, key: str, path: Path | None):
        self.path, self.key = path, key
        if not isinstance(table, dict):
            raise self.error("", "a table", table)
        self.table = table

    def where(self, k: str) -> str:
        return f"{self.key}.{k}" if self.key and k else (self.key or k)

    def error(self, k: str, expected: str, got: object) -> SceneError:
        return SceneError(f"key '{self.where(k)}': expected {expected}, got {got!r}", path=self.path)

    def sub(self, k: str, default: object = None) -> "_Reader":
        return _Reader(self.table.get(k, {} if default is None else default), self.where(k), self.path)

    def num(self, k: str, default: float | None = None, *, lo: float = -math.inf, hi: float = math.inf,
            positive: bool = False) -> float:
        v = self.table.get(k, default)
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi
        if not ok or (positive and v <= 0):
            if positive:
                rng = "a number > 0" + ("" if hi == math.inf else f" and <= {hi:g}")
            else:
                rng = "a number" + ("" if lo == -math.inf and hi == math.inf else f" in [{lo:g}, {hi:g}]")
            raise self.error(k, rng, v)
        return float(v) + 0.0          # -0.0 is 0 (numpy's normal() refuses a negative-signed scale)

    def opt_num(self, k: str, **kw) -> float | None:
        return None if self.table.get(k) is None else self.num(k, **kw)

    def int(self, k: str, default: int, lo: int = 0, hi: int = INT64_MAX) -> int:
        v = self.table.get(k, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.error(k, f"an integer in {lo}..{hi}", v)
        return v

    def text(self, k: str, default: str | None = None, choices: tuple[str, ...] | None = None) -> str:
        v = self.table.get(k, default)
        if not isinstance(v, str) or not v or (choices and v not in choices):
            raise self.error(k, "one of " + ", ".join(repr(c) for c in choices) if choices else "a non-empty string", v)
        return v

    def opt_text(self, k: str, choices: tuple[str, ...] | None = None) -> str | None:
        return None if self.table.get(k) is None else self.text(k, choices=choices)

    def flag(self, k: str, default: bool) -> bool:
        v = self.table.get(k, default)
        if not isinstance(v, bool):
            raise self.error(k, "true or false", v)
        return v

    def point(self, k: str) -> tuple[float, float]:
        v = self.table.get(k)
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                           and abs(c) <= MAX_COORD_M for c in v)):
            raise self.error(k, f"a point [x, y] in metres (each of magnitude at most {MAX_COORD_M:g})", v)
        return (float(v[0]) + 0.0, float(v[1]) + 0.0)

    def list(self, k: str, required: bool = False, most: int = MAX_ITEMS) -> list:
        v = self.table.get(k, None if required else [])
        if not isinstance(v, list):
            raise self.error(k, "an array (e.g. [[" + self.where(k) + "]] tables)", v)
        if len(v) > most:
            raise SceneError(f"key '{self.where(k)}': {len(v)} entries; expected at most {most}", path=self.path)
        return v

    def items(self, k: str) -> list[tuple[str, object]]:
        """The (name, value) pairs of the table at ``k`` (goals, variants, states), at most MAX_ITEMS."""
        table = self.sub(k).table
        if len(table) > MAX_ITEMS:
            raise SceneError(f"key '{self.where(k)}': {len(table)} entries; expected at most {MAX_ITEMS}",
                             path=self.path)
        return list(table.items())




def parse_scenario(data: dict, path: Path | None = None) -> Scenario:
    """A Scenario from parsed TOML data (types and ranges checked; see ``validate`` for the rest)."""
    root = _Reader(data, "", path)
    if data.get("format") != FORMAT_VERSION:
        raise root.error("format", str(FORMAT_VERSION), data.get("format"))
    env = root.sub("environment")
    floor = tuple(_box(_Reader(b, f"environment.floor[{i}]", path), "floor") for i, b in enumerate(env.list("floor")))
    if not floor:
        raise env.error("floor", "at least one [[environment.floor]] box (the walkable area)", None)
    obstacles = tuple(_box(_Reader(b, f"environment.obstacles[{i}]", path))
                      for i, b in enumerate(env.list("obstacles")))
    doors = tuple(_box(_Reader(b, f"environment.doors[{i}]", path), "door") for i, b in enumerate(env.list("doors")))
    part = None
    if "participant" in data:
        r = root.sub("participant")
        x, y = r.point("position")
        part = Participant(x, y, r.num("facing_deg", 180.0, lo=-MAX_DEGREES, hi=MAX_DEGREES),
                           r.num("radius_m", 0.35, positive=True, hi=MAX_RADIUS_M),
                           r.num("eye_height_m", 1.2, positive=True, hi=3.0))
    agents = tuple(_agent(_Reader(a, f"agents[{i}]", path))
                   for i, a in enumerate(root.list("agents", most=MAX_AGENTS)))
    if not agents:
        raise root.error("agents", "at least one [[agents]] table", None)
    people = tuple(_person(_Reader(a, f"people[{i}]", path))
                   for i, a in enumerate(root.list("people", most=MAX_PEOPLE)))
    goals = tuple(_goal(name, _Reader(g, f"goals.{name}", path)) for name, g in root.items("goals"))
    variants = tuple(_variant(name, _Reader(v, f"variants.{name}", path)) for name, v in root.items("variants"))
    script = _script(root.sub("script"), path) if "script" in data else None
    return Scenario(path=path, name=root.text("name", p.stem if (p := path) else "scenario"),
                    description=str(data.get("description", "")), simulation=_simulation(root.sub("simulation")),
                    floor=floor, obstacles=obstacles, doors=doors, participant=part, agents=agents, people=people,
                    goals=goals, bfsm=_bfsm(root.sub("bfsm"), path), script=script, variants=variants)


def _box(r: _Reader, kind: str | None = None) -> Box:
    (x0, y0), (x1, y1) = r.point("min"), r.point("max")
    if not (x0 < x1 and y0 < y1):
        raise r.error("max", f"a corner above and right of min {[x0, y0]}", [x1, y1])
    k = kind or r.text("kind", choices=OBSTACLE_KINDS)
    return Box(r.text("name", r.key), k, x0, y0, x1, y1, r.num("height_m", 2.5, positive=True, hi=MAX_HEIGHT_M))


def _goal(name: str, r: _Reader) -> Goal:
    x, y = r.point("position")
    return Goal(name, x, y, r.opt_text("face", FACINGS), r.opt_num("face_deg", lo=-MAX_DEGREES, hi=MAX_DEGREES))


def _agent(r: _Reader) -> AgentSpec:
    x, y = r.point("start")
    goals = tuple(_goal(n, _Reader(g, r.where(f"goals.{n}"), r.path)) for n, g in r.items("goals"))
    return AgentSpec(r.text("name", r.key), x, y, r.num("heading_deg", 0.0, lo=-MAX_DEGREES, hi=MAX_DEGREES),
                     r.num("radius_m", 0.25, positive=True, hi=MAX_RADIUS_M), goals)


def _person(r: _Reader) -> Person:
    pts = r.list("waypoints", required=True)
    way = tuple(_Reader({"p": p}, r.where(f"waypoints[{i}]"), r.path).point("p") for i, p in enumerate(pts))
    if len(way) < 2:
        raise r.error("waypoints", "at least two points", pts)
    return Person(r.text("name", r.key), way, r.num("speed_m_s", 1.0, positive=True, hi=MAX_SPEED_M_S),
                  r.num("radius_m", 0.25, positive=True, hi=MAX_RADIUS_M),
                  r.num("height_m", 1.75, positive=True, hi=3.0))


def _variant(name: str, r: _Reader) -> Variant:
    return Variant(name, r.num("f", lo=0.0, hi=1.0), r.flag("gestures", True), r.flag("gaze", True),
                   str(r.table.get("description", "")))


def _simulation(r: _Reader) -> Simulation:
    d = Simulation()
    return Simulation(fps=r.num("fps", d.fps, lo=1.0, hi=240.0),
                      max_time_s=r.num("max_time_s", d.max_time_s, positive=True, hi=MAX_TIME_S),
                      seed=r.int("seed", d.seed), jitter_m_s=r.num("jitter_m_s", d.jitter_m_s, lo=0.0, hi=MAX_JITTER_M_S),
                      neighbor_dist_m=r.num("neighbor_dist_m", d.neighbor_dist_m, positive=True, hi=100.0),
                      max_neighbors=r.int("max_neighbors", d.max_neighbors, lo=1, hi=1000),
                      time_horizon_s=r.num("time_horizon_s", d.time_horizon_s, positive=True, hi=60.0),
                      time_horizon_obst_s=r.num("time_horizon_obst_s", d.time_horizon_obst_s, positive=True, hi=60.0),
                      accel_m_s2=r.num("accel_m_s2", d.accel_m_s2, positive=True, hi=100.0),
                      turn_rate_deg_s=r.num("turn_rate_deg_s", d.turn_rate_deg_s, positive=True, hi=MAX_DEGREES),
                      default_speed_m_s=r.num("default_speed_m_s", d.default_speed_m_s, positive=True,
                                              hi=MAX_SPEED_M_S),
                      clearance_margin_m=r.num("clearance_margin_m", d.clearance_margin_m, lo=0.0, hi=MAX_RADIUS_M))


def _script(r: _Reader, path: Path | None) -> Script:
    tasks = []
    for i, t in enumerate(r.list("tasks")):
        tr = _Reader(t, f"script.tasks[{i}]", path)
        tasks.append(Task(tr.text("id"), tr.text("description", ""), tr.text("command"), tr.text("acceptance"),
                          tr.text("completion"), tr.num("command_at_s", lo=0.0, hi=MAX_TIME_S)))
    times = [t.command_at_s for t in tasks]
    if times != sorted(times):
        raise r.error("tasks", "commands in time order (command_at_s non-decreasing)", times)
    return Script(r.text("introduction"), r.text("bye"), tuple(tasks))


def _condition(r: _Reader) -> Condition:
    kind = r.text("type", choices=CONDITION_TYPES)
    if kind in ("all_of", "any_of"):
        items = r.list("of", required=True)
        if not items:
            raise r.error("of", "at least one condition", items)
        return Condition(kind, children=tuple(_condition(_Reader(c, r.where(f"of[{i}]"), r.path))
                                              for i, c in enumerate(items)))
    if kind == "timer":
        return Condition(kind, duration_s=r.num("duration_s", lo=0.0, hi=MAX_TIME_S))
    if kind == "goal_reached":
        return Condition(kind, distance_m=r.num("distance_m", 0.1, positive=True, hi=MAX_COORD_M),
                         facing_tol_deg=r.opt_num("facing_tol_deg", lo=0.0, hi=180.0))
    if kind == "event":
        return Condition(kind, event=r.text("event", choices=EVENTS))
    return Condition(kind)


def _state(name: str, r: _Reader) -> State:
    trans = tuple(Transition(_Reader(t, r.where(f"transitions[{i}]"), r.path).text("to"),
                             _condition(_Reader(t, r.where(f"transitions[{i}]"), r.path).sub("when")))
                  for i, t in enumerate(r.list("transitions")))
    return State(name, r.opt_text("goal"), r.text("locomotion", "stand", LOCOMOTIONS),
                 r.opt_num("gait_f", lo=0.0, hi=1.0), r.text("gesture", "none", GESTURES), r.flag("gaze", False),
                 r.opt_text("say", SAYINGS), r.flag("completes_task", False), r.flag("final", False), trans)


def _bfsm(r: _Reader, path: Path | None) -> Bfsm:
    states = r.sub("states")
    if not states.table:
        raise r.error("states", "at least one [bfsm.states.NAME] table", None)
    return Bfsm(r.text("initial"), tuple(_state(n, states.sub(n)) for n, _ in r.items("states")))
