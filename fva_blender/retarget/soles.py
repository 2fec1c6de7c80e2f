"""Where a character's soles are: points on the underside of each foot, measured at rest.

A foot touches the floor with its sole, not with its ankle joint. A :class:`SoleModel` holds, per
side, points of the foot's surface carried by the foot bone (offsets from the ankle joint) and by
the toe bone (offsets from the toe joint), in rest-pose world axes (metres, Z up). Moving them
rigidly with their bone gives, frame by frame, the lowest point of the shoe, which is what a viewer
sees touching the floor (the skinned mesh blends foot and toe near the ball; that blend moves a
point by millimetres, not centimetres).

Three sources, best first:

- ``sole_from_vertices``: the skinned mesh, vertices weighted mostly to a foot or toe bone (imported
  rigs measure them in Blender, ``blender/soles.py``; built-ins from their definition, the
  numpy mannequin body). Only the convex hull's vertices are kept: the lowest point of a rigidly
  moved point set is always one of them, so nothing is lost and a few dozen points remain.
- ``sole_from_joints``: a rig without a mesh (``rigs/mixamo.toml``): the rest pose stands on
  ``z = min(0, lowest joint)``, so the sole is the points of that floor under the ankle, the toe
  joint and the toe's end.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError

SIDES = ("left", "right")
DOMINANT_WEIGHT = 0.5        # a vertex belongs to the bone carrying at least half of its weight
MIN_VERTICES = 4


@dataclass(frozen=True)
class SoleModel:
    """Sole points of both feet at rest (metres, rest world axes, Z up).

    foot_points : {side: (N, 3)} offsets from the ankle (``*_foot`` joint) of points carried by the
        foot bone. toe_points : {side: (M, 3)} offsets from the toe joint (``*_toe``) of points
        carried by the toe bone; (0, 3) when the rig has no toe. source : ``mesh``, ``definition``
        or ``joints``.
    """

    foot_points: dict[str, np.ndarray]
    toe_points: dict[str, np.ndarray]
    source: str

    def heights_m(self) -> dict[str, dict[str, float]]:
        """{side: {"ankle": sole depth below the ankle joint, "toe": below the toe joint}} at rest."""
        out = {}
        for side in SIDES:
            toe = self.toe_points[side]
            out[side] = {"ankle": float(-self.foot_points[side][:, 2].min()),
                         "toe": float(-toe[:, 2].min()) if len(toe) else float("nan")}
        return out

    def as_dict(self) -> dict:
        """JSON facts for a sidecar: source, point counts, depths below the joints (metres)."""
        return {"source": self.source, "depth_below_joint_m": {
                    s: {k: round(v, 4) for k, v in d.items()} for s, d in self.heights_m().items()},
                "points": {s: [len(self.foot_points[s]), len(self.toe_points[s])] for s in SIDES}}


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull's vertices of ``points (N, 3)`` (all points when the set is flat)."""
    if len(points) <= MIN_VERTICES:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points


def sole_from_vertices(skeleton: Skeleton, found: dict[str, int], vertices_m: np.ndarray,
                       weights: dict[str, np.ndarray], *, source: str = "mesh") -> SoleModel:
    """Sole points from a skinned mesh at rest.

    vertices_m : (V, 3) rest positions, world metres. weights : {bone name: (V,) weight} for the
    foot and toe bones (other bones may be left out). A vertex counts for the foot (toe) bone when
    that bone carries at least half its weight and more than the other one.
    """
    rest_pos, _ = skeleton.rest_world()
    vertices_m = np.asarray(vertices_m, float)
    feet, toes = {}, {}
    for side in SIDES:
        j_foot, j_toe = found[f"{side}_foot"], found.get(f"{side}_toe")
        w_foot = np.asarray(weights.get(skeleton.names[j_foot], np.zeros(len(vertices_m))), float)
        w_toe = (np.asarray(weights.get(skeleton.names[j_toe], np.zeros(len(vertices_m))), float)
                 if j_toe is not None else np.zeros(len(vertices_m)))
        on_foot = (w_foot >= DOMINANT_WEIGHT) & (w_foot >= w_toe)
        on_toe = (w_toe >= DOMINANT_WEIGHT) & (w_toe > w_foot)
        if on_foot.sum() < MIN_VERTICES:
            raise RigError(f"the mesh has fewer than {MIN_VERTICES} vertices weighted to "
                           f"{skeleton.names[j_foot]}: its sole cannot be measured")
        feet[side] = _hull(vertices_m[on_foot]) - rest_pos[j_foot]
        toes[side] = (_hull(vertices_m[on_toe]) - rest_pos[j_toe] if j_toe is not None and on_toe.any()
                      else np.zeros((0, 3)))
    return SoleModel(feet, toes, source)


_JOINT_SOLES: dict = {}


def sole_from_joints(skeleton: Skeleton, found: dict[str, int]) -> SoleModel:
    """Sole points of a rig without a mesh: the rest floor under ankle, toe joint and toe tip.

    Remembered per skeleton (the last few), so retargeting many clips onto one rig builds it once.
    """
    key = (id(skeleton), tuple(sorted(found.items())))
    hit = _JOINT_SOLES.get(key)
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    if len(_JOINT_SOLES) >= 8:
        _JOINT_SOLES.pop(next(iter(_JOINT_SOLES)))
    sole = _joint_sole(skeleton, found)
    _JOINT_SOLES[key] = (skeleton, sole)
    return sole


def _joint_sole(skeleton: Skeleton, found: dict[str, int]) -> SoleModel:
    rest_pos, rest_q = skeleton.rest_world()
    floor_z = min(0.0, float(rest_pos[:, 2].min()))
    feet, toes = {}, {}
    for side in SIDES:
        ankle = rest_pos[found[f"{side}_foot"]]
        feet[side] = np.array([[0.0, 0.0, floor_z - ankle[2]]])
        j_toe = found.get(f"{side}_toe")
        if j_toe is None:
            toes[side] = np.zeros((0, 3))
            continue
        toe = rest_pos[j_toe]
        tips = [rest_pos[c] - toe for c in skeleton.children(j_toe)]
        if j_toe in skeleton.end_sites:
            tips.append(rot.rotate(rest_q[j_toe], skeleton.end_sites[j_toe]))
        pts = [np.zeros(3)] + [t for t in tips if np.linalg.norm(t) > 1e-6]
        pts = np.array(pts)
        pts[:, 2] = floor_z - toe[2]
        toes[side] = pts
    return SoleModel(feet, toes, "joints")
