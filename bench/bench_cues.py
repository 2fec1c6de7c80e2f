"""Benchmark: desired friendliness f -> cues -> gesture + gaze curves for a 300-frame clip.

For each f the friendliness model decides the cues (``friendliness.model.decide``, Eq 3-5); then
the idle base clip, the wave at the decided openness, a nod when m_head is present, the layering
and the gaze layer (Eq 6-7 with limits, tracker and line of sight) are built. The timed part is
everything from ``decide`` to the final CanonicalMotion, including the one retargeting pass gaze
uses to place the hips. Target: <= 5 ms per agent-second of animation.

    .venv/bin/python bench/bench_cues.py [--repeats 20] [--frames 300]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fva_blender.behavior import gaze, gestures, idle, layering
from fva_blender.behavior.visibility import Box
from fva_blender.friendliness.library import GaitEntry, GaitLibrary
from fva_blender.friendliness.model import decide

TARGET_MS_PER_AGENT_S = 5.0
FPS = 30.0
CAMERA = np.array([0.9, -2.6, 1.65])
OBSTACLES = (Box(2.0, -4.0, 2.5, -3.0, height_m=2.0),)
# A small in-memory library: the timed path only needs entries to choose from, not gait files.
LIBRARY = GaitLibrary(tuple(GaitEntry(f"gait_{i}", f"gait_{i}.bvh", f, 0, "estimate")
                            for i, f in enumerate((0.2, 0.35, 0.52, 0.7, 0.9))))


def cues_to_motion(f: float, n_frames: int):
    """One agent: f -> decision -> layered gestures -> gaze. Returns (decision, motion, trace)."""
    decision = decide(f, LIBRARY)
    base = idle.idle((n_frames - 1) / FPS, FPS)
    layers = []
    if decision.m_hand != "absent":
        layers.append((gestures.wave(str(decision.m_hand), fps=FPS), 15))
    if decision.m_head == "present":
        layers.append((gestures.nod(fps=FPS), 150))
    motion = layering.layer_all(base, layers)
    motion, trace = gaze.apply_gaze(motion, CAMERA, decision.xi_f, obstacles=OBSTACLES)
    return decision, motion, trace


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    agent_s = args.frames / FPS
    gaze.rig_geometry("mixamo")           # load the rig once, as a batch job would
    print(f"clip: {args.frames} frames at {FPS:g} fps = {agent_s:.1f} agent-seconds; "
          f"median of {args.repeats} runs after one warm-up")
    for f in (0.2, 0.5, 0.8):
        cues_to_motion(f, args.frames)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            decision, motion, trace = cues_to_motion(f, args.frames)
            times.append(time.perf_counter() - t0)
        ms = 1000.0 * statistics.median(times)
        per_s = ms / agent_s
        err = trace.summary(1.0, FPS)["max_error_deg"]
        print(f"f={f:.1f}  hand={decision.m_hand:<6} head={decision.m_head:<7} xi_f={int(decision.xi_f)}  "
              f"{ms:7.2f} ms total  {per_s:6.3f} ms/agent-s  ratio to target {per_s / TARGET_MS_PER_AGENT_S:5.2f}  "
              f"settled gaze error {'n/a' if err is None else f'{err:.3f} deg'}  layers {len(motion.meta.get('layers', []))}")


if __name__ == "__main__":
    main()
