"""Static geometry of a scenario: the walkable floor, obstacles inflated by an agent's radius, clearances.

Shapely does the polygon work (union, inflation, "is this segment inside the free space"). The
free space for an agent of radius r is the floor shrunk by ``r + margin`` minus every obstacle
grown by ``r + margin`` (mitred, so boxes stay boxes and their corners are the roadmap's nodes).
Clearances are exact point-to-box distances in numpy, batched over agents.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import box as shapely_box

from fva_blender.sim.scenario import Scenario

NODE_OFFSET_M = 0.02      # roadmap nodes sit this far outside the inflated obstacles' corners


def union_of(boxes) -> shapely.Geometry:
    return shapely.union_all([shapely_box(*b.bounds) for b in boxes])


@dataclass(frozen=True)
class FreeSpace:
    """Where the centre of an agent of radius ``radius_m`` may be (with ``margin_m`` to spare).

    region : shapely polygon (prepared) of admissible centres. nodes : (M, 2) corners of the
    inflated obstacles that lie inside ``region`` (the roadmap's vertices).
    """

    radius_m: float
    margin_m: float
    region: shapely.Geometry
    nodes: np.ndarray

    def contains_points(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: the points ``xy (N, 2)`` lie in the free space (boundary included)."""
        return shapely.covers(self.region, shapely.points(np.asarray(xy, float)))

    def visible(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(...) bool: the straight segments ``a -> b`` (..., 2) lie entirely in the free space."""
        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        flat_a, flat_b = a.reshape(-1, 2), b.reshape(-1, 2)
        same = np.all(np.abs(flat_a - flat_b) < 1e-9, axis=1)
        lines = shapely.linestrings(np.stack([flat_a, flat_b + same[:, None] * 1e-7], axis=1))
        return shapely.covers(self.region, lines).reshape(a.shape[:-1])


def free_space(scenario: Scenario, radius_m: float, margin_m: float | None = None) -> FreeSpace:
    """The free space of ``scenario`` for an agent of ``radius_m`` (margin: the scenario's)."""
    margin = scenario.simulation.clearance_margin_m if margin_m is None else float(margin_m)
    grow = float(radius_m) + margin
    floor = union_of(scenario.floor).buffer(-grow, join_style="mitre")
    blocked = [shapely_box(*b.bounds).buffer(grow, join_style="mitre") for b in scenario.obstacles]
    region = floor.difference(shapely.union_all(blocked)) if blocked else floor
    corners = [np.asarray(shapely_box(*b.bounds).buffer(grow + NODE_OFFSET_M, join_style="mitre").exterior.coords)[:-1]
               for b in scenario.obstacles]
    nodes = np.concatenate(corners) if corners else np.zeros((0, 2))
    shapely.prepare(region)
    inside = shapely.covers(region, shapely.points(nodes)) if len(nodes) else np.zeros(0, bool)
    return FreeSpace(float(radius_m), margin, region, nodes[inside])


def box_arrays(boxes) -> np.ndarray:
    """(B, 4) x0, y0, x1, y1 of each box."""
    return np.array([b.bounds for b in boxes], float).reshape(-1, 4)


def distance_to_boxes(xy: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(..., B) distance from points ``xy (..., 2)`` to axis-aligned boxes ``(B, 4)`` (0 inside)."""
    p = np.asarray(xy, float)[..., None, :]
    lo, hi = boxes[:, :2], boxes[:, 2:]
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.linalg.norm(d, axis=-1)


def static_clearance(xy: np.ndarray, radius_m, boxes: np.ndarray) -> np.ndarray:
    """(...) gap between discs at ``xy (..., 2)`` of ``radius_m`` and the nearest box (negative: overlap)."""
    if len(boxes) == 0:
        return np.full(np.asarray(xy).shape[:-1], np.inf)
    return distance_to_boxes(xy, boxes).min(axis=-1) - np.asarray(radius_m, float)


def pairwise_clearance(xy: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N,) for discs ``xy (N, 2)`` of ``radii (N,)``: each one's gap to its nearest other disc.

    Uses a cell grid (cell = twice the largest radius plus 1 m) so 10,000 discs stay cheap.
    """
    from scipy.spatial import cKDTree

    n = len(xy)
    out = np.full(n, np.inf)
    if n < 2:
        return out
    reach = 2.0 * float(np.max(radii)) + 1.0
    tree = cKDTree(xy)
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1) - radii[pairs[:, 0]] - radii[pairs[:, 1]]
        np.minimum.at(out, pairs[:, 0], gap)
        np.minimum.at(out, pairs[:, 1], gap)
    return out
