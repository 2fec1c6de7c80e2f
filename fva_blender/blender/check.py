"""``fva mocap check`` inside Blender: each motion on each character, measured on the rendered figure.

``check_pairs(pairs, options, tile_dir)`` runs in this process (bpy): per character (built once,
kept for its motions: ``reuse.reused_character``) it measures the sole and the standing head at
idle, then per motion retargets with ``--feet lock`` and ``--feet off``, writes each as the
character's action and evaluates every checked frame: the skinned meshes' lowest and highest
point and the posed armature. The verdicts are ``retarget.pair_checks``. A few frames of the
locked clip are rendered (Workbench preview, side camera) as PNG tiles for the sheet.

``python -m fva_blender.blender.check -`` runs a share of the pairs in a fresh interpreter (JSON
on stdin, one JSON line per pair on stdout): ``check_matrix`` starts one per ``--jobs`` slot.
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import json
import os
import sys
import time
import traceback
from pathlib import Path

import bpy
import numpy as np

from fva_blender.blender import qa, styles
from fva_blender.blender import render as rd
from fva_blender.blender import scene as stage
from fva_blender.blender.animation import PoseReader, apply_motion
from fva_blender.blender.jobs import RenderOptions, stage_spec
from fva_blender.blender.reuse import forget, reused_character
from fva_blender.blender.soles import character_sole
from fva_blender.errors import FVAError
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget import pair_checks as pc
from fva_blender.retarget.pair_checks import CheckOptions
from fva_blender.retarget.footskate import levelled_reference
from fva_blender.retarget.solve import retarget_with_reference


def _evaluate(character, n: int, with_pose: bool):
    """(n, 2) lowest and highest mesh point at frames 1..n of the animation, and the posed
    armature's heads and orientations when ``with_pose``."""
    scene = bpy.context.scene
    reader = PoseReader(character) if with_pose else None
    ext = np.empty((n, 2))
    for k in range(n):
        scene.frame_set(k + 1)
        ext[k] = qa.body_extent(character)
        if reader is not None:
            reader.read()
    return ext, (reader.result() if reader is not None else None)


def _render_tiles(character, lock, options: CheckOptions, tile_dir: Path, stem: str) -> list[str]:
    """Render the sheet's frames of the locked clip (already the character's action) as PNGs."""
    scene = bpy.context.scene
    look = styles.check_style("character")
    render = RenderOptions(resolution=tuple(options.resolution), fps=options.fps, camera="side", follow=True)
    stage.setup_stage(scene, stage_spec(render, look), lock.fk()[0], character.height_m)
    rd.configure_engine(scene, "workbench", "preview", flat=look.flat)
    im = scene.render.image_settings
    im.media_type, im.file_format, im.color_mode = "IMAGE", "PNG", "RGB"
    scene.render.use_file_extension = False
    out = []
    for f in pc.sheet_picks(lock.n_frames, options.sheet_frames):
        scene.frame_set(f)
        path = tile_dir / f"{stem}_{f:04d}.png"
        scene.render.filepath = str(path)
        with session.quiet():
            bpy.ops.render.render(write_still=True)
        out.append(str(path))
    return out


def _pair(character, rig: str, sole, head: dict, source, options: CheckOptions, tile_dir: Path, stem: str) -> dict:
    """Every check of one motion on ``character`` (see the module doc)."""
    sk, rig_map = character.skeleton, character.rig_map
    try:
        lock, off = retarget_with_reference(source, sk, target_map=rig_map, fps=options.fps, feet="lock", sole=sole)
    except FVAError as exc:         # the table names the motion already: the message without its path
        why = exc.message if exc.path == source.meta.get("path") else str(exc)
        return {"checks": {"retargeted": {"ok": False, "reason": why}}, "frames": 0, "tiles": []}
    n = min(options.frames, lock.n_frames)
    feet = lock.meta["feet"]
    reference = levelled_reference(off, feet).slice(0, n)
    lock, off = lock.slice(0, n), off.slice(0, n)
    reused_character(rig)           # the previous pair's stage and actions out, the rig at rest
    apply_motion(character, off)
    top_off = _evaluate(character, n, False)[0][:, 1]
    floor_taken = off.root_positions[:, 2] - reference.root_positions[:, 2]
    apply_motion(character, lock)
    ext, (heads, quats) = _evaluate(character, n, True)
    found = rig_map.resolve(sk)
    checks = {"retargeted": {"ok": True},
              "left_stays_left": pc.left_stays_left(heads, quats, sk, found),
              "facing": pc.upright_and_facing(heads, quats, sk, found),
              "height": pc.figure_height(character.height_m, ext[:, 0], ext[:, 1]),
              "floor": pc.floor_contact(ext[:, 0]),
              "posture": pc.posture_kept(ext[:, 1], top_off - floor_taken, top_off),
              "head_level": head}
    tiles = _render_tiles(character, lock, options, tile_dir, stem)
    return {"checks": checks, "frames": int(n), "tiles": tiles,
            "feet": {k: feet[k] for k in ("hips_lowered_max_m", "hips_lowered_limit_m", "pins_given_way_frames",
                                         "floor_level_m") if k in feet}}


def _character_facts(rig: str):
    """The character for ``rig`` with its sole and idle head, or the reason it cannot be checked."""
    try:
        character = reused_character(rig)
        if not character.meshes:
            return None, None, None, "the file has no mesh skinned to its armature (an animation without skin?)"
        sole = character_sole(character)
        head = qa.standing_head(character)
    except FVAError as exc:
        return None, None, None, f"the character cannot be used: {exc}"
    return character, sole, head, None


def check_pairs(pairs: list[dict], options: CheckOptions, tile_dir: str | Path, on_result=None) -> list[dict]:
    """Run ``pairs`` (``{"key", "motion", "rig"}``) in this process; a result dict per pair (with
    its ``key``), passed to ``on_result`` as each finishes."""
    tile_dir = Path(tile_dir)
    by_rig: dict[str, list[dict]] = {}
    for p in pairs:
        by_rig.setdefault(p["rig"], []).append(p)
    sources: dict[str, object] = {}
    results = []
    for rig, todo in by_rig.items():
        character, sole, head, why = _character_facts(rig)
        for p in todo:
            t0 = time.perf_counter()
            if why is not None:
                r = {"checks": {"retargeted": {"ok": False, "reason": why}}, "frames": 0, "tiles": []}
            else:
                if p["motion"] not in sources:
                    sources[p["motion"]] = read_bvh(p["motion"])
                r = _pair(character, rig, sole, head, sources[p["motion"]], options, tile_dir, p["key"])
            ok, failed = pc.verdict(r["checks"])
            r.update(key=p["key"], ok=ok, failed=failed, seconds=round(time.perf_counter() - t0, 3),
                     rest_height_m=None if character is None else round(character.height_m, 4),
                     rest_from_bind=None if character is None else character.rest_from_bind)
            results.append(r)
            if on_result is not None:
                on_result(r)
    forget()
    return results


def main(argv: list[str]) -> int:
    """Worker entry: ``{"pairs": [...], "options": {...}, "tiles": DIR}`` on stdin or in a file."""
    os.environ.setdefault("FVA_NO_PROGRESS", "1")
    text = sys.stdin.read() if len(argv) < 2 or argv[1] == "-" else Path(argv[1]).read_text(encoding="utf-8")
    task = json.loads(text)
    options = CheckOptions.from_dict(task["options"])
    try:
        check_pairs(task["pairs"], options, task["tiles"], on_result=lambda r: print(json.dumps(r), flush=True))
    except Exception:           # a bug: the parent reports the pairs that never came back
        traceback.print_exc()
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
