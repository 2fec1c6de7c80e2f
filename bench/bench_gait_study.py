"""Gait-study speed (issue 18): 49 skeleton videos, their point-light controls, and the web bundle.

Runs, in one go, the real CLI in fresh processes (timed from outside), side by side:

1. ``fva stimuli skeletons`` over 49 BVH files (the CMU fixtures repeated under 49 names), fast
   engine, default ``--jobs`` (the cores this process may use): target <= 40 s wall on 2 cores;
2. the same set as point-light displays with the costliest control (``--style points --control
   limited-lifetime``): its wall time as a ratio to (1);
3. ``fva study bundle`` of the 49 videos (copy, sha256 check, a poster per video, the runtime):
   target <= 5 s; against a plain copy of the same videos (``shutil.copytree``) as the ratio;
4. the motion-energy measurement the fast path adds per video (``io.video.MotionEnergy`` on
   120 frames of 640x480), against the same video's drawing and encoding (from its job record).

The whole gait-study loop (tests/test_gait_study_loop.py) prints its own wall time.

    .venv/bin/python bench/bench_gait_study.py [--repeats 3]

Measured 2026-12-19 22:59-23:01 on the quiet machine (load average 2.2 at the start, after a
benchmark), before the fast path's per-frame savings of 23:05-23:20: 49 skeleton videos 68.5 s
wall; limited lifetime 54.6 s (x0.80); study bundle 2.64 s (target <= 5 s; a copy 0.036 s);
motion energy 9.7 ms per video (0.5 %). After those savings bench_stimuli.py measured the same 49
videos at 37.9-39.0 s (target <= 40 s), x0.58 of the code before that day's work.

Measured 2026-12-19 22:20-22:22 on the shared 2-core machine (load average 4.0 at the start, 4.7 at
the end; no idle window that day): 49 skeleton videos 75.2 s wall with the default --jobs (2);
point-light limited lifetime 40.9 s (x0.54); study bundle of the 49 videos 1.68 s (median of 3;
a plain copy 0.019 s); motion energy 8.4 ms per video, 0.5 % of its drawing+encoding. Against
main side by side (the same 49 files, interleaved, user+sys of all processes): main 98.5 / 96.0 s
CPU, this code 101.7 / 95.5 s, so the idle wall time stays main's ~36 s (bench_stimuli.py).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_stimuli import FIXTURES, gait_folder, run     # the same CLI runner and 49-gait folder


def energy_cost() -> float:
    """Seconds MotionEnergy takes over 120 frames of 640x480 (median of 5)."""
    from fva_blender.io.video import MotionEnergy

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (480, 640, 3), dtype=np.uint8) for _ in range(8)]
    times = []
    for _ in range(5):
        e = MotionEnergy()
        t0 = time.perf_counter()
        for k in range(120):
            e.add(frames[k % 8])
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="bundle builds to take the median of")
    a = ap.parse_args()
    from fva_blender.stimuli.executors import default_workers

    print(f"load average at start: {os.getloadavg()[0]:.1f} ({len(os.sched_getaffinity(0))} cores usable, "
          f"default --jobs {default_workers()})")
    with tempfile.TemporaryDirectory(prefix="bench_gait.") as d:
        tmp = Path(d)
        gaits = gait_folder(tmp)
        if gaits is None:
            sys.exit(f"no fixtures at {FIXTURES}")
        skel = tmp / "skeletons"
        wall_skel = run(["stimuli", "skeletons", str(gaits), "-o", str(skel)])
        wall_pld = run(["stimuli", "skeletons", str(gaits), "-o", str(tmp / "pld"), "--style", "points",
                        "--control", "limited-lifetime"])
        print(f"49 skeleton videos, fast, 4 s each, default --jobs: {wall_skel:.1f} s wall (target <= 40 s)")
        print(f"  the same as point-light, limited lifetime:       {wall_pld:.1f} s wall "
              f"(x{wall_pld / wall_skel:.2f})")
        bundles, copies = [], []
        for i in range(a.repeats):
            bundles.append(run(["study", "bundle", str(skel), "-o", str(tmp / f"bundle{i}"), "--per-participant",
                                "10", "--min-responses", "10"]))
            t0 = time.perf_counter()
            shutil.copytree(skel, tmp / f"copy{i}", ignore=shutil.ignore_patterns(".fva"))
            copies.append(time.perf_counter() - t0)
        b, c = statistics.median(bundles), statistics.median(copies)
        print(f"study bundle of 49 videos (median of {a.repeats}): {b:.2f} s (target <= 5 s); plain copy of the "
              f"videos {c:.3f} s; the bundle includes the CLI start (x{b / max(c, 1e-9):.0f} a copy)")
        recs = [json.loads(p.read_text()) for p in sorted((skel / ".fva" / "jobs").glob("*.json"))]
        render = statistics.median(r["timings_s"]["render_s"] for r in recs)
        cost = energy_cost()
        print(f"motion energy per video (120 frames 640x480): {cost * 1000:.1f} ms, "
              f"{cost / render:.1%} of a video's drawing+encoding ({render:.2f} s, median)")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
