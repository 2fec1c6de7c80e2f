"""Forward kinematics: batched equals a per-frame loop with matrices; Blender-style rest frames."""
import numpy as np

from conftest import TEST_DATA
from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import (
    Skeleton, bone_matrix, forward_kinematics, skeleton_from_bones, with_identity_rest,
)
from fva_blender.io.bvh import read_bvh

RNG = np.random.default_rng(3)


def looped_fk(sk, rotations, root):
    """Reference: one frame at a time, 4x4 matrices, no vectorisation."""
    F, J = rotations.shape[:2]
    out = np.zeros((F, J, 3))
    for f in range(F):
        world = [None] * J
        for j in range(J):
            local = np.eye(4)
            local[:3, :3] = rot.to_matrix(sk.rest_rotations[j]) @ rot.to_matrix(rotations[f, j])
            local[:3, 3] = root[f] if j == 0 else sk.offsets[j]
            world[j] = local if j == 0 else world[sk.parents[j]] @ local
            out[f, j] = world[j][:3, 3]
    return out


def random_skeleton(n=9):
    parents = [-1] + [int(RNG.integers(0, j)) for j in range(1, n)]
    return Skeleton(names=[f"j{i}" for i in range(n)], parents=parents, offsets=RNG.normal(size=(n, 3)),
                    rest_rotations=rot.normalize(RNG.normal(size=(n, 4))))


def test_batched_equals_looped():
    sk = random_skeleton()
    q = rot.normalize(RNG.normal(size=(12, sk.n_joints, 4)))
    root = RNG.normal(size=(12, 3))
    pos, quat = forward_kinematics(sk, q, root)
    assert np.allclose(pos, looped_fk(sk, q, root))
    assert np.allclose(np.linalg.norm(quat, axis=-1), 1.0)


def test_inputs_not_modified():
    m = read_bvh(TEST_DATA / "tiny3.bvh")
    before = m.rotations.copy(), m.root_positions.copy()
    m.fk()
    assert np.array_equal(m.rotations, before[0]) and np.array_equal(m.root_positions, before[1])


def test_skeleton_from_bones_reproduces_heads_and_frames():
    heads = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.3, 0, 1.5]])
    tails = np.array([[0, 0, 1.5], [0, 0, 1.8], [0.6, 0, 1.5]])
    mats = np.stack([bone_matrix(h, t, (0, -1, 0)) for h, t in zip(heads, tails)])
    sk = skeleton_from_bones(["a", "b", "c"], [-1, 0, 1], heads, mats)
    pos, q = sk.rest_world()
    assert np.allclose(pos, heads)
    assert np.allclose(rot.to_matrix(q), mats)
    # local +Y runs head -> tail
    assert np.allclose(rot.rotate(q[2], np.array([0, 1.0, 0])), [1, 0, 0])


def test_with_identity_rest_keeps_world_positions():
    sk = random_skeleton()
    q = rot.normalize(RNG.normal(size=(5, sk.n_joints, 4)))
    root = RNG.normal(size=(5, 3))
    flat_sk, flat_q = with_identity_rest(sk, q)
    assert np.allclose(flat_sk.rest_rotations[:, 0], 1.0)
    assert np.allclose(forward_kinematics(flat_sk, flat_q, root)[0], forward_kinematics(sk, q, root)[0])
