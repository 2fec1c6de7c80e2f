"""Scenario file + variant + rig -> timeline, the one call behind ``fva scenario simulate``.

The rig matters to the timeline: its leg length sets the gait's walking speed (stride per cycle
times cadence, so the feet keep pace with the ground) and its eye height the Eq 6-7 angles. Built-in
characters and character TOMLs are measured here without Blender; for an imported ``.glb``/``.fbx``
the caller passes the skeleton Blender read (``render``/``export`` do), otherwise the gait's source
figure and a 1.6 m eye height stand in.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fva_blender.errors import SceneError
from fva_blender.friendliness.library import load_library
from fva_blender.sim import synthesis
from fva_blender.sim.cues import StateCues, state_cues
from fva_blender.sim.load import load_scenario
from fva_blender.sim.scenario import Scenario, Variant
from fva_blender.sim.simulate import simulate
from fva_blender.sim.timeline import Timeline, build_timeline

DEFAULT_LIBRARY = Path(__file__).resolve().parents[2] / "mocap" / "gaits.toml"
FALLBACK_EYE_M = 1.6




def rig_skeleton(rig: str | Path):
    """(Skeleton, RigMap) of a built-in character or character TOML, else None (an imported file,
    which only Blender reads). A name that is no built-in, another file type or a missing file is
    a ``SceneError`` here, not a silent fallback to the stand-in measures."""
    from fva_blender.retarget.maps import BUILTIN, CHARACTER_SUFFIXES, definition_path
    from fva_blender.retarget.solve import load_rig_skeleton

    path = definition_path(rig)
    if path is None:
        p = Path(str(rig)).expanduser()
        if p.suffix.lower() not in CHARACTER_SUFFIXES:
            raise SceneError(f"--rig {str(rig)!r}: neither a built-in character ({', '.join(sorted(BUILTIN))}) "
                             f"nor a path to a {', '.join(CHARACTER_SUFFIXES)} file")
        if not p.is_file():
            raise SceneError(f"--rig: no such character file {str(p)!r}")
        path = p if p.suffix.lower() == ".toml" else None
    return None if path is None else load_rig_skeleton(path)


def rig_measures(skeleton, rig_map) -> tuple[float, float]:
    """Leg length and standing eye height (metres) of a rig at rest."""
    from fva_blender.behavior.gaze import HeadGeometry
    from fva_blender.core import rotations as rot
    from fva_blender.retarget.humanoid import CANONICAL_JOINTS
    from fva_blender.retarget.rest import leg_length

    found = rig_map.resolve(skeleton)
    rest = skeleton.rest_world()[0]
    geo = HeadGeometry.from_rig(skeleton, rig_map)
    eye = geo.eye_positions(rot.identity((1, len(CANONICAL_JOINTS))), rest[found["hips"]][None])
    return leg_length(skeleton, found, rest), float(eye[0, 2])


def shorten(scenario: Scenario, n_tasks: int | None) -> Scenario:
    """The scenario with only its first ``n_tasks`` tasks (quick previews); unchanged for None."""
    if n_tasks is None or scenario.script is None:
        return scenario
    if n_tasks < 1:
        raise SceneError(f"--tasks must be at least 1, got {n_tasks}", path=scenario.path)
    return replace(scenario, script=replace(scenario.script, tasks=scenario.script.tasks[:n_tasks]))


@dataclass(frozen=True)
class Prepared:
    """A scenario made ready to simulate for one variant on one rig (what simulate and live share).

    legs_m : the rig's leg length (None: unknown, the gait's own figure); eye_m : standing eye height.
    """

    scenario: Scenario
    variant: Variant
    cues: StateCues
    library: Path
    rig: str
    legs_m: float | None
    eye_m: float
    skeleton: object = None
    rig_map: object = None


def prepare(scenario: Scenario | str | Path, variant: str, *, rig: str | Path = "default",
            library: str | Path | None = None, skeleton=None, rig_map=None, n_tasks: int | None = None) -> Prepared:
    """Read and shorten the scenario, measure the rig, decide the cues per state."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = shorten(sc, n_tasks)
    var = sc.variant(variant)
    lib_path = Path(library or DEFAULT_LIBRARY)
    lib = load_library(lib_path)
    if skeleton is None:
        found = rig_skeleton(rig)
        if found is not None:
            skeleton, rig_map = found
    legs, eye = rig_measures(skeleton, rig_map) if skeleton is not None else (None, FALLBACK_EYE_M)
    fps = sc.simulation.fps
    cues = state_cues(sc, var, lib, speed_of=lambda p: synthesis.gait_speed_m_s(p, legs, fps))
    return Prepared(sc, var, cues, lib_path, str(rig), legs, eye, skeleton, rig_map)


def timeline_of(prep: Prepared, result) -> Timeline:
    """The :class:`Timeline` of a finished simulation of ``prep``."""
    tl = build_timeline(prep.scenario, prep.variant, prep.cues, result, rig=prep.rig, eye_height_m=prep.eye_m)
    legs = prep.legs_m
    meta = {"rig_measures": {"leg_length_m": None if legs is None else round(float(legs), 4),
                             "eye_height_m": round(float(prep.eye_m), 4)},
            "library": str(prep.library), "timings_s": {k: round(v, 3) for k, v in result.timings_s.items()}}
    return replace(tl, meta=meta)


def run_scenario(scenario: Scenario | str | Path, variant: str, *, rig: str | Path = "default",
                 library: str | Path | None = None, skeleton=None, rig_map=None,
                 n_tasks: int | None = None, commands=None) -> Timeline:
    """Simulate ``variant`` of ``scenario`` for ``rig``; returns the recorded :class:`Timeline`.

    commands : the operator's command times (``read_commands`` of a live session's log) instead of
    the script's schedule.
    """
    prep = prepare(scenario, variant, rig=rig, library=library, skeleton=skeleton, rig_map=rig_map, n_tasks=n_tasks)
    return timeline_of(prep, simulate(prep.scenario, prep.cues, commands=commands))


def speeds_summary(tl: Timeline) -> dict[str, float]:
    """Each gait's walking speed used by the simulation (m/s)."""
    return {g: round(float(s), 3) for g, s in zip(tl.cues.gait, np.asarray(tl.cues.speed_m_s))}
