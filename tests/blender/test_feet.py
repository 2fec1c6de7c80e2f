"""Feet on the floor, measured on the skinned mesh Blender evaluates (issue 13 acceptance).

For each character (built-ins A and B, Xbot.glb, and an FBX exported from Xbot here), real CMU
walks are retargeted with ``feet="lock"``, written as the character's action and evaluated frame
by frame (no video: ``frame_set`` + the evaluated meshes' vertices, 90 consecutive frames at
30 fps): the lowest body point, the slide of the vertices touching the floor in each detected
stance, the knee angles from the posed bones, and the directions of the mapped segments outside
the legs against the uncleaned retarget. One job goes through ``render_gait`` with ``--blend``
and is measured on the saved scene.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("bpy")

from fva_blender.blender import session  # noqa: E402

import bpy  # noqa: E402

from fva_blender.blender.animation import apply_motion  # noqa: E402
from fva_blender.blender.character import Character, build_character, skeleton_of  # noqa: E402
from fva_blender.blender.footcheck import ground_track, stance_slides_m  # noqa: E402
from fva_blender.blender.soles import character_sole  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget.legik import knee_angle_deg  # noqa: E402
from fva_blender.retarget.maps import load_map  # noqa: E402
from fva_blender.retarget.solve import retarget  # noqa: E402

pytestmark = pytest.mark.blender

FPS = 30.0
N_FRAMES = 90
# Every walk of the fixtures (05_20 is a dance) on every character: ~1 s each.
WALKS = ("02_01_mb", "02_02_daz", "05_01_daz", "06_01_daz", "07_01_daz", "08_04_daz", "08_05_daz",
         "xia_neutral_01_000", "xia_old_13_000")
CHARACTERS = ("default", "default-b", "xbot", "xbot-fbx")
# Mapped segments outside the legs, as (joint, the joint its direction points to).
UPPER_SEGMENTS = (("spine", "spine1"), ("spine2", "neck"), ("neck", "head"), ("left_arm", "left_forearm"),
                  ("left_forearm", "left_hand"), ("right_arm", "right_forearm"), ("right_forearm", "right_hand"))


_FBX: dict = {}


def _rig_path(name: str, xbot_path, tmp_dir):
    """The character to build: a built-in name, Xbot.glb, or Xbot re-exported as FBX by Blender here
    (armature + skinned meshes, no animation; made once per session)."""
    if name == "xbot":
        return xbot_path
    if name != "xbot-fbx":
        return name
    if "path" not in _FBX:
        out = tmp_dir / "xbot.fbx"
        session.reset()
        build_character(xbot_path)
        with session.quiet():
            bpy.ops.export_scene.fbx(filepath=str(out), add_leaf_bones=False, bake_anim=False)
        _FBX["path"] = out
    return _FBX["path"]


def _directions(points: np.ndarray, found: dict, names) -> np.ndarray:
    d = np.stack([points[:, found[b]] - points[:, found[a]] for a, b in names], axis=1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _check_walk(ch: Character, sole, walk: str, cmu_dir) -> dict:
    src = read_bvh(cmu_dir / f"{walk}.bvh")
    off = retarget(src, ch.skeleton, target_map=ch.rig_map, fps=FPS).slice(0, N_FRAMES)
    lock = retarget(src, ch.skeleton, target_map=ch.rig_map, fps=FPS, feet="lock", sole=sole).slice(0, N_FRAMES)
    apply_motion(ch, lock)
    track = ground_track(ch, range(1, lock.n_frames + 1))
    low = track.lowest_m
    slides = stance_slides_m(track, lock.meta["feet"]["contacts"])
    knees = min(knee_angle_deg(*np.moveaxis(track.legs[s], 1, 0)).min() for s in ("left", "right"))
    found = ch.rig_map.resolve(ch.skeleton)
    # Bone heads as Blender poses them, against the numpy FK of the retarget without cleanup.
    scene, mw = bpy.context.scene, np.array(ch.rig.matrix_world)
    frames = range(0, lock.n_frames, 15)
    heads = []
    for f in frames:
        scene.frame_set(f + 1)
        h = np.array([list(pb.head) + [1.0] for pb in (ch.rig.pose.bones[n] for n in ch.skeleton.names)])
        heads.append((h @ mw.T)[:, :3])
    blender_dirs = _directions(np.array(heads), found, UPPER_SEGMENTS)
    source_dirs = _directions(off.fk()[0][list(frames)], found, UPPER_SEGMENTS)
    angle = np.degrees(np.arccos(np.clip(np.sum(blender_dirs * source_dirs, axis=-1), -1, 1))).max()
    return {"within": float(np.mean(np.abs(low) <= 0.015)), "lowest": float(low.min()),
            "slide": float(np.mean(slides)), "n_stances": len(slides), "knee": float(knees), "angle": float(angle)}


@pytest.mark.parametrize("name", CHARACTERS)
def test_feet_meet_the_floor_on_the_skinned_mesh(name, cmu_dir, request, tmp_path_factory):
    xbot_path = request.getfixturevalue("xbot_path") if name.startswith("xbot") else None
    rig = _rig_path(name, xbot_path, tmp_path_factory.mktemp("rig"))
    session.reset()
    ch = build_character(rig)
    sole = character_sole(ch)
    assert sole.source == ("definition" if name.startswith("default") else "mesh")
    for walk in WALKS:
        r = _check_walk(ch, sole, walk, cmu_dir)
        where = f"{name} / {walk}: {r}"
        assert r["within"] >= 0.95 and r["lowest"] >= -0.02, where
        assert r["n_stances"] >= 3 and r["slide"] <= 0.01, where
        assert r["knee"] >= 2.0, where
        assert r["angle"] < 0.01, where


def test_render_gait_records_feet_and_the_saved_scene_stands(cmu_dir, tmp_path):
    from fva_blender.blender.jobs import render_gait

    out = tmp_path / "walk.mp4"
    result = render_gait(cmu_dir / "02_01_mb.bvh", rig="default", resolution=(160, 120), out_mp4=out,
                         blend=tmp_path / "walk.blend", max_frames=24, fps=FPS)
    doc = json.loads(result.sidecar.read_text())
    feet = doc["feet"]
    assert feet["mode"] == "lock" and feet["sole"]["source"] == "definition"
    assert feet["contacts"]["left"] and feet["contacts"]["right"]
    assert all(0 <= a < b <= result.n_frames for runs in feet["contacts"].values() for a, b in runs)
    bpy.ops.wm.open_mainfile(filepath=str(result.blend))
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and any(m.type == "ARMATURE" for m in o.modifiers)]
    ch = Character(rig=rig, meshes=meshes, skeleton=skeleton_of(rig), rig_map=load_map("mixamo"), height_m=0.0,
                   name="saved")
    track = ground_track(ch, range(1, result.n_frames + 1))
    assert np.all(np.abs(track.lowest_m) <= 0.015), track.lowest_m
