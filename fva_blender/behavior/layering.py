"""Layer gesture clips over a gait or idle motion on the canonical humanoid.

Only the clip's joints change, and only while its blend weight is non-zero. Per frame and joint,
with ``L`` the base's local rotation (relative to the canonical parent), ``G`` the clip's and
``w`` its weight:

    override:  L' = slerp(L, G, w)          (waves, folded arms replace the arm swing)
    additive:  L' = L * slerp(1, G, w)       (nods and shakes ride on top of the base head motion)

World rotations are recomposed from the edited local ones, so joints below an edited joint follow
it, while the hips and legs are never touched: the legs keep walking exactly as before.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from fva_blender.behavior.gestures import GestureClip
from fva_blender.behavior.timing import GestureError
from fva_blender.core import rotations as rot
from fva_blender.retarget.humanoid import CANONICAL_INDEX, UPPER_BODY, CanonicalMotion

LAYERABLE_JOINTS: frozenset[str] = frozenset(UPPER_BODY)
MODES = ("override", "additive")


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


def layer_all(base: CanonicalMotion, clips: list[tuple[GestureClip, int]]) -> CanonicalMotion:
    """Apply several ``(clip, start_frame)`` layers in order (later layers act on earlier results)."""
    local = base.local_rotations()
    applied = []
    for clip, start in clips:
        _check(base, clip)
        start = int(start)
        if start < 0:
            raise GestureError(f"start_frame must be >= 0, got {start}")
        stop = min(base.n_frames, start + clip.n_frames)
        if stop <= start:
            continue
        k = stop - start
        w = np.asarray(clip.weights[:k], float)
        for col, name in enumerate(clip.joints):
            c = CANONICAL_INDEX[name]
            g = clip.local_rotations[:k, col]
            cur = local[start:stop, c]
            w_j = np.broadcast_to(w, cur.shape[:-1])
            if clip.mode == "override":
                local[start:stop, c] = rot.slerp(cur, g, w_j)
            else:
                local[start:stop, c] = rot.mul(cur, rot.slerp(rot.identity(g.shape[:-1]), g, w_j))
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
