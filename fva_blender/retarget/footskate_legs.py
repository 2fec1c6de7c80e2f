"""The footskate cleanup's legs: their geometry, their working arrays, and stage 4 (``footskate``).

``cached_legs`` gives each leg's joints, segment lengths and sole points in its bones' frames;
``group_legs`` stacks the legs with equal bones along the frame axis (one batched pass for both);
``lower_and_solve`` lowers the hips by the planned drop and solves each leg onto its ankle target
with analytic two-bone IK, the knee bending in the plane the source knee bends in. Thigh and shin
turn by the shortest arc from their source directions (twist kept); foot and toe keep the
orientations the targets stage gave them.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget import legik
from fva_blender.retarget.soles import SoleModel
from fva_blender.retarget.stances import SIDES

LEG_PARTS = ("upleg", "leg", "foot", "toe")


@dataclass(frozen=True)
class Leg:
    """Joint indices of one leg and its sole geometry in the foot's and toe's local frames."""

    upleg: int
    leg: int
    foot: int
    toe: int | None
    foot_local: np.ndarray      # (N, 3) sole points, foot frame
    toe_local: np.ndarray       # (M, 3) sole points, toe frame
    pivots_local: np.ndarray    # (2, 3) heel and ball pivots, foot frame
    toe_offset: np.ndarray      # (3,) toe joint in the foot frame
    thigh_front: np.ndarray     # (3,) the body's forward (-Y) at rest, thigh frame
    foot_rest: np.ndarray       # (4,) the foot's rest world rotation
    thigh_m: float
    shin_m: float

    @cached_property
    def carried(self) -> tuple[np.ndarray, np.ndarray]:
        """(N + M, 3) twice: each sole point's part carried by the foot bone (the point, or the toe
        joint for a toe point) and by the toe bone (zero, or the point), in their bones' frames."""
        m = len(self.toe_local)
        return (np.concatenate([self.foot_local, np.repeat(self.toe_offset[None], m, axis=0)]),
                np.concatenate([np.zeros_like(self.foot_local), self.toe_local]))


_LEGS_CACHE: dict = {}


def cached_legs(sk: Skeleton, found: dict[str, int], sole: SoleModel) -> dict[str, Leg]:
    """``_legs``, remembered for the last few (skeleton, sole) pairs: a batch of jobs retargets many
    clips onto one character. Entries hold their objects, so an id is never reused while cached."""
    key = (id(sk), id(sole), tuple(sorted(found.items())))
    hit = _LEGS_CACHE.get(key)
    if hit is not None and hit[0] is sk and hit[1] is sole:
        return hit[2]
    if len(_LEGS_CACHE) >= 8:
        _LEGS_CACHE.pop(next(iter(_LEGS_CACHE)))
    legs = _legs(sk, found, sole)
    _LEGS_CACHE[key] = (sk, sole, legs)
    return legs


def _legs(sk: Skeleton, found: dict[str, int], sole: SoleModel) -> dict[str, Leg]:
    """Each leg's joints, segment lengths and sole geometry in its bones' frames."""
    rest_pos, rest_q = sk.rest_world()
    legs = {}
    for side in SIDES:
        j = {p: found.get(f"{side}_{p}") for p in LEG_PARTS}
        chain = [j["upleg"], j["leg"], j["foot"]] + ([j["toe"]] if j["toe"] is not None else [])
        if any(sk.parents[c] != p for p, c in zip(chain, chain[1:])):
            raise RigError(f"the {side} leg's bones must be parent and child (thigh, shin, foot, toe) for "
                           "the feet cleanup")
        qf = rot.conj(rest_q[j["foot"]])
        depth = sole.heights_m()[side]
        if j["toe"] is not None:
            toe_rel = rest_pos[j["toe"]] - rest_pos[j["foot"]]
            ball = toe_rel + [0.0, 0.0, -(depth["toe"] if np.isfinite(depth["toe"]) else depth["ankle"] + toe_rel[2])]
            toe_local = rot.rotate(rot.conj(rest_q[j["toe"]]), sole.toe_points[side])
        else:
            toe_rel = np.zeros(3)
            front = sole.foot_points[side][np.argmin(sole.foot_points[side][:, 1])]
            ball = np.array([front[0], front[1], -depth["ankle"]])
            toe_local = np.zeros((0, 3))
        pivots = np.stack([[0.0, 0.0, -depth["ankle"]], ball])
        legs[side] = Leg(j["upleg"], j["leg"], j["foot"], j["toe"], rot.rotate(qf, sole.foot_points[side]),
                          toe_local, rot.rotate(qf, pivots), rot.rotate(qf, toe_rel),
                          rot.rotate(rot.conj(rest_q[j["upleg"]]), np.array([0.0, -1.0, 0.0])), rest_q[j["foot"]],
                          float(np.linalg.norm(sk.offsets[j["leg"]])), float(np.linalg.norm(sk.offsets[j["foot"]])))
    return legs


def _z_row(q: np.ndarray) -> np.ndarray:
    """(..., 3) bottom row of the rotation matrices of ``q (..., 4)``: ``z of rotate(q, v) = row . v``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0], out[..., 1], out[..., 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return out


def _sole_z(leg: Leg, q_foot: np.ndarray, q_toe: np.ndarray | None) -> np.ndarray:
    """(F, N + M) heights of the sole points (foot's, then toe's) relative to the ankle joint.

    Turning a foot about the vertical changes none of them, so a yaw lock keeps them.
    """
    zf = _z_row(q_foot)
    heel = zf @ leg.foot_local.T
    if q_toe is None or len(leg.toe_local) == 0:
        return heel
    return np.concatenate([heel, (zf @ leg.toe_offset)[:, None] + _z_row(q_toe) @ leg.toe_local.T], axis=1)


def _matrices(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of unit ``q (..., 4)`` (``rot.to_matrix`` without its normalizing)."""
    w, x, y, z = np.ascontiguousarray(q.transpose((q.ndim - 1,) + tuple(range(q.ndim - 1))))   # contiguous components
    x2, y2, z2 = 2 * x, 2 * y, 2 * z
    xx, yy, zz, xy, xz, yz = x * x2, y * y2, z * z2, x * y2, x * z2, y * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = 1 - (yy + zz), xy - wz, xz + wy
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = xy + wz, 1 - (xx + zz), yz - wx
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = xz - wy, yz + wx, 1 - (xx + yy)
    return m


def _times_points(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(F, K, 3) points ``(K, 3)`` turned by each of the matrices ``m (F, 3, 3)`` (one 2-D product:
    numpy's stacked matmul is several times slower on 3 x 3 blocks)."""
    return (m.reshape(-1, 3) @ points.T).reshape(len(m), 3, len(points)).swapaxes(1, 2)


def _sole_frames(leg: Leg, m_foot: np.ndarray, m_toe: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``_sole_z`` ``(F, N + M)`` and the heel and ball pivots' offsets from the ankle ``(F, 2, 3)``,
    from the foot's and toe's rotation matrices ``(F, 3, 3)``."""
    n, zf = len(leg.foot_local), m_foot[:, 2]
    pivots = _times_points(m_foot, leg.pivots_local)
    if m_toe is None or len(leg.toe_local) == 0:
        return zf @ leg.foot_local.T, pivots
    z = np.empty((len(zf), n + len(leg.toe_local)))
    z[:, :n] = zf @ leg.foot_local.T
    z[:, n:] = (zf @ leg.toe_offset)[:, None] + m_toe[:, 2] @ leg.toe_local.T
    return z, pivots


def _heel_toe(leg: Leg, z: np.ndarray) -> np.ndarray:
    """(F, 2) lowest of the foot's and of the toe's sole points in ``_sole_z`` heights."""
    n = len(leg.foot_local)
    z = z.T.copy()          # numpy takes minima down long columns far faster than along short rows
    out = np.empty((2, z.shape[1]))         # stored as rows, for the same reason
    out[0] = np.minimum.reduce(z[:n])
    out[1] = np.minimum.reduce(z[n:]) if len(z) > n else out[0]
    return out.T


@dataclass
class Group:
    """Legs with the same bones, stacked along the frame axis (leg k on rows k*F to (k+1)*F): world
    rotations ``q (L*F, J, 4)`` of thigh, shin, foot (, toe), positions ``p (L*F, 3, 3)`` of hip, knee,
    ankle and the foot's (, toe's) rotation matrices ``m_ends (L*F, J-2, 3, 3)``. The legs' ``Side``
    arrays are views of these, so batched work needs no concatenation."""

    names: list[str]
    q: np.ndarray
    p: np.ndarray
    m_ends: np.ndarray


def _stacked(a: np.ndarray, joints: list[list[int]]) -> np.ndarray:
    """``a[:, joints[k]]`` ``(F, J, ...)`` of each leg k stacked along the frame axis: ``(L*F, J, ...)``,
    stored joint by joint (a joint's rows adjacent: the layout the per-joint arithmetic runs fastest on)."""
    n_legs, n_joints = len(joints), len(joints[0])
    # Fancy indexing along axis 1 stores the picked joints outermost, so the reshape is a view.
    picked = a[:, [joints[k][j] for j in range(n_joints) for k in range(n_legs)]]
    axes = (1, 0) + tuple(range(2, a.ndim))
    return picked.transpose(axes).reshape((n_joints, n_legs * a.shape[0]) + a.shape[2:]).transpose(axes)


def group_legs(legs: dict[str, Leg], world: np.ndarray, positions: np.ndarray) -> tuple[list[Group], dict]:
    """The legs batched in groups of equal bones (both legs together unless only one has a toe) and
    each leg's ``Side`` (views into its group's arrays)."""
    js = {s: [j for j in (g.upleg, g.leg, g.foot, g.toe) if j is not None] for s, g in legs.items()}
    order = list(legs)
    names = [order] if len({len(j) for j in js.values()}) == 1 else [[s] for s in order]
    groups, sides, n = [], {}, len(world)
    for group in names:
        q = _stacked(world, [js[s] for s in group])
        p = _stacked(positions, [js[s][:3] for s in group])
        m_ends = _matrices(q[:, 2:])
        groups.append(Group(group, q, p, m_ends))
        for k, s in enumerate(group):
            rows, g = slice(k * n, (k + 1) * n), legs[s]
            m = m_ends[rows]
            sole_z, pivots = _sole_frames(g, m[:, 0], m[:, 1] if m.shape[1] > 1 else None)
            sides[s] = Side(g, js[s], q[rows], p[rows], sole_z, pivots, m, _heel_toe(g, sole_z))
    return groups, sides


@dataclass
class Side:
    """One leg's working arrays: world rotations ``q (F, 3|4, 4)`` of thigh, shin, foot (, toe),
    positions ``p (F, 3, 3)`` of hip, knee, ankle, the sole points' heights ``sole_z (F, N+M)``, the
    heel and ball pivots' offsets ``pivots (F, 2, 3)``, the foot's (, toe's) ``m_ends (F, 1|2, 3, 3)`` and
    ``heel_toe (F, 2)``, the lowest of the foot's and of the toe's points in ``sole_z``."""

    leg: Leg
    joints: list[int]
    q: np.ndarray
    p: np.ndarray
    sole_z: np.ndarray
    pivots: np.ndarray
    m_ends: np.ndarray
    heel_toe: np.ndarray

    @property
    def q_toe(self) -> np.ndarray | None:
        return self.q[:, 3] if len(self.joints) > 3 else None


def _arc_times(u: np.ndarray, v: np.ndarray, q: np.ndarray) -> None:
    """``q (F, 4)`` := ``rot.mul(a, q)`` (in place) where ``a`` is the shortest arc taking ``u`` onto
    ``v`` (columns of ``(3, F)``, any lengths, never opposite here), written out (np.cross, a
    concatenation and the broadcasting product cost more than the arithmetic on a clip's frames)."""
    ux, uy, uz = u
    vx, vy, vz = v
    a = np.array([np.sqrt(legik.dot_cols(u, u) * legik.dot_cols(v, v)) + legik.dot_cols(u, v),
                  uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx])
    aw, ax, ay, az = a * (1.0 / np.sqrt(np.add.reduce(a * a)))       # summed row by row, w first
    bw, bx, by, bz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                                          aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _solve_legs(legs: list[Leg], q: np.ndarray, p: np.ndarray, target: np.ndarray) -> None:
    """Thigh and shin world rotations ``q[:, 0:2]`` (in place) that put the ankles on ``target``.

    The legs are stacked along the first axis (F frames each): q : (L*F, 2+, 4) world rotations of
    thigh, shin, ...; p : (L*F, 3, 3) hip, knee, ankle positions; target : (3, L*F) its columns
    the targets. Vectors are worked on as columns of (3, L*F) arrays (``legik.solve_two_bone_cols``).
    """
    n = len(p) // len(legs)
    thigh_m, shin_m = ((getattr(legs[0], k) if all(getattr(g, k) == getattr(legs[0], k) for g in legs)
                        else np.repeat([getattr(g, k) for g in legs], n)) for k in ("thigh_m", "shin_m"))
    hip, knee_src, ankle_src = np.ascontiguousarray(p.transpose(1, 2, 0))
    reach, thigh = ankle_src - hip, knee_src - hip
    perp = thigh - (legik.dot_cols(thigh, reach) / np.maximum(legik.dot_cols(reach, reach), 1e-12)) * reach
    # the body's forward at rest turned with each thigh (one vector a leg, broadcast over its frames)
    front = rot.rotate(q[:, 0].reshape(len(legs), n, 4), np.array([g.thigh_front for g in legs])[:, None])
    front = front.reshape(-1, 3).T
    forward_bend = legik.dot_cols(perp, front) > 0
    pole = np.where(forward_bend, perp, 0.0) + 0.05 * np.asarray(thigh_m) * front
    knee, ankle = legik.solve_two_bone_cols(hip, target, pole, thigh_m, shin_m)
    m = len(q)
    both = np.concatenate([q[:, 0], q[:, 1]])           # thighs, then shins: one pass for both bones
    _arc_times(np.concatenate([thigh, ankle_src - knee_src], axis=1), np.concatenate([knee - hip, ankle - knee], axis=1),
               both)
    q[:, 0], q[:, 1] = both[:m], both[m:]


def lower_and_solve(groups: list[Group], legs: dict[str, Leg], targets: list, drop: np.ndarray,
                    held_up: np.ndarray) -> int:
    """Lower the hips by ``drop`` and solve the legs onto their targets (``q`` in place). On the
    frames ``held_up (F,)``, where the hips were not let down as far as the pins needed, pinned
    targets out of reach give way (``give_way``); returns how many leg frames did."""
    given_way = 0
    for gr, (xy, w, lock_z) in zip(groups, targets):
        p = gr.p
        p[..., 2] -= np.concatenate([drop] * len(gr.names))[:, None]
        z = p[:, 2, 2]
        group = [legs[s] for s in gr.names]
        target = np.array([xy[0], xy[1], np.maximum(z + w * (lock_z - z), lock_z)])
        n = len(p) // len(group)
        reach = np.repeat([legik.max_reach(g.thigh_m, g.shin_m) for g in group], n)
        pinned = (w > 0) & np.concatenate([held_up] * len(group))
        given_way += give_way(p[:, 0].T, target, reach, pinned)
        _solve_legs(group, gr.q, p, target)
    return given_way


def give_way(hip: np.ndarray, target: np.ndarray, reach: np.ndarray, pinned: np.ndarray) -> int:
    """Move each ``pinned (F,)`` ankle target ``(3, F)`` (columns) that lies beyond ``reach (F,)`` of
    its ``hip (3, F)`` horizontally toward the hip, onto the reach sphere at the target's height (in
    place): the pin gives way and the foot slides instead of the hips coming lower. A target too low
    to reach even straight below the hip is left for the IK to meet as closely as it can, as are
    the frames not ``pinned``. Returns how many targets moved."""
    d = target - hip
    far = pinned & (legik.dot_cols(d, d) > reach * reach)
    if not far.any():
        return 0
    horizontal = np.sqrt(d[0, far] ** 2 + d[1, far] ** 2)
    room = reach[far] ** 2 - d[2, far] ** 2
    ok = room > 0.0
    scale = np.where(ok, np.sqrt(np.maximum(room, 0.0)) / np.maximum(horizontal, 1e-12), 1.0)
    cols = far.nonzero()[0]
    target[0, cols] = hip[0, cols] + d[0, cols] * scale
    target[1, cols] = hip[1, cols] + d[1, cols] * scale
    return int(ok.sum())
