"""Quaternion and Euler helpers, vectorised over leading axes.

All quaternions are wxyz, shape ``(..., 4)``. Euler angles follow the BVH meaning of a channel
order: ``order="ZXY"`` means ``R = Rz(a0) @ Rx(a1) @ Ry(a2)`` (intrinsic, in the listed order).
"""
from __future__ import annotations

import warnings

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _xyzw(q: np.ndarray) -> np.ndarray:
    return q[..., [1, 2, 3, 0]]


def _wxyz(q: np.ndarray) -> np.ndarray:
    return q[..., [3, 0, 1, 2]]


def identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of the given leading shape: ``shape + (4,)``."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def normalize(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


# Small batches (a live runtime's single frame) go through one outer product and one matrix
# product: per numpy call the overhead, not the arithmetic, is the cost there (3-5x faster than the
# component-wise form below, which wins from a few hundred quaternions on). Same values to ~1e-16.
_SMALL = 512          # elements in both operands together
_MUL = np.zeros((4, 4, 4))
_ROT = np.zeros((4, 4, 3, 3))


def _init_tables() -> None:
    e = np.eye(4)
    for i in range(4):
        for j in range(4):
            _MUL[i, j] = _mul_components(e[i][None], e[j][None])[0]

    def matrix(q):        # the rotation of unit q, as a quadratic form in q (not normalised)
        w, x, y, z = q
        return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])
    for k in range(4):
        for m in range(4):
            _ROT[k, m] = matrix(e[k]) if k == m else 0.5 * (matrix(e[k] + e[m]) - matrix(e[k]) - matrix(e[m]))


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), broadcasting."""
    if a.size + b.size <= _SMALL:
        ab = a[..., :, None] * b[..., None, :]
        return ab.reshape(ab.shape[:-2] + (16,)) @ _MUL.reshape(16, 4)
    return _mul_components(a, b)


def _mul_components(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``, broadcasting."""
    if q.size + v.size <= _SMALL:
        qq = (q[..., :, None] * q[..., None, :]).reshape(q.shape[:-1] + (16,)) @ _ROT.reshape(16, 9)
        return (qq.reshape(qq.shape[:-1] + (3, 3)) @ v[..., :, None])[..., 0]
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    # t = 2 (u x v); v' = v + w t + u x t   (written out: np.cross is slow on small batches)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    out = np.empty(np.broadcast_shapes(q.shape[:-1], v.shape[:-1]) + (3,))
    out[..., 0] = vx + w * tx + (y * tz - z * ty)
    out[..., 1] = vy + w * ty + (z * tx - x * tz)
    out[..., 2] = vz + w * tz + (x * ty - y * tx)
    return out


_init_tables()


def to_matrix(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` wxyz -> ``(..., 3, 3)`` rotation matrices."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def from_matrix(m: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 4)`` wxyz with w >= 0."""
    from scipy.spatial.transform import Rotation     # here: importing scipy.spatial costs ~0.1 s

    shape = m.shape[:-2]
    q = _wxyz(Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()).reshape(shape + (4,))
    return np.where(q[..., :1] < 0, -q, q)


def from_euler(angles_rad: np.ndarray, order: str) -> np.ndarray:
    """Euler angles ``(..., 3)`` in the BVH sense of ``order`` (e.g. ``"ZYX"``) -> wxyz.

    ``R = R_order[0](a0) @ R_order[1](a1) @ R_order[2](a2)``. Three distinct axes use the
    closed-form product of the three axis quaternions (this is the hot loop of BVH decoding);
    other orders compose axis quaternions one by one.
    """
    angles_rad = np.asarray(angles_rad, float)
    order = order.upper()
    # Component-first (3, ...) copies keep every elementwise product on contiguous memory.
    half = np.moveaxis(0.5 * angles_rad, -1, 0).copy()
    c, s = np.cos(half), np.sin(half)
    if len(order) == 3 and len(set(order)) == 3:
        i, j, k = ("XYZ".index(a) for a in order)
        eps = 1.0 if (j - i) % 3 == 1 else -1.0          # +1 for cyclic orders (XYZ, YZX, ZXY)
        ci, cj, ck = c
        si, sj, sk = s
        pw, pi, pj, pk = ci * cj, si * cj, ci * sj, eps * si * sj      # e_i * e_j
        q = np.empty((4,) + angles_rad.shape[:-1])
        q[0] = ck * pw - sk * pk                                       # (e_i * e_j) * e_k
        q[1 + i] = ck * pi + eps * sk * pj
        q[1 + j] = ck * pj - eps * sk * pi
        q[1 + k] = ck * pk + sk * pw
        return np.moveaxis(q, 0, -1)
    c, s = np.moveaxis(c, 0, -1), np.moveaxis(s, 0, -1)
    q = None
    for n, axis in enumerate(order):
        e = np.zeros(angles_rad.shape[:-1] + (4,))
        e[..., 0] = c[..., n]
        e[..., "XYZ".index(axis) + 1] = s[..., n]
        q = e if q is None else mul(q, e)
    return q


def to_euler(q: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`from_euler`: wxyz -> angles ``(..., 3)`` in radians."""
    from scipy.spatial.transform import Rotation

    shape = q.shape[:-1]
    r = Rotation.from_quat(_xyzw(q).reshape(-1, 4))
    with warnings.catch_warnings():
        # At gimbal lock scipy sets the third angle to zero and warns; the angles still give the
        # same rotation, which is all a BVH writer needs, so the warning is noise on stderr.
        warnings.filterwarnings("ignore", message="Gimbal lock detected", category=UserWarning)
        return r.as_euler(order.upper()).reshape(shape + (3,))


def from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation of ``angle_rad (...)`` about unit ``axis (..., 3)`` (broadcasting)."""
    axis = np.asarray(axis, float)
    half = 0.5 * np.asarray(angle_rad, float)[..., None]
    return np.concatenate([np.cos(half) + 0 * axis[..., :1], np.sin(half) * axis], axis=-1)


def between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation taking direction ``u`` onto ``v`` (``(..., 3)``, any length)."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    d = np.sum(u * v, axis=-1, keepdims=True)
    c = np.cross(u, v)
    q = np.concatenate([1.0 + d, c], axis=-1)
    # Opposite vectors: any axis perpendicular to u works; pick one stably.
    opposite = (1.0 + d[..., 0]) < 1e-9
    if np.any(opposite):
        uo = u[opposite]
        alt = np.where(np.abs(uo[:, :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        axis = np.cross(uo, alt)
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        q[opposite] = np.concatenate([np.zeros((len(uo), 1)), axis], axis=-1)
    return normalize(q)


def angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in radians of each quaternion, in [0, pi]."""
    return 2.0 * np.arccos(np.clip(np.abs(q[..., 0]), 0.0, 1.0))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation taking ``a`` to ``b``."""
    d = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def make_continuous(q: np.ndarray, axis: int = 0, before: np.ndarray | None = None) -> np.ndarray:
    """Flip signs along ``axis`` (frames) so consecutive quaternions lie in one hemisphere.

    before : the frame preceding ``q`` (continuing a sequence chunk by chunk), or None.
    """
    q = np.moveaxis(np.array(q, float, copy=True), axis, 0)
    if before is not None:
        q[0] *= np.where(np.sum(q[0] * before, axis=-1) < 0, -1.0, 1.0)[..., None]
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation, shortest path, broadcasting ``t (...)`` over the leading axes."""
    t = np.asarray(t, float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-6
    s_safe = np.where(small, 1.0, s)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / s_safe)
    w1 = np.where(small, t, np.sin(t * theta) / s_safe)
    return normalize(w0 * q0 + w1 * q1)
