"""Standing gesture and gaze stimuli (the paper's validation videos, Section 4.5) on a target rig.

Each builder returns a ``Motion`` on the target skeleton (world metres, ready for Blender) and a
plain dict of facts for the render sidecar: the idle base, which gesture with which parameters and
timing, and for gaze the achieved per-frame error. Pure numpy: ``fva render gesture`` calls these
and hands the Motion to the render job.
"""
from __future__ import annotations

import math

import numpy as np

from fva_blender.behavior import eyes, gaze, gestures, idle, layering
from fva_blender.behavior.timing import GestureError, check_positive
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.humanoid import CanonicalMotion
from fva_blender.retarget.maps import RigMap
from fva_blender.retarget.solve import from_canonical

GESTURES = gestures.CLIPS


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
    clip = gestures.clip(kind, openness=openness, repeats=repeats, fps=fps)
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


STANDING_VIEWER_EYE_M = (0.0, -4.5, 1.6)    # in front of an agent at the origin, far enough to frame it


def viewer_eye_for_walk(hips_m: np.ndarray, *, ahead_m: float = 4.5, left_m: float = 1.5,
                        height_m: float = 1.6) -> np.ndarray:
    """(3,) a viewer standing ``ahead_m`` beyond the walk's end and ``left_m`` to the walker's left."""
    travel = hips_m[-1, :2] - hips_m[0, :2]
    if np.linalg.norm(travel) < 0.3:
        raise GestureError("the gait barely travels; give the viewer's eye explicitly")
    ahead = travel / np.linalg.norm(travel)
    left = np.array([-ahead[1], ahead[0]])
    return np.append(hips_m[-1, :2] + ahead_m * ahead + left_m * left, height_m)


def gaze_motion(skeleton: Skeleton, rig_map: RigMap, eye_m=None, *, contact: bool = True,
                heading_deg: float = -35.0, contact_from_s: float = 1.0, duration_s: float = 4.0,
                fps: float = 30.0, obstacles=(), gait: CanonicalMotion | None = None) -> tuple[Motion, dict]:
    """An agent seeking eye contact with the viewer's eye ``eye_m`` from ``contact_from_s`` seconds on.

    Standing (default): an idle at the origin, body turned ``heading_deg`` away from -Y, lasting
    ``duration_s``; eye_m defaults to ``STANDING_VIEWER_EYE_M``. With ``gait`` (at ``fps``): the
    walk as it travels, eye_m defaulting to a viewer ahead of and beside its end
    (``viewer_eye_for_walk``). contact : False gives the paper's "no eye contact" agent (xi = 0).
    """
    fps = check_positive("fps", fps)
    if gait is None:
        base = idle.idle(duration_s, fps, heading_rad=math.radians(float(heading_deg)))
    elif abs(gait.fps - fps) > 1e-6:
        raise GestureError(f"the gait is at {gait.fps:g} fps; resample it to {fps:g} fps first")
    else:
        base = gait
    in_place = gait is None
    hips = from_canonical(base, skeleton, rig_map, in_place=in_place).root_positions
    if eye_m is None:
        eye = np.asarray(STANDING_VIEWER_EYE_M) if gait is None else viewer_eye_for_walk(hips)
    else:
        eye = np.asarray(eye_m, float).reshape(3)
    n = base.n_frames
    xi = (np.arange(n) / fps >= check_positive("contact_from_s", contact_from_s, allow_zero=True)) & bool(contact)
    geometry = gaze.HeadGeometry.from_rig(skeleton, rig_map)
    canon, trace = gaze.apply_gaze(base, eye, xi, geometry=geometry, hips_world_m=hips, obstacles=obstacles,
                                   start="base")
    motion = from_canonical(canon, skeleton, rig_map, in_place=in_place)
    motion, eye_facts = eyes.aim_eyes(motion, rig_map, eye, xi)      # rigs with eye bones: the eyes too
    summary = trace.summary(0.8, fps)
    facts = {"job": "gaze", "base": "idle" if gait is None else "gait", "contact": bool(contact),
             "heading_deg": float(heading_deg) if gait is None else None, "contact_from_s": contact_from_s,
             "user_eye_m": eye.round(4).tolist(),
             "gaze_error_deg": {k: round(v, 3) if isinstance(v, float) else v for k, v in summary.items()},
             "final_error_deg": round(math.degrees(float(trace.error_rad[-1])), 3),
             "max_yaw_deg": round(math.degrees(float(np.abs(trace.yaw_rad).max())), 2),
             "eyes": eye_facts, "per_frame": gaze.trace_columns(trace)}
    return motion, facts
