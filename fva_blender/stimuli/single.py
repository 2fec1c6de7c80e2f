"""Rendering one job with Blender: a single agent on the project's render path, or a group of agents
through the group driver. Imported only inside a worker (it imports bpy through ``blender.jobs``).

The motion comes from the existing builders (``behavior.stimulus`` for gestures and gaze, the
retargeting for walks); a walk is trimmed or looped to the job's duration
(:mod:`fva_blender.stimuli.cycles`), then ``blender.jobs.render_motion`` films it.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from fva_blender.blender import reuse, session
from fva_blender.blender.character import build_character
from fva_blender.blender.jobs import Outputs, RenderOptions, load_bvh, render_motion
from fva_blender.core.motion import Motion
from fva_blender.errors import RenderError
from fva_blender.stimuli.cycles import face_heading, fit_length, stride_period_frames
from fva_blender.behavior.agents import AgentSpec
from fva_blender.stimuli.job import Job

GESTURE_ACTIONS = ("wave", "nod", "shake", "folded-arms")


def options_of(job: Job, **extra) -> RenderOptions:
    r = job.render
    if r.eye_m is not None:
        extra.setdefault("eye_m", tuple(r.eye_m))
    return RenderOptions(style=r.style, engine=r.engine, quality=r.quality, resolution=tuple(r.resolution),
                         fps=float(r.fps), camera=r.camera, follow=r.follow, seed=job.seed, max_frames=r.max_frames,
                         control=r.control, dots=r.dots, lifetime_frames=r.lifetime_frames, **extra)


def target_frames(job: Job, natural: int) -> int:
    """Frames the video gets: the job's duration (else the motion's own), cut by max_frames."""
    r = job.render
    n = natural if r.duration_s is None else int(round(r.duration_s * r.fps))
    return max(1, n if r.max_frames is None else min(n, r.max_frames))


def walk_motion(agent: AgentSpec, character, fps: float, n_frames: int | None) -> tuple[Motion, dict]:
    """The agent's BVH on ``character`` at ``fps``, looped/trimmed to ``n_frames`` (None: as is)."""
    from fva_blender.core.motion import resample
    from fva_blender.retarget.features import gait_features
    from fva_blender.retarget.solve import from_canonical, to_canonical

    source = load_bvh(agent.bvh)
    canon = face_heading(to_canonical(resample(source, fps)), agent.heading_deg)
    motion = from_canonical(canon, character.skeleton, character.rig_map, in_place=agent.in_place)
    features = gait_features(source)
    facts = {"source": {"frames": source.n_frames, "fps": source.fps, "tpose_dropped": source.meta.get("tpose_dropped")},
             "walking_speed_m_s": round(float(features["speed_m_s"]), 4)}
    if n_frames is not None and n_frames != motion.n_frames:
        period = None
        if n_frames > motion.n_frames:
            period = stride_period_frames(features["cadence_steps_s"], fps)
        motion = fit_length(motion, n_frames, period)
        facts["fitted"] = motion.meta.get("looped", {"trimmed_to": n_frames})
    if not agent.in_place:          # the path's middle at the agent's position: same camera for every gait
        shift = np.array([*agent.position_m, 0.0]) - np.r_[motion.root_positions[:, :2].mean(axis=0), 0.0]
        motion = replace(motion, root_positions=motion.root_positions + shift)
    return motion, facts


def standing_motion(agent: AgentSpec, character, fps: float, duration_s: float | None) -> tuple[Motion, dict]:
    """A standing agent: idle, a gesture over the idle, or gaze (Section 4.5's standing stimuli)."""
    from fva_blender.behavior import idle
    from fva_blender.behavior.stimulus import gaze_motion, gesture_motion
    from fva_blender.retarget.solve import from_canonical

    sk, rig_map = character.skeleton, character.rig_map
    if agent.action in GESTURE_ACTIONS:
        kw = dict(openness=agent.openness, repeats=agent.repeats, fps=fps, lead_s=agent.start_s)
        motion, facts = gesture_motion(agent.action, sk, rig_map, tail_s=0.0, **kw)
        if duration_s is not None and duration_s > motion.duration_s:
            motion, facts = gesture_motion(agent.action, sk, rig_map, tail_s=duration_s - motion.duration_s, **kw)
        return motion, facts
    duration = 4.0 if duration_s is None else duration_s
    if agent.action == "gaze":
        return gaze_motion(sk, rig_map, None, contact=bool(agent.contact), heading_deg=agent.heading_deg,
                           contact_from_s=agent.start_s, duration_s=duration, fps=fps)
    if agent.action == "idle":
        base = idle.idle(duration, fps, heading_rad=math.radians(agent.heading_deg))
        return from_canonical(base, sk, rig_map, in_place=True), {"job": "idle"}
    raise RenderError(f"action '{agent.action}' cannot be rendered on the single-agent path")


def render_single(job: Job, mp4: Path):
    """One agent: build the character, make its motion, film it with ``render_motion``."""
    agent = job.agents[0].spec
    if job.render.engine == "fast":         # skeleton studies: one figure for the worker's jobs
        character = reuse.reused_character(agent.rig)
    else:
        reuse.forget()
        session.reset()
        character = build_character(agent.rig)
    fps = float(job.render.fps)
    eye = None
    if agent.action == "walk":
        motion, facts = walk_motion(agent, character, fps, target_frames(job, 10 ** 9) if job.render.duration_s
                                    or job.render.max_frames else None)
    else:
        motion, facts = standing_motion(agent, character, fps, job.render.duration_s)
        eye = facts.get("user_eye_m") if job.render.camera == "viewer" else None
    motion = motion.slice(0, target_frames(job, motion.n_frames))
    options = options_of(job, **({} if eye is None else {"eye_m": tuple(eye)}))
    inputs = {k: Path(v["path"]) for k, v in job.inputs.items() if k != "library"}
    facts = dict(facts, job=facts.get("job", agent.action), rig=agent.rig, action=agent.action)
    facts.pop("per_frame", None)
    extra = {"style_with": reuse.styled} if job.render.engine == "fast" else {}
    return render_motion(character, motion, options, Outputs(mp4=mp4), inputs=inputs, facts=facts, **extra)


def render_with_group(group, job: Job, mp4: Path):
    """Several agents (or upper-body framing) through the group driver ``fva_blender.blender.group``."""
    specs = [a.spec for a in job.agents]
    inputs = {k: Path(v["path"]) for k, v in job.inputs.items() if k != "library"}
    facts = {"job": "group", "agents": [a.rating_id for a in job.agents]}
    r = job.render
    options = options_of(job)
    if r.duration_s is not None:            # exactly duration x fps frames, as on the single-agent path
        options = replace(options, max_frames=target_frames(job, 0))
    return group.render_group(specs, options, Outputs(mp4=mp4), framing=job.render.framing,
                              duration_s=job.render.duration_s, inputs=inputs, facts=facts)
