import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fva_blender.core import rotations as rot

RNG = np.random.default_rng(7)


def random_quats(n):
    return rot.normalize(RNG.normal(size=(n, 4)))


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ", "YXZ"])
def test_euler_round_trip_and_matches_scipy(order):
    angles = RNG.uniform(-1.4, 1.4, size=(200, 3))
    q = rot.from_euler(angles, order)
    ref = Rotation.from_euler(order, angles).as_quat()[:, [3, 0, 1, 2]]
    assert np.allclose(np.abs(np.sum(q * ref, axis=-1)), 1.0, atol=1e-12)
    assert np.allclose(rot.to_euler(q, order), angles, atol=1e-9)


def test_bvh_order_means_intrinsic_listed_order():
    # "ZYX" = Rz @ Ry @ Rx: rotating x-hat by Rx(90) leaves it, Ry(90) sends it to -z, Rz(90) keeps -z.
    q = rot.from_euler(np.radians([[90.0, 90.0, 0.0]]), "ZYX")
    assert np.allclose(rot.rotate(q, np.array([1.0, 0, 0])), [[0, 0, -1]], atol=1e-12)


def test_mul_rotate_matrix_agree():
    a, b = random_quats(50), random_quats(50)
    v = RNG.normal(size=(50, 3))
    assert np.allclose(rot.rotate(rot.mul(a, b), v), rot.rotate(a, rot.rotate(b, v)))
    assert np.allclose(rot.to_matrix(a) @ v[..., None], rot.rotate(a, v)[..., None])
    assert np.allclose(np.abs(np.sum(rot.from_matrix(rot.to_matrix(a)) * a, -1)), 1.0)


def test_between_takes_u_onto_v_including_opposite():
    u = RNG.normal(size=(100, 3))
    v = RNG.normal(size=(100, 3))
    v[0] = -u[0]
    out = rot.rotate(rot.between(u, v), u)
    assert np.allclose(out / np.linalg.norm(out, axis=-1, keepdims=True),
                       v / np.linalg.norm(v, axis=-1, keepdims=True), atol=1e-9)


def test_make_continuous_and_slerp():
    q = random_quats(30)
    flipped = q * np.where(RNG.random(30) < 0.5, -1.0, 1.0)[:, None]
    c = rot.make_continuous(flipped)
    assert np.allclose(np.abs(np.sum(c * q, -1)), 1.0)
    a, b = random_quats(10), random_quats(10)
    assert np.allclose(np.abs(np.sum(rot.slerp(a, b, 0.0) * a, -1)), 1)
    assert np.allclose(np.abs(np.sum(rot.slerp(a, b, 1.0) * b, -1)), 1)
    mid = rot.slerp(a, b, 0.5)
    assert np.allclose(rot.angle_between(a, mid), rot.angle_between(mid, b))


def test_make_continuous_removes_sign_flips():
    base = rot.from_axis_angle(np.array([0.0, 0, 1]), np.linspace(0, 3, 40))
    signs = np.where(np.arange(40) % 3 == 0, -1.0, 1.0)[:, None]
    c = rot.make_continuous(base * signs)
    assert np.all(np.sum(c[1:] * c[:-1], -1) > 0)
