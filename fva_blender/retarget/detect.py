"""Which name map fits a skeleton: a map under ``rigs/``, or one inferred from the skeleton.

It sits above both ``maps`` (the written maps) and ``automap`` (inference), which must not know
about each other's users.
"""
from __future__ import annotations

from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.automap import infer_map
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, REQUIRED_JOINTS
from fva_blender.retarget import maps
from fva_blender.retarget.maps import RigMap, available_maps, normalize_name


def detect_map(skeleton: Skeleton, *, where: str = "") -> RigMap:
    """The map that fits ``skeleton`` best (most joints matched, all required present).

    Raises ``RigError`` naming, for the closest map, the required joints it could not find.
    """
    best, best_score, best_missing = None, float("-inf"), None
    for m in available_maps():
        lookup = {normalize_name(n) for n in skeleton.names}
        matched = {c for c, n in m.joints.items() if normalize_name(n) in lookup}
        missing = REQUIRED_JOINTS - matched
        score = len(matched) - 100 * len(missing)
        if score > best_score:
            best, best_score, best_missing = m, score, missing
    if best is None:
        raise RigError("no rig maps found in " + str(maps.RIGS_DIR))
    if best_missing:
        try:
            return infer_map(skeleton, where=where).rig_map
        except RigError as auto:
            inferred = f" ({auto.message})"
        names = ", ".join(f"{c} (expected '{best.joints.get(c, '?')}')"
                          for c in sorted(best_missing, key=CANONICAL_JOINTS.index))
        raise RigError(f"no rig map fits this skeleton; closest is '{best.name}', which lacks the required "
                       f"joints {names}. Add a map under rigs/ for this naming convention{inferred}.",
                       path=where or None)
    return best
