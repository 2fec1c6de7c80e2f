"""Batch speed: the validation set on each executor, a 49-gait skeleton set, and the batch overhead.

Runs, in one go, the real CLI in fresh processes (timed from outside):

1. ``fva stimuli render scenes/validation.toml`` at preview quality (Workbench, 640x480) with
   ``--jobs 1``, ``--jobs 2`` and ``--dask-local 2``, each into its own empty folder; reports the
   wall time, the speed-up over ``--jobs 1``, whether the three runs are byte-identical, and the
   per-stimulus breakdown (frames, agents, Blender's render seconds, the whole job's seconds);
2. ``fva stimuli skeletons`` over 49 BVH files (the CMU fixtures repeated under 49 names) with
   ``--engine fast`` and the default ``--jobs`` (the cores this process may use).

Batch overhead = everything but Blender's own rendering (``render_s`` in each job record: the
``render(animation=True)`` call, or the fast path's drawing + encoding), as a share of the time the
workers were busy: ``1 - sum(render_s) / (workers * wall)``. Targets: validation <= 5 min,
skeletons <= 60 s, overhead <= 10 %.

    .venv/bin/python bench/bench_stimuli.py                   # everything (~10 min on an idle 2-core box)
    .venv/bin/python bench/bench_stimuli.py --frames 20       # a shorter validation pass
    .venv/bin/python bench/bench_stimuli.py --skip-validation # only the 49-gait skeleton set

Measured 2026-12-19 23:00-23:20, 49-gait skeleton set only, this tree against a worktree of the
commit before that day's work (ca149b7), each run in turn (PYTHONPATH=<tree>), load average 1-4:
after the fast path's per-frame savings (the empty frame copied, not filled; frames drawn in RGB;
part ends from one matrix product; a frame's parts sized at once; the horizon once per camera;
all byte-identical on the ten CMU fixtures, skeleton and points, in place and --across):
37.9 / 39.0 s wall (drawing+encoding 48.9 / 50.6 s, overhead 35 %) against ca149b7's 65.8 / 67.5 s
(101-103 s, 23 %): x0.58. Before those savings the two trees were level (54.7 / 52.5 s against
55.4 / 52.2 s). This machine is slower at this set than the one of 2026-12-15 below (ca149b7 took
35.6 s there), so the ratio is the figure to compare.

Measured 2026-12-15 18:47-18:57, a whole run of this script on the otherwise idle machine (load
average 0.8 at the start), after the fast path's single evaluation pass, the contact sheet from
the encoder's pictures, x264 on one thread, figure reuse and thread-slot executors:
- 49-gait skeleton set, fast, --jobs 2: 35.6 s wall, drawing+encoding 55.2 s, overhead 22.4 %
  (other runs that hour, shared with a helper's benchmarks: 32.5-37.9 s wall, 20.4-23.8 %).
- validation set, full length, preview 640x480: --jobs 1 191.2 s, --jobs 2 156.8 s (x1.22: a
  Workbench render already keeps both cores busy), --dask-local 2 179.2 s (x1.07); overhead
  5.9 % / 6.6 % / 6.0 %; byte-identical outputs. Per stimulus (--jobs 1, render s / job s):
  gait_1 13.4/13.7, gait_2 13.9/14.4, gait_3 13.5/13.9, gazing_lr 18.5/21.0, gazing_rl 16.1/18.0,
  nodding_lr 14.1/14.8, nodding_rl 13.9/14.6, shaking_lr 13.6/14.3, shaking_rl 13.5/14.2,
  waving_1 16.6/17.0, waving_2 16.9/17.3, waving_3 16.0/16.5.
What is left on the fast path, per video in one worker (idle): motion from the BVH 22 ms, the rig
QA in Blender (skin at 12 frames 25 ms, poses 15 ms), contact sheet 30 ms (resize, PNG),
confounds 8 ms, keyframes and stage 10 ms, record/hash/sidecar 10 ms (~0.14 s in the batch);
per run ~8 worker-s of fixed costs (19:03 run, 34.5 s wall, 24.1 %: 2.0 s before the first jobs:
CLI, validating the 49 files, child interpreters; 3.0 s of first-job setup: import bpy, the
first character; 3.1 s after the last jobs: the odd last video, the merge and chart, the exit),
~12 % of the run by itself.

Earlier, 2026-12-15 17:04-17:11, 49-gait skeleton set only (``--skip-validation``), the code before
(3807038) and after the overhead work (fewer child starts for fast-path sets, the contact sheet
converts only its 12 frames, QA reuses a kept figure's rigid vertices, matplotlib imported while
the workers render) run one after the other on the shared machine (CI load, load average 2.7-5.4);
outputs byte-identical (every file but confounds.png, manifests included):
- before: 49.8 s wall, drawing+encoding 67.8 s, overhead 31.9 %; 55.1 s, 72.6 s, 34.1 %.
- after:  46.9 s wall, 67.3 s, 28.3 %; 55.6 s, 82.3 s, 25.9 %; 48.2 s, 72.4 s, 24.9 %.
What is left (one after-run's records, per video): QA on the rig ~0.1-0.15 s and stage/style
inside ``scene_s`` 0.22 s, the contact sheet (a full H.264 decode, needed for identical sheets)
~0.15 s, hashing/confounds 0.05 s, motion ~0.05 s; ~6 s of the run outside the jobs (2 child
interpreter starts, the CLI's planning and the merge/chart while workers wait).

A whole run of this script at 16:33-16:44 (load average 1.0 at the start, 3.9-4.1 later):
- 49-gait skeleton set, fast, --jobs 2: 49.7 s wall, drawing+encoding 74.3 s, overhead 25.2 %.
- validation set, full length, preview 640x480: --jobs 1 253.5 s, --jobs 2 155.9 s (x1.63),
  --dask-local 2 177.3 s (x1.43); overhead 4.1 % / 5.6 % / 6.0 %; byte-identical outputs.
  Per stimulus (--jobs 1, render s / job s): gait_1 12.9/13.2, gait_2 23.1/23.5, gait_3 13.2/13.5,
  gazing_lr 20.6/21.9, gazing_rl 22.0/23.6, nodding_lr 22.7/23.3, nodding_rl 16.1/17.3,
  shaking_lr 23.3/23.9, shaking_rl 15.4/15.9, waving_1 29.6/29.9, waving_2 15.8/16.1,
  waving_3 28.5/29.0 (120-150 frames; pairs have two characters).
Earlier runs under heavier load (load average 6-11, wall times 2-5x longer):
- 49-gait skeleton set, fast, --jobs 2: 77.9 s wall (load 6.1-6.7), overhead 28 %; a second run
  86.0 s wall with 84.9 s user + 3.4 s sys CPU in all processes, i.e. ~44 s of work per core.
  Inside the jobs: drawing+encoding 124.9 s, contact sheets 13.3 s, stage 4.3 s, outputs after
  the render 4.4 s, motion + scene restore ~10.8 s; ~14 s outside jobs (4 interpreter starts).
  Before reusing the figure across a worker's jobs (blender/reuse.py) the same set took 195 s
  (load 9-12), overhead 36 %.
- validation set, first 30 frames of each video (load 7-8): --jobs 1 171.6 s, --jobs 2 132.1 s
  (x1.30), --dask-local 2 122.0 s (x1.41); overhead 11.9 % / 16.7 % / 17.0 %; byte-identical.
- validation set, full length, --jobs 2 (the README command with --jobs 2): 6 min 2 s wall
  (load 5.6-7.3), 5 min 12 s user CPU in all processes.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures" / "cmu"
FVA = [sys.executable, "-m", "fva_blender.cli"]


def run(args: list[str]) -> float:
    env = dict(os.environ, FVA_NO_PROGRESS="1")
    t0 = time.perf_counter()
    res = subprocess.run(FVA + args, cwd=REPO, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"failed: fva {' '.join(args)}\n{res.stderr[-3000:]}")
    return wall


def records(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / ".fva" / "jobs").glob("*.json"))]


def digest(out: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(out.glob("*")):
        if p.is_file() and p.name != "confounds.png":
            h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()[:16]


def overhead(recs: list[dict], wall: float, workers: int) -> float:
    return 1.0 - sum(r["timings_s"]["render_s"] for r in recs) / (workers * wall)


def bench_validation(tmp: Path, frames: int | None) -> None:
    extra = [] if frames is None else ["--frames", str(frames)]
    print(f"validation set, preview 640x480{'' if frames is None else f', first {frames} frames'}")
    rows = []
    for label, opts, workers in (("--jobs 1", ["--jobs", "1"], 1), ("--jobs 2", ["--jobs", "2"], 2),
                                 ("--dask-local 2", ["--dask-local", "2"], 2)):
        out = tmp / label.replace(" ", "").replace("-", "")
        wall = run(["stimuli", "render", "scenes/validation.toml", "-o", str(out), *opts, *extra])
        recs = records(out)
        rows.append((label, wall, overhead(recs, wall, workers), digest(out), recs))
    base = rows[0][1]
    print(f"{'executor':<16} {'wall s':>8} {'speed-up':>8} {'overhead':>8}  outputs")
    for label, wall, ovh, dig, _ in rows:
        print(f"{label:<16} {wall:8.1f} {base / wall:8.2f} {ovh:8.1%}  {dig}")
    print("byte-identical across executors:", len({r[3] for r in rows}) == 1)
    print(f"\nper stimulus (--jobs 1): {'id':<12} {'frames':>6} {'agents':>6} {'render s':>9} {'job s':>7}")
    for r in rows[0][4]:
        e, t = r["entry"], r["timings_s"]
        print(f"{'':<24} {e['id']:<12} {e['frames']:>6} {len(e['agents']):>6} {t['render_s']:9.2f} {t['job_s']:7.2f}")


def gait_folder(tmp: Path) -> Path | None:
    """49 BVH files (the CMU fixtures repeated under 49 names, as links) in ``tmp/gaits49``."""
    files = sorted(FIXTURES.glob("*.bvh"))
    if not files:
        return None
    gaits = tmp / "gaits49"
    gaits.mkdir()
    for i in range(49):
        src = files[i % len(files)]
        (gaits / f"g{i:02d}_{src.stem}.bvh").symlink_to(src)
    return gaits


def bench_skeletons(tmp: Path) -> None:
    gaits = gait_folder(tmp)
    if gaits is None:
        print(f"skeleton set skipped: no fixtures at {FIXTURES}")
        return
    out = tmp / "skeletons"
    from fva_blender.stimuli.executors import default_workers

    workers = default_workers()
    wall = run(["stimuli", "skeletons", str(gaits), "-o", str(out), "--engine", "fast"])     # default --jobs
    recs = records(out)
    render = sum(r["timings_s"]["render_s"] for r in recs)
    print(f"\n49-gait skeleton set, fast engine, 4 s each, default --jobs ({workers}): {wall:.1f} s wall "
          f"({len(recs)} videos, drawing+encoding {render:.1f} s, overhead {overhead(recs, wall, workers):.1%})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=None, help="validation: render only the first N frames")
    ap.add_argument("--skip-validation", action="store_true")
    ap.add_argument("--skip-skeletons", action="store_true")
    a = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory(prefix="bench_stimuli.") as d:
        if not a.skip_skeletons:
            bench_skeletons(Path(d))
        if not a.skip_validation:
            bench_validation(Path(d), a.frames)
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
