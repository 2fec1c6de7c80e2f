"""Procedural gesture clips on the canonical humanoid: waves, folded arms, head nod and shake.

Poses are written in the body frame of an upright chest (canonical T-pose axes: facing -Y, left
= +X, up +Z) and stored as rotations relative to each joint's canonical parent, so when a clip is
layered over a gait (``behavior.layering``) the arm follows the walking chest.

Arm segments are placed by direction plus a "palm normal" that fixes their twist; the upper arm's
twist is chosen so that the elbow bends about its hinge axis (perpendicular to upper arm and
forearm), which keeps the skinning of a Mixamo mesh natural. The three wave levels follow the
paper's validation stimuli (Section 4.5, Fig. 3): *closed* keeps the elbow tucked and the hand
low in front of the chest with a small wrist motion; *slight* raises the hand to about head height
beside the head; *open* raises the arm high and out with a large forearm swing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fva_blender.behavior.timing import GestureError, Timing, check_positive, frame_times
from fva_blender.core import rotations as rot

WAVE_LEVELS = ("closed", "slight", "open")
_REST_DIR_RIGHT = np.array([-1.0, 0.0, 0.0])    # right arm segments in the T-pose
_REST_NORMAL = np.array([0.0, 0.0, -1.0])       # palms face down in the T-pose
_FORWARD = np.array([0.0, -1.0, 0.0])
_ARM_JOINTS = ("shoulder", "arm", "forearm", "hand")


@dataclass(frozen=True)
class GestureClip:
    """An upper-body or head gesture, ready to layer over a base motion.

    joints : canonical joints the clip drives (no hips or legs).
    local_rotations : (F, K, 4) wxyz, one column per joint in ``joints``, relative to the joint's
        canonical parent. ``mode="override"``: the pose to blend towards; ``mode="additive"``: an
        offset applied after the base's own local rotation.
    weights : (F,) blend weight in [0, 1] (the timing envelope).
    fps : frames per second; ``timing`` the gesture's synchronisation points (seconds from frame 0).
    """

    name: str
    joints: tuple[str, ...]
    local_rotations: np.ndarray
    weights: np.ndarray
    fps: float
    timing: Timing
    mode: str = "override"
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.weights.shape[0])


@dataclass(frozen=True)
class ArmShape:
    """One pose of the right arm: segment directions in the upright body frame (need not be unit).

    palm_normal sets the twist of forearm and hand (pronation lives in the forearm); the upper
    arm's twist follows from its elbow hinge. The swings are amplitudes of the wave oscillation.
    """

    upper_dir: tuple[float, float, float]
    forearm_dir: tuple[float, float, float]
    hand_dir: tuple[float, float, float]
    palm_normal: tuple[float, float, float]
    shoulder_raise_deg: float = 0.0
    forearm_swing_deg: float = 0.0     # side-to-side about the forward axis (the wave's big motion)
    wrist_swing_deg: float = 0.0       # about the palm normal (the wave's small motion)


_WAVES: dict[str, ArmShape] = {
    # elbow at the side of the ribs, forearm forward-up-inwards, hand in front of the chest
    "closed": ArmShape((-0.12, -0.22, -0.97), (0.45, -0.72, 0.45), (0.15, -0.35, 0.92), (0.0, -1.0, 0.15),
                        shoulder_raise_deg=0.0, forearm_swing_deg=3.0, wrist_swing_deg=18.0),
    # upper arm out and slightly down, forearm up: hand beside the head
    "slight": ArmShape((-0.72, -0.35, -0.58), (-0.08, -0.22, 0.97), (-0.05, -0.12, 0.99), (0.0, -1.0, 0.0),
                        shoulder_raise_deg=4.0, forearm_swing_deg=16.0, wrist_swing_deg=12.0),
    # upper arm raised high and out, forearm up: hand well above and outside the head
    "open": ArmShape((-0.70, -0.12, 0.70), (-0.12, -0.10, 0.99), (-0.08, -0.05, 1.0), (0.0, -1.0, 0.0),
                      shoulder_raise_deg=14.0, forearm_swing_deg=26.0, wrist_swing_deg=12.0),
}

# Folded arms: elbows forward of the belly, forearms across (left over right), hands on the
# other arm near its elbow. Each arm in world axes (the left one is mirrored when built).
_FOLD_RIGHT = ArmShape((-0.05, -0.45, -0.89), (0.97, -0.15, -0.05), (0.70, 0.45, 0.55), (0.0, 0.3, -1.0))
_FOLD_LEFT = ArmShape((0.05, -0.62, -0.74), (-0.93, -0.22, 0.30), (-0.62, 0.75, -0.15), (0.0, 0.3, -1.0))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def frame_rotation(dirs: np.ndarray, normals: np.ndarray, rest_dir: np.ndarray = _REST_DIR_RIGHT,
                   rest_normal: np.ndarray = _REST_NORMAL) -> np.ndarray:
    """(..., 4) rotation taking ``rest_dir -> dirs`` and ``rest_normal`` as near ``normals`` as possible.

    dirs, normals : (..., 3); normals are made perpendicular to dirs (Gram-Schmidt).
    """
    def basis(d, n):
        d = _unit(np.asarray(d, float))
        n = np.asarray(n, float)
        n = _unit(n - np.sum(n * d, axis=-1, keepdims=True) * d)
        return np.stack([d, n, np.cross(d, n)], axis=-1)     # columns

    target = basis(dirs, normals)
    rest = basis(rest_dir, rest_normal)
    return rot.from_matrix(target @ np.swapaxes(rest, -1, -2))


def arm_world(shape: ArmShape, swing: np.ndarray, wrist: np.ndarray) -> list[np.ndarray]:
    """World rotations (F, 4) of right shoulder, arm, forearm and hand for oscillations in [-1, 1]."""
    n = swing.shape[0]
    u = _unit(np.asarray(shape.upper_dir, float))
    f0 = _unit(np.asarray(shape.forearm_dir, float))
    hinge = np.cross(u, f0)
    if np.linalg.norm(hinge) < 1e-3:
        raise GestureError("internal arm shape has a straight elbow; its hinge is undefined")
    # the elbow flexes about the upper arm's local +Z (= minus the T-pose palm normal)
    q_upper = frame_rotation(u, -_unit(hinge))
    q_fore0 = frame_rotation(f0, np.asarray(shape.palm_normal, float))
    q_hand0 = frame_rotation(np.asarray(shape.hand_dir, float), np.asarray(shape.palm_normal, float))
    q_swing = rot.from_axis_angle(_FORWARD, np.radians(shape.forearm_swing_deg) * swing)
    palm = rot.rotate(q_hand0, _REST_NORMAL)
    q_wrist = rot.from_axis_angle(palm, np.radians(shape.wrist_swing_deg) * wrist)
    q_shoulder = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.full(n, np.radians(shape.shoulder_raise_deg)))
    return [q_shoulder, np.broadcast_to(q_upper, (n, 4)), rot.mul(q_swing, q_fore0),
            rot.mul(q_swing, rot.mul(q_wrist, q_hand0))]


def _arm_locals(world: list[np.ndarray]) -> np.ndarray:
    """(F, 4, 4) local rotations of the shoulder chain (the chest is the identity in the body frame)."""
    local = [world[0]] + [rot.mul(rot.conj(p), c) for p, c in zip(world[:-1], world[1:])]
    return np.stack(local, axis=1)


def mirror_x(q: np.ndarray) -> np.ndarray:
    """Rotations reflected through the body's mid-sagittal plane (x -> -x): wxyz -> (w, x, -y, -z)."""
    return q * np.array([1.0, 1.0, -1.0, -1.0])


def _check_side(side: str) -> str:
    if side not in ("left", "right"):
        raise GestureError(f"side must be 'left' or 'right', got {side!r}")
    return side


def wave(openness: str = "open", *, side: str = "right", repeats: int = 3, period_s: float | None = None,
         preparation_s: float = 0.8, retraction_s: float = 0.8, start_s: float = 0.0,
         fps: float = 30.0) -> GestureClip:
    """A hand wave at one of the paper's three openness levels.

    openness : "closed" | "slight" | "open". side : the waving arm.
    repeats : number of side-to-side cycles in the stroke phase, each ``period_s`` long
        (default 0.8 s for the open/slight waves, 0.5 s for the closed wrist wave).
    Returns an override clip on the four joints of that arm.
    """
    if openness not in _WAVES:
        raise GestureError(f"openness must be one of {', '.join(WAVE_LEVELS)}, got {openness!r}")
    side = _check_side(side)
    fps = check_positive("fps", fps)
    period_s = (0.5 if openness == "closed" else 0.8) if period_s is None else period_s
    timing = Timing.for_strokes(start_s=start_s, preparation_s=preparation_s, repeats=repeats,
                                period_s=period_s, retraction_s=retraction_s)
    t = frame_times(timing.n_frames(fps), fps)
    phase = 2.0 * math.pi * (t - timing.ready_s) / period_s
    # the hand lags the forearm a little, which reads as a loose, natural wrist
    local = _arm_locals(arm_world(_WAVES[openness], np.sin(phase), np.sin(phase - 0.7)))
    if side == "left":
        local = mirror_x(local)
    joints = tuple(f"{side}_{j}" for j in _ARM_JOINTS)
    meta = {"gesture": "wave", "openness": openness, "side": side, "repeats": repeats, "period_s": period_s}
    return GestureClip(f"wave_{openness}", joints, local, timing.envelope(t), fps, timing, "override", meta)


def folded_arms(*, hold_s: float = 3.0, preparation_s: float = 0.8, retraction_s: float = 0.8,
                start_s: float = 0.0, fps: float = 30.0) -> GestureClip:
    """Arms folded across the chest (a closed posture), held for ``hold_s`` seconds."""
    fps = check_positive("fps", fps)
    timing = Timing.for_strokes(start_s=start_s, preparation_s=preparation_s, repeats=1,
                                period_s=check_positive("hold_s", hold_s), retraction_s=retraction_s)
    t = frame_times(timing.n_frames(fps), fps)
    still = np.zeros_like(t)
    right = _arm_locals(arm_world(_FOLD_RIGHT, still, still))
    # the left arm is built as a right arm of the mirrored shape, then mirrored back
    left_shape = ArmShape(*[(-v[0], v[1], v[2]) for v in (_FOLD_LEFT.upper_dir, _FOLD_LEFT.forearm_dir,
                                                            _FOLD_LEFT.hand_dir, _FOLD_LEFT.palm_normal)])
    left = mirror_x(_arm_locals(arm_world(left_shape, still, still)))
    joints = tuple(f"right_{j}" for j in _ARM_JOINTS) + tuple(f"left_{j}" for j in _ARM_JOINTS)
    local = np.concatenate([right, left], axis=1)
    return GestureClip("folded_arms", joints, local, timing.envelope(t), fps, timing, "override",
                       {"gesture": "folded_arms", "hold_s": hold_s})


def _head_gesture(name: str, axis: np.ndarray, *, repeats: int, amplitude_deg: float, period_s: float,
                  smoothing_s: float, start_s: float, neck_share: float, fps: float) -> GestureClip:
    """Additive oscillation of neck + head about ``axis``: ``amplitude * sin(2 pi (t - ready) / period)``."""
    fps = check_positive("fps", fps)
    amplitude = math.radians(check_positive("amplitude_deg", amplitude_deg))
    if not 0.0 <= float(neck_share) <= 1.0:
        raise GestureError(f"neck_share must be in [0, 1], got {neck_share!r}")
    smoothing_s = check_positive("smoothing_s", smoothing_s, allow_zero=True)
    timing = Timing.for_strokes(start_s=start_s, preparation_s=smoothing_s, repeats=repeats,
                                period_s=period_s, retraction_s=smoothing_s)
    t = frame_times(timing.n_frames(fps), fps)
    angle = amplitude * np.sin(2.0 * math.pi * (t - timing.ready_s) / period_s)
    local = np.stack([rot.from_axis_angle(axis, neck_share * angle),
                      rot.from_axis_angle(axis, (1.0 - neck_share) * angle)], axis=1)
    meta = {"gesture": name, "repeats": repeats, "amplitude_deg": amplitude_deg, "period_s": period_s,
            "smoothing_s": smoothing_s, "neck_share": neck_share}
    return GestureClip(name, ("neck", "head"), local, timing.envelope(t), fps, timing, "additive", meta)


def nod(*, repeats: int = 2, amplitude_deg: float = 15.0, period_s: float = 0.5, smoothing_s: float = 0.15,
        start_s: float = 0.0, neck_share: float = 0.4, fps: float = 30.0) -> GestureClip:
    """Head nod: pitch about the body's left-right axis, first stroke forward (chin down).

    amplitude_deg is the peak head pitch (neck + head together); ``smoothing_s`` the ease-in and
    ease-out time; ``neck_share`` the fraction of the rotation given to the neck.
    """
    return _head_gesture("nod", np.array([1.0, 0.0, 0.0]), repeats=repeats, amplitude_deg=amplitude_deg,
                         period_s=period_s, smoothing_s=smoothing_s, start_s=start_s, neck_share=neck_share,
                         fps=fps)


def shake(*, repeats: int = 2, amplitude_deg: float = 18.0, period_s: float = 0.5, smoothing_s: float = 0.15,
          start_s: float = 0.0, neck_share: float = 0.4, fps: float = 30.0) -> GestureClip:
    """Head shake: yaw about the body's vertical axis, first stroke to the agent's left."""
    return _head_gesture("shake", np.array([0.0, 0.0, 1.0]), repeats=repeats, amplitude_deg=amplitude_deg,
                         period_s=period_s, smoothing_s=smoothing_s, start_s=start_s, neck_share=neck_share,
                         fps=fps)


CLIPS = ("wave", "nod", "shake", "folded-arms")


def clip(kind: str, *, openness: str = "open", repeats: int | None = None, fps: float = 30.0) -> GestureClip:
    """The library's clip of ``kind`` (``CLIPS``) at its defaults: a wave of ``openness``;
    ``repeats`` strokes where given (a folded-arms hold has none). ``GestureError`` for another kind."""
    extra = {} if repeats is None else {"repeats": repeats}
    if kind == "wave":
        return wave(openness, fps=fps, **extra)
    if kind == "nod":
        return nod(fps=fps, **extra)
    if kind == "shake":
        return shake(fps=fps, **extra)
    if kind == "folded-arms":
        return folded_arms(fps=fps)
    raise GestureError(f"gesture must be one of {', '.join(CLIPS)}, got {kind!r}")
