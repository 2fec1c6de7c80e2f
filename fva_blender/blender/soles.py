"""A character's sole geometry (``retarget.soles.SoleModel``), measured from its mesh at rest.

Built-in characters are measured from their definition: the numpy mannequin body that
``character.py`` skins (``mannequin.build_body``), so no Blender state is read. Imported rigs
are measured in Blender: the rest-pose mesh vertices weighted to the foot and toe bones (the mesh
data, which the armature deforms from, placed by the objects' transforms once ``character.py``
has reset the pose the file was saved in and moved a posed glTF back onto its bind pose).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fva_blender.blender import mannequin
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.soles import SIDES, SoleModel, sole_from_joints, sole_from_vertices


def definition_sole(rig: str | Path, skeleton: Skeleton, found: dict[str, int]) -> SoleModel:
    """The sole of a built-in character (``default``, ``default-b`` or a character TOML)."""
    body = mannequin.build_body(mannequin.load_definition(rig))
    weights = {b: body.weights[:, k] for k, b in enumerate(body.bones)}
    return sole_from_vertices(skeleton, found, body.vertices, weights, source="definition")


def _foot_bones(skeleton: Skeleton, found: dict[str, int]) -> list[str]:
    return [skeleton.names[found[f"{s}_{p}"]] for s in SIDES for p in ("foot", "toe") if f"{s}_{p}" in found]


def group_weights(ob, bones: list[str]) -> dict[str, np.ndarray]:
    """{bone: (V,) weight of ``ob``'s vertex group of that name} (zeros when it has none)."""
    index = {vg.index: vg.name for vg in ob.vertex_groups if vg.name in bones}
    cols = {b: np.zeros(len(ob.data.vertices)) for b in bones}
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group in index:
                cols[index[g.group]][v.index] = g.weight
    return cols


def mesh_sole(character) -> SoleModel:
    """The sole of an imported character: its meshes' rest vertices (world metres) weighted to the
    foot and toe bones; the joints' floor when no mesh is skinned to them."""
    import bpy  # noqa: F401  (only this function needs Blender)

    found = character.rig_map.resolve(character.skeleton)
    wanted = _foot_bones(character.skeleton, found)
    verts, weights = [], {b: [] for b in wanted}
    for ob in character.meshes:
        me = ob.data
        co = np.empty(3 * len(me.vertices), np.float32)
        me.vertices.foreach_get("co", co)
        mw = np.array(ob.matrix_world)
        verts.append(co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3])
        for b, col in group_weights(ob, wanted).items():
            weights[b].append(col)
    if not verts or not any(np.concatenate(w).any() for w in weights.values()):
        return sole_from_joints(character.skeleton, found)
    return sole_from_vertices(character.skeleton, found, np.concatenate(verts),
                              {b: np.concatenate(w) for b, w in weights.items()})


def character_sole(character) -> SoleModel:
    """The sole of any ``character.Character``: from its definition or from its mesh."""
    source = Path(character.source) if character.source else None
    if source is not None and source.suffix.lower() == ".toml":
        found = character.rig_map.resolve(character.skeleton)
        return definition_sole(source, character.skeleton, found)
    return mesh_sole(character)
