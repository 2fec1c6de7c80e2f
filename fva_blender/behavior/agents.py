"""Agents of a group stimulus: what each one does, where it stands and which way it faces.

An :class:`AgentSpec` is plain, JSON-serialisable data (a scene file's agent table).
``agent_motion`` turns one into a ``Motion`` on a character's own skeleton, in world metres, with
the existing behaviour code: the standing idle (``idle``), gestures over the idle or a walk
(``stimulus.gesture_motion``), eye contact (``stimulus.gaze_motion``, which turns the eyes too,
``eyes.aim_eyes``), or a retargeted walk. Pure numpy: ``blender/group.py`` films the result.

Placement: every motion is built at the origin facing -Y (the rest facing, toward a front
camera), then turned by ``heading_deg`` about +Z and moved so that the hips start above
``position_m``. A walk is first turned so that it travels along its facing, so ``heading_deg``
is also the walking direction (0 = toward a front camera). Targets given in world coordinates
(the camera for eye contact, ``look_at_m``) are mapped into that local frame for the gaze layer.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from fva_blender.behavior import idle, stimulus
from fva_blender.behavior.gestures import WAVE_LEVELS
from fva_blender.behavior.timing import check_positive
from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.errors import FVAError, SceneError

ACTIONS = ("walk", "idle", "wave", "nod", "shake", "folded-arms", "gaze")
HEAD_ACTIONS = ("nod", "shake", "gaze")       # framed from mid-thigh up by default
DEFAULT_DURATION_S = 4.0                      # idle and gaze when nothing sets the length
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class AgentSpec:
    """One agent of a stimulus (all fields plain str/float/bool/tuple, so it is JSON-serialisable).

    rig : "default" | "default-b" | path to a Mixamo-rigged .glb/.gltf/.fbx (or a character .toml).
    action : one of ``ACTIONS``. bvh : the walk for ``action="walk"``; for a gesture or gaze, an
        optional walk to layer it over (legs keep walking).
    openness : the wave's level (closed | slight | open). repeats : gesture strokes (None = default).
    contact : gaze keeps eye contact with the camera; False = look at ``look_at_m`` (world metres,
        e.g. a floor point ahead) or, without it, keep the idle's own head direction.
    position_m : world (x, y) where the hips start. heading_deg : turn about +Z from -Y.
    in_place : remove a walk's travel. start_s : when the gesture (or eye contact) starts.
    label : a name for the sidecar and manifest, e.g. "left" or "nodder".
    """

    rig: str = "default"
    action: str = "idle"
    bvh: str | None = None
    openness: str = "open"
    contact: bool = True
    look_at_m: tuple[float, float, float] | None = None
    position_m: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    in_place: bool = False
    repeats: int | None = None
    start_s: float = 0.5
    label: str = ""

    @classmethod
    def from_dict(cls, data: dict, *, where: str = "agent", path: str | Path | None = None) -> "AgentSpec":
        """An AgentSpec from a scene file's table; ``SceneError`` naming ``where`` and the key."""
        if not isinstance(data, dict):
            raise SceneError(f"{where}: expected a table of agent fields, got {type(data).__name__}", path=path)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SceneError(f"{where}: unknown key {unknown[0]!r}; expected {', '.join(sorted(known))}", path=path)
        return cls(**data).check(where=where, path=path)

    def to_dict(self) -> dict:
        """Plain JSON data (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def check(self, *, where: str = "agent", path: str | Path | None = None) -> "AgentSpec":
        """This spec with numbers as floats and tuples; ``SceneError`` naming the field otherwise."""
        def bad(key, expected, value):
            return SceneError(f"{where}.{key}: expected {expected}, got {value!r}", path=path)

        if not isinstance(self.rig, str) or not self.rig:
            raise bad("rig", "default, default-b or a path to a .glb/.gltf/.fbx file", self.rig)
        if self.action not in ACTIONS:
            raise bad("action", " | ".join(ACTIONS), self.action)
        if self.action == "walk" and not self.bvh:
            raise bad("bvh", "a .bvh file for action 'walk'", self.bvh)
        if self.bvh is not None:
            if self.action == "idle":
                raise bad("bvh", "no walk for action 'idle' (use action 'walk')", self.bvh)
            if not isinstance(self.bvh, str) or Path(self.bvh).suffix.lower() != ".bvh":
                raise bad("bvh", "a path to a .bvh file", self.bvh)
            if not Path(self.bvh).expanduser().is_file():
                raise SceneError(f"{where}.bvh: no such file", path=self.bvh)
        if self.look_at_m is not None and (self.action != "gaze" or self.contact):
            raise bad("look_at_m", "a gaze target only for action 'gaze' with contact = false", self.look_at_m)
        if self.openness not in WAVE_LEVELS:
            raise bad("openness", " | ".join(WAVE_LEVELS), self.openness)
        for key in ("contact", "in_place"):
            if not isinstance(getattr(self, key), bool):
                raise bad(key, "true or false", getattr(self, key))
        if self.repeats is not None and (isinstance(self.repeats, bool) or not isinstance(self.repeats, int)
                                         or self.repeats < 1):
            raise bad("repeats", "a whole number >= 1", self.repeats)
        if not isinstance(self.label, str):
            raise bad("label", "a string", self.label)
        return replace(self, position_m=_floats(self.position_m, 2, bad, "position_m"),
                       look_at_m=None if self.look_at_m is None else _floats(self.look_at_m, 3, bad, "look_at_m"),
                       heading_deg=_floats([self.heading_deg], 1, bad, "heading_deg")[0],
                       start_s=_start(self.start_s, bad))

    @property
    def facing_xy(self) -> np.ndarray:
        """(2,) unit world direction the agent faces (and walks): -Y turned by ``heading_deg``."""
        h = math.radians(self.heading_deg)
        return np.array([math.sin(h), -math.cos(h)])


def _floats(value, n: int, bad, key: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise bad(key, f"{n} numbers", value) from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise bad(key, f"{n} finite numbers", value)
    return out


def _start(value, bad) -> float:
    try:
        return check_positive("start_s", value, allow_zero=True)
    except FVAError:
        raise bad("start_s", "a number of seconds >= 0", value) from None


@dataclass(frozen=True)
class AgentMotion:
    """What ``agent_motion`` returns: the placed motion and the facts for the sidecar.

    motion : on the character's skeleton, world metres (``rotations (F, J, 4)`` basis wxyz).
    facts : plain data: the agent's fields and what its action did (gesture timing, gaze errors...).
    natural_duration_s : the clip's own length (walk, gesture), or None when any length fits.
    """

    motion: Motion
    facts: dict
    natural_duration_s: float | None


def n_frames_for(duration_s: float, fps: float) -> int:
    """Frames of a clip lasting ``duration_s`` (the idle's count: floor(duration * fps) + 1)."""
    return int(math.floor(check_positive("duration_s", duration_s) * fps + 1e-9)) + 1


def fit_frames(motion: Motion, n: int) -> Motion:
    """``motion`` cut to ``n`` frames, or held on its last pose up to ``n`` frames."""
    if motion.n_frames >= n:
        return motion.slice(0, n)
    pad = n - motion.n_frames
    tr = None if motion.translations is None else np.concatenate(
        [motion.translations, np.repeat(motion.translations[-1:], pad, axis=0)])
    return replace(motion, rotations=np.concatenate([motion.rotations, np.repeat(motion.rotations[-1:], pad, 0)]),
                   root_positions=np.concatenate([motion.root_positions, np.repeat(motion.root_positions[-1:], pad, 0)]),
                   translations=tr, meta=dict(motion.meta, held_frames=pad))


def place_motion(motion: Motion, turn_rad: float, position_xy) -> Motion:
    """``motion`` turned by ``turn_rad`` about +Z around its first hips point, hips starting at
    ``position_xy`` (world metres; heights unchanged). Input unchanged."""
    q = rot.from_axis_angle(_Z, np.asarray(float(turn_rad)))
    rest0 = motion.skeleton.rest_rotations[0]
    rotations = np.array(motion.rotations, float, copy=True)
    # World root rotation = rest0 * basis; turning it in world axes: basis' = rest0^-1 q rest0 basis.
    rotations[:, 0] = rot.mul(rot.mul(rot.conj(rest0), rot.mul(q, rest0)), rotations[:, 0])
    start = motion.root_positions[0] * np.array([1.0, 1.0, 0.0])
    root = rot.rotate(q, motion.root_positions - start) + np.r_[np.asarray(position_xy, float), 0.0]
    return replace(motion, rotations=rotations, root_positions=root)


def to_local(points_m, turn_rad: float, start_xy, position_xy) -> np.ndarray:
    """World points (..., 3) in the frame the motion is built in (inverse of ``place_motion``)."""
    q = rot.from_axis_angle(_Z, np.asarray(-float(turn_rad)))
    p = np.asarray(points_m, float) - np.r_[np.asarray(position_xy, float), 0.0]
    return rot.rotate(q, p) + np.r_[np.asarray(start_xy, float), 0.0]


def _gait(agent: AgentSpec, fps: float):
    """The agent's walk on the canonical humanoid at ``fps``, or None."""
    if agent.bvh is None:
        return None
    from fva_blender.core.motion import resample
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import to_canonical

    return to_canonical(resample(read_bvh(Path(agent.bvh).expanduser()), fps))


def travel_turn_rad(canon) -> float:
    """Turn about +Z (radians) that makes a canonical walk travel along -Y; 0 if it barely travels."""
    d = canon.hips_positions[-1, :2] - canon.hips_positions[0, :2]
    if np.linalg.norm(d) * canon.leg_length_m < 0.3:
        return 0.0
    return -math.pi / 2 - math.atan2(float(d[1]), float(d[0]))


def _clip_length_s(motion: Motion) -> float:
    return (motion.n_frames - 1) / motion.fps


def _action_motion(agent: AgentSpec, sk, rig_map, fps: float, duration_s: float | None, gait,
                   target_local: np.ndarray | None) -> tuple[Motion, dict, float | None]:
    """The action at the origin facing -Y: motion, facts, natural length (seconds or None)."""
    from fva_blender.retarget.solve import from_canonical

    if agent.action == "walk":
        motion = from_canonical(gait, sk, rig_map, in_place=agent.in_place)
        return motion, {"bvh": str(agent.bvh), "frames": gait.n_frames}, _clip_length_s(motion)
    if agent.action == "idle":
        canon = idle.idle(duration_s or DEFAULT_DURATION_S, fps)
        return from_canonical(canon, sk, rig_map, in_place=True), {"base": "idle"}, None
    if agent.action == "gaze":
        motion, facts = stimulus.gaze_motion(
            sk, rig_map, target_local, contact=target_local is not None, heading_deg=0.0,
            contact_from_s=agent.start_s, duration_s=duration_s or DEFAULT_DURATION_S, fps=fps, gait=gait)
        facts = {k: v for k, v in facts.items() if k not in ("heading_deg", "user_eye_m", "contact")}
        return motion, facts, None if gait is None else _clip_length_s(motion)
    kw = dict(openness=agent.openness, repeats=agent.repeats, fps=fps, lead_s=agent.start_s, gait=gait,
              in_place=agent.in_place)
    motion, facts = stimulus.gesture_motion(agent.action, sk, rig_map, **kw)
    natural = _clip_length_s(motion)
    if gait is None and duration_s is not None and duration_s > natural:
        motion, facts = stimulus.gesture_motion(agent.action, sk, rig_map, tail_s=0.5 + duration_s - natural, **kw)
    return motion, facts, natural


def gaze_target(agent: AgentSpec, eye_m) -> np.ndarray | None:
    """Where a gaze agent looks (world metres): the camera's eye, ``look_at_m``, or None (nowhere)."""
    if agent.action != "gaze":
        return None
    if agent.contact:
        return np.asarray(stimulus.STANDING_VIEWER_EYE_M if eye_m is None else eye_m, float).reshape(3)
    return None if agent.look_at_m is None else np.asarray(agent.look_at_m, float)


def agent_motion(agent: AgentSpec, character, fps: float, duration_s: float | None = None, *,
                 eye_m=None) -> AgentMotion:
    """The agent's motion on ``character`` (anything with ``.skeleton`` and ``.rig_map``), placed.

    fps : frame rate. duration_s : the clip length (frames = floor(duration * fps) + 1); None = the
        action's own length (a walk's, a gesture's with 0.5 s after it, else ``DEFAULT_DURATION_S``).
        Shorter actions hold their last pose, longer ones are cut.
    eye_m : (3,) world metres, the camera (viewer's eye) a gaze agent keeps eye contact with;
        default ``stimulus.STANDING_VIEWER_EYE_M``.
    """
    agent = agent.check()
    fps = check_positive("fps", fps)
    sk, rig_map = character.skeleton, character.rig_map
    gait = _gait(agent, fps)
    turn = math.radians(agent.heading_deg) + (travel_turn_rad(gait) if gait is not None else 0.0)
    start_xy = sk.rest_world()[0][0, :2]
    target = gaze_target(agent, eye_m)
    target_local = None if target is None else to_local(target, turn, start_xy, agent.position_m)
    motion, facts, natural = _action_motion(agent, sk, rig_map, fps, duration_s, gait, target_local)
    n = n_frames_for(duration_s or natural or DEFAULT_DURATION_S, fps)
    motion = place_motion(fit_frames(motion, n), turn, agent.position_m)
    if target is not None:       # the head and (``gaze_motion``) the eyes turned toward it
        facts["target_m"] = np.round(target, 4).tolist()
    doc = {"label": agent.label, "rig": agent.rig, "action": agent.action,
           "position_m": list(agent.position_m), "heading_deg": agent.heading_deg,
           "contact": agent.contact if agent.action == "gaze" else None, "behaviour": facts}
    return AgentMotion(motion, doc, natural)
