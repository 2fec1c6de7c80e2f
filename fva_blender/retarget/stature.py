"""Figure height and file units from human proportions (``fva mocap info``, automatic maps).

A rest pose is not always a straight stance (CMU's legs are splayed by 20 degrees), so the height
is measured along the body rather than as a vertical extent: ankle height above the sole, plus
shin and thigh lengths, plus the pelvis drop from the hips joint to the hip joints, plus the
path from the hips up the spine to the head top (the head's End Site, or a head-top leaf joint).
Without a head top the crown is estimated from the head joint (at 92 % of stature in adults).

The unit is the known mocap unit that makes that height most human: the map's own unit when it
gives 1.0-2.3 m, else the one whose height is nearest 1.7 m on a log scale. The rule depends on
the skeleton only, so every file of one convention (same skeleton) gets the same unit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.rest import KNOWN_UNITS_M

UNIT_NAMES = {1.0: "m", 0.01: "cm", 0.0254: "inch", 0.0254 / 0.45: "cgspeed (inch / 0.45)", 0.001: "mm"}
TYPICAL_HEIGHT_M = 1.7
PLAUSIBLE_HEIGHT_M = (1.0, 2.3)
HEAD_JOINT_FRACTION = 0.92    # head joint (skull base) height / stature, adults


@dataclass(frozen=True)
class Stature:
    """height_units : standing height in file units; method : how it was measured."""

    height_units: float
    method: str
    head_top: bool


def _path_up(skeleton: Skeleton, top: int, bottom: int, where: str = "") -> list[int]:
    """Joint indices from ``bottom`` up the tree to ``top`` (inclusive), bottom first."""
    path, j = [], top
    while j != -1:
        path.append(j)
        if j == bottom:
            return path[::-1]
        j = int(skeleton.parents[j])
    raise RigError(f"cannot measure the figure's height: the head joint '{skeleton.names[top]}' is not below the "
                   f"hips joint '{skeleton.names[bottom]}' (expected a chain hips > spine > neck > head)",
                   path=where or None)


def standing_height(skeleton: Skeleton, found: dict[str, int], up: np.ndarray,
                    head_top: int | str | None = None, where: str = "") -> Stature:
    """Standing height (file units) of the figure ``found`` maps; ``up`` in file axes.

    head_top : a joint index whose head is the head top, "end" for the head joint's End Site,
        or None when the skeleton has neither (the crown is then estimated; an End Site on the
        head joint itself, as Bandai-Namco writes them, is no head top).
    where : the file, for the error when the head is not below the hips.
    """
    up = np.asarray(up, float) / np.linalg.norm(up)
    pos, quat = skeleton.rest_world()
    legs = []
    for side in ("left", "right"):
        hip, knee, ankle = (pos[found[f"{side}_{p}"]] for p in ("upleg", "leg", "foot"))
        foot_pts = [ankle] + ([pos[found[f"{side}_toe"]]] if f"{side}_toe" in found else [])
        for j in (found[f"{side}_foot"], found.get(f"{side}_toe")):
            if j is not None and j in skeleton.end_sites:
                foot_pts.append(pos[j] + rot.rotate(quat[j], skeleton.end_sites[j]))
        sole = min(float(p @ up) for p in foot_pts)
        legs.append((float(ankle @ up) - sole) + np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee)
                    + float((pos[found["hips"]] - hip) @ up))
    head = found["head"]
    pts = [pos[j] for j in _path_up(skeleton, head, found["hips"], where)]
    end = skeleton.end_sites.get(head)
    if head_top == "end" and end is not None and np.linalg.norm(end) > 1e-9 * (float(np.ptp(pos, axis=0).max()) or 1.0):
        pts.append(pos[head] + rot.rotate(quat[head], end))
        method = "floor to head top (End Site), along the leg and spine chains"
    elif isinstance(head_top, (int, np.integer)) and head_top != head:
        pts.append(pos[int(head_top)])
        method = f"floor to head top ({skeleton.names[int(head_top)]}), along the leg and spine chains"
    else:
        head_top = None
        method = (f"floor to the head joint along the leg and spine chains, head top estimated "
                  f"(head joint at {HEAD_JOINT_FRACTION:.0%} of stature; no End Site above the head)")
    torso = float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))
    height = float(np.mean(legs)) + torso
    if head_top is None:
        height /= HEAD_JOINT_FRACTION
    return Stature(height, method, head_top is not None)


def infer_unit(height_units: float, hint: float | None = None) -> tuple[float, bool]:
    """(metres per unit, guessed): ``hint`` if it gives a human height, else the most human known unit."""
    lo, hi = PLAUSIBLE_HEIGHT_M
    if hint and lo <= height_units * hint <= hi:
        return float(hint), False
    if height_units <= 0:
        return float(hint or 1.0), True
    best = min(KNOWN_UNITS_M, key=lambda s: abs(np.log(height_units * s / TYPICAL_HEIGHT_M)))
    return float(best), True


def unit_name(scale: float) -> str:
    for s, name in UNIT_NAMES.items():
        if abs(scale - s) < 1e-9 * max(s, 1e-12) + 1e-12:
            return name
    return f"{scale:g} m"
