"""Several agents in one scene, each with its own motion, position and heading, filmed together.

``render_group(agents, options, outputs)`` builds one character per :class:`AgentSpec`, makes each
agent's motion with ``behavior.agents.agent_motion`` (numpy), frames the group with one static
camera (``framing``: ``full`` body, ``upper`` = mid-thigh up for head gestures and gaze), gives
gaze agents the camera as the viewer's eye, and renders through the back half every job shares
(``jobs.film_and_record``: MP4, PNGs, ``.blend``, contact sheet, sidecar).

What the viewer sees is measured in the scene after the motions are written: per agent, the side
of the frame its hips are on at the middle frame (``left``/``right``/``center``), the head's
on-screen height in pixels (the evaluated mesh vertices skinned to the head, projected with the
camera's own matrices) and the figure's on-screen box. They go into the sidecar under ``agents``.
"""
from __future__ import annotations

import time

import numpy as np

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy

from fva_blender.behavior.agents import (DEFAULT_DURATION_S, HEAD_ACTIONS, AgentMotion, AgentSpec,  # noqa: F401
                                         agent_motion)
from fva_blender.blender import framing as frm
from fva_blender.blender import jobs, onscreen, styles
from fva_blender.blender import scene as stage
from fva_blender.blender.animation import apply_motion
from fva_blender.blender.character import Character, build_character
from fva_blender.errors import RenderError, SceneError

__all__ = ["AgentSpec", "agent_motion", "render_group", "default_framing", "check_agents"]
MIN_GAP_M = 0.3            # hips closer than this at the start: two bodies in one place


def check_agents(agents) -> tuple[AgentSpec, ...]:
    """The agents as checked AgentSpecs; ``SceneError`` naming ``agents[k].field``."""
    agents = tuple(agents)
    if not agents:
        raise SceneError("a group needs at least one agent")
    for k, a in enumerate(agents):
        if not isinstance(a, AgentSpec):
            raise SceneError(f"agents[{k}]: expected an AgentSpec, got {type(a).__name__}")
    agents = tuple(a.check(where=f"agents[{k}]") for k, a in enumerate(agents))
    for i in range(len(agents)):
        for j in range(i):
            gap = float(np.hypot(*np.subtract(agents[i].position_m, agents[j].position_m)))
            if gap < MIN_GAP_M:
                raise SceneError(f"agents[{i}].position_m: {gap:.2f} m from agents[{j}]; agents must start at "
                                 f"least {MIN_GAP_M} m apart (they would stand inside each other)")
    return agents


def default_framing(agents) -> str:
    """``upper`` when the agents stand and at least one nods, shakes or gazes; else ``full``."""
    actions = {a.action for a in agents}
    standing = all(a.bvh is None for a in agents) and actions <= {*HEAD_ACTIONS, "idle"}
    return "upper" if standing and actions & set(HEAD_ACTIONS) else "full"


def render_group(agents, options: jobs.RenderOptions, outputs: jobs.Outputs, *, framing: str = "full",
                 duration_s: float | None = None, inputs: dict | None = None,
                 facts: dict | None = None) -> jobs.RenderResult:
    """Render ``agents`` together in one MP4 (+ contact sheet and sidecar, like every job).

    framing : ``full``, ``upper`` or ``auto`` (``default_framing``). duration_s : the clip length;
    None = the longest action's own length (walks and gestures), else 4 s. inputs : extra files to
    hash into the sidecar; facts : extra sidecar facts (stimulus id, cue decisions...), written
    after ``job``; the keys ``framing``, ``agents`` and ``characters`` are the driver's own.
    ``options.camera`` is relative to the group's mean facing; the camera is static (``follow``
    does not apply); ``options.eye_m`` with camera ``viewer``.
    """
    agents = check_agents(agents)
    framing = default_framing(agents) if framing == "auto" else frm.check_framing(framing)
    if options.engine == jobs.FAST_ENGINE and len(agents) > 1:
        raise RenderError("engine 'fast' draws one agent; render a group with workbench, cycles or eevee")
    if duration_s is not None and not (isinstance(duration_s, (int, float)) and 0 < duration_s <= 600):
        raise RenderError(f"duration_s must be a number of seconds in (0, 600], got {duration_s!r}")
    outputs = jobs.check_job(options, outputs)
    t0 = time.perf_counter()
    session.reset()
    characters = [build_character(a.rig, verbose=options.verbose) for a in agents]
    t1 = time.perf_counter()
    look = styles.check_style(options.style)
    spec = jobs.stage_spec(options, look)
    planned, camera, framing_facts = _plan(agents, characters, spec, options.fps, duration_s, framing)
    motions = [p.motion for p in planned]
    if options.max_frames is not None:
        motions = [m.slice(0, options.max_frames) for m in motions]
        camera = (camera[0][:options.max_frames], camera[1][:options.max_frames])
    timings = {"load_s": t1 - t0, "motion_s": time.perf_counter() - t1}
    for character, motion in zip(characters, motions):
        apply_motion(character, motion)
    scene = bpy.context.scene
    joints = [m.fk()[0] for m in motions]
    stage_joints = np.concatenate([np.mean([j[:, 0] for j in joints], axis=0)[:, None], *joints], axis=1)
    stage.setup_stage(scene, spec, stage_joints, max(c.height_m for c in characters), camera_m=camera)
    figures = [styles.apply_style(c, options.style) for c in characters]
    seen = onscreen.measure(scene, characters, meshes=[f.objects or c.meshes for f, c in zip(figures, characters)])
    warnings = _small_heads(framing, seen, options.resolution[1])
    framing_facts["warnings"] = list(warnings)
    framing_facts["left_to_right"] = sorted(range(len(seen)), key=lambda k: seen[k]["hips_px"][0])
    doc = {"job": "group"}
    doc.update(facts or {})
    doc.update({"framing": framing_facts,
                "agents": [{**p.facts, **s} for p, s in zip(planned, seen)],
                "characters": [{"name": c.name, "source": c.source, "height_m": c.height_m} for c in characters]})
    return jobs.film_and_record(scene, figures[0], look, options, outputs, n_frames=motions[0].n_frames, doc=doc,
                                inputs=_inputs(agents, characters, inputs), timings=timings, t0=t0,
                                warnings=warnings)


def _small_heads(framing: str, seen: list[dict], height_px: int) -> tuple[str, ...]:
    """A warning when an upper-body shot leaves a head below a sixth of the frame height."""
    small = [f"agent {k} ({s['head_px']:.0f} px)" for k, s in enumerate(seen)
             if s["head_px"] < frm.MIN_HEAD_FRACTION * height_px]
    if framing != "upper" or not small:
        return ()
    return (f"framing 'upper': the head of {', '.join(small)} spans less than a sixth of the "
            f"{height_px} px frame height; stand the agents closer together (within about 1 m)",)


def _plan(agents, characters, spec, fps, duration_s, framing) -> tuple[list[AgentMotion], tuple, dict]:
    """Every agent's motion, one length for all, and the camera that frames them.

    The camera is framed on the motions made with the default viewer's eye; gaze agents are then
    made again looking at the camera itself (their heads move a few centimetres at most).
    """
    first = [agent_motion(a, c, fps, duration_s) for a, c in zip(agents, characters)]
    if duration_s is None:
        duration_s = max((m.natural_duration_s for m in first if m.natural_duration_s), default=DEFAULT_DURATION_S)
        first = [agent_motion(a, c, fps, duration_s) for a, c in zip(agents, characters)]
    joints = [m.motion.fk()[0] for m in first]
    height = max(c.height_m for c in characters)
    cut = mid_thigh_z(characters, joints) if framing == "upper" else None
    facing = frm.group_facing([a.facing_xy for a in agents])
    camera = frm.group_camera(spec, joints, height, facing, framing=framing, cut_z_m=cut)
    eye = camera[0][0]
    final = [agent_motion(a, c, fps, duration_s, eye_m=eye) if a.action == "gaze" else m
             for a, c, m in zip(agents, characters, first)]
    facts = {"kind": framing, "duration_s": float(duration_s), "camera_m": np.round(eye, 4).tolist(),
             "look_at_m": np.round(camera[1][0], 4).tolist(), "follow": False,
             "cut_z_m": None if cut is None else round(cut, 4)}
    return final, camera, facts


def mid_thigh_z(characters: list[Character], joints: list[np.ndarray]) -> float:
    """Lowest height (metres) halfway between a hip joint and its knee, over agents and frames."""
    out = []
    for c, pos in zip(characters, joints):
        found = c.rig_map.resolve(c.skeleton)
        for side in ("left", "right"):
            out.append(0.5 * (pos[:, found[f"{side}_upleg"], 2] + pos[:, found[f"{side}_leg"], 2]).min())
    return float(min(out))


def _inputs(agents, characters, extra) -> dict:
    inputs = dict(extra or {})
    for k, (a, c) in enumerate(zip(agents, characters)):
        if c.source:
            inputs[f"agent{k}_rig"] = c.source
        if a.bvh:
            inputs[f"agent{k}_motion"] = a.bvh
    return inputs
