"""Bandai-Namco walk and wave rendered on model A, measured on the rendered rig (issue 17, case 1).

Their BVH zero pose is not a standing figure (every bone along +X), so before, `fva render gait`
refused them (no thigh and shin pointing down). Now they go through `render_gait` as any file
does, with no map written by hand (the rest is read from the posed frames, `retarget/posed.py`),
with the default `--feet lock`. The saved scene (`--blend`) is opened and evaluated in Blender:
the armature at every rendered frame, the skinned mesh at every 10th.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("bpy")

from fva_blender.blender import session  # noqa: E402

import bpy  # noqa: E402

from fva_blender.blender.animation import sample_world_pose  # noqa: E402
from fva_blender.blender.character import Character, evaluated_vertices, skeleton_of  # noqa: E402
from fva_blender.blender.jobs import render_gait  # noqa: E402
from fva_blender.blender.soles import group_weights  # noqa: E402
from fva_blender.retarget import quality as qm  # noqa: E402
from fva_blender.retarget.maps import load_map  # noqa: E402

pytestmark = pytest.mark.blender

WALK, WAVE = "bandai2_walk_normal_001.bvh", "bandai2_wave-right-hand_normal_001.bvh"


def _saved(result) -> Character:
    bpy.ops.wm.open_mainfile(filepath=str(result.blend))
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and any(m.type == "ARMATURE" for m in o.modifiers)]
    return Character(rig=rig, meshes=meshes, skeleton=skeleton_of(rig), rig_map=load_map("mixamo"), height_m=0.0,
                     name="saved")


def _heights_m(ch: Character, frames) -> np.ndarray:
    """Per frame: the top of the skin the head bone carries, above the lowest point of the body."""
    head = ch.skeleton.names[ch.rig_map.resolve(ch.skeleton)["head"]]
    carried = [np.flatnonzero(group_weights(ob, [head])[head] >= 0.75) for ob in ch.meshes]
    scene, out = bpy.context.scene, []
    for f in frames:
        scene.frame_set(int(f))
        dg = bpy.context.evaluated_depsgraph_get()
        verts = [evaluated_vertices(ob, dg) for ob in ch.meshes]
        top = max(float(v[i, 2].max()) for v, i in zip(verts, carried) if len(i))
        out.append(top - min(float(v[:, 2].min()) for v in verts))
    return np.array(out)


def _render_and_measure(other_dir, tmp_path, name: str) -> dict:
    result = render_gait(other_dir / name, rig="default", resolution=(160, 120), out_mp4=tmp_path / "clip.mp4",
                         blend=tmp_path / "clip.blend", fps=30.0)
    sidecar = json.loads(result.sidecar.read_text())
    ch = _saved(result)
    found = ch.rig_map.resolve(ch.skeleton)
    frames = np.arange(1, result.n_frames + 1)
    heads, quats = sample_world_pose(ch, frames)
    up = heads[:, found["head"]] - (heads[:, found["left_foot"]] + heads[:, found["right_foot"]]) / 2
    tilt = np.degrees(np.arccos(up[:, 2] / np.linalg.norm(up, axis=1)))
    top = heads[:, ch.skeleton.index("mixamorig:HeadTop_End")]
    return {"n_frames": result.n_frames, "source_frames": sidecar["source"]["frames"], "tilt_deg": tilt,
            "head_above_hips": heads[:, found["head"], 2] - heads[:, found["hips"], 2],
            "left": qm.left_stays_left(heads, quats[:, found["hips"]], ch.skeleton, found),
            "right_hand_over_top": heads[:, found["right_hand"], 2] - top[:, 2],
            "left_hand_over_top": heads[:, found["left_hand"], 2] - top[:, 2],
            "height_m": _heights_m(ch, frames[::10]),
            "travel_m": heads[-1, found["hips"], :2] - heads[0, found["hips"], :2]}


def test_bandai_walk_stands_upright_on_model_a(other_dir, tmp_path):
    r = _render_and_measure(other_dir, tmp_path, WALK)
    assert r["n_frames"] == r["source_frames"] == 273           # every frame of the file, at 30 fps
    assert r["tilt_deg"].max() < 20 and r["head_above_hips"].min() > 0.4, r["tilt_deg"].max()
    assert r["left"]["ok"], r["left"]
    assert np.all((1.5 <= r["height_m"]) & (r["height_m"] <= 1.9)), r["height_m"]
    assert np.linalg.norm(r["travel_m"]) > 5.0                  # it walks (9 s at ~1.2 m/s on a 1.78 m figure)


def test_bandai_wave_raises_the_right_hand_above_the_head(other_dir, tmp_path):
    r = _render_and_measure(other_dir, tmp_path, WAVE)
    assert r["n_frames"] == r["source_frames"] == 187
    assert r["tilt_deg"].max() < 15 and r["head_above_hips"].min() > 0.4, r["tilt_deg"].max()
    assert r["left"]["ok"], r["left"]
    assert np.all((1.5 <= r["height_m"]) & (r["height_m"] <= 1.9)), r["height_m"]
    above = r["right_hand_over_top"] > 0
    assert above.mean() > 0.5 and r["right_hand_over_top"].max() > 0.15, r["right_hand_over_top"].max()
    assert np.all(r["left_hand_over_top"] < -0.5)               # the other hand hangs
    assert np.linalg.norm(r["travel_m"]) < 0.2                  # and the figure stays where it is
