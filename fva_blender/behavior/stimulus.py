"""Standing gesture and gaze stimuli (the paper's validation videos, Section 4.5) on a target rig.

Each builder returns a ``Motion`` on the target skeleton (world metres, ready for Blender) and a
plain dict of facts for the render sidecar: the idle base, which gesture with which parameters and
timing, and for gaze the achieved per-frame error. Pure numpy: ``fva render gesture`` calls these
and hands the Motion to the render job.
"""
from __future__ import annotations

import math

import numpy as np

from fva_blender.behavior import gaze, gestures, idle, layering
from fva_blender.behavior.timing import GestureError, check_positive
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.humanoid import CanonicalMotion
from fva_blender.retarget.maps import RigMap
from fva_blender.retarget.solve import from_canonical

GESTURES = ("wave", "nod", "shake", "folded-arms")


def _clip(kind: str, fps: float, openness: str, repeats: int | None) -> gestures.GestureClip:
    extra = {} if repeats is None else {"repeats": repeats}
    if kind == "wave":
        return gestures.wave(openness, fps=fps, **extra)
    if kind == "nod":
        return gestures.nod(fps=fps, **extra)
    if kind == "shake":
        return gestures.shake(fps=fps, **extra)
    if kind == "folded-arms":
        return gestures.folded_arms(fps=fps)
    raise GestureError(f"gesture must be one of {', '.join(GESTURES)}, got {kind!r}")


def gesture_motion(kind: str, skeleton: Skeleton, rig_map: RigMap, *, openness: str = "open",
                   repeats: int | None = None, fps: float = 30.0, lead_s: float = 0.5,
                   tail_s: float = 0.5, gait: CanonicalMotion | None = None,
                   in_place: bool = False) -> tuple[Motion, dict]:
    """One gesture starting after ``lead_s`` seconds, over a standing idle or a gait, on ``skeleton``.

    kind : "wave" (with ``openness`` closed|slight|open), "nod", "shake" or "folded-arms".
    repeats : strokes (waves, nods, shakes); None keeps each gesture's default.
    gait : a walk on the canonical humanoid (at ``fps``) to layer over instead of the idle; the
        gesture is cut where the walk ends. in_place : remove the walk's travel.
    """
    fps = check_positive("fps", fps)
    clip = _clip(kind, fps, openness, repeats)
    lead = check_positive("lead_s", lead_s, allow_zero=True)
    if gait is None:
        duration = lead + clip.timing.duration_s + check_positive("tail_s", tail_s, allow_zero=True)
        base, in_place = idle.idle(duration, fps), True
    elif abs(gait.fps - fps) > 1e-6:
        raise GestureError(f"the gait is at {gait.fps:g} fps; resample it to {fps:g} fps first")
    else:
        base = gait
    start = int(round(lead * fps))
    canon = layering.layer(base, clip, start_frame=start)
    motion = from_canonical(canon, skeleton, rig_map, in_place=in_place)
    facts = {"job": "gesture", "gesture": kind, "base": "idle" if gait is None else "gait", "clip": clip.name,
             "start_frame": start, "frames_shown": canon.meta["layers"][-1]["frames"] if canon.meta["layers"] else 0,
             "timing_s": {k: round(lead + getattr(clip.timing, k), 4)
                          for k in ("start_s", "ready_s", "stroke_s", "relax_s", "end_s")},
             "params": {k: v for k, v in clip.meta.items() if k != "gesture"}}
    return motion, facts


def gaze_motion(skeleton: Skeleton, rig_map: RigMap, eye_m, *, contact: bool = True, heading_deg: float = -35.0,
                contact_from_s: float = 1.0, duration_s: float = 4.0, fps: float = 30.0,
                obstacles=()) -> tuple[Motion, dict]:
    """An idle agent turned ``heading_deg`` away, seeking eye contact with ``eye_m`` from ``contact_from_s``.

    eye_m : (3,) the viewer's eye (the camera) in world metres; the agent stands at the origin.
    contact : False gives the paper's "no eye contact" agent (xi = 0 throughout).
    """
    fps = check_positive("fps", fps)
    eye = np.asarray(eye_m, float).reshape(3)
    base = idle.idle(duration_s, fps, heading_rad=math.radians(float(heading_deg)))
    n = base.n_frames
    xi = (np.arange(n) / fps >= check_positive("contact_from_s", contact_from_s, allow_zero=True)) & bool(contact)
    hips = from_canonical(base, skeleton, rig_map, in_place=True).root_positions
    geometry = gaze.HeadGeometry.from_rig(skeleton, rig_map)
    canon, trace = gaze.apply_gaze(base, eye, xi, geometry=geometry, hips_world_m=hips, obstacles=obstacles,
                                   start="base")
    motion = from_canonical(canon, skeleton, rig_map, in_place=True)
    summary = trace.summary(0.8, fps)
    facts = {"job": "gaze", "contact": bool(contact), "heading_deg": float(heading_deg),
             "contact_from_s": contact_from_s, "user_eye_m": eye.round(4).tolist(),
             "gaze_error_deg": {k: round(v, 3) if isinstance(v, float) else v for k, v in summary.items()},
             "final_error_deg": round(math.degrees(float(trace.error_rad[-1])), 3)}
    return motion, facts
