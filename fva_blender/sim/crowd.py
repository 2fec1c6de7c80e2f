"""Generated crossing scenarios: N agents on a circle, each walking to the opposite point.

The classic ORCA stress test (everyone meets in the middle) for the acceptance test (20 agents
crossing the room without collisions) and the speed bench (10 to 10,000 agents). Built as TOML
data and parsed by the same code as a scenario file, so it runs through the same BFSM and
navigation; a pillar in the middle makes the global planner route around a static obstacle.
"""
from __future__ import annotations

import math

import numpy as np

from fva_blender.sim.scenario import Scenario, parse_scenario
from fva_blender.sim.validate import validate


def crossing_scenario(n_agents: int, *, spacing_m: float = 0.8, radius_m: float = 0.25, pillar: bool = True,
                      seed: int = 0, speed_m_s: float = 1.3) -> Scenario:
    """``n_agents`` on a circle whose circumference gives each ``spacing_m``, crossing to the far side."""
    ring = max(3.0, n_agents * spacing_m / (2.0 * math.pi))
    half = ring + 1.5
    angles = 2.0 * math.pi * np.arange(n_agents) / n_agents
    start = np.c_[np.cos(angles), np.sin(angles)] * ring
    agents = [{"name": f"a{i}", "start": start[i].round(4).tolist(), "radius_m": radius_m,
               "heading_deg": float(np.degrees(angles[i]) - 90.0),
               "goals": {"across": {"position": (-start[i]).round(4).tolist()}}} for i in range(n_agents)]
    obstacles = [{"name": "pillar", "kind": "furniture", "min": [-0.4, -0.4], "max": [0.4, 0.4]}] if pillar else []
    data = {
        "format": 1, "name": f"crossing_{n_agents}",
        "simulation": {"fps": 30.0, "max_time_s": 60.0 + 2.0 * ring / speed_m_s, "seed": seed,
                       "default_speed_m_s": speed_m_s, "clearance_margin_m": 0.05},
        "environment": {"floor": [{"name": "hall", "min": [-half, -half], "max": [half, half]}], "obstacles": obstacles},
        "agents": agents,
        "goals": {"across": {"position": (-start[0]).round(4).tolist()}},   # each agent overrides it
        "variants": {"crowd": {"f": 0.5, "gestures": False, "gaze": False}},
        "bfsm": {"initial": "cross", "states": {
            "cross": {"goal": "across", "locomotion": "walk",
                      "transitions": [{"to": "arrived", "when": {"type": "goal_reached", "distance_m": 0.2}}]},
            "arrived": {"goal": "across", "final": True}}},
    }
    sc = parse_scenario(data)
    validate(sc)
    return sc
