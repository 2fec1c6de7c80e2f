"""A scenario file -> a checked :class:`Scenario`: parse (``scenario``), then whole-scenario checks
(``validate``, which needs the geometry). Above both, so neither knows the other's users."""
from __future__ import annotations

from pathlib import Path

from fva_blender.errors import SceneError
from fva_blender.io.checks import load_toml
from fva_blender.sim.scenario import Scenario, parse_scenario
from fva_blender.sim.validate import validate


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML; ``SceneError`` naming the file and the key."""
    p = Path(path)
    data = load_toml(p, error=SceneError, what="scenario file")   # bytes, syntax, huge ints, depth
    scenario = parse_scenario(data, p)
    validate(scenario)
    return scenario
