"""Snapshot the built-in characters' and Xbot's outputs, to compare two versions of the code.

    PYTHONPATH=/path/to/other/checkout .venv/bin/python bench/snapshot_outputs.py snap OUT_A
    .venv/bin/python bench/snapshot_outputs.py snap OUT_B
    .venv/bin/python bench/snapshot_outputs.py compare OUT_A OUT_B

``snap`` retargets every CMU fixture onto mixamo, model_a, model_b and Xbot (30 fps; FK joint
positions saved to fk.npz) and renders 8 Workbench frames of 02_01_mb on each character in the
character and skeleton styles (sha256 per MP4 in hashes.json). ``compare`` prints the largest
joint-position difference (m) and which MP4s differ. Issue 7 was checked this way against 3f0d303
(a ``git archive`` of it on PYTHONPATH): 40 clips with 0.0 m difference, 6 MP4s byte-identical.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

CMU = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "cmu"
XBOT = CMU.parent / "rigs" / "Xbot.glb"


def snap(out: Path) -> None:
    os.environ["FVA_NO_PROGRESS"] = "1"
    import fva_blender
    from fva_blender.blender import session
    from fva_blender.blender.character import build_character
    from fva_blender.blender.jobs import render_gait
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import load_rig_skeleton, retarget

    print("code from", Path(fva_blender.__file__).parent)
    out.mkdir(parents=True, exist_ok=True)
    session.reset()
    xbot = build_character(XBOT)
    targets = {rig: load_rig_skeleton(rig) for rig in ("mixamo", "model_a", "model_b")}
    targets["xbot"] = (xbot.skeleton, xbot.rig_map)
    arrays = {f"{f.stem}_{rig}": retarget(read_bvh(f), sk, target_map=m, fps=30).fk()[0]
              for f in sorted(CMU.glob("*.bvh")) for rig, (sk, m) in targets.items()}
    np.savez(out / "fk.npz", **arrays)
    hashes = {}
    for rig in ("default", "default-b", str(XBOT)):
        for style in ("character", "skeleton"):
            mp4 = out / f"{Path(rig).stem}_{style}.mp4"
            render_gait(CMU / "02_01_mb.bvh", rig=rig, style=style, resolution=(160, 120), fps=10,
                        out_mp4=mp4, max_frames=8)
            hashes[mp4.name] = hashlib.sha256(mp4.read_bytes()).hexdigest()
    (out / "hashes.json").write_text(json.dumps(hashes, indent=1) + "\n")


def compare(a: Path, b: Path) -> None:
    fa, fb = np.load(a / "fk.npz"), np.load(b / "fk.npz")
    diff = max(float(np.abs(fa[k] - fb[k]).max()) for k in fa) if set(fa) == set(fb) else float("inf")
    print(f"{len(fa)} retargeted clips; largest joint-position difference {diff:.3g} m")
    ha, hb = (json.loads((d / "hashes.json").read_text()) for d in (a, b))
    for name in sorted(ha):
        print(f"{name:28s} {'identical' if ha[name] == hb.get(name) else 'DIFFERENT'}")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "snap":
        snap(Path(sys.argv[2]))
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit(__doc__)
