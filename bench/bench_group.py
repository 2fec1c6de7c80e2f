"""Benchmark: what filming agents as a group costs beyond the single-agent job.

Interleaves, in one process and run by run: (a) ``fva render gesture nod`` 's path
(``stimulus.gesture_motion`` + ``jobs.render_motion``), (b) the same nod as a one-agent
``render_group`` and (c) the validation set's two-agent nod pair. Each job renders the same
frames at the same size, so the ratio b/a is the group driver's overhead (planning the motions
twice, framing, measuring sides and head heights on the evaluated scene) and c/b what the second
character costs. Prints median wall seconds per job and the ratios.

    .venv/bin/python bench/bench_group.py [--repeats 3] [--frames 30] [--resolution 640x480]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from fva_blender.behavior.stimulus import gesture_motion  # noqa: E402
from fva_blender.blender import session  # noqa: E402
from fva_blender.blender.character import build_character  # noqa: E402
from fva_blender.blender.group import AgentSpec, render_group  # noqa: E402
from fva_blender.blender.jobs import Outputs, RenderOptions, render_motion  # noqa: E402


def single(options: RenderOptions, out: Path):
    session.reset()
    character = build_character("default")
    motion, facts = gesture_motion("nod", character.skeleton, character.rig_map, fps=options.fps)
    return render_motion(character, motion.slice(0, options.max_frames), options, Outputs(mp4=out), inputs={},
                         facts=facts)


def group_of(agents):
    def run(options: RenderOptions, out: Path):
        return render_group(agents, options, Outputs(mp4=out), framing="full")
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--resolution", default="640x480")
    args = ap.parse_args()
    w, h = (int(v) for v in args.resolution.split("x"))
    options = RenderOptions(camera="front", resolution=(w, h), max_frames=args.frames)
    jobs = {"single render_motion": single,
            "render_group, 1 agent": group_of([AgentSpec(action="nod")]),
            "render_group, 2 agents": group_of([AgentSpec(action="nod", position_m=(-0.4, 0.0)),
                                                AgentSpec(action="idle", rig="default-b", position_m=(0.4, 0.0))])}
    times = {k: [] for k in jobs}
    beyond = {k: [] for k in jobs}                        # wall seconds outside Blender's render call
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats + 1):               # run 0 warms up (first render, EGL start)
            for name, job in jobs.items():
                t0 = time.perf_counter()
                result = job(options, Path(tmp) / f"{len(times[name])}_{name.replace(' ', '_').replace(',', '')}.mp4")
                if r:
                    times[name].append(time.perf_counter() - t0)
                    beyond[name].append(times[name][-1] - result.timings_s["render_s"])
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in med.items():
        extra = statistics.median(beyond[k])
        print(f"{k:24s} {v:6.2f} s per job, {extra:5.2f} s of it outside the render "
              f"({args.frames} frames at {w}x{h})")
    a, b, c = med.values()
    print(f"group overhead (1 agent / single): {b / a:.3f}; second agent (2 / 1): {c / b:.3f}; "
          f"non-render seconds 1 agent - single: {statistics.median(beyond[list(jobs)[1]]) - statistics.median(beyond[list(jobs)[0]]):+.2f}")


if __name__ == "__main__":
    main()
