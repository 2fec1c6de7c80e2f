"""The eyes' layer of gaze: eye bones turn toward a target, within the eyes' own range.

Works on a motion already on the target rig (``Motion`` from ``from_canonical``), because eye
bones are not canonical joints: retargeting leaves them at rest relative to the head, looking
wherever the head looks. Here each eye (a bone named ``*eye*`` below the head, as on Mixamo rigs
and the built-in characters) turns so that its forward axis, the character's rest facing (-Y),
points from the eye's own centre at the target, so the two eyes converge on it. The turn is the
shortest arc (no roll), clamped to ``EyeLimits`` in the head's frame, and blended in over
``ramp_s`` (a saccade) wherever ``active`` is true; elsewhere the eyes stay as they were.

With the head layer (``behavior.gaze``) tracking the same target, the eyes reach it first and then
counter-rotate while the head turns, as people's eyes do; once the head is on target the eyes are
back near their rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fva_blender.behavior.gaze import descends, direction, yaw_pitch
from fva_blender.behavior.timing import GestureError, check_positive, smootherstep
from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.maps import RigMap, normalize_name

FORWARD = np.array([0.0, -1.0, 0.0])        # every rig's rest facing (project convention)


@dataclass(frozen=True)
class EyeLimits:
    """How far eyes turn from the head's forward direction (radians), and the saccade time.

    People's eyes reach about 45 degrees but rarely go past 25-35 before the head turns too.
    """

    max_yaw_rad: float = math.radians(35.0)
    max_pitch_rad: float = math.radians(25.0)
    ramp_s: float = 0.06

    def __post_init__(self):
        for name in ("max_yaw_rad", "max_pitch_rad", "ramp_s"):
            check_positive(f"eye limits.{name}", getattr(self, name), allow_zero=name == "ramp_s")


def eye_bones(skeleton: Skeleton, rig_map: RigMap) -> list[int]:
    """Indices of the bones below the head whose names contain ``eye`` (empty if none)."""
    head = rig_map.resolve(skeleton)["head"]
    return [j for j in range(skeleton.n_joints) if j != head and "eye" in normalize_name(skeleton.names[j])
            and descends(skeleton, j, head)]


@dataclass
class EyeState:
    """The saccade ramp carried from one chunk of frames to the next (None: no frame yet)."""

    weight: float | None = None
    bones: tuple | None = None         # (skeleton, rig map, eye bone indices, head index) last used


def _ramp(active: np.ndarray, fps: float, ramp_s: float, state: EyeState) -> np.ndarray:
    """(F,) 0..1 weight following ``active`` with a smooth rise and fall of ``ramp_s`` seconds."""
    step = 1.0 / max(1.0, ramp_s * fps)
    out = np.empty(active.shape[0])
    cur = (1.0 if active[0] else 0.0) if state.weight is None else state.weight
    for i, a in enumerate(active):
        cur = min(cur + step, 1.0) if a else max(cur - step, 0.0)
        out[i] = cur
    state.weight = cur
    return smootherstep(out)


def _clamped_direction(head_rel: np.ndarray, to_target: np.ndarray, limits: EyeLimits) -> tuple[np.ndarray, np.ndarray]:
    """World directions (F, 3) toward the target clamped in the head's frame, and whether clamped.

    head_rel : (F, 4) the head's world rotation relative to its rest (rest facing = -Y).
    """
    local = rot.rotate(rot.conj(head_rel), to_target)
    yaw, pitch = yaw_pitch(local)
    lim_y, lim_p = limits.max_yaw_rad, limits.max_pitch_rad
    clamped = (np.abs(yaw) > lim_y) | (np.abs(pitch) > lim_p)
    d = direction(np.clip(yaw, -lim_y, lim_y), np.clip(pitch, -lim_p, lim_p))
    return rot.rotate(head_rel, d), clamped


def aim_eyes(motion: Motion, rig_map: RigMap, target_m, active=True, *,
             limits: EyeLimits = EyeLimits(), state: EyeState | None = None) -> tuple[Motion, dict]:
    """``motion`` with its eye bones turned toward ``target_m`` where ``active``.

    target_m : (3,) or (F, 3) world metres (the motion's own space). active : bool or (F,) bools.
    Returns the new motion (input unchanged) and facts: the eye bones, the largest eye turn from
    the head's forward direction, the frames where the limits held an eye back, and the angle
    left between an eye's forward axis and its target (degrees): the largest over the active,
    unclamped frames after the saccade, and at the last frame. state : continue the saccade ramp
    of the previous frames (a live runtime's frame-by-frame use; updated in place).
    """
    sk = motion.skeleton
    state = state if state is not None else EyeState()
    if state.bones is None or state.bones[0] is not sk or state.bones[1] is not rig_map:
        state.bones = (sk, rig_map, eye_bones(sk, rig_map), rig_map.resolve(sk)["head"])
    eyes, head = state.bones[2], state.bones[3]
    if not eyes:
        return motion, {"eye_bones": [], "note": "the rig has no eye bones; only the head turns"}
    n = motion.n_frames
    target = np.broadcast_to(np.asarray(target_m, float), (n, 3))
    if not np.all(np.isfinite(target)):
        raise GestureError("the eyes' target must be finite world coordinates in metres")
    act = np.broadcast_to(np.asarray(active, bool), (n,))
    w = _ramp(act, motion.fps, limits.ramp_s, state)
    pos, quat = motion.fk()
    _, rest_q = sk.rest_world()
    head_rel = rot.mul(quat[:, head], rot.conj(rest_q[head]))[:, None]        # (n, 1, 4)
    rotations = np.array(motion.rotations, float, copy=True)
    world = quat[:, eyes]                                                     # (n, E, 4): both eyes at once
    forward = rot.rotate(rot.mul(world, rot.conj(rest_q[eyes])[None]), FORWARD)
    to_target = target[:, None] - pos[:, eyes]
    dist = np.linalg.norm(to_target, axis=-1, keepdims=True)
    if np.any(dist < 1e-6):
        raise GestureError("the eyes' target coincides with an eye")
    to_target = to_target / dist
    want, clamped = _clamped_direction(head_rel, to_target, limits)
    delta = rot.slerp(rot.identity(world.shape[:-1]), rot.between(forward, want), np.broadcast_to(w[:, None], dist.shape[:-1]))
    # A world turn ``delta`` of the eye is the local offset conj(W) delta W on its basis.
    rotations[:, eyes] = rot.mul(rotations[:, eyes], rot.mul(rot.conj(world), rot.mul(delta, world)))
    new_fwd = rot.rotate(delta, forward)
    head_fwd = rot.rotate(head_rel, FORWARD)
    turn = float(np.degrees(np.arccos(np.clip(np.sum(new_fwd * head_fwd, -1), -1, 1))).max())
    err = np.degrees(np.arccos(np.clip(np.sum(new_fwd * to_target, -1), -1, 1))).max(axis=1)
    clamped_frames = clamped.any(axis=1)
    settled = act & (w >= 1.0 - 1e-9) & ~clamped_frames
    facts = {"eye_bones": [sk.names[j] for j in eyes], "active_frames": int(act.sum()),
             "max_turn_deg": round(turn, 3), "clamped_frames": int((clamped_frames & act).sum()),
             "max_error_deg": round(float(err[settled].max()), 3) if settled.any() else None,
             "final_error_deg": round(float(err[-1]), 3) if act[-1] else None}
    return replace(motion, rotations=rotations, meta=dict(motion.meta, eyes=facts)), facts
