"""``fva mocap check`` speed (issue 17 target: 12 motions x 6 characters at 160x120, 90 frames,
<= 3 min on 2 cores), side by side with what it replaces.

1. The check: the ten CMU fixtures plus two of the project's own gaits (``mocap/``) on built-ins A
   and B, Xbot.glb, x_bot.fbx, y_bot.fbx and Y Bot saved mid-walk as one FBX (built here as the
   tests build it, ``tests/conftest._build_animated_ybot``), ``--jobs 2``, as a user runs it
   (``python -m fva_blender.cli mocap check``, fresh processes).
2. The reference: one ``fva render gait`` of one pair at the same size and length (a walk on
   y_bot.fbx, 90 frames, 160x120, Workbench preview), the video a researcher would otherwise
   render and watch per pair; repeated, median. The figure reported is the check's wall time per
   pair against it (the check renders 3 frames a pair, but evaluates every frame twice).

Run:  .venv/bin/python bench/bench_check.py [--jobs 2] [--repeat 3]
Reports the load average before and after (the machine is shared).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIX = REPO.parent / "shared" / "fixtures"
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

TARGET_S = 180.0


def _fva(*args) -> tuple[float, subprocess.CompletedProcess]:
    env = dict(os.environ, FVA_NO_PROGRESS="1", PYTHONPATH=str(REPO))
    t = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "fva_blender.cli", *map(str, args)], env=env, capture_output=True,
                         text=True)
    return time.perf_counter() - t, run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="render-gait repeats for the reference")
    args = ap.parse_args()
    motions = sorted((FIX / "cmu").glob("*.bvh"))[:10] + [REPO / "mocap" / f"{g}.bvh" for g in ("default_walk", "brisk")]
    rigs = [FIX / "rigs" / n for n in ("Xbot.glb", "x_bot.fbx", "y_bot.fbx")]
    if len(motions) < 12 or not all(r.is_file() for r in rigs):
        print(f"needs the fixtures under {FIX}")
        return 1
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        from conftest import _build_animated_ybot

        animated = _build_animated_ybot(tmp)["fbx"]
        characters = ["default", "default-b", *rigs, animated]
        wall, run = _fva("mocap", "check", *motions, *[a for r in characters for a in ("--rig", r)],
                         "-o", tmp / "check", "--frames", 90, "--resolution", "160x120", "--jobs", args.jobs)
        if run.returncode not in (0, 1):
            print(run.stderr[-2000:])
            return 1
        doc = json.loads((tmp / "check" / "check.json").read_text())
        per_pair = [p["seconds"] for p in doc["pairs"]]
        n = len(doc["pairs"])
        renders = []
        for _ in range(args.repeat):
            t, r = _fva("render", "gait", FIX / "cmu" / "02_01_mb.bvh", "--rig", FIX / "rigs" / "y_bot.fbx",
                        "--resolution", "160x120", "--frames", 90, "-o", tmp / "one.mp4")
            if r.returncode != 0:
                print(r.stderr[-2000:])
                return 1
            renders.append(t)
    render_s = statistics.median(renders)
    ok = sum(p["ok"] for p in doc["pairs"])
    print(f"mocap check: {len(motions)} motions x {len(characters)} characters = {n} pairs, 90 frames, 160x120, "
          f"--jobs {args.jobs}: {wall:.1f} s wall ({wall / TARGET_S:.2f} of the 180 s target); {ok}/{n} pairs OK")
    print(f"  per pair in its worker: median {statistics.median(per_pair):.2f} s, max {max(per_pair):.2f} s; "
          f"wall per pair {wall / n:.2f} s")
    print(f"  one `fva render gait` of one pair (same size and length, fresh process): median {render_s:.2f} s "
          f"of {args.repeat} -> the check costs {wall / n / render_s:.2f}x a render per pair")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
