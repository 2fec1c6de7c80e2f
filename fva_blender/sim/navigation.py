"""Global and local navigation: a visibility roadmap with shortest paths, and ORCA through RVO2.

**Global.** The roadmap's nodes are the corners of the static obstacles inflated by the agent's
radius plus a margin (:mod:`fva_blender.sim.geometry`); an edge joins two nodes that see each other
through the free space, weighted by its length (networkx). For each goal one Dijkstra from the
goal gives every node its distance to the goal and its next hop, so planning a batch of agents is
one vectorised visibility query: an agent's first waypoint is the visible node minimising
``|agent - node| + distance(node, goal)`` (or the goal itself when visible), then the hops follow.
Paths are recomputed whenever an agent's goal changes.

**Local.** :class:`Orca` owns one ``pyrvo.RVOSimulator`` (the RVO2 library's ORCA): the BFSM
agents, the walking people and the participant are its agents (the participant with zero speed),
the obstacles' boxes its static polygons. ``step(pref_velocities)`` returns the new positions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np
import pyrvo
import shapely

from fva_blender.errors import SceneError
from fva_blender.sim.geometry import FreeSpace
from fva_blender.sim.scenario import Simulation


@dataclass
class Roadmap:
    """Visibility graph over ``free.nodes``; per-goal shortest-path trees are cached."""

    free: FreeSpace
    graph: nx.Graph
    _trees: dict = field(default_factory=dict)

    @classmethod
    def build(cls, free: FreeSpace) -> "Roadmap":
        nodes = free.nodes
        g = nx.Graph()
        g.add_nodes_from(range(len(nodes)))
        if len(nodes) > 1:
            vis = free.visible(nodes[:, None, :], nodes[None, :, :])
            i, j = np.nonzero(np.triu(vis, 1))
            lengths = np.linalg.norm(nodes[i] - nodes[j], axis=1)
            g.add_weighted_edges_from(zip(i.tolist(), j.tolist(), lengths.tolist()))
        return cls(free, g)

    def tree(self, goal_xy) -> tuple[np.ndarray, np.ndarray]:
        """(M,) distance from each node to ``goal_xy`` and (M,) next hop (-1: the goal itself)."""
        key = (round(float(goal_xy[0]), 6), round(float(goal_xy[1]), 6))
        if key not in self._trees:
            nodes, goal = self.free.nodes, np.asarray(key)
            g = self.graph.copy()
            if len(nodes):
                seen = np.flatnonzero(self.free.visible(nodes, goal[None]))
                g.add_weighted_edges_from((int(n), "goal", float(np.linalg.norm(nodes[n] - goal))) for n in seen)
            dist = np.full(len(nodes), np.inf)
            nxt = np.full(len(nodes), -1)
            if "goal" in g:
                lengths, paths = nx.single_source_dijkstra(g, "goal")
                for n, d in lengths.items():
                    if n != "goal":
                        dist[n] = d
                        hop = paths[n][-2]
                        nxt[n] = -1 if hop == "goal" else hop
            self._trees[key] = (dist, nxt)
        return self._trees[key]

    def plan(self, starts: np.ndarray, goals) -> list[np.ndarray]:
        """Waypoints ``(K, 2)`` (ending at the goal) from each of ``starts (N, 2)`` to ``goals (N, 2)``.

        ``goals`` may be one point for all. A start outside the free space (pushed there by a
        neighbour) plans from the nearest free point. ``SceneError`` if a goal cannot be reached.
        """
        starts = self._into_free(np.atleast_2d(np.asarray(starts, float)))
        goals = np.broadcast_to(np.asarray(goals, float), starts.shape)
        out: list[np.ndarray] = [g[None].copy() for g in goals]
        todo = np.flatnonzero(~self.free.visible(starts, goals))
        if len(todo) == 0:
            return out
        nodes = self.free.nodes
        keys, inverse = np.unique(goals[todo], axis=0, return_inverse=True)
        trees = [self.tree(g) for g in keys]
        dist = np.stack([d for d, _ in trees])[inverse.ravel()] if len(nodes) else np.zeros((len(todo), 0))
        vis = self.free.visible(starts[todo, None, :], nodes[None]) if len(nodes) else dist.astype(bool)
        cost = np.linalg.norm(starts[todo, None, :] - nodes[None], axis=-1) + dist
        cost[~vis] = np.inf
        first = np.argmin(cost, axis=1) if len(nodes) else np.zeros(len(todo), int)
        for k, a in enumerate(todo.tolist()):
            if not len(nodes) or not np.isfinite(cost[k, first[k]]):
                raise SceneError(f"no path from ({starts[a, 0]:.2f}, {starts[a, 1]:.2f}) to goal "
                                 f"({goals[a, 0]:.2f}, {goals[a, 1]:.2f}) through the free space")
            nxt = trees[int(inverse.ravel()[k])][1]
            hops, n = [], int(first[k])
            while n >= 0:
                hops.append(nodes[n])
                n = int(nxt[n])
            out[a] = np.vstack(hops + [goals[a]])
        return out

    def _into_free(self, xy: np.ndarray) -> np.ndarray:
        inside = self.free.contains_points(xy)
        if inside.all():
            return xy
        out = xy.copy()
        bad = np.flatnonzero(~inside)
        lines = shapely.shortest_line(shapely.points(xy[bad]), self.free.region)
        out[bad] = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 1]
        return out


class Orca:
    """ORCA (RVO2 through ``pyrvo``) for discs ``xy (N, 2)`` of ``radii (N,)`` and ``max_speeds (N,)``.

    boxes : (B, 4) static obstacles x0, y0, x1, y1 (entered counter-clockwise, as RVO2 requires).
    """

    def __init__(self, sim: Simulation, xy: np.ndarray, radii: np.ndarray, max_speeds: np.ndarray,
                 boxes: np.ndarray):
        self.dt = 1.0 / sim.fps
        self.rvo = pyrvo.RVOSimulator(self.dt, sim.neighbor_dist_m, sim.max_neighbors, sim.time_horizon_s,
                                      sim.time_horizon_obst_s, 0.25, 1.0)
        for p, r, v in zip(np.asarray(xy, float).tolist(), np.asarray(radii).tolist(), np.asarray(max_speeds).tolist()):
            self.rvo.add_agent(p, sim.neighbor_dist_m, sim.max_neighbors, sim.time_horizon_s,
                               sim.time_horizon_obst_s, r, v)
        for x0, y0, x1, y1 in np.asarray(boxes, float).reshape(-1, 4).tolist():
            self.rvo.add_obstacle([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        self.rvo.process_obstacles()
        self.n = len(radii)

    def set_max_speeds(self, speeds: np.ndarray, which: np.ndarray) -> None:
        for i, v in zip(which.tolist(), np.asarray(speeds, float).tolist()):
            self.rvo.set_agent_max_speed(i, v)

    def step(self, pref_velocities: np.ndarray) -> np.ndarray:
        """Advance one step with preferred velocities ``(N, 2)``; returns positions ``(N, 2)``."""
        set_pref = self.rvo.set_agent_pref_velocity
        for i, v in enumerate(np.asarray(pref_velocities, float).tolist()):
            set_pref(i, v)
        self.rvo.do_step()
        get = self.rvo.get_agent_position
        return np.array([get(i).to_tuple() for i in range(self.n)])
