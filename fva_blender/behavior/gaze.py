"""Eye contact (paper Section 5.6, Eq 6-7): neck flexion and rotation towards the user's eye.

The paper, for an agent facing +x with z up, user's eye (the rendering camera) ``p_c`` and the
agent's eye/head ``p_FVA``, with ``d = ||p_c - p_FVA||``:

    theta_f = asin((p_c,z - p_FVA,z) / d)        flexion (up positive)        (Eq 6)
    theta_r = asin((p_c,y - p_FVA,y) / d)        rotation (to the left positive) (Eq 7)

Eq 7 is printed with the x components; for an agent facing +x that is the *forward* component
(asin = 90 degrees for a user straight ahead, and left cannot be told from right), so we implement
the evident intent, the lateral component, which for an agent facing +x is y.

**Coordinate transform.** Our characters face -Y at rest with left = +X. For an agent whose frame
(the chest, i.e. the neck's parent joint) has world rotation ``Q``, the paper's axes are
``x' = Q (0,-1,0)`` (forward), ``y' = Q (1,0,0)`` (left), ``z' = Q (0,0,1)`` (up), and
``(x', y', z') = (-l_y, l_x, l_z)`` with ``l = Q^-1 (p_c - p_FVA)``. The paper's case is
``Q = rotation of +90 degrees about Z``. Working in the chest frame makes the limits joint limits.

The head direction with flexion ``theta_f`` and yaw ``psi`` is ``(cos f cos psi, cos f sin psi,
sin f)`` in (x', y', z'), so the yaw that points it exactly at the user is
``psi = atan2(y', x')`` (= asin(sin theta_r / cos theta_f) for users in front). Yaw and pitch are
clamped to the neck limits (beyond them the head turns as far as allowed). A critically damped
tracker with a maximum angular speed and a velocity feed-forward (no lag on a steadily moving
user) runs on the head's *world* direction, so the neck absorbs the chest's sway during a walk as
people's does; the result is clamped again and spread over neck and head. Without eye contact
(``xi = 0``, or the user hidden by an obstacle) the head returns to the base motion's own
orientation and the layer fades out: with ``xi = 0`` throughout the base comes out untouched.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from fva_blender.behavior.timing import GestureError, check_positive, smootherstep
from fva_blender.behavior.visibility import line_of_sight
from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.humanoid import CANONICAL_INDEX, CANONICAL_PARENT, CANONICAL_REST_DIR, CanonicalMotion
from fva_blender.retarget.maps import RigMap, normalize_name
from fva_blender.retarget.solve import from_canonical, load_rig_skeleton, segment_directions

FORWARD = np.array([0.0, -1.0, 0.0])        # the canonical facing direction
_Z = np.array([0.0, 0.0, 1.0])
_CHAIN = ("hips", "spine", "spine1", "spine2", "neck", "head")
_I_NECK, _I_HEAD, _I_CHEST = CANONICAL_INDEX["neck"], CANONICAL_INDEX["head"], CANONICAL_INDEX[CANONICAL_PARENT["neck"]]


def heading_rotation(heading_rad) -> np.ndarray:
    """(..., 4) rotation about +Z by ``heading_rad``: 0 faces -Y (our rest), pi/2 faces +X (the paper's)."""
    h = np.asarray(heading_rad, float)
    return rot.from_axis_angle(np.broadcast_to(_Z, h.shape + (3,)), h)


def eq67_angles(p_c: np.ndarray, p_fva: np.ndarray, agent_rotation: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Eq 6-7: ``(theta_f_rad, theta_r_rad)`` of the user's eye ``p_c`` seen from ``p_fva`` (..., 3).

    agent_rotation : (..., 4) world rotation of the agent's frame (identity = facing -Y; use
        ``heading_rotation(pi/2)`` for the paper's agent facing +x). theta_r > 0: user to the left.
    """
    delta = np.asarray(p_c, float) - np.asarray(p_fva, float)
    if agent_rotation is not None:
        delta = rot.rotate(rot.conj(np.asarray(agent_rotation, float)), delta)
    d = np.linalg.norm(delta, axis=-1)
    if np.any(d < 1e-9):
        raise GestureError("the user's eye coincides with the agent's eye; gaze direction is undefined")
    return np.arcsin(np.clip(delta[..., 2] / d, -1, 1)), np.arcsin(np.clip(delta[..., 0] / d, -1, 1))


def yaw_pitch(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Yaw (left +) and pitch (up +) in radians of directions ``v (..., 3)`` in a canonical frame."""
    return np.arctan2(v[..., 0], -v[..., 1]), np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))


def swing(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(..., 4) rotation ``Rz(yaw) Rx(-pitch)`` taking the forward axis to that yaw and pitch.

    Written out (the product of the two axis rotations has four non-zero terms): the gaze layer
    calls it per solve pass on every frame, and a live runtime on one frame at a time.
    """
    yaw, pitch = np.broadcast_arrays(np.asarray(yaw_rad, float), np.asarray(pitch_rad, float))
    cy, sy, cp, sp = np.cos(0.5 * yaw), np.sin(0.5 * yaw), np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    return np.stack([cy * cp, -cy * sp, -sy * sp, sy * cp], axis=-1)


def direction(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(..., 3) the forward axis turned by ``swing(yaw, pitch)``: the inverse of :func:`yaw_pitch`."""
    cp = np.cos(pitch_rad)
    return np.stack([np.sin(yaw_rad) * cp, -np.cos(yaw_rad) * cp, np.sin(pitch_rad) + 0.0 * cp], axis=-1)


@dataclass(frozen=True)
class HeadGeometry:
    """Where a target rig's eyes are, as a function of the canonical rotations.

    offsets_m : (K, 3) rest offset of each joint of ``chain`` from the previous one, in the previous
        joint's canonical frame (the first row is zero); eye_m : (3,) the eye midpoint from the head
        joint, in the head's canonical frame. ``skeleton``/``rig_map`` place the hips as the
        retargeting does (``from_canonical``), so eyes land where the rendered character's are.
    """

    chain: tuple[str, ...]
    offsets_m: np.ndarray
    eye_m: np.ndarray
    skeleton: Skeleton
    rig_map: RigMap

    @classmethod
    def from_rig(cls, skeleton: Skeleton, rig_map: RigMap) -> "HeadGeometry":
        """Measure a rig at rest; the eyes are the midpoint of bones below the head named ``*eye*``."""
        found = rig_map.resolve(skeleton)
        rest_pos, rest_q = skeleton.rest_world()
        dirs = segment_directions(skeleton, rig_map, found, rest_pos, rest_q)
        chain = tuple(c for c in _CHAIN if c in found)
        align = {c: rot.IDENTITY if rig_map.uses_rest_frame(c) else rot.between(dirs[c], CANONICAL_REST_DIR[c])
                 for c in chain}
        offsets = np.zeros((len(chain), 3))
        for k in range(1, len(chain)):
            prev = chain[k - 1]
            offsets[k] = rot.rotate(align[prev], rest_pos[found[chain[k]]] - rest_pos[found[prev]])
        head = found["head"]
        eyes = [j for j in range(skeleton.n_joints) if "eye" in normalize_name(skeleton.names[j])
                and descends(skeleton, j, head)]
        if eyes:
            eye_m = rot.rotate(align["head"], rest_pos[eyes].mean(axis=0) - rest_pos[head])
        else:   # no eye bones: on Mixamo-style heads the eyes sit ~0.8 neck lengths up and in front
            length = float(np.linalg.norm(rest_pos[head] - rest_pos[found["neck"]]))
            eye_m = 0.8 * length * (_Z + FORWARD)
        return cls(chain, offsets, eye_m, skeleton, rig_map)

    def hips_world(self, canon: CanonicalMotion) -> np.ndarray:
        """(F, 3) the hips (root) in world metres exactly as ``from_canonical`` places them."""
        return from_canonical(canon, self.skeleton, self.rig_map).root_positions

    def eye_positions(self, world_rotations: np.ndarray, hips_m: np.ndarray) -> np.ndarray:
        """(F, 3) eye midpoint in world metres for canonical world rotations (F, C, 4)."""
        # every link of the chain (hips .. head) and the eye offset from the head in one product
        joints = [CANONICAL_INDEX[c] for c in self.chain[:-1]] + [_I_HEAD]
        links = np.concatenate([self.offsets_m[1:], self.eye_m[None]])
        return np.asarray(hips_m, float) + rot.rotate(world_rotations[:, joints], links[None]).sum(axis=1)


def descends(skeleton: Skeleton, j: int, ancestor: int) -> bool:
    while j >= 0:
        if j == ancestor:
            return True
        j = int(skeleton.parents[j])
    return False


@functools.lru_cache(maxsize=4)
def rig_geometry(rig: str = "mixamo") -> HeadGeometry:
    """HeadGeometry of a rig TOML with ``[[bones]]`` (default: the Mixamo rest skeleton)."""
    return HeadGeometry.from_rig(*load_rig_skeleton(rig))


@dataclass(frozen=True)
class GazeLimits:
    """Neck limits and head dynamics (chest-relative, radians and seconds)."""

    max_pitch_rad: float = math.radians(45.0)
    max_yaw_rad: float = math.radians(90.0)
    max_speed_rad_s: float = math.radians(200.0)   # peak head speed of human gaze shifts: 150-300 deg/s
    time_constant_s: float = 0.08                  # critically damped tracker, 1 / omega

    def __post_init__(self):
        for name in ("max_pitch_rad", "max_yaw_rad", "max_speed_rad_s", "time_constant_s"):
            check_positive(f"limits.{name}", getattr(self, name))


def track(goal: np.ndarray, goal_velocity: np.ndarray, fps: float, limits: GazeLimits,
          start: np.ndarray, *, clamp: bool = True) -> np.ndarray:
    """(F, 2) yaw/pitch following ``goal (F, 2)`` with a critically damped, speed-limited tracker.

    goal_velocity : (F, 2) rad/s feed-forward; start : (2,) state at frame 0; clamp : keep the
    state inside the neck limits (off when tracking world angles).
    The speed ``|(yaw', pitch')|`` (exactly the head's angular speed relative to the chest) is
    capped at ``max(max_speed, |goal_velocity|)``: turning towards a new goal never exceeds the
    limit, while pursuit may keep up with a goal that itself moves faster (the chest swaying under
    the neck during a walk) -- people stabilise the head rather than let it wobble with the torso.
    """
    return track_from(goal, goal_velocity, fps, limits, start, (0.0, 0.0), clamp=clamp)[0]


def track_from(goal: np.ndarray, goal_velocity: np.ndarray, fps: float, limits: GazeLimits, start, velocity,
               *, clamp: bool = True) -> tuple[np.ndarray, list[float], list[float]]:
    """:func:`track` from the state ``(start, velocity)``; also returns the state after the last frame,
    so a live runtime continues frame by frame exactly where the previous frames left off."""
    omega = 1.0 / limits.time_constant_s
    dt = 1.0 / float(fps)
    n_sub = max(1, math.ceil(dt * omega / 0.2))     # keeps the explicit update stable at low fps
    h = dt / n_sub
    vmax = limits.max_speed_rad_s
    ylim, plim = (float(limits.max_yaw_rad), float(limits.max_pitch_rad)) if clamp else (math.inf, math.inf)
    out = np.empty_like(goal)
    a = np.clip(np.asarray(start, float), [-ylim, -plim], [ylim, plim]).tolist()
    v = [float(velocity[0]), float(velocity[1])]
    for i in range(goal.shape[0]):
        g0, g1 = float(goal[i, 0]), float(goal[i, 1])
        gv0, gv1 = float(goal_velocity[i, 0]), float(goal_velocity[i, 1])
        for _ in range(n_sub):
            v[0] += h * (omega * omega * (g0 - a[0]) + 2.0 * omega * (gv0 - v[0]))
            v[1] += h * (omega * omega * (g1 - a[1]) + 2.0 * omega * (gv1 - v[1]))
            speed = math.hypot(v[0], v[1])
            cap = max(vmax, math.hypot(gv0, gv1))
            if speed > cap:
                v[0] *= cap / speed
                v[1] *= cap / speed
            a[0] = min(max(a[0] + h * v[0], -ylim), ylim)
            a[1] = min(max(a[1] + h * v[1], -plim), plim)
        out[i] = a
    return out, a, v


@dataclass
class _Carry:
    """One solve iteration's state between chunks of frames (None: nothing seen yet)."""

    a: list | None = None                # tracker: world yaw/pitch and their rates
    v: tuple = (0.0, 0.0)
    goal: np.ndarray | None = None       # last world goal (yaw unwrapped), for the goal's velocity
    active: bool | None = None
    steady: bool | None = None
    clamp: np.ndarray | None = None      # last clamped goal, and whether it was beyond the limits
    beyond: bool = False
    last_active: float = -math.inf       # frame number of the last frame seeking contact
    weight: float | None = None          # the layer's ramp before smoothing


@dataclass
class GazeState:
    """What the gaze layer carries from one chunk of frames to the next.

    ``apply_gaze(..., state=s)`` called on consecutive chunks (a live runtime's frames, one at a
    time) gives the frames that one call on the whole motion gives: every pass is causal.
    """

    start: str = "target"
    iterations: int = 3
    frame: int = 0
    carries: list = field(default_factory=list)
    last: np.ndarray | None = None       # last frame's world rotations (quaternion continuity)

    def __post_init__(self):
        if not self.carries:
            self.carries = [_Carry() for _ in range(max(1, int(self.iterations)))]


@dataclass(frozen=True)
class GazeTrace:
    """Per-frame record of the gaze layer (all (F,) arrays; angles in radians, chest-relative).

    theta_f_rad / theta_r_rad : Eq 6-7 towards the user in the chest frame (the paper's angles).
    goal_yaw_rad / goal_pitch_rad : what the tracker aimed for (clamped user direction while eye
        contact is sought, else the base motion's own head direction).
    yaw_rad / pitch_rad : achieved head direction; visible : line of sight; active : xi and visible;
    within_limits : the user's direction lies inside the neck limits; error_rad : angle between the
    head's forward axis and the direction from the eyes to the user's eye.
    """

    theta_f_rad: np.ndarray
    theta_r_rad: np.ndarray
    goal_yaw_rad: np.ndarray
    goal_pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    pitch_rad: np.ndarray
    visible: np.ndarray
    active: np.ndarray
    within_limits: np.ndarray
    error_rad: np.ndarray

    def summary(self, settle_s: float, fps: float) -> dict:
        """Max/mean error over frames that have been active and within limits for ``settle_s``."""
        settled = settled_mask(self.active & self.within_limits, settle_s, fps)
        err = np.degrees(self.error_rad[settled])
        return {"settled_frames": int(settled.sum()), "max_error_deg": float(err.max()) if err.size else None,
                "mean_error_deg": float(err.mean()) if err.size else None,
                "visible_frames": int(self.visible.sum()), "active_frames": int(self.active.sum())}


def settled_mask(ok: np.ndarray, settle_s: float, fps: float) -> np.ndarray:
    """(F,) frames where ``ok`` has held for more than ``settle_s`` seconds without a break."""
    run = np.zeros(ok.shape[0], int)
    for i in range(ok.shape[0]):
        run[i] = (run[i - 1] + 1 if i else 1) if ok[i] else 0
    return run > int(round(settle_s * fps))


def clamp_to_limits(want: np.ndarray, lim: np.ndarray, carry: "_Carry | None" = None) -> np.ndarray:
    """(F, 2) yaw/pitch clipped to ``+-lim``, keeping the side while the user is out of reach.

    A user passing behind the agent flips atan2's yaw from +180 to -180 degrees; the head should
    stay turned to the side it reached until the user is within the limits again, not swing across.
    carry : the previous chunk's last frame (updated), for frame-by-frame use.
    """
    out = np.clip(want, -lim, lim)
    beyond = np.abs(want[:, 0]) > lim[0]
    if carry is not None and carry.clamp is not None and beyond[0] and carry.beyond:
        out[0, 0] = carry.clamp[0]
    for i in range(1, out.shape[0]):
        if beyond[i] and beyond[i - 1]:
            out[i, 0] = out[i - 1, 0]
    if carry is not None:
        carry.clamp, carry.beyond = out[-1].copy(), bool(beyond[-1])
    return out


def trace_columns(trace: GazeTrace, decimals: int = 3) -> dict[str, list]:
    """The trace as plain per-frame lists (degrees, bools) for a JSON sidecar."""
    deg = {"theta_f_deg": trace.theta_f_rad, "theta_r_deg": trace.theta_r_rad, "yaw_deg": trace.yaw_rad,
           "pitch_deg": trace.pitch_rad, "error_deg": trace.error_rad}
    out: dict[str, list] = {k: np.round(np.degrees(v), decimals).tolist() for k, v in deg.items()}
    out.update(visible=trace.visible.tolist(), active=trace.active.tolist(), within_limits=trace.within_limits.tolist())
    return out


def _flags(xi, n: int) -> np.ndarray:
    arr = np.asarray(xi)
    if arr.dtype != bool and not (np.issubdtype(arr.dtype, np.integer) and np.isin(arr, (0, 1)).all()):
        raise GestureError(f"xi must be a bool, 0/1, or one such value per frame, got {xi!r}")
    if arr.ndim == 0:
        return np.full(n, bool(arr))
    if arr.shape != (n,):
        raise GestureError(f"xi must have one value per frame ({n}), got shape {arr.shape}")
    return arr.astype(bool)


def _goal_velocity(goal: np.ndarray, active: np.ndarray, fps: float, vmax: float, carry: _Carry) -> np.ndarray:
    """Goal velocity (F, 2) by backward differences, zero around switches of ``active``.

    Causal (a live runtime has no next frame): the first frame ever has no velocity. Capped at
    ``vmax`` (the pursuit cap, see ``track``) so a teleporting user cannot whip the head.
    """
    prev = goal[:1] if carry.goal is None else carry.goal[None]
    diff = np.diff(np.concatenate([prev, goal]), axis=0)
    vel = diff * fps
    jump = np.linalg.norm(diff, axis=1) * fps > vmax
    prev_active = bool(active[0]) if carry.active is None else carry.active
    steady = (active == np.r_[prev_active, active[:-1]]) & ~jump   # a goal that leaps is no pursuit
    prev_steady = bool(steady[0]) if carry.steady is None else carry.steady
    vel[~steady | ~np.r_[prev_steady, steady[:-1]]] = 0.0
    carry.goal, carry.active, carry.steady = goal[-1].copy(), bool(active[-1]), bool(steady[-1])
    speed = np.linalg.norm(vel, axis=1, keepdims=True)
    return vel * np.minimum(1.0, vmax / np.maximum(speed, 1e-12))


ENGAGE_RAMP_S = 0.15      # fade of the gaze layer in and out around eye contact
_BACK_AT_BASE_RAD = math.radians(1.0)


def _engagement(active: np.ndarray, away: np.ndarray, fps: float, linger_s: float, carry: _Carry,
                frame0: int) -> np.ndarray:
    """(F,) weight of the gaze layer: 1 while seeking contact and while the head returns to the base.

    away : (F,) the tracked head is still more than ~1 degree from the base head direction. The
    layer lingers at most ``linger_s`` after contact ends, then fades over ``ENGAGE_RAMP_S``, so with
    xi = 0 the base motion comes out exactly. frame0 : frame number of the first frame.
    """
    n = active.shape[0]
    engaged = active.copy()
    last = carry.last_active
    for i in range(n):
        if active[i]:
            last = frame0 + i
        elif (frame0 + i - last) / fps < linger_s and away[i]:
            engaged[i] = True
    step = 1.0 / max(1.0, ENGAGE_RAMP_S * fps)
    w = np.empty(n)
    cur = (1.0 if engaged[0] else 0.0) if carry.weight is None else carry.weight
    for i in range(n):
        cur = min(cur + step, 1.0) if engaged[i] else max(cur - step, 0.0)
        w[i] = cur
    carry.last_active, carry.weight = last, cur
    return smootherstep(w)


def _world_angles(chest: np.ndarray, rel: np.ndarray, yaw_before: float | None = None) -> np.ndarray:
    """(F, 2) world yaw (unwrapped, continuing from ``yaw_before``) and pitch of chest-relative
    yaw/pitch ``rel (F, 2)``."""
    d = rot.rotate(chest, direction(rel[:, 0], rel[:, 1]))
    out = np.stack(yaw_pitch(d), axis=1)
    if yaw_before is None:
        out[:, 0] = np.unwrap(out[:, 0])
    else:
        out[:, 0] = np.unwrap(np.r_[yaw_before, out[:, 0]])[1:]
    return out


@dataclass(frozen=True)
class _Base:
    """What every solve pass of one call shares: the chest, the base head and the neck/head locals."""

    chest: np.ndarray          # (F, 4) world rotation of the neck's parent
    chest_inv: np.ndarray
    yp: np.ndarray             # (F, 2) chest-relative yaw/pitch of the base head
    swing: np.ndarray          # (F, 4) swing(yp)
    dir: np.ndarray            # (F, 3) the base head's forward axis, chest frame
    neck: np.ndarray           # (F, 4) local rotations of neck and head, and neck * head
    neck_inv: np.ndarray
    neck_head: np.ndarray

    @classmethod
    def of(cls, world: np.ndarray, local: np.ndarray) -> "_Base":
        chest = world[:, _I_CHEST]
        chest_inv = rot.conj(chest)
        yp = np.stack(yaw_pitch(rot.rotate(rot.mul(chest_inv, world[:, _I_HEAD]), FORWARD)), axis=1)
        neck, head = local[:, _I_NECK], local[:, _I_HEAD]
        return cls(chest, chest_inv, yp, swing(yp[:, 0], yp[:, 1]), direction(yp[:, 0], yp[:, 1]), neck,
                   rot.conj(neck), rot.mul(neck, head))


def _head_offsets(goal: np.ndarray, base: _Base, active: np.ndarray, fps: float, limits: GazeLimits, start: str,
                  carry: _Carry, frame0: int) -> tuple[np.ndarray, np.ndarray]:
    """Chest-frame head offsets (F, 4) and the achieved chest-relative yaw/pitch (F, 2).

    The tracker runs on the head's *world* direction, so the neck absorbs the chest's sway (people
    stabilise the head in space while walking); the result is then clamped to the neck limits.
    goal : (F, 2) chest-relative yaw/pitch of the goal (the base head's own where not seeking).
    carry : this solve iteration's state from the previous frames (updated).
    """
    chest = base.chest
    goal_w = _world_angles(chest, goal, None if carry.goal is None else float(carry.goal[0]))
    vel = _goal_velocity(goal_w, active, fps, 2.0 * limits.max_speed_rad_s, carry)
    if carry.a is None:
        first = goal_w[0].copy()
        if start == "base":
            first = _world_angles(chest[:1], base.yp[:1])[0]
            first[0] += 2.0 * math.pi * round((goal_w[0, 0] - first[0]) / (2.0 * math.pi))
        carry.a = first.tolist()
    state_w, carry.a, carry.v = track_from(goal_w, vel, fps, limits, carry.a, carry.v, clamp=False)
    head = direction(state_w[:, 0], state_w[:, 1])
    rel = np.stack(yaw_pitch(rot.rotate(base.chest_inv, head)), axis=1)
    lim = np.array([limits.max_yaw_rad, limits.max_pitch_rad])
    rel = np.clip(rel, -lim, lim)
    rel_dir = direction(rel[:, 0], rel[:, 1])
    away = np.sum(base.dir * rel_dir, axis=1) < math.cos(_BACK_AT_BASE_RAD)
    w = _engagement(active, away, fps, math.pi / limits.max_speed_rad_s + 1.0, carry, frame0)
    full = rot.mul(swing(rel[:, 0], rel[:, 1]), rot.conj(base.swing))
    offset = rot.slerp(rot.identity((goal.shape[0],)), full, w)
    achieved = np.stack(yaw_pitch(rot.rotate(offset, base.dir)), axis=1)
    return offset, achieved


def _with_head_offset(world: np.ndarray, base: _Base, offset: np.ndarray, neck_share: float) -> np.ndarray:
    """World rotations with the chest-frame ``offset (F, 4)`` spread over neck and head.

    neck' = O^k neck and head' = neck^-1 O^(1-k) neck head, so neck' head' = O neck head exactly
    and an identity offset leaves the base untouched.
    """
    out = world.copy()
    ident = rot.identity(offset.shape[:-1])
    neck_new = rot.mul(rot.slerp(ident, offset, neck_share), base.neck)
    head_new = rot.mul(base.neck_inv, rot.mul(rot.slerp(ident, offset, 1.0 - neck_share), base.neck_head))
    out[:, _I_NECK] = rot.mul(base.chest, neck_new)
    out[:, _I_HEAD] = rot.mul(out[:, _I_NECK], head_new)
    return out


def apply_gaze(canon: CanonicalMotion, user_eye_m: np.ndarray, xi=True, *, geometry: HeadGeometry | None = None,
               obstacles=(), limits: GazeLimits = GazeLimits(), neck_share: float = 0.4, start: str = "target",
               hips_world_m: np.ndarray | None = None, iterations: int = 3,
               state: GazeState | None = None) -> tuple[CanonicalMotion, GazeTrace]:
    """Turn neck and head towards the user's eye where ``xi`` (= xi_f and xi_BFSM) and sight allow.

    user_eye_m : (3,) or (F, 3) world metres (the rendering camera). xi : bool or (F,) bools.
    geometry : the rendered rig's head geometry (default: Mixamo); hips_world_m : (F, 3) the hips as
    rendered when already known (else computed via ``from_canonical``). start : "target" starts in
    eye contact, "base" starts from the base head pose and turns. ``iterations`` re-solves with the
    eyes where the turned head puts them. Returns the edited motion and a :class:`GazeTrace`.
    state : continue from the previous frames' :class:`GazeState` (updated in place; its ``start``
    and ``iterations`` apply): a live runtime passes one frame at a time.
    """
    if state is not None:
        start, iterations = state.start, state.iterations
    if start not in ("target", "base"):
        raise GestureError(f"start must be 'target' or 'base', got {start!r}")
    if not 0.0 <= float(neck_share) <= 1.0:
        raise GestureError(f"neck_share must be in [0, 1], got {neck_share!r}")
    n = canon.n_frames
    target = np.broadcast_to(np.asarray(user_eye_m, float), (n, 3))
    if not np.all(np.isfinite(target)):
        raise GestureError("user_eye_m must be finite world coordinates in metres")
    xi = _flags(xi, n)
    state = state if state is not None else GazeState(start, max(1, int(iterations)))
    geometry = geometry or rig_geometry("mixamo")
    hips = geometry.hips_world(canon) if hips_world_m is None else np.asarray(hips_world_m, float)
    world = canon.world_rotations
    base = _Base.of(world, canon.local_rotations())
    lim = np.array([limits.max_yaw_rad, limits.max_pitch_rad])
    new_world, eye = world, geometry.eye_positions(world, hips)
    for carry in state.carries:
        want = yaw_pitch(rot.rotate(base.chest_inv, target - eye))
        want = np.stack(want, axis=1)
        visible = line_of_sight(eye, target, obstacles)
        active = xi & visible
        within = np.all(np.abs(want) <= lim, axis=1)
        goal = np.where(active[:, None], clamp_to_limits(want, lim, carry), base.yp)
        offset, achieved = _head_offsets(goal, base, active, canon.fps, limits, start, carry, state.frame)
        new_world = _with_head_offset(world, base, offset, float(neck_share))
        eye = geometry.eye_positions(new_world, hips)
    state.frame += n
    to_user = target - eye
    head_fwd = rot.rotate(new_world[:, _I_HEAD], FORWARD)
    cos = np.sum(head_fwd * to_user, axis=1) / np.linalg.norm(to_user, axis=1)
    theta_f, theta_r = eq67_angles(target, eye, world[:, _I_CHEST])
    trace = GazeTrace(theta_f, theta_r, goal[:, 0], goal[:, 1], achieved[:, 0], achieved[:, 1], visible, active,
                      within, np.arccos(np.clip(cos, -1.0, 1.0)))
    meta = dict(canon.meta, gaze={"neck_share": neck_share, "start": start, "obstacles": len(obstacles),
                                  "max_speed_deg_s": math.degrees(limits.max_speed_rad_s)})
    new_world = rot.make_continuous(new_world, before=state.last)
    state.last = new_world[-1].copy()
    return replace(canon, world_rotations=new_world, meta=meta), trace
