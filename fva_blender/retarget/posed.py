"""BVH files whose zero pose is not a standing figure: a standing rest read from the posed frames.

Bandai-Namco's and Reallusion CC3's BVH hierarchies put each bone along an axis of its parent's
frame (Bandai: the spine, arms and legs all along +X; CC3: the hips offset along +Z, thigh -> calf
along +Y). The joints' bind orientations live in the motion's rotation channels, so only posed
frames show the figure (``../shared/fixtures/other/PROVENANCE.md``). Everything that reads rest
geometry (roles, up, facing, stature, segment directions, the rest frames of the feet and head)
would read it from a figure lying in pieces, so such a motion is re-expressed on a standing rest
taken from its own frames (``core.motion.with_rest_frames``: every frame's joint positions stay
exactly as they were; only what "rest" means moves). In named passes:

1. **detect** (``infer_motion``): the zero pose stands when the automatic mapping finds thigh and
   shin pointing down with the figure's up along the file's up axis (+Y in a BVH), or along the
   axis the posed frames stand on (a Z-up file). Otherwise:
2. **frames**: at most ``MAX_FRAMES`` frames, evenly spread. A frame stands along a signed axis when
   the head is above the hips and both feet are below them, each within 60 deg of the axis; the
   axis most frames stand on is up. The roles come from the topology and names as always, the
   geometry from one standing frame (the middle one), which gives up, facing and the sides;
3. **reference**: each joint's world rotation on every standing frame, turned about up so that the
   body (left minus right hips and shoulders) faces the forward axis exactly, averaged: the mean
   posture (the arms hang, the legs are straight on average, the head is carried as the actor
   carried it). The feet and toes are averaged over their stance frames only (low and slow: flat
   on the floor) and turned so that ankle -> toe points straight forward; a zero pose's feet are
   parallel, and the toe-out stays in the motion;
4. the motion on that rest is mapped again (``automap.infer_map(..., posed=...)``); the map says
   ``rest_pose = "posed"``, and every later file it fits (``posed_motion``) gets its rest the same
   way, from its own frames, so a written map gives the same output as the inference.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, with_rest_frames
from fva_blender.core.skeleton import forward_kinematics, skeleton_with_rest_frames
from fva_blender.errors import RigError
from fva_blender.retarget.automap import Inference, LimbEnds, infer_map, limb_ends
from fva_blender.retarget.maps import SIGNED_AXES, RigMap

MAX_FRAMES = 480           # frames read for the reference (evenly spread over longer clips)
STAND_COS = 0.5            # head above / feet below the hips: within 60 deg of up
STANCE_HEIGHT_LEGS = 0.05  # a foot in stance: within 5 % of a leg length of its lowest point...
STANCE_SPEED_LEGS_S = 0.5  # ... and moving slower than half a leg length per second
_AXIS_NAMES = ("+x", "+y", "+z", "-x", "-y", "-z")        # the order ties are broken in
_AXES = np.array([SIGNED_AXES[a] for a in _AXIS_NAMES], float)


@dataclass(frozen=True)
class _Frames:
    """FK of the sampled frames: frame numbers (S,), positions (S, J, 3), world rotations (S, J, 4)."""

    index: np.ndarray
    pos: np.ndarray
    quat: np.ndarray

    def point(self, joint: int, offset: np.ndarray) -> np.ndarray:
        """(S, 3) world positions of a point fixed in ``joint``'s frame."""
        return self.pos[:, joint] + rot.rotate(self.quat[:, joint], np.broadcast_to(offset, (len(self.index), 3)))


def _sample(motion: Motion) -> _Frames:
    n = motion.n_frames
    idx = np.arange(n) if n <= MAX_FRAMES else np.unique(np.linspace(0, n - 1, MAX_FRAMES).round().astype(int))
    tr = None if motion.translations is None else motion.translations[idx]
    pos, quat = forward_kinematics(motion.skeleton, motion.rotations[idx], motion.root_positions[idx], tr)
    return _Frames(idx, pos, quat)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _standing(hips: np.ndarray, head: np.ndarray, feet: list[np.ndarray], up: np.ndarray) -> np.ndarray:
    """(S,) frames where the head is above the hips and every foot below them along ``up``."""
    ok = _unit(head - hips) @ up >= STAND_COS
    for foot in feet:
        ok &= _unit(hips - foot) @ up >= STAND_COS
    return ok


def _stand_axis(frames: _Frames, hips: np.ndarray, head: np.ndarray, feet: list[np.ndarray]) -> str | None:
    """The signed axis most frames stand on, or None when no frame stands on any."""
    counts = [int(_standing(hips, head, feet, a).sum()) for a in _AXES]
    best = int(np.argmax(counts))
    return _AXIS_NAMES[best] if counts[best] else None


def _yaw_onto(forward: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(S, 4) rotations about ``up`` taking horizontal directions ``forward (S, 3)`` onto ``target``."""
    angle = np.arctan2(np.cross(forward, target) @ up, forward @ target)
    return rot.from_axis_angle(up, angle)


def _mean(q: np.ndarray) -> np.ndarray:
    """Normalised mean over the first axis of unit quaternions ``(S, ..., 4)``, signs aligned to the first."""
    q = q * np.where(np.sum(q * q[:1], axis=-1) < 0, -1.0, 1.0)[..., None]
    return rot.normalize(q.mean(axis=0))


def _leg_units(frames: _Frames, found: dict[str, int]) -> float:
    p = frames.pos[0]
    return float(np.mean([np.linalg.norm(p[found[f"{s}_leg"]] - p[found[f"{s}_upleg"]])
                          + np.linalg.norm(p[found[f"{s}_foot"]] - p[found[f"{s}_leg"]]) for s in ("left", "right")]))


def _stance(frames: _Frames, foot: int, up: np.ndarray, standing: np.ndarray, fps: float, leg: float) -> np.ndarray:
    """(S,) standing frames where ``foot`` is low and slow (flat on the floor)."""
    p = frames.pos[:, foot]
    h = p @ up
    speed = np.zeros(len(p))
    if len(p) > 1:
        flat = p - h[:, None] * up
        speed = np.linalg.norm(np.gradient(flat, axis=0), axis=1) / (np.gradient(frames.index.astype(float)) / fps)
    low = h <= h[standing].min() + STANCE_HEIGHT_LEGS * leg
    stance = standing & low & (speed <= STANCE_SPEED_LEGS_S * leg)
    if stance.sum() < 3:          # no clear stance (a short or a jumping clip): the lowest fifth
        stance = standing & (h <= np.percentile(h[standing], 20))
    return stance


@dataclass(frozen=True)
class Reference:
    """A standing rest read from posed frames.

    world : (J, 4) wxyz world rotation of each joint at the new rest (file axes).
    first, last : first and last frame used; standing : how many of the frames read stood;
    read : how many frames were read; stance : stance frames used for the left and right foot.
    """

    world: np.ndarray
    first: int
    last: int
    standing: int
    read: int
    stance: tuple[int, int]

    def describe(self, reason: str, what: str = "roles, up, facing and height") -> str:
        """One line for ``fva mocap info`` and the written map: why, which frames, what was read."""
        return (f"rest pose is not a standing figure ({reason}); {what} read from posed frames "
                f"{self.first}..{self.last} (the mean posture of the {self.standing} of {self.read} frames read "
                f"where the figure stands; the feet from {self.stance[0]}/{self.stance[1]} stance frames)")


def reference(motion: Motion, found: dict[str, int], up_axis: str, forward_axis: str, *,
              frames: _Frames | None = None, where: str = "") -> Reference:
    """The standing rest of ``motion`` (see the module doc, pass 3) for the roles ``found`` and the
    figure's ``up_axis``/``forward_axis`` (signed file axes such as "+y")."""
    frames = frames or _sample(motion)
    up, fwd = (np.array(SIGNED_AXES[a], float) for a in (up_axis, forward_axis))
    hips = frames.pos[:, found["hips"]]
    feet = [frames.pos[:, found[f"{s}_foot"]] for s in ("left", "right")]
    standing = _standing(hips, frames.pos[:, found["head"]], feet, up)
    if not standing.any():
        raise RigError(f"no frame of the motion shows a standing figure along {up_axis} (head above the hips, "
                       "feet below them), so its rest pose cannot be read from the posed frames", path=where or None)
    lateral = sum(frames.pos[:, found[f"left_{p}"]] - frames.pos[:, found[f"right_{p}"]] for p in ("upleg", "arm"))
    lateral = lateral - (lateral @ up)[:, None] * up
    turned = rot.mul(_yaw_onto(_unit(np.cross(lateral, up)), fwd, up)[:, None], frames.quat)   # (S, J, 4)
    world = _mean(turned[standing])
    leg = _leg_units(frames, found)
    counts = []
    for side in ("left", "right"):
        foot, toe = found[f"{side}_foot"], found.get(f"{side}_toe")
        stance = _stance(frames, foot, up, standing, motion.fps, leg)
        counts.append(int(stance.sum()))
        joints = [foot] + ([toe] if toe is not None else [])
        for j in joints:
            world[j] = _mean(turned[stance, j])
        tip = motion.skeleton.offsets[toe] if toe is not None else motion.skeleton.end_sites.get(foot)
        if tip is None:
            continue
        along = rot.rotate(world[foot], np.asarray(tip, float))
        flat = along - (along @ up) * up
        if np.linalg.norm(flat) > 0.3 * np.linalg.norm(along):      # a foot that points forward at all
            yaw = _yaw_onto(_unit(flat)[None], fwd, up)[0]
            for j in joints:
                world[j] = rot.mul(yaw, world[j])
    used = frames.index[standing]
    return Reference(world, int(used[0]), int(used[-1]), int(standing.sum()), len(frames.index), tuple(counts))


def _rebased(motion: Motion, ref: Reference, note: str) -> Motion:
    out = with_rest_frames(motion, ref.world)
    return Motion(out.skeleton, out.rotations, out.root_positions, out.fps, out.translations,
                  dict(motion.meta, rest_pose=note, posed_rest=True))


def posed_motion(motion: Motion, rig_map: RigMap, *, where: str = "") -> Motion:
    """``motion`` on the standing rest its posed frames give, for a map that says
    ``rest_pose = "posed"`` (its roles, ``[rig] up`` and ``forward``); unchanged when already done."""
    if motion.meta.get("posed_rest"):
        return motion
    rig = rig_map.data.get("rig", {})
    found = rig_map.resolve(motion.skeleton, where=where)
    ref = reference(motion, found, rig["up"], rig["forward"], where=where)
    return _rebased(motion, ref, ref.describe(f"rig map '{rig_map.name}': rest_pose = \"posed\"", "the rest"))


def _file_up(motion: Motion) -> str:
    return "+" + str(motion.meta.get("up_axis", "y"))


def infer_motion(motion: Motion, *, where: str = "") -> tuple[Inference, Motion]:
    """The inferred map of ``motion``'s skeleton and the motion it applies to: ``motion`` itself when
    its zero pose stands, else ``motion`` on the standing rest of its posed frames (module doc).

    Raises ``RigError`` (automatic mapping failed: ...) when neither the zero pose nor any frame
    shows a standing humanoid.
    """
    if motion.meta.get("posed_rest"):
        return infer_map(motion.skeleton, where=where, posed=motion.meta["rest_pose"]), motion
    sk = motion.skeleton
    try:
        rest, rest_error = infer_map(sk, where=where), None
    except RigError as exc:
        rest, rest_error = None, exc
    if rest is not None and rest.up == _file_up(motion):
        return rest, motion
    ends = limb_ends(sk) if rest_error is None else _limbs_or_raise(sk, rest_error)
    frames = _sample(motion)
    hips = frames.pos[:, ends.hips]
    axis = _stand_axis(frames, hips, frames.point(*ends.head), [frames.point(*e) for e in ends.legs])
    if rest is not None and axis in (None, rest.up):
        return rest, motion                       # a Z-up file, or a motion that never stands
    if axis is None:
        raise RigError(f"{rest_error.message}; and no frame of the motion shows a standing figure either "
                       "(head above the hips, feet below them)", path=where or None)
    reason = (f"at zero rotation its up is {rest.up} while its frames stand along {axis}" if rest is not None else
              "at zero rotation, " + rest_error.message.removeprefix("automatic mapping failed: "))
    return _infer_posed(motion, frames, ends, axis, reason, where)


def _limbs_or_raise(skeleton, rest_error: RigError) -> LimbEnds:
    """The limb ends, or the zero pose's error when the topology is not a humanoid's either."""
    try:
        return limb_ends(skeleton)
    except RigError:
        raise rest_error from None


def _infer_posed(motion: Motion, frames: _Frames, ends: LimbEnds, axis: str, reason: str,
                 where: str) -> tuple[Inference, Motion]:
    hips = frames.pos[:, ends.hips]
    up = np.array(SIGNED_AXES[axis], float)
    standing = np.flatnonzero(_standing(hips, frames.point(*ends.head), [frames.point(*e) for e in ends.legs], up))
    middle = int(standing[len(standing) // 2])
    inf = infer_map(skeleton_with_rest_frames(motion.skeleton, frames.quat[middle]), where=where)
    up_axis, forward_axis = inf.up, inf.forward
    for _ in range(2):                            # settles at once; a second pass only if the facing moved
        found = inf.rig_map.resolve(motion.skeleton, where=where)
        ref = reference(motion, found, up_axis, forward_axis, frames=frames, where=where)
        out = _rebased(motion, ref, ref.describe(reason))
        inf = infer_map(out.skeleton, where=where, posed=out.meta["rest_pose"])
        if (inf.up, inf.forward) == (up_axis, forward_axis):
            return inf, out
        up_axis, forward_axis = inf.up, inf.forward
    raise RigError(f"automatic mapping failed: the figure's up and facing in the posed frames do not settle "
                   f"({up_axis}, {forward_axis})", path=where or None)
