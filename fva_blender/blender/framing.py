"""Framing a group of agents: one static camera that shows every agent, full body or mid-thigh up.

Numpy only (the helpers come from ``scene``, which holds the single-agent framing). The camera
looks horizontally along a preset relative to the group's mean facing (``front``: at their faces),
from the middle of the vertical window, at the smallest distance that keeps every joint of every
agent and frame in shot:

- ``full``: today's full-body window (floor strip to above the head, as ``scene.camera_path``).
- ``upper``: from mid-thigh (halfway between hip and knee joints) to just above the highest joint
  left in shot, with a tighter margin; for head gestures and gaze, where the head must be large
  enough to read (at least a sixth of the frame height, ``MIN_HEAD_FRACTION``).
"""
from __future__ import annotations

import numpy as np

from fva_blender.blender import scene as stage
from fva_blender.errors import RenderError

FRAMINGS = ("full", "upper")
UPPER_MARGIN = 0.05            # room around the joints in an upper-body shot, in heights
MIN_HEAD_FRACTION = 1.0 / 6.0  # the bar for head gestures: 80 px at 640x480


def check_framing(framing: str) -> str:
    if framing not in FRAMINGS:
        raise RenderError(f"unknown framing '{framing}'; expected one of {', '.join(FRAMINGS)} (or 'auto')")
    return framing


def group_facing(facings_xy) -> np.ndarray:
    """(2,) unit mean of the agents' facing directions; -Y when they cancel out."""
    mean = np.mean(np.asarray(facings_xy, float).reshape(-1, 2), axis=0)
    n = np.linalg.norm(mean)
    return mean / n if n > 1e-6 else np.array([0.0, -1.0])


def group_camera(spec: stage.StageSpec, joints: list[np.ndarray], height: float, facing_xy, *,
                 framing: str = "full", cut_z_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Camera positions and look-at points ``(F, 3)`` (static) framing every agent.

    joints : per agent ``(F, J_k, 3)`` world joint positions (same F). height : metres, the tallest
    agent's standing height. facing_xy : (2,) the group's facing (``group_facing``).
    cut_z_m : for ``upper``, the lowest height to show (mid-thigh); joints that never rise above
    it are left out of the fit.
    """
    check_framing(framing)
    pts = np.concatenate([np.asarray(j, float) for j in joints], axis=1)
    n = pts.shape[0]
    if framing == "upper":
        if cut_z_m is None:
            raise RenderError("framing 'upper' needs the mid-thigh height (cut_z_m)")
        pts = pts[:, pts[..., 2].max(axis=0) >= cut_z_m]
        margin = UPPER_MARGIN * height
        lo, hi = float(cut_z_m), float(pts[..., 2].max()) + margin
    else:
        margin = stage.MARGIN * height
        lo, hi = stage._vertical_window(pts, height)
    z_eye = 0.5 * (lo + hi)
    heading = np.asarray(facing_xy, float)
    view = (stage.view_direction(spec.camera, heading) if spec.camera != "viewer"
            else _viewer_direction(spec, pts))
    right = np.array([view[1], -view[0]])
    lateral, along = pts[..., :2] @ right, pts[..., :2] @ view
    centre = 0.5 * (lateral.max() + lateral.min()) * right + along.mean() * view
    target = np.broadcast_to(np.r_[centre, z_eye], (n, 3)).copy()
    if spec.camera == "viewer":
        return np.broadcast_to(np.asarray(spec.eye_m, float), (n, 3)).copy(), target
    t_h, t_v = stage.tan_half_fov(spec)
    rel = pts[..., :2] - centre
    if framing == "upper":
        d = _fit_upper(rel @ view, rel @ right, pts[..., 2], z_eye, 0.5 * (hi - lo), margin, t_h, t_v)
    else:
        d = stage.fit_distance(pts, np.broadcast_to(centre, (n, 2)), view, z_eye, 0.5 * (hi - lo) - margin,
                               height, t_h, t_v)
    return np.broadcast_to(np.r_[centre - d * view, z_eye], (n, 3)).copy(), target


def _fit_upper(along, lateral, z, z_eye: float, half_window: float, margin: float, t_h: float, t_v: float) -> float:
    """Camera distance for an upper-body shot: the window's half height at the group's centre, and
    every joint (at its own depth) inside the sides and below the top with ``margin``. The bottom
    edge is a cut (mid-thigh), so joints near it need no margin."""
    need_top = np.where(z > z_eye, (z - z_eye + margin) / t_v - along, -np.inf)
    need_side = (np.abs(lateral) + margin) / t_h - along
    return float(max(half_window / t_v, need_top.max(), need_side.max()))


def _viewer_direction(spec: stage.StageSpec, pts: np.ndarray) -> np.ndarray:
    if spec.eye_m is None:
        raise RenderError("camera 'viewer' needs an eye position (x, y, z) in metres")
    d = pts[..., :2].reshape(-1, 2).mean(axis=0) - np.asarray(spec.eye_m, float)[:2]
    if np.linalg.norm(d) < 1e-6:
        raise RenderError("the viewer's eye stands on the agents; move it away")
    return d / np.linalg.norm(d)
