"""Footskate cleanup of a retargeted motion: feet that meet the floor and stay where they land.

``clean_feet(motion, found, sole, mode)`` works on a motion already on the target skeleton
(world metres, Z up, as ``solve.from_canonical`` returns it) and changes only the legs and the
hips' height. Four stages, each in its module:

1. **Floor level** (here). Sole heights come from the character's :class:`~soles.SoleModel` (the
   lowest shoe point carried by the foot bone = heel, by the toe bone = toe). Captures stand on
   floors that are not quite level (CMU 02_01's rises 4 cm): a running median (1.5 s) of the lower
   foot's sole height, smoothed by a box average of the same width, is taken off the hips' height,
   so the floor is z = 0 throughout.
2. **Contacts** (``footskate_contacts.detect_contacts``): heel and toe of each foot touch when their
   sole height and horizontal speed are small in units of the leg length, with hysteresis; a foot
   is in stance while heel or toe touches (gaps closed, short stances dropped, a walk's short
   flights joined to the next stance).
3. **Targets** (``footskate_targets.plan``). In stance the foot's lowest sole point is put on z = 0
   (``floor`` and ``lock``). ``lock`` also pins it: the foot keeps the yaw it had when the contact
   began, and the pivot (the sole under the ankle while the heel touches, under the ball once only
   the toe does) stays where it landed; at a pivot change the new pivot is pinned where it is then,
   so nothing jumps. Targets blend in over ``BLEND_S`` before a stance and out after it
   (smoothstep). On every frame the foot is kept out of the floor.
4. **Legs** (``footskate_legs.lower_and_solve``). Hips are lowered (smoothly) where a leg could not
   reach its target without straightening past ``legik.MIN_KNEE_DEG``, but never more than
   ``MAX_HIPS_LOWERED_LEGS`` leg lengths below the uncleaned motion on the levelled floor (taking
   the floor level off moves the whole figure, feet too): foot locking does not change the
   posture. A target still out of reach gives way (moved horizontally toward the hip until the
   leg reaches it: the foot slides a little). Then each leg is solved with analytic two-bone IK, the knee bending in the plane the source knee
   bends in. Thigh and shin turn by the shortest arc from their source directions (twist kept);
   foot and toe take their target orientations.

Every bone outside the legs keeps its source rotation, so mapped segments outside the legs keep
their source directions exactly; ``mode="off"`` returns the motion unchanged.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.ndimage import percentile_filter, uniform_filter1d

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import FVAError
from fva_blender.retarget.footskate_contacts import Contacts, detect_contacts
from fva_blender.retarget.footskate_legs import LEG_PARTS, Side, cached_legs, group_legs, lower_and_solve
from fva_blender.retarget.footskate_targets import plan
from fva_blender.retarget.soles import SoleModel
from fva_blender.retarget.stances import SIDES

MODES = ("off", "floor", "lock")
FLOOR_WINDOW_S = 1.5
FLOOR_PERCENTILE = 50
# The hips come down at most this many leg lengths below the uncleaned (--feet off) motion on the
# levelled floor: a pin that needs more gives way (the foot slides) rather than the body crouching.
MAX_HIPS_LOWERED_LEGS = 0.1


def check_mode(mode: str) -> str:
    """``mode`` if it is one of ``MODES``, else ``FVAError`` naming the choices."""
    if mode not in MODES:
        raise FVAError(f"unknown feet mode '{mode}'; expected one of {', '.join(MODES)}")
    return mode


def _floor_level(lowest_m: np.ndarray, fps: float) -> np.ndarray:
    """(F,) smooth floor height under a walk from the lower foot's sole height per frame."""
    window = max(3, int(round(FLOOR_WINDOW_S * fps)))
    level = percentile_filter(lowest_m, FLOOR_PERCENTILE, size=window, output=np.empty_like(lowest_m), mode="nearest")
    return uniform_filter1d(level, size=window, output=np.empty_like(level), mode="nearest")


def _level_and_detect(sides: dict[str, Side], fps: float, leg_m: float) -> tuple[np.ndarray, Contacts]:
    """Take the floor level off the legs' heights (in place); the floor level ``(F,)`` and the contacts."""
    heights = {s: d.p[:, 2, 2] + d.heel_toe.T for s, d in sides.items()}         # (2, F) rows
    lowest = [np.minimum(h[0], h[1]) for h in heights.values()]
    floor = _floor_level(lowest[0] if len(lowest) == 1 else np.minimum(*lowest), fps)
    points = {}
    for s, d in sides.items():
        d.p[..., 2] -= floor[:, None]
        # (F, pivot, xy) views of (pivot, xy, F) rows, which the detection reads row by row
        points[s] = (d.pivots[..., :2].transpose(1, 2, 0) + d.p[:, 2, :2].T).transpose(2, 0, 1)
    return floor, detect_contacts({s: (h - floor).T for s, h in heights.items()}, points, fps, leg_m)


def _feet_report(mode: str, contacts: Contacts, leg_m: float, floor: np.ndarray, drop: np.ndarray,
                 given_way: int, sole: SoleModel) -> dict:
    return {"mode": mode, "contacts": contacts.as_dict(), "leg_length_m": round(leg_m, 4),
            "floor_level_m": [round(float(floor.min()), 4), round(float(floor.max()), 4)],
            "hips_lowered_max_m": round(float(drop.max()), 4),
            "hips_lowered_limit_m": round(MAX_HIPS_LOWERED_LEGS * leg_m, 4),
            "pins_given_way_frames": int(given_way), "sole": sole.as_dict(),
            "floor_level_per_frame_m": np.round(floor, 4).tolist()}


def report_for_frames(report: dict, n_frames: int) -> dict:
    """``report`` (``meta["feet"]``) with its stances and per-frame floor cut to the first ``n_frames`` frames."""
    if "contacts" not in report:
        return report
    cut = {s: [[a, min(b, n_frames)] for a, b in runs if a < n_frames] for s, runs in report["contacts"].items()}
    out = dict(report, contacts=cut)
    if "floor_level_per_frame_m" in report:
        out["floor_level_per_frame_m"] = report["floor_level_per_frame_m"][:n_frames]
    return out


def levelled_reference(off: Motion, feet: dict) -> Motion:
    """The ``--feet off`` motion ``off`` standing on the floor the cleanup levelled (``feet`` its
    report, ``meta["feet"]``): the root lowered by the floor level taken off in each frame, so it
    differs from the cleaned motion only by what foot locking did to the posture."""
    floor = np.asarray(feet.get("floor_level_per_frame_m", []), float)
    if not len(floor):
        return off
    root = off.root_positions.copy()
    n = min(len(root), len(floor))
    root[:n, 2] -= floor[:n]
    return replace(off, root_positions=root)


def clean_world(skeleton: Skeleton, world: np.ndarray, positions: np.ndarray, root: np.ndarray, fps: float,
                found: dict[str, int], sole: SoleModel, mode: str = "lock", *,
                in_place: bool = False) -> tuple[np.ndarray, np.ndarray, dict]:
    """The cleanup on FK arrays: world rotations ``(F, J, 4)`` and positions ``(F, J, 3)`` (metres,
    Z up) of a motion on ``skeleton`` and its root path ``(F, 3)``.

    Returns new world rotations (only the legs' joints differ), the new root path and the report
    (mode, stances as frame ranges, floor level taken off, hips lowered, sole facts).
    ``in_place``: the legs' new rotations are written into ``world`` itself, which is returned
    (for a caller whose ``world`` is its own temporary: it saves copying the whole array).
    """
    check_mode(mode)
    legs = cached_legs(skeleton, found, sole)
    leg_m = sum(g.thigh_m + g.shin_m for g in legs.values()) / len(legs)
    groups, sides = group_legs(legs, world, positions)
    floor, contacts = _level_and_detect(sides, fps, leg_m)
    targets, drop, held_up = plan(groups, sides, contacts, mode, fps, MAX_HIPS_LOWERED_LEGS * leg_m)
    given_way = lower_and_solve(groups, legs, targets, drop, held_up)
    out = world if in_place else world.copy()
    for d in sides.values():
        out[:, d.joints] = d.q
    root = root.copy()
    root[:, 2] -= floor + drop
    report = _feet_report(mode, contacts, leg_m, floor, drop, given_way, sole)
    return out, root, report


def clean_feet(motion: Motion, found: dict[str, int], sole: SoleModel, mode: str = "lock") -> Motion:
    """``motion`` (target skeleton, basis rotations, root in world metres, Z up) with its feet on the
    floor (``floor``) and planted (``lock``); see the module doc. ``meta["feet"]`` holds the report."""
    check_mode(mode)
    if mode == "off":
        return replace(motion, meta=dict(motion.meta, feet={"mode": "off"}))
    positions, world = motion.fk()
    world_new, root, feet = clean_world(motion.skeleton, world, positions, motion.root_positions, motion.fps,
                                        found, sole, mode)
    sk = motion.skeleton
    js = [j for s in SIDES for j in (found[f"{s}_{p}"] for p in LEG_PARTS if f"{s}_{p}" in found)]
    local = rot.mul(rot.conj(world_new[:, sk.parents[js]]), world_new[:, js])
    basis = motion.rotations.copy()
    basis[:, js] = rot.make_continuous(rot.mul(rot.conj(sk.rest_rotations[js])[None], local))
    return replace(motion, rotations=basis, root_positions=root, meta=dict(motion.meta, feet=feet))
