"""What ``fva mocap check`` asks of one motion on one character, as numbers and verdicts (numpy only).

``blender/check.py`` evaluates the rendered character in Blender (the skinned mesh and the posed
armature, frame by frame) and hands the arrays here. Conventions as in ``fva_blender.core``:
world metres, Z up, quaternions wxyz; the floor is z = 0. Each check returns a plain dict with
its numbers and ``ok``; ``verdict`` names the checks that failed.

- ``floor``: the lowest point of the body within ``FLOOR_TOLERANCE_M`` of the floor in at least
  ``FLOOR_SHARE`` of the frames and never below ``FLOOR_LOWEST_M`` (feet on the floor, none in it);
- ``posture``: the top of the body against the same clip without foot locking on the levelled
  floor (``footskate.levelled_reference``): median drop within ``POSTURE_MEDIAN_M``, any frame
  within ``POSTURE_MAX_M``; the drop against the uncleaned render as it is (floor not levelled) is
  reported beside it;
- ``facing``: the figure upright (hips -> head within ``UPRIGHT_LIMIT_DEG`` of vertical, median:
  not lying down or upside down)
  and, for a clip that travels ``MIN_TRAVEL_M`` or more, facing its direction of travel within
  ``FACING_LIMIT_DEG`` (a figure turned or mirrored walks sideways or backwards);
- ``height``: the standing height at rest in ``HEIGHT_RANGE_M`` (a character in centimetres, or a
  hand, is not a person) and the rendered figure at least ``RENDERED_HEIGHT_SHARE`` of it (median;
  a kneeling or lying figure is not);
- ``left_stays_left`` and ``head_level`` come from ``quality`` (the qa block's checks).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.retarget import quality as qm

FLOOR_TOLERANCE_M = 0.015
FLOOR_SHARE = 0.95
FLOOR_LOWEST_M = -0.02
POSTURE_MEDIAN_M = 0.05
POSTURE_MAX_M = 0.10
UPRIGHT_LIMIT_DEG = 60.0     # a stooped old walk leans ~35 deg; a lying figure 90, an upside-down one 180
FACING_LIMIT_DEG = 60.0
MIN_TRAVEL_M = 0.5
HEIGHT_RANGE_M = (1.0, 2.5)
RENDERED_HEIGHT_SHARE = 0.8
CHECKS = ("retargeted", "left_stays_left", "facing", "height", "floor", "posture", "head_level")


@dataclass(frozen=True)
class CheckOptions:
    """fps : the clips' rate. frames : the first N frames of each clip are checked. resolution :
    (width, height) of the rendered tiles. sheet_frames : tiles per pair on the sheet."""

    fps: float = 30.0
    frames: int = 90
    resolution: tuple[int, int] = (160, 120)
    sheet_frames: int = 3

    def as_dict(self) -> dict:
        return {"fps": self.fps, "frames": self.frames, "resolution": list(self.resolution),
                "sheet_frames": self.sheet_frames}

    @classmethod
    def from_dict(cls, d: dict) -> "CheckOptions":
        return cls(fps=float(d["fps"]), frames=int(d["frames"]), resolution=tuple(d["resolution"]),
                   sheet_frames=int(d["sheet_frames"]))


def sheet_picks(n_frames: int, k: int) -> list[int]:
    """Blender frames (1-based) of the ``k`` tiles of an ``n_frames`` clip, spread evenly inside it."""
    return sorted({int(n_frames * (i + 0.5) / k) + 1 for i in range(k)})


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def floor_contact(lowest_m: np.ndarray) -> dict:
    """The lowest body point per frame ``(F,)`` against the floor (see the module doc)."""
    lowest_m = np.asarray(lowest_m, float)
    share = float(np.mean(np.abs(lowest_m) <= FLOOR_TOLERANCE_M))
    return {"within_share": _r(share, 3), "lowest_min_m": _r(lowest_m.min()), "lowest_max_m": _r(lowest_m.max()),
            "ok": bool(share >= FLOOR_SHARE and lowest_m.min() >= FLOOR_LOWEST_M)}


def posture_kept(top_m: np.ndarray, top_reference_m: np.ndarray, top_uncleaned_m: np.ndarray) -> dict:
    """Top of the body per frame ``(F,)`` with foot locking, without it on the levelled floor
    (``top_reference_m``) and without it as rendered (``top_uncleaned_m``)."""
    below = np.asarray(top_reference_m, float) - np.asarray(top_m, float)
    raw = np.asarray(top_uncleaned_m, float) - np.asarray(top_m, float)
    return {"below_median_m": _r(np.median(below)), "below_max_m": _r(below.max()),
            "below_uncleaned_median_m": _r(np.median(raw)), "below_uncleaned_max_m": _r(raw.max()),
            "ok": bool(np.median(below) <= POSTURE_MEDIAN_M and below.max() <= POSTURE_MAX_M)}


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(a * b, axis=-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def upright_and_facing(heads: np.ndarray, quats: np.ndarray, skeleton: Skeleton, found: dict[str, int]) -> dict:
    """From the posed armature: heads ``(F, J, 3)``, world orientations ``(F, J, 4)`` of ``skeleton``'s
    joints. Forward is the body's rest left (left minus right hip joint) carried by the hips, crossed
    with up (left +X x up +Z = forward -Y, the project's convention)."""
    hips, head = found["hips"], found["head"]
    spine = heads[:, head] - heads[:, hips]
    upright = float(np.median(_angle_deg(spine, np.array([0.0, 0.0, 1.0]))))
    rest_pos, rest_q = skeleton.rest_world()
    lateral = rest_pos[found["left_upleg"]] - rest_pos[found["right_upleg"]]
    left = rot.rotate(rot.mul(quats[:, hips], rot.conj(rest_q[hips])[None]), lateral / np.linalg.norm(lateral))
    forward = np.cross(left, [0.0, 0.0, 1.0])
    forward[:, 2] = 0.0
    travel = heads[-1, hips, :2] - heads[0, hips, :2]
    out = {"upright_deg": _r(upright, 2), "travel_m": _r(np.linalg.norm(travel), 3), "facing_travel_deg": None}
    ok = upright <= UPRIGHT_LIMIT_DEG
    if np.linalg.norm(travel) >= MIN_TRAVEL_M:
        mean_forward = forward.mean(axis=0)
        facing = float(_angle_deg(mean_forward[:2], travel))
        out["facing_travel_deg"] = _r(facing, 2)
        ok = ok and facing <= FACING_LIMIT_DEG
    out["ok"] = bool(ok)
    return out


def figure_height(rest_height_m: float, lowest_m: np.ndarray, top_m: np.ndarray) -> dict:
    """The character's rest height and the rendered figure's (top minus lowest point, median)."""
    rendered = float(np.median(np.asarray(top_m, float) - np.asarray(lowest_m, float)))
    lo, hi = HEIGHT_RANGE_M
    return {"rest_m": _r(rest_height_m, 3), "rendered_median_m": _r(rendered, 3),
            "ok": bool(lo <= rest_height_m <= hi and rendered >= RENDERED_HEIGHT_SHARE * rest_height_m)}


def left_stays_left(heads: np.ndarray, quats: np.ndarray, skeleton: Skeleton, found: dict[str, int]) -> dict:
    """``quality.left_stays_left`` on the posed armature."""
    return qm.left_stays_left(heads, quats[:, found["hips"]], skeleton, found)


def verdict(checks: dict[str, dict | None]) -> tuple[bool, list[str]]:
    """Whether every check that ran passed, and the names of those that failed (in ``CHECKS`` order)."""
    failed = [name for name in CHECKS if checks.get(name) is not None and not checks[name].get("ok", False)]
    return not failed, failed
