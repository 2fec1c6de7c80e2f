"""Layer gesture clips over a gait or idle motion on the canonical humanoid.

Only the clip's joints change, and only while its blend weight is non-zero. Per frame and joint,
with ``L`` the base's local rotation (relative to the canonical parent), ``G`` the clip's and
``w`` its weight:

    override:  L' = swing-twist blend of L towards G by w   (waves, folded arms replace the arm swing)
    additive:  L' = L * slerp(1, G, w)                      (nods, shakes ride on the base head motion)

The override blend splits each rotation into a swing of the joint's segment (its canonical rest
direction) and a twist about it, moves the segment direction along the great circle and the twist
angle linearly. A plain slerp would mix a large elbow flexion with a forearm twist into one
rotation about a diagonal axis and swing the forearm out sideways on the way (measured: the hand
of the closed wave passed 12 cm outside both end poses).

World rotations are recomposed from the edited local ones, so joints below an edited joint follow
it, while the hips and legs are never touched: the legs keep walking exactly as before.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from fva_blender.behavior.gestures import GestureClip
from fva_blender.behavior.timing import GestureError
from fva_blender.core import rotations as rot
from fva_blender.retarget.humanoid import CANONICAL_INDEX, CANONICAL_REST_DIR, UPPER_BODY, CanonicalMotion

LAYERABLE_JOINTS: frozenset[str] = frozenset(UPPER_BODY)
MODES = ("override", "additive")


def _twist_angle(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Angle (rad) of the twist about unit ``axis`` left after removing the swing of ``axis`` from ``q``."""
    swing = rot.between(np.broadcast_to(axis, q.shape[:-1] + (3,)), rot.rotate(q, axis))
    twist = rot.mul(rot.conj(swing), q)
    return 2.0 * np.arctan2(twist[..., 1:] @ axis, twist[..., 0])


def blend_swing_twist(a: np.ndarray, b: np.ndarray, w: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(..., 4) from ``a`` (w = 0) to ``b`` (w = 1): segment direction on the great circle, twist linear.

    a, b : (..., 4) wxyz; w : (...) weights; axis : (3,) the segment's rest direction.
    Falls back to slerp where the two directions are nearly opposite (the great circle is undefined).
    """
    axis = np.asarray(axis, float)
    w = np.asarray(w, float)
    da, db = rot.rotate(a, axis), rot.rotate(b, axis)
    arc = rot.between(da, db)
    d = rot.rotate(rot.slerp(rot.identity(arc.shape[:-1]), arc, w), da)
    ta, tb = _twist_angle(a, axis), _twist_angle(b, axis)
    t = ta + w * (np.mod(tb - ta + np.pi, 2.0 * np.pi) - np.pi)
    out = rot.mul(rot.between(np.broadcast_to(axis, d.shape), d), rot.from_axis_angle(np.broadcast_to(axis, d.shape), t))
    opposite = np.sum(da * db, axis=-1) < -0.995
    return np.where(opposite[..., None], rot.slerp(a, b, w), out)


def _check(base: CanonicalMotion, clip: GestureClip) -> None:
    if abs(float(base.fps) - float(clip.fps)) > 1e-6:
        raise GestureError(f"gesture '{clip.name}' is at {clip.fps:g} fps but the base motion is at "
                           f"{base.fps:g} fps; build the clip with fps={base.fps:g}")
    bad = [j for j in clip.joints if j not in LAYERABLE_JOINTS]
    if bad:
        raise GestureError(f"gesture '{clip.name}' drives {', '.join(bad)}; only upper-body joints "
                           f"({', '.join(UPPER_BODY)}) can be layered")
    if clip.mode not in MODES:
        raise GestureError(f"gesture '{clip.name}' has mode {clip.mode!r}; expected one of {', '.join(MODES)}")
    if clip.local_rotations.shape != (clip.n_frames, len(clip.joints), 4):
        raise GestureError(f"gesture '{clip.name}': local_rotations must have shape "
                           f"({clip.n_frames}, {len(clip.joints)}, 4), got {clip.local_rotations.shape}")


def layer(base: CanonicalMotion, clip: GestureClip, *, start_frame: int = 0) -> CanonicalMotion:
    """``base`` with ``clip`` blended in from base frame ``start_frame`` (0-based).

    Clip frames that fall after the base's end are dropped (lengthen the base to show them all).
    Returns a new CanonicalMotion; ``base`` is not modified.
    """
    return layer_all(base, [(clip, start_frame)])


def layer_all(base: CanonicalMotion, clips: list[tuple[GestureClip, int]], *, first_frame: int = 0) -> CanonicalMotion:
    """Apply several ``(clip, start_frame)`` layers in order (later layers act on earlier results).

    first_frame : the frame number of ``base``'s first frame on the timeline the starts refer to,
    so a live runtime layers a clip that started in an earlier chunk onto the frames of this one
    (frame by frame it gives exactly what the whole timeline at once gives). Starts must be >= 0.
    """
    local = base.local_rotations()
    applied = []
    for clip, start in clips:
        _check(base, clip)
        start = int(start)
        if start < 0:
            raise GestureError(f"start_frame must be >= 0, got {start}")
        lo = max(start, first_frame)                       # timeline frames of the clip inside base
        stop = min(first_frame + base.n_frames, start + clip.n_frames)
        if stop <= lo:
            continue
        c0, b0, k = lo - start, lo - first_frame, stop - lo
        w = np.asarray(clip.weights[c0:c0 + k], float)
        for col, name in enumerate(clip.joints):
            c = CANONICAL_INDEX[name]
            g = clip.local_rotations[c0:c0 + k, col]
            cur = local[b0:b0 + k, c]
            w_j = np.broadcast_to(w, cur.shape[:-1])
            if clip.mode == "override":
                local[b0:b0 + k, c] = blend_swing_twist(cur, g, w_j, CANONICAL_REST_DIR[name])
            else:
                local[b0:b0 + k, c] = rot.mul(cur, rot.slerp(rot.identity(g.shape[:-1]), g, w_j))
        applied.append({**clip.meta, "clip": clip.name, "start_frame": start, "frames": k, "mode": clip.mode})
    out = base.with_local_rotations(local)
    return replace(out, meta=dict(base.meta, layers=list(base.meta.get("layers", [])) + applied))


def weight_track(clip: GestureClip, n_frames: int, *, start_frame: int = 0) -> np.ndarray:
    """(n_frames,) the clip's blend weight placed on a base timeline (0 outside the clip)."""
    out = np.zeros(int(n_frames))
    stop = min(int(n_frames), start_frame + clip.n_frames)
    if stop > start_frame:
        out[start_frame:stop] = clip.weights[:stop - start_frame]
    return out
