"""Facts about a mocap file for ``fva mocap info``."""
from __future__ import annotations

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.errors import RigError
from fva_blender.retarget.detect import source_map
from fva_blender.retarget.maps import TIP_END, RigMap
from fva_blender.retarget.rest import file_to_world
from fva_blender.retarget.stature import Stature, infer_unit, standing_height, unit_name


def figure_height_units(motion: Motion, up_axis: int) -> float:
    """Rest-pose extent along the up axis, End Sites included, in file units."""
    rest_pos, rest_q = motion.skeleton.rest_world()
    pts = [rest_pos] + [rest_pos[j] + rot.rotate(rest_q[j], off) for j, off in motion.skeleton.end_sites.items()]
    pts = np.vstack([np.atleast_2d(p) for p in pts])
    return float(np.ptp(pts[:, up_axis]))


def figure_stature(motion: Motion, rig_map: RigMap | None) -> Stature:
    """Standing height in file units (see ``stature``); the rest-pose extent when no map fits."""
    sk = motion.skeleton
    if rig_map is None:
        up = 1 if motion.meta.get("up_axis", "y") == "y" else 2
        return Stature(figure_height_units(motion, up), "vertical extent of the rest pose (no humanoid roles)",
                       False)
    where = motion.meta.get("path", "")
    found = rig_map.resolve(sk, where=where)
    tip = rig_map.tip_index("head", sk)
    head = found["head"]
    head_top = tip if isinstance(tip, (int, np.integer)) else TIP_END if head in sk.end_sites else None
    return standing_height(sk, found, file_to_world(rig_map, motion.meta)[2], head_top, where)


def motion_info(motion: Motion) -> dict:
    """Joints, frames, fps, duration, convention, figure height (m), T-pose frame, and where the rest
    pose came from (the zero pose, or posed frames when the zero pose is not a standing figure)."""
    try:
        motion, rig_map = source_map(motion)
        convention, note = rig_map.name, rig_map.description
    except RigError as exc:
        rig_map, convention, note = None, "unknown", str(exc)
    stature = figure_stature(motion, rig_map)
    # A human figure is 1.0-2.3 m tall: trust the map's unit unless it says otherwise.
    scale, guessed = infer_unit(stature.height_units, rig_map.unit_scale_m if rig_map else None)
    return {
        "unit_scale_m": scale,
        "unit": unit_name(scale) + (" (inferred from proportions)" if guessed else ""),
        "file": motion.meta.get("path", ""),
        "joints": motion.skeleton.n_joints,
        "channels": sum(len(c) for c in motion.skeleton.channels),
        "frames": motion.n_frames,
        "frames_in_file": motion.meta.get("frames_in_file", motion.n_frames),
        "fps": motion.fps,
        "duration_s": round(motion.duration_s, 4),
        "convention": convention,
        "convention_note": note,
        "figure_height_units": round(stature.height_units, 3),
        "figure_height_m": round(stature.height_units * scale, 3),
        "figure_height_method": stature.method,
        "rest_pose": motion.meta.get("rest_pose", "the zero pose (every rotation channel 0)"),
        "tpose_frame_detected": bool(motion.meta.get("tpose_detected", False)),
        "tpose_frame_dropped": bool(motion.meta.get("tpose_dropped", False)),
        "lead_in_frames_dropped": int(motion.meta.get("lead_in_frames_dropped", 0)),
    }
