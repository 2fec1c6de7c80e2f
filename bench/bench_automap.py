"""Automatic rig-map inference against parsing the file it comes from (issue 7 speed target).

A 150-joint skeleton in the Reallusion CC style (extra root, pelvis, twist, share, face, tongue,
eye, finger and toe bones; built from a CMU fixture by tests/bvh_families.py plus extra face
bones) is written as a BVH with the fixture's whole clip. Side by side, interleaved:

- ``read_bvh`` of that file (parse + decode, the cost a user pays anyway);
- ``infer_map`` with its cache cleared (the inference itself; target <= 50 ms);
- ``infer_map`` cached (what every later call on the same hierarchy costs).

Then real files side by side (issue 17): automatic mapping of a CMU file (its zero pose stands:
the rest is read as it is) and of the two conventions whose zero pose is not a standing figure
(Bandai-Namco, Reallusion CC3 from iClone: ``retarget.posed`` reads a standing rest from the posed
frames and maps the motion on it), each against parsing the same file. ``infer_motion`` with the
inference cache cleared is what ``fva mocap map`` and the first retarget of a file pay
(target <= 50 ms).

Run:  .venv/bin/python bench/bench_automap.py [--repeat 20]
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
sys.path.insert(0, str(REPO / "tests"))

from bvh_families import Builder, _cc  # noqa: E402
from fva_blender.io.bvh import read_bvh, write_bvh  # noqa: E402
from fva_blender.retarget import automap  # noqa: E402
from fva_blender.retarget.posed import infer_motion  # noqa: E402

FIXTURES = REPO.parent / "shared" / "fixtures"
FIXTURE = FIXTURES / "cmu" / "02_01_mb.bvh"
REAL_FILES = (FIXTURE, FIXTURES / "other" / "bandai2_walk_normal_001.bvh",
              FIXTURES / "other" / "bandai2_wave-right-hand_normal_001.bvh",
              FIXTURES / "other" / "iclone_ccbase_cmu_002_01.bvh")


def skeleton_file(folder: Path, n_joints: int = 150) -> Path:
    b = Builder.from_motion(read_bvh(FIXTURE))
    _cc(b)
    k = 0
    while len(b.joints) < n_joints:
        b.add_leaf("CC_Base_FacialBone", f"CC_Base_FaceDetail{k:02d}", (0.05 * (k % 7 - 3), 0.1, 0.8), end=(0, 0, 0.1))
        k += 1
    return write_bvh(b.motion(), folder / "cc150.bvh")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    if not FIXTURE.is_file():
        sys.exit(f"fixture not found: {FIXTURE}")
    with tempfile.TemporaryDirectory() as d:
        path = skeleton_file(Path(d))
        motion = read_bvh(path)
        sk = motion.skeleton
        parse, infer, cached = [], [], []
        for _ in range(args.repeat):            # interleaved: the same load disturbs every side
            t = time.perf_counter()
            read_bvh(path)
            parse.append(time.perf_counter() - t)
            automap._CACHE.clear()
            t = time.perf_counter()
            inf = automap.infer_map(sk)
            infer.append(time.perf_counter() - t)
            t = time.perf_counter()
            automap.infer_map(sk)
            cached.append(time.perf_counter() - t)
        size_kb = path.stat().st_size / 1024
    print(f"skeleton: {sk.n_joints} joints, {motion.n_frames} frames, file {size_kb:.0f} KB; "
          f"{len(inf.roles)} roles, {len(inf.helpers)} helpers, {len(inf.guesses)} guesses")
    print(f"{'':24s}{'median ms':>10s}{'best ms':>10s}")
    for label, ts in (("read_bvh (parse)", parse), ("infer_map (uncached)", infer), ("infer_map (cached)", cached)):
        print(f"{label:24s}{1e3 * np.median(ts):10.2f}{1e3 * min(ts):10.2f}")
    print(f"inference / parse (medians): {np.median(infer) / np.median(parse):.2f}; "
          f"target: inference <= 50 ms -> {'met' if np.median(infer) <= 0.05 else 'NOT met'}")
    real_files(args.repeat)


def real_files(repeat: int) -> None:
    """Automatic mapping of real files, CMU and posed-frame conventions interleaved in one run."""
    files = [p for p in REAL_FILES if p.is_file()]
    if len(files) < len(REAL_FILES):
        print("real files: some fixtures are missing; timing the ones found")
    motions = {p: read_bvh(p) for p in files}
    parse = {p: [] for p in files}
    infer = {p: [] for p in files}
    for _ in range(repeat):
        for p in files:
            t = time.perf_counter()
            read_bvh(p)
            parse[p].append(time.perf_counter() - t)
            automap._CACHE.clear()
            t = time.perf_counter()
            inf, _ = infer_motion(motions[p])
            infer[p].append(time.perf_counter() - t)
    print(f"\n{'real file (automatic mapping)':42s}{'joints':>7s}{'frames':>7s}{'rest':>7s}"
          f"{'parse ms':>10s}{'map ms':>9s}{'map/parse':>10s}")
    for p in files:
        m, posed = motions[p], "posed" if infer_motion(motions[p])[0].rest_pose else "zero"
        a, b = np.median(parse[p]), np.median(infer[p])
        print(f"{p.name:42s}{m.skeleton.n_joints:7d}{m.n_frames:7d}{posed:>7s}{1e3 * a:10.2f}{1e3 * b:9.2f}"
              f"{b / a:10.2f}")
    worst = max(np.median(infer[p]) for p in files)
    print(f"slowest automatic mapping (median): {1e3 * worst:.1f} ms; target <= 50 ms -> "
          f"{'met' if worst <= 0.05 else 'NOT met'}")


if __name__ == "__main__":
    main()
