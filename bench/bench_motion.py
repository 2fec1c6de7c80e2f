"""Motion-core speed against Blender, side by side in one run (issue 2 targets).

1. Parse + FK of a 2000-frame CMU file: fva's numpy reader vs ``bpy.ops.import_anim.bvh``
   (target: >= 20x faster).
2. Retargeting a 600-frame clip onto the Mixamo skeleton, parsing excluded: fva's numpy solve vs
   Blender's constraint-and-bake approach (Copy Rotation/Location onto helper bones, then
   ``bpy.ops.nla.bake``) on the same clip and target (target: >= 20x faster). The bake's result
   is checked against ours (bone-tail disagreement) so the two do the same work.
3. The footskate cleanup (issue 13): the same retarget with ``feet="off"`` and ``feet="lock"``
   side by side (target: the cleanup adds <= 20 %). Measured 2026-12-15 with
   ``.venv/bin/python bench/bench_motion.py --repeat 10 --clock cpu`` on the shared 2-core machine
   (other jobs running; best of 10 per side, so one run's figure moves by a few %), three runs
   alternating with the code before the cleanup's speed work (e66dfaf): before, off 10.0-10.4 ms,
   lock 12.8-13.2 ms, the cleanup adding 26.7-29.0 % (2.8-2.9 ms; earlier runs that day 20-25 %);
   after, off 10.0-10.5 ms, lock 11.7-12.3 ms, adding 16.5-17.5 % (1.7-1.8 ms; other runs of
   nearly the final code 14.4-21.0 %). The output is unchanged (tests/test_footskate_regression.py).
   The lead's runs of the merged code, 18:44-18:50 on the otherwise idle machine: best-of figures
   22.6, 18.9, 15.2, 18.8, 16.9, 18.1, 20.9, 21.6, 20.3, 17.0 % (median 18.85 %); the second figure,
   the median of the ten paired off/lock repeats (each pair back to back, so less disturbed by
   load), 18.1, 20.6, 17.9, 16.4, 18.2 % with --clock cpu and 16.8, 19.6 % with --clock wall.

Run:  .venv/bin/python bench/bench_motion.py [--repeat 5]
Uses ../shared/fixtures/cmu/05_20_mb.bvh (1095 frames, tiled to 2000) when present, else the
project's own mocap/default_walk.bvh.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fva_blender.core import rotations as rot  # noqa: E402
from fva_blender.core.motion import BVH_TO_WORLD, change_basis  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.retarget.detect import detect_map  # noqa: E402
from fva_blender.retarget.solve import (  # noqa: E402
    leg_length, load_rig_skeleton, retarget, segment_directions,
)

FIXTURE = REPO.parent / "shared" / "fixtures" / "cmu" / "05_20_mb.bvh"
OWN = REPO / "mocap" / "default_walk.bvh"


def tiled_bvh(src: Path, n_frames: int, out: Path) -> Path:
    """``src`` with its frame lines repeated up to ``n_frames`` (header rewritten)."""
    lines = src.read_text().replace("\r\n", "\n").split("\n")
    m = lines.index("MOTION")
    rows = [ln for ln in lines[m + 3:] if ln.strip()]
    rows = (rows * (n_frames // len(rows) + 1))[:n_frames]
    out.write_text("\n".join(lines[:m + 1] + [f"Frames: {n_frames}", lines[m + 2]] + rows) + "\n")
    return out


# Each figure is the best of the repeats. --clock cpu uses this process's CPU time instead of
# wall time: the measured work is single-threaded on both sides, and CPU time is less disturbed
# by other load on a shared 2-core machine (wall time is the default: it is what a user waits).
clock = time.perf_counter


def timed(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return min(times)


def ours_parse_fk(path: Path) -> None:
    read_bvh(path).fk()


def blender_import(bpy, path: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    t = clock()
    bpy.ops.import_anim.bvh(filepath=str(path))
    return clock() - t


def build_target_armature(bpy, target, name="Target"):
    from mathutils import Matrix
    arm = bpy.data.armatures.new(name)
    ob = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    rest_pos, rest_q = target.rest_world()
    mats = rot.to_matrix(rest_q)
    for j, n in enumerate(target.names):
        eb = arm.edit_bones.new(n)
        eb.head, eb.tail = (0, 0, 0), (0, 0.05, 0)
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = mats[j], rest_pos[j]
        eb.matrix = Matrix(m.tolist())
        eb.length = 0.05
        if target.parents[j] >= 0:
            eb.parent = arm.edit_bones[target.names[target.parents[j]]]
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in ob.pose.bones:
        pb.rotation_mode = "QUATERNION"
    return ob


def blender_bake(bpy, src_path: Path, source, target, tmap) -> tuple[float, float, object]:
    """Constraint-and-bake retarget; returns (setup s, bake s, target object)."""
    from mathutils import Matrix
    bpy.ops.wm.read_factory_settings(use_empty=True)
    smap = detect_map(source.skeleton)
    sz = change_basis(source, BVH_TO_WORLD)
    s_found = smap.resolve(sz.skeleton)
    s_rest_pos, s_rest_q = sz.skeleton.rest_world()
    s_dirs = segment_directions(sz.skeleton, smap, s_found, s_rest_pos, s_rest_q)
    t_found = tmap.resolve(target)
    t_rest_pos, t_rest_q = target.rest_world()
    t_dirs = segment_directions(target, tmap, t_found, t_rest_pos, t_rest_q)
    scale = leg_length(target, t_found, t_rest_pos) / leg_length(sz.skeleton, s_found, s_rest_pos)
    bpy.ops.import_anim.bvh(filepath=str(src_path), global_scale=scale, rotate_mode="NATIVE")
    src_ob = bpy.context.view_layer.objects.active
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, source.n_frames
    tgt = build_target_armature(bpy, target)
    t0 = clock()
    # Helper bones on the source: parented to the source joint, rest = A_b * Rest_b (world).
    bpy.context.view_layer.objects.active = src_ob
    bpy.ops.object.mode_set(mode="EDIT")
    helpers = {}
    for c, tj in t_found.items():
        sj = s_found.get(c)
        if sj is None:
            continue
        name = f"helper_{c}"
        eb = src_ob.data.edit_bones.new(name)
        eb.head, eb.tail = (0, 0, 0), (0, 0.05, 0)
        m = np.eye(4)
        align = rot.between(t_dirs[c], s_dirs[c])
        m[:3, :3] = rot.to_matrix(rot.mul(align, t_rest_q[tj]))
        m[:3, 3] = t_rest_pos[tj]
        eb.matrix = Matrix(m.tolist())
        eb.length = 0.05
        eb.parent = src_ob.data.edit_bones[source.skeleton.names[sj]]
        eb.use_deform = False
        helpers[target.names[tj]] = name
    bpy.ops.object.mode_set(mode="OBJECT")
    for bone, helper in helpers.items():
        con = tgt.pose.bones[bone].constraints.new("COPY_ROTATION")
        con.target, con.subtarget = src_ob, helper
    hips = target.names[t_found["hips"]]
    con = tgt.pose.bones[hips].constraints.new("COPY_LOCATION")
    con.target, con.subtarget = src_ob, source.skeleton.names[s_found["hips"]]
    setup = clock() - t0
    bpy.context.view_layer.objects.active = tgt
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob is tgt)
    bpy.ops.object.mode_set(mode="POSE")
    t1 = clock()
    bpy.ops.nla.bake(frame_start=1, frame_end=source.n_frames, only_selected=False, visual_keying=True,
                     clear_constraints=True, bake_types={"POSE"}, channel_types={"LOCATION", "ROTATION"})
    bake = clock() - t1
    bpy.ops.object.mode_set(mode="OBJECT")
    return setup, bake, tgt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = ap.parse_args()
    global clock
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    src = FIXTURE if FIXTURE.is_file() else OWN
    import bpy  # noqa: F401  (imported once, like a real session)
    from fva_blender.blender.session import quiet
    with tempfile.TemporaryDirectory() as tmp:
        big = tiled_bvh(src, 2000, Path(tmp) / "clip2000.bvh")
        clip = tiled_bvh(src, 601, Path(tmp) / "clip600.bvh")   # 600 frames after the T-pose drop
        # Interleaved, best of N each: right after `import bpy` the process runs slower for a
        # while (measured: 41 vs 29 ms for the same parse), so neither side may run only then.
        t_ours, t_bl = float("inf"), float("inf")
        for _ in range(args.repeat):
            t_ours = min(t_ours, timed(lambda: ours_parse_fk(big), 1))
            with quiet():
                t_bl = min(t_bl, blender_import(bpy, big))
        print(f"source: {src.name} tiled to 2000 frames; {args.clock} clock, best of {args.repeat}")
        print(f"{'parse + FK, 2000 frames':44s} fva {t_ours * 1e3:8.1f} ms | Blender import_anim.bvh "
              f"{t_bl * 1e3:8.1f} ms | ratio {t_bl / t_ours:6.1f}x (target >= 20x)")
        source = read_bvh(clip, keep_tpose=False)
        target, tmap = load_rig_skeleton("mixamo")
        ours = retarget(source, target, target_map=tmap, floor=False)
        t_rt = t_rt_floor = t_rt_lock = float("inf")
        runs, paired = [], []
        for _ in range(args.repeat):          # interleaved with the bake, as above
            t_rt = min(t_rt, timed(lambda: retarget(source, target, target_map=tmap, floor=False), 1))
            off = timed(lambda: retarget(source, target, target_map=tmap), 1)
            lock = timed(lambda: retarget(source, target, target_map=tmap, feet="lock"), 1)
            t_rt_floor, t_rt_lock = min(t_rt_floor, off), min(t_rt_lock, lock)
            paired.append(lock / off)       # the two sides back to back: less disturbed by other load
            with quiet():
                runs.append(blender_bake(bpy, clip, read_bvh(clip, keep_tpose=True), target, tmap))
        setup, bake = min((r[0], r[1]) for r in runs)
        tgt = runs[-1][2]            # the earlier runs' objects are gone with the factory reset
        found = tmap.resolve(target)
        # The Blender importer keeps the T-pose frame: its frame k+1 is our frame k.
        dis = bake_disagreement_deg_shifted(bpy, tgt, ours, found)
        t_b = setup + bake
        print(f"{'retarget 600 frames (no parsing)':44s} fva {t_rt * 1e3:8.1f} ms | constraints + nla.bake "
              f"{t_b * 1e3:8.1f} ms (setup {setup * 1e3:.0f} + bake {bake * 1e3:.0f}) | ratio "
              f"{t_b / t_rt:6.1f}x (target >= 20x)")
        print(f"{'  with feet-on-floor pass':44s} fva {t_rt_floor * 1e3:8.1f} ms | ratio {t_b / t_rt_floor:6.1f}x")
        print(f"{'  footskate cleanup: feet=off vs feet=lock':44s} off {t_rt_floor * 1e3:8.1f} ms | lock "
              f"{t_rt_lock * 1e3:8.1f} ms | cleanup adds {100 * (t_rt_lock / t_rt_floor - 1):5.1f} % (target <= 20 %)")
        print(f"{'    the same, median of paired repeats':44s} cleanup adds {100 * (np.median(paired) - 1):5.1f} % "
              f"(range {100 * (min(paired) - 1):.1f}-{100 * (max(paired) - 1):.1f} %)")
        print(f"{'  bake vs fva bone directions':44s} largest disagreement {dis:.4f} deg over sampled frames")


def bake_disagreement_deg_shifted(bpy, tgt, ours, found) -> float:
    frames = list(range(0, ours.n_frames, max(1, ours.n_frames // 12)))
    pos, _ = ours.fk()
    worst = 0.0
    pairs = (("left_arm", "left_forearm"), ("left_forearm", "left_hand"), ("right_upleg", "right_leg"),
             ("right_leg", "right_foot"), ("left_upleg", "left_leg"), ("right_arm", "right_forearm"))
    for f in frames:
        bpy.context.scene.frame_set(f + 2)
        for a, b in pairs:
            ha = np.array(tgt.pose.bones[ours.skeleton.names[found[a]]].head)
            hb = np.array(tgt.pose.bones[ours.skeleton.names[found[b]]].head)
            u, v = hb - ha, pos[f, found[b]] - pos[f, found[a]]
            cos = np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v)
            worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1)))))
    return worst


if __name__ == "__main__":
    main()
