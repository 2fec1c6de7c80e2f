"""Whole-scenario checks after parsing: the BFSM's graph, names that must exist, goals on the floor.

Each check raises ``SceneError`` naming the file and the key, e.g.
``scenes/ar_lab.toml: key 'bfsm.states.walk_out.transitions[0].to': unknown state 'perfrom'``.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from fva_blender.errors import SceneError
from fva_blender.sim.geometry import free_space, union_of
from fva_blender.sim.scenario import Condition, Scenario


def _err(scenario: Scenario, key: str, message: str) -> SceneError:
    return SceneError(f"key '{key}': {message}", path=scenario.path)


def validate(scenario: Scenario) -> None:
    """All checks below, in the order a reader of the file would want them."""
    check_bfsm(scenario)
    check_names(scenario)
    check_positions(scenario)


def _conditions(c: Condition):
    yield c
    for child in c.children:
        yield from _conditions(child)


def check_bfsm(scenario: Scenario) -> None:
    """Initial state known; transitions to known states; a final state; every state reachable."""
    bfsm = scenario.bfsm
    names = bfsm.names
    known = ", ".join(names)
    if bfsm.initial not in names:
        raise _err(scenario, "bfsm.initial", f"unknown state '{bfsm.initial}' (states: {known})")
    for s in bfsm.states:
        for i, t in enumerate(s.transitions):
            if t.to not in names:
                raise _err(scenario, f"bfsm.states.{s.name}.transitions[{i}].to",
                           f"unknown state '{t.to}' (states: {known})")
        if s.final and s.transitions:
            raise _err(scenario, f"bfsm.states.{s.name}.transitions", "a final state has no transitions")
        if not s.final and not s.transitions:
            raise _err(scenario, f"bfsm.states.{s.name}",
                       "a state that is not final needs at least one transition (or final = true)")
    finals = [s.name for s in bfsm.states if s.final]
    if not finals:
        raise _err(scenario, "bfsm.states", "no final state (mark the state that ends the scenario final = true)")
    reached = _reachable(scenario)
    for s in bfsm.states:
        if s.name not in reached:
            raise _err(scenario, f"bfsm.states.{s.name}", f"unreachable from the initial state '{bfsm.initial}'")
    if not any(f in reached for f in finals):
        raise _err(scenario, "bfsm.states", "no final state is reachable from the initial state")


def _reachable(scenario: Scenario) -> set[str]:
    by_name = {s.name: s for s in scenario.bfsm.states}
    seen, todo = {scenario.bfsm.initial}, deque([scenario.bfsm.initial])
    while todo:
        for t in by_name[todo.popleft()].transitions:
            if t.to not in seen:
                seen.add(t.to)
                todo.append(t.to)
    return seen


def check_names(scenario: Scenario) -> None:
    """Goals named by states exist; walking states have goals; script parts the BFSM uses exist."""
    goals = {g.name for g in scenario.goals}
    tasks = scenario.script.tasks if scenario.script else ()
    for s in scenario.bfsm.states:
        key = f"bfsm.states.{s.name}"
        if s.goal is not None and s.goal not in goals and not all(
                any(g.name == s.goal for g in a.goals) for a in scenario.agents):
            raise _err(scenario, f"{key}.goal", f"unknown goal '{s.goal}' (goals: {', '.join(sorted(goals)) or 'none'})")
        if s.locomotion == "walk" and s.goal is None:
            raise _err(scenario, f"{key}.goal", "a walking state needs a goal")
        if s.say is not None and scenario.script is None:
            raise _err(scenario, f"{key}.say", f"says the {s.say} but the scenario has no [script]")
        if s.say in ("acceptance", "completion") and not tasks:
            raise _err(scenario, f"{key}.say", f"says a task's {s.say} but [script] has no tasks")
        for i, t in enumerate(s.transitions):
            if any(c.type == "event" for c in _conditions(t.when)) and not tasks:
                raise _err(scenario, f"{key}.transitions[{i}].when", "waits for a command but [script] has no tasks")
    if not scenario.variants:
        raise _err(scenario, "variants", "at least one [variants.NAME] table (e.g. default and fva)")


def check_positions(scenario: Scenario) -> None:
    """Goals, agent starts and people's waypoints inside the walkable area (the agents' free space)."""
    radius = max(a.radius_m for a in scenario.agents)
    free = free_space(scenario, radius)
    points: list[tuple[str, tuple[float, float]]] = [(f"goals.{g.name}.position", (g.x, g.y)) for g in scenario.goals]
    for i, a in enumerate(scenario.agents):
        points.append((f"agents[{i}].start", (a.x, a.y)))
        points += [(f"agents[{i}].goals.{g.name}.position", (g.x, g.y)) for g in a.goals]
    ok = free.contains_points(np.array([p for _, p in points]))
    for (key, p), good in zip(points, ok):
        if not good:
            raise _err(scenario, key, f"({p[0]:g}, {p[1]:g}) is outside the walkable area for an agent of radius "
                                      f"{radius:g} m (floor minus obstacles, with "
                                      f"{scenario.simulation.clearance_margin_m:g} m margin)")
    for i, person in enumerate(scenario.people):
        free_p = free_space(scenario, person.radius_m)
        inside = free_p.contains_points(np.array(person.waypoints))
        for k in np.flatnonzero(~inside):
            raise _err(scenario, f"people[{i}].waypoints[{k}]", "outside the walkable area")
    if scenario.participant is not None:
        import shapely

        p = scenario.participant
        if not shapely.covers(union_of(scenario.floor), shapely.points(p.x, p.y)):
            raise _err(scenario, "participant.position", f"({p.x:g}, {p.y:g}) is not on the floor")
