"""Skeleton (joint tree with rest pose) and forward kinematics.

One model serves BVH skeletons and Blender armatures alike. Joint ``j`` has a parent ``p``, an
``offset`` (its rest position in ``p``'s frame) and a ``rest_rotation`` (its rest frame relative to
``p``'s frame). A pose rotation ``q_j`` acts in the joint's own rest frame, so

    world_rot[j] = world_rot[p] * rest_rotation[j] * q_j
    world_pos[j] = world_pos[p] + world_rot[p] (rotating) translation_j

which is exactly Blender's ``pose_bone.matrix = parent.matrix @ (parent_rest^-1 @ rest) @ basis``
when ``rest_rotation[j] = parent_rest^-1 @ bone_rest`` (armature space). For a BVH every
``rest_rotation`` is the identity and ``q_j`` is the decoded channel rotation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fva_blender.core import rotations as rot


@dataclass(frozen=True)
class Skeleton:
    """A joint tree.

    names : joint names, parents before children.
    parents : (J,) int, -1 for the root.
    offsets : (J, 3) float, rest position of each joint in its parent's frame (file units).
    rest_rotations : (J, 4) wxyz, rest frame of each joint relative to its parent's frame.
    end_sites : {joint index: (3,) offset} for BVH End Sites (leaf tips), in the joint's frame.
    channels : per joint, the BVH channel names in file order (empty tuple when unknown).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    rest_rotations: np.ndarray = None  # type: ignore[assignment]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    channels: tuple[tuple[str, ...], ...] = ()

    def __post_init__(self):
        n = len(self.names)
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=float).reshape(n, 3)
        rest = rot.identity((n,)) if self.rest_rotations is None else np.asarray(self.rest_rotations, float)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "rest_rotations", rest.reshape(n, 4))
        object.__setattr__(self, "names", tuple(self.names))
        if not self.channels:
            object.__setattr__(self, "channels", tuple(() for _ in range(n)))
        if n and parents[0] != -1:
            raise ValueError("the first joint must be the root (parent -1)")
        if np.any(parents[1:] >= np.arange(1, n)) or np.any(parents[1:] < 0):
            raise ValueError("parents must come before their children, with a single root")
        depth = np.zeros(n, dtype=np.int64)
        for j in range(1, n):
            depth[j] = depth[parents[j]] + 1
        # Joints grouped by depth: FK handles a whole level at once (a CMU skeleton has 31
        # joints but about 9 levels, so about 3x fewer numpy calls than joint by joint).
        levels = tuple(np.flatnonzero(depth == d) for d in range(1, int(depth.max(initial=0)) + 1))
        object.__setattr__(self, "_levels", levels)
        object.__setattr__(self, "_rest_world", None)
        object.__setattr__(self, "_identity_rest", bool(np.all(rest[..., 0] == 1.0)))

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    @property
    def levels(self) -> tuple[np.ndarray, ...]:
        """Non-root joint indices grouped by depth in the tree (depth 1 first)."""
        return self._levels

    def rest_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Rest-pose world positions ``(J, 3)`` and world rotations ``(J, 4)`` (computed once)."""
        if self._rest_world is None:
            pos, quat = forward_kinematics(self, rot.identity((1, self.n_joints)), self.offsets[None, 0])
            pos.flags.writeable = False
            quat.flags.writeable = False
            object.__setattr__(self, "_rest_world", (pos[0], quat[0]))
        return self._rest_world


def forward_kinematics(
    skeleton: Skeleton,
    rotations: np.ndarray,
    root_positions: np.ndarray,
    translations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions and orientations for every frame.

    rotations : (F, J, 4) wxyz local pose rotations.
    root_positions : (F, 3) position of the root joint in the skeleton's space.
    translations : optional (F, J, 3) animated local translations replacing ``offsets`` (BVH
        position channels on non-root joints); rows of NaN mean "use the rest offset".
    Returns ``positions (F, J, 3)`` and ``orientations (F, J, 4)``; inputs are not modified.
    """
    rotations = np.asarray(rotations, float)
    n_frames, n_joints = rotations.shape[:2]
    # BVH skeletons have identity rest frames: skip a full (F, J) product.
    local = rotations if skeleton._identity_rest else rot.mul(skeleton.rest_rotations[None], rotations)
    animated = None if translations is None else ~np.isnan(translations[0, :, 0])
    if n_frames * n_joints <= 128 and animated is None:
        # A frame or two (a live runtime): per-call overhead dominates, and rot's small-batch
        # products (one matrix product each) beat the component-first layout below.
        wq = np.empty_like(local)
        wp = np.empty((n_frames, n_joints, 3))
        wq[:, 0] = local[:, 0]
        wp[:, 0] = root_positions
        for js in skeleton.levels:
            ps = skeleton.parents[js]
            wq[:, js] = rot.mul(wq[:, ps], local[:, js])
            wp[:, js] = wp[:, ps] + rot.rotate(wq[:, ps], skeleton.offsets[js][None])
        return wp, wq
    # Work component-first, (4, J, F): every quaternion component of a tree level is then one
    # contiguous block, which makes the per-level products about 3x faster than on (F, J, 4).
    lq = np.ascontiguousarray(local.transpose(2, 1, 0))
    wq = np.empty_like(lq)
    wp = np.empty((3, n_joints, n_frames))
    wq[:, 0] = lq[:, 0]
    wp[:, 0] = np.asarray(root_positions, float).T
    for js in skeleton.levels:
        ps = skeleton.parents[js]
        pq = wq[:, ps]
        wq[:, js] = _mul_cf(pq, lq[:, js])
        offsets = skeleton.offsets[js].T[:, :, None]               # (3, Jl, 1), broadcast over frames
        if animated is not None and animated[js].any():
            offsets = np.where(animated[js][None, :, None], translations[:, js].transpose(2, 1, 0), offsets)
        wp[:, js] = wp[:, ps] + _rotate_cf(pq, offsets)
    world_p = wp.transpose(2, 1, 0)
    world_q = wq.transpose(2, 1, 0)
    return world_p, world_q


def _mul_cf(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion product on component-first arrays ``(4, ...)``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def _rotate_cf(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate component-first vectors ``(3, ...)`` by component-first quaternions ``(4, ...)``."""
    w, x, y, z = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.stack([vx + w * tx + (y * tz - z * ty),
                     vy + w * ty + (z * tx - x * tz),
                     vz + w * tz + (x * ty - y * tx)])


def end_site_positions(skeleton: Skeleton, positions: np.ndarray, orientations: np.ndarray) -> dict[int, np.ndarray]:
    """World positions ``(F, 3)`` of each End Site, keyed by the joint that carries it."""
    return {j: positions[:, j] + rot.rotate(orientations[:, j], off) for j, off in skeleton.end_sites.items()}


def bone_matrix(head: np.ndarray, tail: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    """Rest frame of a bone as a 3x3 (columns = local X, Y, Z in world axes).

    Blender's convention: local +Y runs head -> tail. ``z_hint`` says where local +Z should point
    (it is made orthogonal to Y); this plays the role of Blender's roll.
    """
    y = np.asarray(tail, float) - np.asarray(head, float)
    y /= np.linalg.norm(y)
    z = np.asarray(z_hint, float) - np.dot(z_hint, y) * y
    if np.linalg.norm(z) < 1e-8:
        raise ValueError("z_hint is parallel to the bone")
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


def skeleton_from_bones(names, parents, heads, rest_matrices, end_sites=None) -> Skeleton:
    """A ``Skeleton`` from armature-style bones (heads ``(J,3)``, rest frames ``(J,3,3)``).

    This is how a Blender armature (``bone.head_local``, ``bone.matrix_local``) or a rig definition
    in ``rigs/*.toml`` becomes the joint model used by FK and retargeting. Joints must be ordered
    parents first; ``parents`` holds indices (-1 for the root).
    """
    heads = np.asarray(heads, float)
    rest_q = rot.from_matrix(np.asarray(rest_matrices, float))
    parents = np.asarray(parents, int)
    offsets = heads.copy()
    local_q = rest_q.copy()
    for j in range(1, len(names)):
        p = parents[j]
        inv = rot.conj(rest_q[p])
        offsets[j] = rot.rotate(inv, heads[j] - heads[p])
        local_q[j] = rot.mul(inv, rest_q[j])
    return Skeleton(names=tuple(names), parents=parents, offsets=offsets, rest_rotations=local_q,
                    end_sites=dict(end_sites or {}))


def skeleton_with_rest_frames(skeleton: Skeleton, rest_world: np.ndarray) -> Skeleton:
    """The skeleton whose rest pose has world rotation ``rest_world[j]`` (J, 4) at joint ``j``: offsets
    and End Sites turned into the new parent frames (``offset' = rest_world[parent] * offset``), rest
    rotations identity. Only for skeletons with identity rest rotations (BVH); the motion side is
    ``core.motion.with_rest_frames``."""
    if not skeleton._identity_rest:
        raise ValueError("new rest frames need a skeleton with identity rest rotations (a BVH skeleton)")
    ref = rot.normalize(np.asarray(rest_world, float).reshape(skeleton.n_joints, 4))
    offsets = skeleton.offsets.copy()
    offsets[1:] = rot.rotate(ref[skeleton.parents[1:]], skeleton.offsets[1:])
    ends = {j: rot.rotate(ref[j], v) for j, v in skeleton.end_sites.items()}
    return Skeleton(names=skeleton.names, parents=skeleton.parents, offsets=offsets, end_sites=ends,
                    channels=skeleton.channels)


def with_identity_rest(skeleton: Skeleton, rotations: np.ndarray) -> tuple[Skeleton, np.ndarray]:
    """Re-express a posed skeleton with identity rest rotations (as a BVH needs).

    Returns a skeleton whose offsets are the rest world offsets and the local rotations that give
    the same world positions; joint world orientations become ``world * rest_world^-1``.
    """
    rest_pos, rest_q = skeleton.rest_world()
    offsets = rest_pos.copy()
    offsets[1:] = rest_pos[1:] - rest_pos[skeleton.parents[1:]]
    n = skeleton.n_joints
    root = np.zeros((rotations.shape[0], 3))
    _, world_q = forward_kinematics(skeleton, rotations, root)
    delta = rot.mul(world_q, rot.conj(rest_q)[None])
    local = delta.copy()
    local[:, 1:] = rot.mul(rot.conj(delta[:, skeleton.parents[1:]]), delta[:, 1:])
    ends = {j: rot.rotate(rest_q[j], off) for j, off in skeleton.end_sites.items()}
    new = Skeleton(names=skeleton.names, parents=skeleton.parents, offsets=offsets,
                   rest_rotations=rot.identity((n,)), end_sites=ends)
    return new, rot.make_continuous(local)
