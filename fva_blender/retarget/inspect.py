"""Facts about a mocap file for ``fva mocap info``."""
from __future__ import annotations

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.errors import RigError
from fva_blender.retarget.maps import detect_map
from fva_blender.retarget.solve import KNOWN_UNITS_M


def figure_height_units(motion: Motion, up_axis: int) -> float:
    """Rest-pose extent along the up axis, End Sites included, in file units."""
    rest_pos, rest_q = motion.skeleton.rest_world()
    pts = [rest_pos] + [rest_pos[j] + rot.rotate(rest_q[j], off) for j, off in motion.skeleton.end_sites.items()]
    pts = np.vstack([np.atleast_2d(p) for p in pts])
    return float(np.ptp(pts[:, up_axis]))


def motion_info(motion: Motion) -> dict:
    """Joints, frames, fps, duration, convention, figure height (m), T-pose frame."""
    try:
        rig_map = detect_map(motion.skeleton)
        convention, note = rig_map.name, rig_map.description
    except RigError as exc:
        rig_map, convention, note = None, "unknown", str(exc)
    up_axis = motion.meta.get("up_axis") or (rig_map.up_axis if rig_map else "y")
    height_units = figure_height_units(motion, 1 if up_axis == "y" else 2)
    # A human figure is 1.0-2.2 m tall: trust the map's unit unless it says otherwise.
    scale = None
    hint = rig_map.unit_scale_m if rig_map else None
    for s in ((hint,) if hint else ()) + KNOWN_UNITS_M:
        if 1.0 <= height_units * s <= 2.3:
            scale = s
            break
    return {
        "unit_scale_m": scale,
        "file": motion.meta.get("path", ""),
        "joints": motion.skeleton.n_joints,
        "channels": sum(len(c) for c in motion.skeleton.channels),
        "frames": motion.n_frames,
        "frames_in_file": motion.meta.get("frames_in_file", motion.n_frames),
        "fps": motion.fps,
        "duration_s": round(motion.duration_s, 4),
        "convention": convention,
        "convention_note": note,
        "figure_height_units": round(height_units, 3),
        "figure_height_m": None if scale is None else round(height_units * scale, 3),
        "tpose_frame_detected": bool(motion.meta.get("tpose_detected", False)),
        "tpose_frame_dropped": bool(motion.meta.get("tpose_dropped", False)),
        "lead_in_frames_dropped": int(motion.meta.get("lead_in_frames_dropped", 0)),
    }
