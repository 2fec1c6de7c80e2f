"""Scenario speed: the simulation alone (scaling 10 to 10,000 agents) and the preview render.

1. **Simulation without rendering**: BFSM, global planning (the batched re-planning included),
   ORCA through pyrvo, headings and cue scheduling, on crossing scenarios (N agents on a circle
   walking to the opposite point around a pillar, ``sim.crowd``). Steps per second of the loop,
   interleaved with a bare pyrvo loop on the same agents (set preferred velocities, do_step, read
   positions: the floor any Python driver of RVO2 pays), so the ratio shows our layer's cost.
   Targets: 100 agents >= 1000 steps/s, 1000 agents >= 100 steps/s.
2. **Preview render per variant** (``--render``): ``fva scenario render`` at 640x480 Workbench
   in a fresh process, timed from outside, against Blender's bare render of the job's own saved
   ``.blend`` (bench_render.run_bare): frames per second and overhead.

    .venv/bin/python bench/bench_sim.py                       # simulation scaling only
    .venv/bin/python bench/bench_sim.py --render --frames 150 # plus the four variants' renders

Measured 2026-12-15 on the shared 2-core machine (7 other engineers; load average 7-8), best of 3:
simulation steps/s (bare pyrvo steps/s): 10 agents 4596 (20308), 100 agents 1370 (2506),
1000 agents 215 (439), 10,000 agents 17.7 (21.1), over the first 600/300/30/30 steps; the whole
100-agent crossing through the crowded middle (1500 steps, best of 2): 953 (1555). Preview render,
640x480 Workbench, first 90 frames of a one-task scenario, best of 3 (load 5-8): job / bare s =
31.4 / 37.2, 27.5 / 21.3, 30.3 / 22.4, 15.6 / 14.4 (default|fva x default|default-b), bare 2.4-6.3
frames/s; with 90 frames the job's fixed cost (Python, import bpy, simulation, synthesis, room,
captions, sheet, plot ~8 s) dominates and the bare renders of the same .blend varied 2.6x with load.
First 300 frames, one run each (load 7): 105.2 / 84.1, 81.2 / 108.7, 72.4 / 43.7, 89.7 / 84.8 s;
summed over the four variants job / bare = 348.5 / 321.4 s = 1.08 (90 frames: 104.8 / 95.3 = 1.10).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from fva_blender.sim.crowd import crossing_scenario  # noqa: E402
from fva_blender.sim.cues import state_cues  # noqa: E402
from fva_blender.sim.navigation import Orca  # noqa: E402
from fva_blender.sim.simulate import Simulator  # noqa: E402

SCENE = REPO / "scenes" / "ar_lab.toml"


def steps_for(n: int) -> int:
    return int(min(600, max(30, 30000 // n)))


def time_sim(n: int, steps: int) -> tuple[float, float]:
    """(setup seconds, steps per second) of the full simulation loop."""
    sc = crossing_scenario(n)
    cues = state_cues(sc, sc.variants[0], None)
    t0 = time.perf_counter()
    sim = Simulator(sc, cues, clearance=False)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return setup, steps / (time.perf_counter() - t0)


def time_bare_orca(n: int, steps: int) -> float:
    """Steps per second of pyrvo alone on the same agents heading straight for their goals."""
    sc = crossing_scenario(n)
    xy = np.array([(a.x, a.y) for a in sc.agents])
    goals = np.array([(a.goals[0].x, a.goals[0].y) for a in sc.agents])
    boxes = np.array([b.bounds for b in sc.obstacles])
    orca = Orca(sc.simulation, xy, np.full(n, 0.3), np.full(n, 1.3), boxes)
    t0 = time.perf_counter()
    for _ in range(steps):
        d = goals - xy
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        xy = orca.step(d / np.maximum(dist, 1e-9) * np.minimum(1.3, dist))
    return steps / (time.perf_counter() - t0)


def bench_simulation(sizes: list[int], repeat: int, steps_override: int | None = None) -> None:
    rows = []
    for n in sizes:
        steps = steps_override or steps_for(n)
        best_sim, best_bare, setup = 0.0, 0.0, np.inf
        for _ in range(repeat):            # interleaved: both sides see the same machine load
            s, rate = time_sim(n, steps)
            best_sim, setup = max(best_sim, rate), min(setup, s)
            best_bare = max(best_bare, time_bare_orca(n, steps))
        rows.append((n, steps, setup, best_sim, best_bare, best_bare / best_sim, best_sim * n))
        print(f"  done {n} agents", file=sys.stderr)
    print(f"\nsimulation (crossing, BFSM + roadmap + ORCA + cues), best of {repeat}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}\n")
    print("| agents | steps | setup s | sim steps/s | bare pyrvo steps/s | bare/sim | agent-steps/s |")
    print("|---|---|---|---|---|---|---|")
    for n, steps, setup, sim, bare, ratio, agent_steps in rows:
        print(f"| {n} | {steps} | {setup:.3f} | {sim:.1f} | {bare:.1f} | {ratio:.2f} | {agent_steps:.0f} |")


def bench_render(frames: int, repeat: int, resolution: str) -> None:
    from bench_render import run_bare

    rows = []
    with tempfile.TemporaryDirectory(prefix="fva_bench_sim_") as tmp:
        out_dir = Path(tmp)
        for variant in ("default", "fva"):
            for rig in ("default", "default-b"):
                walls, bares = [], []
                for _ in range(repeat):
                    out = out_dir / f"{variant}_{rig}.mp4"
                    cmd = [sys.executable, "-c", "from fva_blender.cli import main; main()", "scenario", "render",
                           str(SCENE), "--variant", variant, "--rig", rig, "--tasks", "1", "--frames", str(frames),
                           "--resolution", resolution, "--blend", str(out.with_suffix(".blend")), "-o", str(out)]
                    t0 = time.perf_counter()
                    subprocess.run(cmd, check=True, cwd=REPO, capture_output=True)
                    walls.append(time.perf_counter() - t0)
                    bare, n = run_bare(out.with_suffix(".blend"), out_dir)
                    assert n == frames, (n, frames)
                    bares.append(bare)
                wall, bare = min(walls), min(bares)
                rows.append((variant, rig, frames, wall, bare, wall / bare, frames / bare, frames / wall))
                print(f"  done {variant} {rig}", file=sys.stderr)
    print(f"\nscenario preview render, {resolution} Workbench, first {frames} frames, best of {repeat}, "
          f"load average {os.getloadavg()[0]:.2f}\n")
    print("| variant | rig | frames | job s | bare s | job/bare | bare fps | job fps |")
    print("|---|---|---|---|---|---|---|---|")
    for v, r, n, w, b, ratio, fb, fj in rows:
        print(f"| {v} | {r} | {n} | {w:.2f} | {b:.2f} | {ratio:.3f} | {fb:.1f} | {fj:.1f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="10,100,1000,10000", help="agent counts, comma-separated")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--steps", type=int, default=None,
                    help="steps per run for every size (default: 30,000 / agents, 30 to 600); the crossing "
                         "agents meet in the middle after ~ring radius / 1.3 m/s")
    ap.add_argument("--render", action="store_true", help="also time the four variants' preview renders")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--resolution", default="640x480")
    args = ap.parse_args()
    bench_simulation([int(s) for s in args.sizes.split(",")], args.repeat, args.steps)
    if args.render:
        bench_render(args.frames, args.repeat, args.resolution)
    return 0


if __name__ == "__main__":
    sys.exit(main())
