"""What a skeleton's rest pose and its file say, before any solve: units, leg length, file axes.

Shared by the solve, automatic mapping, stature and foot contacts, so it sits below all of them.
"""
from __future__ import annotations

import numpy as np

from fva_blender.core.motion import BVH_TO_WORLD
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget.maps import SIGNED_AXES, RigMap

# Common mocap units, metres per unit: metre, centimetre, inch, cgspeed MB (inch / 0.45), millimetre.
KNOWN_UNITS_M = (1.0, 0.01, 0.0254, 0.0254 / 0.45, 0.001)


def plausible_unit_scale(leg_units: float, hint: float | None) -> float | None:
    """Metres per unit: the map's ``hint`` if it gives a human leg (0.5-1.3 m), else a known unit that does."""
    for scale in ((hint,) if hint else ()) + KNOWN_UNITS_M:
        if 0.5 <= leg_units * scale <= 1.3:
            return scale
    return None


def leg_length(skeleton: Skeleton, found: dict[str, int], rest_pos: np.ndarray) -> float:
    """Mean thigh + shin length at rest, in the skeleton's units."""
    total = []
    for side in ("left", "right"):
        hip, knee, ankle = (rest_pos[found[f"{side}_{p}"]] for p in ("upleg", "leg", "foot"))
        total.append(np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee))
    return float(np.mean(total))


def file_to_world(rig_map: RigMap, meta: dict) -> np.ndarray:
    """3x3 taking a motion's file axes to world axes (Z-up, facing -Y, left +X).

    A map's ``[rig] up`` and ``forward`` (signed file axes such as "+y", "+z", written by
    ``retarget.automap``) say it; otherwise the file format decides (``RigMap.is_y_up``).
    """
    rig = (rig_map.data or {}).get("rig", {})
    if rig.get("up") in SIGNED_AXES and rig.get("forward") in SIGNED_AXES:
        up, fwd = (np.array(SIGNED_AXES[rig[k]], float) for k in ("up", "forward"))
        if abs(up @ fwd) < 0.5:
            return np.stack([np.cross(up, fwd), -fwd, up])
    return BVH_TO_WORLD if rig_map.is_y_up(meta) else np.eye(3)
