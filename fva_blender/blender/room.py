"""Simple room geometry for scenario renders: walls, door frames, furniture and walking people.

Every static obstacle of the scenario becomes a box of its footprint and height; each door gets
a lintel from the door's height up to the wall's; people are capsule-like props (a cylinder and
a head sphere) keyed along their simulated paths. Colours per kind, so the agent stays easy to
tell from the room.
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy
import numpy as np

from fva_blender.blender.scene import key_object, material

COLOURS = {"wall": (0.93, 0.92, 0.88), "door_frame": (0.45, 0.30, 0.18), "furniture": (0.55, 0.42, 0.30),
           "lintel": (0.93, 0.92, 0.88), "person": (0.35, 0.45, 0.55)}


def _box(scene, name: str, x0, y0, z0, x1, y1, z1, mat):
    mesh = bpy.data.meshes.new(name)
    v = [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh.from_pydata(v, [], faces)
    mesh.materials.append(mat)
    ob = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(ob)
    return ob


def add_room(scene, scenario) -> list:
    """Boxes for the scenario's obstacles and door lintels; returns the objects."""
    mats = {k: material(f"Room_{k}", c) for k, c in COLOURS.items()}
    made = [_box(scene, f"Room_{b.name}", b.x0, b.y0, 0.0, b.x1, b.y1, b.height_m, mats[b.kind])
            for b in scenario.obstacles]
    walls = [b for b in scenario.obstacles if b.kind == "wall"]
    top = max((b.height_m for b in walls), default=2.5)
    for d in scenario.doors:
        if d.height_m < top:
            made.append(_box(scene, f"Room_{d.name}_lintel", d.x0, d.y0, d.height_m, d.x1, d.y1, top, mats["lintel"]))
    return made


def add_people(scene, scenario, people_xy: np.ndarray, frame_start: int = 1) -> list:
    """A prop per person, keyed every frame along ``people_xy (P, F, 2)``."""
    mat = material("Room_person", COLOURS["person"])
    made = []
    for i, person in enumerate(scenario.people):
        bpy.ops.mesh.primitive_cylinder_add(radius=person.radius_m * 0.8, depth=person.height_m * 0.85,
                                            location=(0, 0, person.height_m * 0.425))
        body = bpy.context.active_object
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.11, location=(0, 0, person.height_m - 0.12))
        head = bpy.context.active_object
        for part in (body, head):
            part.data.materials.append(mat)
        root = bpy.data.objects.new(f"Person_{person.name}", None)
        scene.collection.objects.link(root)
        body.parent = head.parent = root
        xy = np.asarray(people_xy[i], float)
        key_object(root, "location", np.c_[xy, np.zeros(len(xy))], frame_start)
        made.append(root)
    return made
