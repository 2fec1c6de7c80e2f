"""Looks of the same motion: ``character`` (skinned mesh), ``skeleton`` (capsules) and ``points``.

Armatures are never drawn by any render engine, so the skeleton and point-light looks are built as
geometry: one mesh whose parts are rigidly weighted (one vertex group each) to the bones that
carry them, deformed by an Armature modifier, with the character's own meshes hidden from the
render (notes section 6). Parts are generated in numpy from the character's rest skeleton, in
world metres, sized by the character's height.

- ``skeleton``: the paper's perception-study look, bones as capsules (cylinders with a sphere at
  every joint) and a sphere head, on the neutral studio background with the floor.
- ``points``: a point-light display (Johansson), 15 white dots on black, no floor.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fva_blender.blender import session  # noqa: F401  (first: imports bpy itself)

import bpy
import numpy as np

from fva_blender.blender.scene import material
from fva_blender.errors import RenderError
from fva_blender.synth import pointlight

STYLES = ("character", "skeleton", "points")

# Canonical segments drawn as cylinders: (from joint, to joint or tip of the first joint).
_TIP = "tip"
SKELETON_SEGMENTS = (
    ("hips", "spine"), ("spine", "spine1"), ("spine1", "spine2"), ("spine2", "neck"), ("neck", "head"),
    ("spine2", "left_shoulder"), ("left_shoulder", "left_arm"), ("left_arm", "left_forearm"),
    ("left_forearm", "left_hand"), ("left_hand", _TIP),
    ("spine2", "right_shoulder"), ("right_shoulder", "right_arm"), ("right_arm", "right_forearm"),
    ("right_forearm", "right_hand"), ("right_hand", _TIP),
    ("hips", "left_upleg"), ("left_upleg", "left_leg"), ("left_leg", "left_foot"), ("left_foot", "left_toe"),
    ("left_toe", _TIP),
    ("hips", "right_upleg"), ("right_upleg", "right_leg"), ("right_leg", "right_foot"), ("right_foot", "right_toe"),
    ("right_toe", _TIP),
)
TORSO = {"hips", "spine", "spine1", "spine2", "neck"}
# The 15 markers of a point-light walker: head, neck, shoulders, elbows, wrists, pelvis, hips, knees, ankles.
POINT_JOINTS = pointlight.POINT_JOINTS


@dataclass(frozen=True)
class Look:
    """Stage settings a style needs: background (sRGB 0-1), floor, unlit Workbench shading."""

    background: tuple[float, float, float]
    floor: bool
    flat: bool


LOOKS = {
    "character": Look(background=(0.80, 0.80, 0.82), floor=True, flat=False),
    "skeleton": Look(background=(0.80, 0.80, 0.82), floor=True, flat=False),
    "points": Look(background=(0.0, 0.0, 0.0), floor=False, flat=True),
}
SKELETON_COLOUR = (0.18, 0.30, 0.55)
POINT_COLOUR = (1.0, 1.0, 1.0)


def check_style(style: str) -> Look:
    if style not in LOOKS:
        raise RenderError(f"unknown style '{style}'; expected one of {', '.join(STYLES)}")
    return LOOKS[style]


# ---------------------------------------------------------------- numpy geometry

def uv_sphere(centre: np.ndarray, radius: float, n_u: int = 12, n_v: int = 8) -> tuple[np.ndarray, list]:
    """Vertices ``(V, 3)`` and faces (index tuples) of a UV sphere."""
    verts = [centre + [0, 0, radius]]
    for i in range(1, n_v):
        th = np.pi * i / n_v
        for k in range(n_u):
            ph = 2 * np.pi * k / n_u
            verts.append(centre + radius * np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]))
    verts.append(centre - [0, 0, radius])
    faces = [(0, 1 + (k + 1) % n_u, 1 + k) for k in range(n_u)]
    for i in range(n_v - 2):
        a, b = 1 + i * n_u, 1 + (i + 1) * n_u
        faces += [(a + k, a + (k + 1) % n_u, b + (k + 1) % n_u, b + k) for k in range(n_u)]
    last, base = len(verts) - 1, 1 + (n_v - 2) * n_u
    faces += [(last, base + k, base + (k + 1) % n_u) for k in range(n_u)]
    return np.asarray(verts, float), faces


def cylinder(a: np.ndarray, b: np.ndarray, radius: float, n: int = 10) -> tuple[np.ndarray, list]:
    """An open-ended cylinder from ``a`` to ``b`` (its ends sit inside the joint spheres)."""
    axis = b - a
    length = np.linalg.norm(axis)
    axis = axis / length
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    ang = 2 * np.pi * np.arange(n) / n
    ring = radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
    verts = np.concatenate([a + ring, b + ring])
    faces = [(k, (k + 1) % n, n + (k + 1) % n, n + k) for k in range(n)]
    return verts, faces


# ---------------------------------------------------------------- where the parts go

def _joint_positions(character) -> tuple[dict[str, int], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Canonical joint -> bone index, rest world position, and tip position (metres)."""
    sk = character.skeleton
    found = character.rig_map.resolve(sk)
    rest_pos, rest_q = sk.rest_world()
    pos = {c: rest_pos[j] for c, j in found.items()}
    tips = {}
    for c, j in found.items():
        tip = character.rig_map.tip_index(c, sk)
        if isinstance(tip, (int, np.integer)):
            tips[c] = rest_pos[tip]
        elif j in sk.end_sites:
            from fva_blender.core import rotations as rot
            tips[c] = rest_pos[j] + rot.rotate(rest_q[j], sk.end_sites[j])
    return found, pos, tips


def skeleton_parts(character) -> list[tuple[str, np.ndarray, list]]:
    """``[(bone name, vertices (V, 3) world metres, faces)]`` for the capsule skeleton."""
    found, pos, tips = _joint_positions(character)
    h = float(character.height_m)
    names = character.skeleton.names
    parts = []
    for c0, c1 in SKELETON_SEGMENTS:
        if c0 not in found:
            continue
        a = pos[c0]
        b = tips.get(c0) if c1 == _TIP else pos.get(c1)
        if b is None or np.linalg.norm(b - a) < 1e-3 * h:
            continue
        radius = (0.028 if c0 in TORSO else 0.018) * h
        parts.append((names[found[c0]], *cylinder(a, b, radius)))
    for c, p in pos.items():
        if c in ("head", "hips") or c.endswith("_toe"):
            continue
        radius = (0.034 if c in TORSO else 0.026) * h
        parts.append((names[found[c]], *uv_sphere(p, radius)))
    head_top = tips.get("head", pos["head"] + [0, 0, 0.12 * h])
    centre = 0.5 * (pos["head"] + head_top)
    parts.append((names[found["head"]], *uv_sphere(centre, max(0.065 * h, 0.5 * np.linalg.norm(head_top - pos["head"])),
                                                    16, 12)))
    parts.append((names[found["hips"]], *uv_sphere(pos["hips"], 0.045 * h)))
    return parts


def point_parts(character) -> list[tuple[str, np.ndarray, list]]:
    """``[(bone name, vertices, faces)]``: 15 small spheres (see ``POINT_JOINTS``)."""
    return [part for _, part in _labelled_points(character)]


def _labelled_points(character) -> list[tuple[str, tuple[str, np.ndarray, list]]]:
    """``point_parts`` with the canonical joint of each sphere (``POINT_JOINTS`` order)."""
    found, pos, tips = _joint_positions(character)
    h = float(character.height_m)
    names = character.skeleton.names
    parts = []
    for c in POINT_JOINTS:
        if c == "head_centre":
            top = tips.get("head", pos["head"] + [0, 0, 0.12 * h])
            parts.append((c, (names[found["head"]], *uv_sphere(0.5 * (pos["head"] + top), 0.022 * h))))
        elif c in found:
            parts.append((c, (names[found[c]], *uv_sphere(pos[c], 0.022 * h))))
    return parts


# ---------------------------------------------------------------- Blender objects

@dataclass(frozen=True)
class Part:
    """Where one part's vertices sit in the style mesh, so the fast path can find it again.

    kind : "sphere" (centre = mean of its vertices) or "cylinder" (ends = means of its two rings).
    start, stop : vertex index range.  radius_m : world radius at rest.
    """

    kind: str
    start: int
    stop: int
    radius_m: float


@dataclass
class Figure:
    """The geometry a style added: the mesh object and its parts (empty for ``character``).

    labels : the canonical joint of each part, for ``points`` (``POINT_JOINTS`` names), else empty.
    """

    objects: list
    parts: list[Part]
    labels: list[str] = field(default_factory=list)


def rigid_mesh(name: str, parts: list[tuple[str, np.ndarray, list]], rig: bpy.types.Object,
               mat: bpy.types.Material) -> tuple[bpy.types.Object, list[Part]]:
    """One mesh object from ``parts``, each part weighted 1.0 to its bone, deformed by ``rig``.

    Vertices are given in world metres and stored in the armature's object space (the Xbot
    armature has scale 0.01), with the mesh parented to the rig at identity.
    """
    world_to_rig = np.linalg.inv(np.array(rig.matrix_world))
    verts, faces, groups, table = [], [], {}, []
    offset = 0
    for bone, v, f in parts:
        vh = np.c_[v, np.ones(len(v))] @ world_to_rig.T
        verts.append(vh[:, :3])
        faces.extend(tuple(i + offset for i in face) for face in f)
        groups.setdefault(bone, []).extend(range(offset, offset + len(v)))
        is_cylinder = len(f) > 0 and len(f[0]) == 4 and len(v) == 2 * len(f)
        if is_cylinder:
            radius = float(np.linalg.norm(v[0] - v[: len(v) // 2].mean(axis=0)))
        else:
            radius = float(np.linalg.norm(v - v.mean(axis=0), axis=1).max())
        table.append(Part("cylinder" if is_cylinder else "sphere", offset, offset + len(v), radius))
        offset += len(v)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.concatenate(verts).tolist(), [], faces)
    mesh.materials.append(mat)
    for poly in mesh.polygons:
        poly.use_smooth = True
    ob = bpy.data.objects.new(name, mesh)
    for collection in rig.users_collection:
        collection.objects.link(ob)
    ob.parent = rig
    for bone, idx in groups.items():
        if bone not in rig.data.bones:
            raise RenderError(f"bone '{bone}' is not in armature '{rig.name}'")
        rig.data.bones[bone].use_deform = True
        ob.vertex_groups.new(name=bone).add(idx, 1.0, "REPLACE")
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = rig
    mod.use_vertex_groups, mod.use_bone_envelopes = True, False
    return ob, table


def hide_body(character) -> None:
    """The character's own meshes out of the render (a figure style draws in their place)."""
    for mesh in character.meshes:
        mesh.hide_render = True


def apply_style(character, style: str) -> Figure:
    """Make ``character`` render in ``style``; returns the geometry added (none for ``character``)."""
    check_style(style)
    if style == "character":
        return Figure([], [])
    hide_body(character)
    if style == "skeleton":
        mat = material("Skeleton", SKELETON_COLOUR, roughness=0.5)
        ob, parts = rigid_mesh(f"{character.name}_skeleton", skeleton_parts(character), character.rig, mat)
    else:
        mat = material("PointLight", POINT_COLOUR, emission=1.0)
        labelled = _labelled_points(character)
        ob, parts = rigid_mesh(f"{character.name}_points", [p for _, p in labelled], character.rig, mat)
        return Figure([ob], parts, [label for label, _ in labelled])
    return Figure([ob], parts)
