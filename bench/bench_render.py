"""Render speed: a whole ``fva render gait`` job against Blender's bare render of the same scene.

For each (engine, style) this runs, side by side in one go:

1. the whole job as a user runs it: ``fva render gait SRC --blend job.blend -o job.mp4`` in a fresh
   process (Python start, ``import bpy``, BVH read, retarget, character, scene, render, encode,
   sidecar, contact sheet), timed from outside;
2. the bare render: a fresh process opens the job's own ``job.blend`` (the same scene, frames and
   output settings) and only ``bpy.ops.render.render(animation=True)`` is timed.

The overhead ratio is (1) / (2); the target is <= 1.15. For ``--engine fast`` (OpenCV, no Blender
render) the bare time is the job's own drawing + encoding time from the sidecar.

    .venv/bin/python bench/bench_render.py                      # 640x480, Workbench styles + fast
    .venv/bin/python bench/bench_render.py --configs workbench:character,cycles:character --frames 24

Measured 2026-12-12 on the 2-core dev machine (shared; load average 1.4), 05_20_mb (274 frames at
30 fps) on model A, 640x480, best of 2 (job s / bare s / ratio / bare frames/s):
workbench character 31.97 / 30.87 / 1.036 / 8.9; skeleton 32.48 / 32.35 / 1.004 / 8.5;
points 26.47 / 24.96 / 1.060 / 11.0; fast skeleton 4.32 / 2.92 / 1.48 / 94; fast points
4.10 / 2.66 / 1.54 / 103. Cycles preview (16 spp, 12 frames): character 0.4, skeleton 0.5
frames/s; EEVEE preview (4 samples, 6 frames): 0.15 frames/s. The job's fixed cost (Python,
import bpy + scipy ~1.5 s, character ~0.6 s, sheet + sidecar ~0.3 s) is ~2.5 s, so the 1.15 target
holds once the bare render takes more than ~17 s (about 150 Workbench frames at 640x480).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BVH = REPO.parent / "shared" / "fixtures" / "cmu" / "05_20_mb.bvh"
DEFAULT_CONFIGS = "workbench:character,workbench:skeleton,workbench:points,fast:skeleton,fast:points"

BARE = r"""
import sys, time, bpy
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
scene = bpy.context.scene
scene.render.filepath = sys.argv[2]
t0 = time.perf_counter()
bpy.ops.render.render(animation=True)
print("BARE_SECONDS", time.perf_counter() - t0, scene.frame_end - scene.frame_start + 1, file=sys.stderr)
"""


def run_job(bvh: Path, engine: str, style: str, args, out_dir: Path) -> tuple[float, dict]:
    out = out_dir / f"{engine}_{style}.mp4"
    cmd = [sys.executable, "-c", "from fva_blender.cli import main; main()", "render", "gait", str(bvh),
           "--rig", args.rig, "--engine", engine, "--style", style, "--resolution", args.resolution,
           "-o", str(out)]
    if engine != "fast":
        cmd += ["--blend", str(out.with_suffix(".blend"))]
    if args.frames:
        cmd += ["--frames", str(args.frames)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=REPO, capture_output=True, env=dict(os.environ, FVA_NO_PROGRESS="1"))
    wall = time.perf_counter() - t0
    return wall, json.loads(out.with_suffix(".json").read_text())


def run_bare(blend: Path, out_dir: Path) -> tuple[float, int]:
    target = out_dir / "bare.mp4"
    proc = subprocess.run([sys.executable, "-c", BARE, str(blend), str(target)], check=True, cwd=REPO,
                          capture_output=True, text=True)
    line = [ln for ln in proc.stderr.splitlines() if ln.startswith("BARE_SECONDS")][-1]
    _, seconds, frames = line.split()
    target.unlink(missing_ok=True)
    return float(seconds), int(frames)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bvh", type=Path, default=DEFAULT_BVH)
    ap.add_argument("--rig", default="default")
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--frames", type=int, default=None, help="render only the first N frames")
    ap.add_argument("--configs", default=DEFAULT_CONFIGS, help="comma-separated engine:style pairs")
    ap.add_argument("--repeat", type=int, default=2,
                    help="runs of each (job, bare) pair, interleaved; the fastest of each is kept, since "
                         "other processes on a shared machine only ever add time")
    args = ap.parse_args()
    if not args.bvh.is_file():
        print(f"no such BVH: {args.bvh}", file=sys.stderr)
        return 2
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="fva_bench_") as tmp:
        out_dir = Path(tmp)
        for pair in args.configs.split(","):
            engine, style = pair.split(":")
            walls, bares = [], []
            for _ in range(max(1, args.repeat)):
                wall, doc = run_job(args.bvh, engine, style, args, out_dir)
                frames = doc["frames"]["count"]
                if engine == "fast":
                    bare = doc["timings_s"]["render_s"]
                else:
                    bare, bare_frames = run_bare(out_dir / f"{engine}_{style}.blend", out_dir)
                    assert bare_frames == frames, (bare_frames, frames)
                walls.append(wall)
                bares.append(bare)
            wall, bare = min(walls), min(bares)
            rows.append((engine, style, frames, wall, bare, wall / bare, frames / bare, frames / wall))
            print(f"  done {engine}:{style}", file=sys.stderr)
    print(f"\n{args.bvh.name} on rig '{args.rig}', {args.resolution}, {os.cpu_count()} cores, "
          f"best of {args.repeat}, load average before: {load0:.2f}\n")
    head = ("engine", "style", "frames", "job s", "bare s", "job/bare", "bare fps", "job fps")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for e, s, n, w, b, r, fb, fj in rows:
        print(f"| {e} | {s} | {n} | {w:.2f} | {b:.2f} | {r:.3f} | {fb:.1f} | {fj:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
