"""What the viewer sees of the feet: the evaluated (skinned) mesh against the floor, frame by frame.

``ground_track(character, frames)`` evaluates the scene at Blender ``frames`` and returns, as
arrays, the lowest point of every mesh deformed by the rig, the vertices that the foot and toe
bones carry (for foot slide) and the leg joints (for knee angles). Used by the acceptance tests on
a scene built in-process or opened from a ``--blend`` file.
"""
from __future__ import annotations

from dataclasses import dataclass

from fva_blender.blender import session  # noqa: F401  (first: the one module that imports bpy itself)

import bpy
import numpy as np

from fva_blender.blender.character import evaluated_vertices
from fva_blender.blender.soles import group_weights
from fva_blender.retarget.soles import DOMINANT_WEIGHT, SIDES

TOUCH_M = 0.015


@dataclass(frozen=True)
class GroundTrack:
    """frames : (S,) Blender frames. lowest_m : (S,) lowest mesh point. feet : {side: (S, V, 3)}
    vertices carried by that foot's bones. legs : {side: (S, 3, 3)} hip, knee, ankle heads (world m)."""

    frames: np.ndarray
    lowest_m: np.ndarray
    feet: dict[str, np.ndarray]
    legs: dict[str, np.ndarray]


def ground_track(character, frames) -> GroundTrack:
    """Evaluate ``character`` (a ``character.Character``) at Blender ``frames`` (see the module doc)."""
    sk, rig = character.skeleton, character.rig
    found = character.rig_map.resolve(sk)
    feet_idx = {}
    for side in SIDES:
        bones = [sk.names[found[f"{side}_{p}"]] for p in ("foot", "toe") if f"{side}_{p}" in found]
        feet_idx[side] = [np.flatnonzero(np.sum(list(group_weights(ob, bones).values()), axis=0) >= DOMINANT_WEIGHT)
                          for ob in character.meshes]
    leg_bones = {s: [sk.names[found[f"{s}_{p}"]] for p in ("upleg", "leg", "foot")] for s in SIDES}
    scene, mw = bpy.context.scene, np.array(rig.matrix_world)
    lowest, feet, legs = [], {s: [] for s in SIDES}, {s: [] for s in SIDES}
    for f in frames:
        scene.frame_set(int(f))
        dg = bpy.context.evaluated_depsgraph_get()
        verts = [evaluated_vertices(ob, dg) for ob in character.meshes]
        lowest.append(min(float(v[:, 2].min()) for v in verts))
        for s in SIDES:
            feet[s].append(np.concatenate([v[i] for v, i in zip(verts, feet_idx[s])]))
            heads = np.array([list(rig.pose.bones[b].head) + [1.0] for b in leg_bones[s]])
            legs[s].append((heads @ mw.T)[:, :3])
    return GroundTrack(np.asarray(frames), np.asarray(lowest), {s: np.asarray(v) for s, v in feet.items()},
                       {s: np.asarray(v) for s, v in legs.items()})


def stance_slides_m(track: GroundTrack, stances: dict[str, list], frame_start: int = 1) -> list[float]:
    """Horizontal slide of each stance (``{side: [[first, stop), ...]]``, 0-based motion frames),
    summed over consecutive sampled frames: per step, the smallest move among the foot's vertices
    touching the floor (within ``TOUCH_M``) at both ends of it; stances with < 2 samples are skipped."""
    out = []
    for side, runs in stances.items():
        v = track.feet[side]
        for a, b in runs:
            rows = np.flatnonzero((track.frames - frame_start >= a) & (track.frames - frame_start < b))
            if len(rows) < 2:
                continue
            total = 0.0
            for r0, r1 in zip(rows[:-1], rows[1:]):
                touch = (v[r0][:, 2] < TOUCH_M) & (v[r1][:, 2] < TOUCH_M)
                if touch.any():
                    total += float(np.linalg.norm(v[r1][touch, :2] - v[r0][touch, :2], axis=1).min())
            out.append(total)
    return out
