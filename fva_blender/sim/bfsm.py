"""The behavioural finite state machine B(t, E) -> state id, stepped for all agents at once.

Each agent has a current state (an index into ``Bfsm.states``) and the time it entered it. One
call of :meth:`Machine.step` is the paper's B: given the time and the environment as seen by each
agent (:class:`Env`), every agent's transitions are tried in file order and the first whose
condition holds fires (at most one per step, as in Menge). Conditions are evaluated as numpy masks
over the agents in a state, so the cost per step grows with the number of states and transitions,
not with the number of agents.

Conditions: ``timer`` (time in state >= duration), ``goal_reached`` (within a distance, optionally
facing the goal's direction within a tolerance, and standing still), ``event`` (a command is
pending: its scheduled time has come and it has not been taken), ``tasks_done`` (every task of the
script completed), ``all_of`` / ``any_of``. A transition whose condition involves an event takes
that event (the command becomes the agent's current task).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fva_blender.sim.scenario import Bfsm, Condition

STILL_M_S = 0.15      # "reached" also means no longer walking


@dataclass(frozen=True)
class Env:
    """What the BFSM sees of the environment, per agent (all (N,) arrays, or scalars).

    t_s : time; time_in_state_s; goal_dist_m : distance to the state's goal (inf without one);
    facing_err_deg : |heading - the goal's facing| (0 when the goal has none); speed_m_s;
    pending : a command is waiting; tasks_done : all tasks completed.
    """

    t_s: float
    time_in_state_s: np.ndarray
    goal_dist_m: np.ndarray
    facing_err_deg: np.ndarray
    speed_m_s: np.ndarray
    pending: np.ndarray
    tasks_done: np.ndarray


def holds(cond: Condition, env: Env, idx: np.ndarray) -> np.ndarray:
    """(len(idx),) bool: ``cond`` for the agents ``idx``."""
    if cond.type == "timer":
        return env.time_in_state_s[idx] >= cond.duration_s - 1e-9
    if cond.type == "goal_reached":
        ok = (env.goal_dist_m[idx] <= cond.distance_m) & (env.speed_m_s[idx] < STILL_M_S)
        if cond.facing_tol_deg is not None:
            ok &= env.facing_err_deg[idx] <= cond.facing_tol_deg
        return ok
    if cond.type == "event":
        return env.pending[idx].copy()
    if cond.type == "tasks_done":
        return env.tasks_done[idx].copy()
    parts = [holds(c, env, idx) for c in cond.children]
    return np.logical_and.reduce(parts) if cond.type == "all_of" else np.logical_or.reduce(parts)


def takes_event(cond: Condition) -> bool:
    return cond.type == "event" or any(takes_event(c) for c in cond.children)


class Machine:
    """The compiled BFSM: state indices, transitions as (target index, condition, takes an event)."""

    def __init__(self, bfsm: Bfsm):
        self.bfsm = bfsm
        self.names = bfsm.names
        self.initial = bfsm.index(bfsm.initial)
        self.final = np.array([s.final for s in bfsm.states])
        self.transitions = [[(bfsm.index(t.to), t.when, takes_event(t.when)) for t in s.transitions]
                            for s in bfsm.states]

    def step(self, state: np.ndarray, env: Env) -> tuple[np.ndarray, np.ndarray]:
        """New states ``(N,)`` and which agents took an event ``(N,)`` bool; ``state`` is not modified."""
        new = state.copy()
        took = np.zeros(state.shape, bool)
        for s, trans in enumerate(self.transitions):
            if not trans:
                continue
            idx = np.flatnonzero(state == s)
            for to, cond, event in trans:
                if len(idx) == 0:
                    break
                fire = holds(cond, env, idx)
                hit = idx[fire]
                new[hit] = to
                took[hit] = event
                idx = idx[~fire]
        return new, took
