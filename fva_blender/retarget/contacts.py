"""Foot contacts and foot slide, measured the same way on any humanoid motion.

Each foot is watched through two joints: the ankle (canonical ``*_foot``, standing in for the
heel) and the ball (``*_toe``, when the rig has one). Positions are first smoothed with a centred
0.1 s moving average: real captures jitter by several millimetres from frame to frame (the Daz
conversions wobble at ~10 Hz), and summing raw per-frame steps would count that noise as slide.
A joint touches the floor on a frame when it is within ``height_tol_m`` of its own floor level
and its horizontal speed is below ``speed_tol_m_s``. The floor level is a running 5th percentile
of the joint's height over 1.5 s, which follows floors that are not level (CMU 02_01's feet rise
by 4 cm over the walk) and ignores the ankle's resting height above the sole. A foot is in stance
while either joint touches; runs shorter than ``min_stance_s`` are dropped. The slide of a frame
is the smallest horizontal displacement among the joints touching then (a foot rolling over its
ball has a still ball and a moving ankle: only the ball counts). A stance's slide is the sum over
its frames, in metres.

Positions are computed by FK in world metres, Z up (BVH files are converted with their rig map's
up axis and ``unit_scale_m``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import percentile_filter, uniform_filter1d

from fva_blender.core.motion import Motion, change_basis
from fva_blender.errors import RigError
from fva_blender.retarget.detect import source_map
from fva_blender.retarget.maps import RigMap
from fva_blender.retarget.rest import file_to_world, leg_length
from fva_blender.retarget.stances import SIDES, runs

DEFAULT_HEIGHT_TOL_M = 0.03
DEFAULT_SPEED_TOL_M_S = 0.35
MIN_STANCE_S = 0.08
SMOOTH_S = 0.1
FLOOR_WINDOW_S = 1.5


@dataclass(frozen=True)
class WorldFK:
    """A motion's FK in world metres, Z up, with its rig map resolved.

    positions_m : (F, J, 3) joint positions. orientations : (F, J, 4) wxyz world rotations.
    rest_orientations : (J, 4) world rotations at rest (so ``q * rest^-1`` is the change from rest).
    found : {canonical joint: joint index}. leg_length_m : mean thigh + shin length at rest.
    """

    positions_m: np.ndarray
    orientations: np.ndarray
    rest_orientations: np.ndarray
    found: dict[str, int]
    rig_map: RigMap
    leg_length_m: float
    fps: float


def world_fk(motion: Motion, rig_map: RigMap | None = None) -> WorldFK:
    """FK of ``motion`` in metres, Z up (BVH files converted by their map's up axis and unit scale)."""
    where = motion.meta.get("path", "")
    motion, rig_map = source_map(motion, rig_map, where=where)
    if rig_map.unit_scale_m is None:
        raise RigError(f"rig map '{rig_map.name}' has no unit_scale_m, so distances cannot be given in metres",
                       path=where or None)
    axes = file_to_world(rig_map, motion.meta)
    if not np.array_equal(axes, np.eye(3)):
        motion = change_basis(motion, axes)
    found = rig_map.resolve(motion.skeleton, where=where)
    pos, quat = motion.fk()
    rest_pos, rest_q = motion.skeleton.rest_world()
    scale = rig_map.unit_scale_m
    legs_m = leg_length(motion.skeleton, found, rest_pos) * scale
    return WorldFK(pos * scale, quat, rest_q, found, rig_map, legs_m, motion.fps)


def foot_points_m(pos_m: np.ndarray, found: dict[str, int], fps: float) -> dict[str, np.ndarray]:
    """{side: (F, P, 3)} smoothed positions of the ankle and (when mapped) the ball of each foot."""
    size = max(1, int(round(SMOOTH_S * fps)) | 1)   # odd, so the average is centred
    out = {}
    for side in SIDES:
        joints = [found[f"{side}_foot"]] + ([found[f"{side}_toe"]] if f"{side}_toe" in found else [])
        out[side] = uniform_filter1d(pos_m[:, joints], size=size, axis=0, mode="nearest")
    return out


@dataclass(frozen=True)
class FootContacts:
    """Stance detection result for one motion.

    touching : {side: (F, P) bool} which watched joint touches the floor on each frame.
    stance : {side: (F,) bool} the foot is in stance.
    points_m : {side: (F, P, 3)} world positions (metres, Z up) of the watched joints.
    fps : frames per second.
    """

    touching: dict[str, np.ndarray]
    stance: dict[str, np.ndarray]
    points_m: dict[str, np.ndarray]
    fps: float

    def stances(self, side: str) -> list[tuple[int, int]]:
        """[(first frame, stop frame)) of each stance of ``side``."""
        return runs(self.stance[side])


def detect_contacts(points_m: dict[str, np.ndarray], fps: float, *,
                    height_tol_m: float = DEFAULT_HEIGHT_TOL_M, speed_tol_m_s: float = DEFAULT_SPEED_TOL_M_S,
                    min_stance_s: float = MIN_STANCE_S) -> FootContacts:
    """Stance of each foot from its joints' heights and horizontal speeds (see the module doc)."""
    touching, stance = {}, {}
    for side, pts in points_m.items():
        height = pts[..., 2]
        window = max(3, int(round(FLOOR_WINDOW_S * fps)))
        floor = percentile_filter(height, 5, size=(window, 1), mode="nearest")
        step = np.linalg.norm(np.diff(pts[..., :2], axis=0), axis=-1)       # (F-1, P) metres
        speed = np.concatenate([step[:1], 0.5 * (step[1:] + step[:-1]), step[-1:]]) * fps
        touch = (height - floor < height_tol_m) & (speed < speed_tol_m_s)
        foot = touch.any(axis=1)
        min_len = max(1, int(round(min_stance_s * fps)))
        for a, b in runs(foot):
            if b - a < min_len:
                foot[a:b] = False
        touching[side] = touch & foot[:, None]
        stance[side] = foot
    return FootContacts(touching, stance, points_m, float(fps))


def stance_slides_m(contacts: FootContacts, side: str) -> np.ndarray:
    """(S,) horizontal slide in metres of each stance of ``side`` (see the module doc)."""
    pts = contacts.points_m[side]
    touch = contacts.touching[side]
    step = np.linalg.norm(np.diff(pts[..., :2], axis=0), axis=-1)         # (F-1, P)
    both = touch[1:] & touch[:-1]
    either = touch[1:] | touch[:-1]
    use = np.where(both.any(axis=1, keepdims=True), both, either)
    per_frame = np.where(use, step, np.inf).min(axis=1)
    per_frame[~np.isfinite(per_frame)] = 0.0
    return np.array([per_frame[a:b - 1].sum() for a, b in contacts.stances(side)])


@dataclass(frozen=True)
class SlideReport:
    """Foot slide of a motion. Lengths in metres, speeds in m/s, times in seconds."""

    n_stances: int
    mean_slide_m: float
    max_slide_m: float
    mean_slide_speed_m_s: float
    stance_time_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def foot_slide(motion: Motion, rig_map: RigMap | None = None, *, height_tol_m: float = DEFAULT_HEIGHT_TOL_M,
               speed_tol_m_s: float = DEFAULT_SPEED_TOL_M_S) -> SlideReport:
    """Detect stances on ``motion`` and measure how far the planted feet slide.

    Stances cut off by the clip's first or last frame are excluded (their length is unknown).
    """
    fk = world_fk(motion, rig_map)
    points = foot_points_m(fk.positions_m, fk.found, motion.fps)
    contacts = detect_contacts(points, motion.fps, height_tol_m=height_tol_m, speed_tol_m_s=speed_tol_m_s)
    slides, frames = [], 0
    for side in SIDES:
        runs = contacts.stances(side)
        per = stance_slides_m(contacts, side)
        for (a, b), s in zip(runs, per):
            if a > 0 and b < motion.n_frames:
                slides.append(s)
                frames += b - a
    if not slides:
        return SlideReport(0, float("nan"), float("nan"), float("nan"), 0.0)
    slides = np.asarray(slides)
    time_s = frames / motion.fps
    return SlideReport(len(slides), float(slides.mean()), float(slides.max()), float(slides.sum() / time_s),
                       time_s)
