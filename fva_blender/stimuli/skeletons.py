"""Skeleton-only perception studies (paper Section 4.1): one video per gait in a folder of BVH files.

Every gait gets the same camera, duration and framing: the camera is fixed (not fitted to each
walk) at a distance chosen once for the whole set, and every clip is trimmed or looped to the same
number of frames. ``in_place`` (default) removes the travel, so the figure walks on the spot in the
middle of the frame; otherwise each path is centred on the origin and the camera is far enough
back for the longest path of the set to cross the frame. Pure Python (reads the BVHs to check
them and to measure their travel); the jobs render through the normal batch engine.
"""
from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

from fva_blender.behavior.agents import AgentSpec
from fva_blender.errors import SceneError
from fva_blender.stimuli.expand import hashed_inputs
from fva_blender.stimuli.job import AgentJob, Job, RenderSpec, derive_seed
from fva_blender.synth.pointlight import PointLight

LENS_TAN_HALF_H = 18.0 / 50.0        # the stage's 50 mm lens on a 36 mm sensor (blender/scene.py)
FIGURE_M = 1.9                       # a generous standing height to frame (the built-in figures are ~1.75 m)
EYE_Z_M = 1.0                        # camera height: level with the middle of the figure
MARGIN = 1.25


def side_distance_m(resolution: tuple[int, int], path_m: float = 0.0) -> float:
    """Camera distance (m) that frames a figure of ``FIGURE_M`` and a straight path of ``path_m``."""
    w, h = resolution
    tan_v = LENS_TAN_HALF_H * h / w
    vertical = MARGIN * 0.5 * FIGURE_M / tan_v
    horizontal = MARGIN * 0.5 * (path_m + 0.8) / LENS_TAN_HALF_H
    return round(max(vertical, horizontal), 3)


def _stem_id(stem: str) -> str:
    sid = re.sub(r"[^A-Za-z0-9_.-]", "_", stem)
    return sid if sid[:1].isalnum() else "g" + sid


def _path_length_m(bvh: Path, duration_s: float) -> float:
    from fva_blender.retarget.features import gait_features
    from fva_blender.io.bvh import read_bvh

    speed = gait_features(read_bvh(bvh))["speed_m_s"]
    return float(speed) * duration_s if math.isfinite(speed) else 0.0


def gait_files(folder: str | Path) -> list[Path]:
    d = Path(folder)
    if not d.is_dir():
        raise SceneError("not a folder of BVH files", path=d)
    files = sorted(p for p in d.iterdir() if p.suffix.lower() == ".bvh" and p.is_file())
    if not files:
        raise SceneError("no .bvh files in this folder", path=d)
    return files


def skeleton_jobs(folder: str | Path, out_dir: str | Path, *, style: str = "skeleton", engine: str = "fast",
                  duration_s: float = 4.0, in_place: bool = True, rig: str = "default",
                  resolution: tuple[int, int] = (640, 480), fps: float = 30.0, seed: int = 0,
                  max_frames: int | None = None, pointlight: PointLight = PointLight()) -> tuple[list[Job], dict]:
    """The jobs of a skeleton study over ``folder``'s BVH files, and the manifest's ``set`` block.

    pointlight : for ``style="points"``, the control and dots (``synth.pointlight``); each video's
    randomness comes from its own seed (derived from ``seed`` and its id).
    """
    from fva_blender.io.bvh import read_bvh

    pointlight.check(SceneError)
    if not pointlight.plain and (style != "points" or engine != "fast"):
        raise SceneError(f"{pointlight.describe()} needs --style points and --engine fast")
    files = gait_files(folder)
    ids: dict[str, Path] = {}
    for f in files:
        sid = _stem_id(f.stem)
        if sid in ids:
            raise SceneError(f"gaits '{ids[sid].name}' and '{f.name}' give the same stimulus id '{sid}'", path=f)
        ids[sid] = f
    if in_place:
        for f in files:
            read_bvh(f)                              # bad input fails here, before any render
        path_m = 0.0
    else:
        path_m = max(_path_length_m(f, duration_s) for f in files)
    eye = (side_distance_m(resolution, path_m), 0.0, EYE_Z_M)
    spec = RenderSpec(style=style, engine=engine, quality="preview", resolution=tuple(resolution), fps=float(fps),
                      camera="viewer", framing="full", duration_s=float(duration_s), max_frames=max_frames,
                      follow=in_place, eye_m=eye, control=pointlight.control, dots=pointlight.dots,
                      lifetime_frames=pointlight.lifetime_frames)
    out = str(Path(out_dir).resolve())
    jobs = []
    for sid, f in sorted(ids.items()):
        walk = AgentSpec(rig=rig, action="walk", bvh=str(f.resolve()), in_place=in_place, label=f.stem)
        agent = AgentJob(rating_id=f.stem, spec=walk, description=f"skeleton walk of {f.name}")
        look = style if style != "points" or pointlight.plain else (
            f"points, {pointlight.dots} dots, {pointlight.control}")
        jobs.append(Job(id=sid, group=sid, kind="gait", description=f"gait {f.stem} ({look}, "
                        f"{'in place' if in_place else 'across the frame'})", seed=derive_seed(seed, sid),
                        agents=(agent,), render=spec, inputs=hashed_inputs({"motion": str(f)}), out_dir=out))
    digest = hashlib.sha256("".join(f"{j.id}:{j.inputs['motion']['sha256']}\n" for j in jobs).encode()).hexdigest()
    set_info = {"name": Path(folder).resolve().name, "file": str(Path(folder).resolve()), "sha256": digest,
                "kind": "skeletons", "style": style,
                **({"pointlight": {"control": pointlight.control, "dots": pointlight.dots,
                                   **({"lifetime_frames": pointlight.lifetime_frames}
                                      if pointlight.control == "limited-lifetime" else {})}}
                   if style == "points" else {})}
    return jobs, set_info
