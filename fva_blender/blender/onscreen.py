"""Where characters land in the picture: screen side, head height and figure box, in pixels.

Measured on the evaluated scene (the armature-deformed meshes and the posed bones at a Blender
frame), projected with the scene camera's own matrices (``scene.projection_matrices``), so the
numbers are what the render shows. The head is the set of mesh vertices skinned mostly to the head
bone or the bones below it (eyes, head top); a rig whose meshes carry no such weights falls back
to the head bone's two ends (head joint to head top).
"""
from __future__ import annotations

from fva_blender.blender import session  # noqa: F401  (first: imports bpy itself)

import bpy
import numpy as np

from fva_blender.blender.animation import sample_world_pose
from fva_blender.blender.character import evaluated_vertices
from fva_blender.blender.fastpath import project
from fva_blender.blender.scene import projection_matrices

CENTER_BAND = 0.05         # hips within 5 % of the width from the middle read as "center"


def screen_side(x_px: float, width: int) -> str:
    """``left`` / ``right`` / ``center`` of a horizontal pixel position as the camera sees it."""
    off = x_px / width - 0.5
    return "center" if abs(off) <= CENTER_BAND else ("left" if off < 0 else "right")


def _head_bones(character) -> set[str]:
    sk = character.skeleton
    head = character.rig_map.resolve(sk)["head"]
    below = {head}
    for j in range(head + 1, sk.n_joints):
        if int(sk.parents[j]) in below:
            below.add(j)
    return {sk.names[j] for j in below}


def head_vertices(character, meshes=None) -> list[tuple[object, np.ndarray]]:
    """Per mesh, the indices of vertices whose weights are mostly on the head (or below it).

    Only vertices above the neck joint at rest are read one by one (Blender has no bulk access to
    vertex weights): a third of a built-in body, a tenth of Xbot's.
    """
    names = _head_bones(character)
    sk = character.skeleton
    neck_z = sk.rest_world()[0][character.rig_map.resolve(sk)["neck"], 2]
    out = []
    for ob in character.meshes if meshes is None else meshes:
        groups = {vg.index for vg in ob.vertex_groups if vg.name in names}
        if not groups:
            continue
        verts = ob.data.vertices
        co = np.empty(3 * len(verts), np.float32)
        verts.foreach_get("co", co)
        mw = np.array(ob.matrix_world)
        z = co.reshape(-1, 3).astype(float) @ mw[2, :3] + mw[2, 3]
        idx = [int(i) for i in np.flatnonzero(z > neck_z)
               if _share(verts[int(i)].groups, groups) > 0.5]
        if idx:
            out.append((ob, np.array(idx)))
    return out


def _share(vertex_groups, groups: set[int]) -> float:
    """Fraction of a vertex's weight on ``groups``."""
    total = sum(g.weight for g in vertex_groups)
    return sum(g.weight for g in vertex_groups if g.group in groups) / total if total > 0 else 0.0


def _bone_head_points(character, frame: int) -> np.ndarray:
    sk, rig_map = character.skeleton, character.rig_map
    head = rig_map.resolve(sk)["head"]
    tip = rig_map.tip_index("head", sk)
    names = [sk.names[head]] + ([sk.names[tip]] if isinstance(tip, (int, np.integer)) else [])
    pos, quat = sample_world_pose(character, [frame], names)
    if len(names) == 1:     # no head-top bone: a head segment as long as the neck, straight up
        return np.vstack([pos[0, 0], pos[0, 0] + [0, 0, 0.18 * character.height_m]])
    return pos[0]


def measure(scene, characters, frames: list[int] | None = None, meshes: list[list] | None = None) -> list[dict]:
    """Per character: screen side of its hips at the middle frame, head height (px) there, and its
    on-screen box over the first, middle and last frames (x0, y0, x1, y1; y down).

    meshes : per character, the mesh objects the render shows (a style's figure instead of the
    character's own meshes); default ``character.meshes``.
    """
    meshes = [c.meshes for c in characters] if meshes is None else meshes
    w, h = scene.render.resolution_x, scene.render.resolution_y
    first, last = scene.frame_start, scene.frame_end
    mid = (first + last) // 2
    frames = sorted({first, mid, last}) if frames is None else list(frames)
    mats = dict(zip(frames + [mid], projection_matrices(scene, frames + [mid])))
    heads = [head_vertices(c, m) for c, m in zip(characters, meshes)]
    keep = scene.frame_current
    out = []
    boxes = [[] for _ in characters]
    head_px = [None] * len(characters)
    for f in frames:
        scene.frame_set(f)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for k, c in enumerate(characters):
            pts = np.vstack([evaluated_vertices(ob, depsgraph) for ob in meshes[k]]) if meshes[k] else None
            if pts is not None:
                px, _ = project(mats[f], pts, (w, h))
                boxes[k].append(np.r_[px.min(axis=0), px.max(axis=0)])
            if f == mid and heads[k]:
                hp = np.vstack([evaluated_vertices(ob, depsgraph)[idx] for ob, idx in heads[k]])
                head_px[k] = ("mesh", float(np.ptp(project(mats[mid], hp, (w, h))[0][:, 1])))
    scene.frame_set(keep)
    for k, c in enumerate(characters):
        hips = sample_world_pose(c, [mid], [c.skeleton.names[0]])[0][0]
        hips_px = project(mats[mid], hips, (w, h))[0][0]
        if head_px[k] is None:
            head_px[k] = ("bones", float(np.ptp(project(mats[mid], _bone_head_points(c, mid), (w, h))[0][:, 1])))
        box = np.array(boxes[k]) if boxes[k] else None
        bbox = None if box is None else [float(box[:, 0].min()), float(box[:, 1].min()),
                                         float(box[:, 2].max()), float(box[:, 3].max())]
        out.append({"side": screen_side(float(hips_px[0]), w), "hips_px": np.round(hips_px, 2).tolist(),
                    "head_px": round(head_px[k][1], 2), "head_px_from": head_px[k][0], "frame": mid,
                    "box_px": None if bbox is None else np.round(bbox, 1).tolist(),
                    "in_frame": None if bbox is None else bool(bbox[0] >= 0 and bbox[2] <= w and bbox[1] >= 0),
                    "feet_in_frame": None if bbox is None else bool(bbox[3] <= h)})
    return out
