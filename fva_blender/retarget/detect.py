"""Which name map fits a skeleton: a map under ``rigs/``, or one inferred from the skeleton.

It sits above both ``maps`` (the written maps) and ``automap`` (inference), which must not know
about each other's users. ``source_map`` is the entry for a source motion: a file whose zero pose
is not a standing figure gets its rest from its posed frames (``retarget.posed``).
"""
from __future__ import annotations

from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.automap import infer_map
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, REQUIRED_JOINTS
from fva_blender.retarget import maps
from fva_blender.retarget.maps import RigMap, available_maps, normalize_name
from fva_blender.retarget.posed import infer_motion, posed_motion


def _named(skeleton: Skeleton, where: str) -> tuple[RigMap | None, str]:
    """(the written map that fits ``skeleton`` best, or None; why the closest one does not fit)."""
    best, best_score, best_missing = None, float("-inf"), None
    lookup = {normalize_name(n) for n in skeleton.names}
    for m in available_maps():
        matched = {c for c, n in m.joints.items() if normalize_name(n) in lookup}
        missing = REQUIRED_JOINTS - matched
        score = len(matched) - 100 * len(missing)
        if score > best_score:
            best, best_score, best_missing = m, score, missing
    if best is None:
        raise RigError("no rig maps found in " + str(maps.RIGS_DIR))
    if best_missing:
        names = ", ".join(f"{c} (expected '{best.joints.get(c, '?')}')"
                          for c in sorted(best_missing, key=CANONICAL_JOINTS.index))
        return None, (f"no rig map fits this skeleton; closest is '{best.name}', which lacks the required "
                      f"joints {names}. Add a map under rigs/ for this naming convention")
    try:
        best.resolve(skeleton, where=where)
    except RigError as exc:                  # every name matches, but not in a chain (a renamed file)
        return None, exc.message
    return best, ""


def _no_fit(why: str, auto: RigError, where: str) -> RigError:
    return RigError(f"{why} ({auto.message}).", path=where or None)


def detect_map(skeleton: Skeleton, *, where: str = "") -> RigMap:
    """The map that fits ``skeleton`` best (most joints matched, all required present, in a chain),
    else one inferred from its rest pose (``automap``).

    Raises ``RigError`` naming, for the closest map, the required joints it could not find.
    For a source motion use ``source_map``, which also handles rest poses that do not stand.
    """
    best, why = _named(skeleton, where)
    if best is not None:
        return best
    try:
        return infer_map(skeleton, where=where).rig_map
    except RigError as auto:
        raise _no_fit(why, auto, where) from None


def source_map(motion: Motion, rig_map: RigMap | None = None, *, where: str = "") -> tuple[Motion, RigMap]:
    """(the motion to solve from, its map): ``rig_map`` or the one that fits, and ``motion`` itself,
    or ``motion`` on the standing rest of its posed frames when its zero pose is not a standing
    figure (``retarget.posed``: a map with ``rest_pose = "posed"``, or an inference that finds so)."""
    if rig_map is None:
        rig_map, why = _named(motion.skeleton, where)
        if rig_map is None:
            try:
                inference, motion = infer_motion(motion, where=where)
            except RigError as auto:
                raise _no_fit(why, auto, where) from None
            return motion, inference.rig_map
    if rig_map.posed_rest:
        motion = posed_motion(motion, rig_map, where=where)
    return motion, rig_map
