"""Quaternion and rotation helpers, vectorised over leading axes.

Convention (DESIGN.md section 3): Hamilton quaternions, scalar first ``(w, x, y, z)``,
unit norm. ``q_AB`` rotates vectors from frame B into frame A:
``v_A = q_AB * v_B * q_AB^-1``, the same as the rotation matrix ``R_AB``.
Every function accepts arrays of shape ``(..., 4)`` / ``(..., 3)`` and broadcasts.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) with a non-negative scalar part (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


# Small inputs go through one einsum with these structure tensors (numpy's per-call overhead
# dominates there); large ones through the elementwise formulas (einsum is slower at size).
_SMALL = 64
_HAMILTON = np.zeros((4, 4, 4))  # (p * q)_i = sum_jk _HAMILTON[i, j, k] p_j q_k
for _i, _j, _k, _sgn in (
    (0, 0, 0, 1), (0, 1, 1, -1), (0, 2, 2, -1), (0, 3, 3, -1),
    (1, 0, 1, 1), (1, 1, 0, 1), (1, 2, 3, 1), (1, 3, 2, -1),
    (2, 0, 2, 1), (2, 1, 3, -1), (2, 2, 0, 1), (2, 3, 1, 1),
    (3, 0, 3, 1), (3, 1, 2, 1), (3, 2, 1, -1), (3, 3, 0, 1),
):  # fmt: skip
    _HAMILTON[_i, _j, _k] = _sgn
_ROT = np.zeros((3, 3, 4, 4))  # R_ij = sum_kl _ROT[i, j, k, l] q_k q_l for unit q


def _fill_rot() -> None:
    w, x, y, z = range(4)
    terms = {
        (0, 0): [(w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)],
        (1, 1): [(w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)],
        (2, 2): [(w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)],
        (0, 1): [(x, y, 2), (w, z, -2)], (1, 0): [(x, y, 2), (w, z, 2)],
        (0, 2): [(x, z, 2), (w, y, 2)], (2, 0): [(x, z, 2), (w, y, -2)],
        (1, 2): [(y, z, 2), (w, x, -2)], (2, 1): [(y, z, 2), (w, x, 2)],
    }  # fmt: skip
    for (i, j), ts in terms.items():
        for k, m, c in ts:
            _ROT[i, j, k, m] += c


_fill_rot()


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` (apply q first, then p): ``q_AC = multiply(q_AB, q_BC)``."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.size + q.size <= _SMALL:
        return np.einsum("ijk,...j,...k->...i", _HAMILTON, p, q)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion: ``q_BA = conjugate(q_AB)``."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v_A = rotate(q_AB, v_B)``."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis * angle, radians)."""
    rv = np.asarray(rv, dtype=float)
    angle = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its limit 0.5 at angle -> 0
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), k * rv], axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle in [0, pi], radians) of a unit quaternion."""
    q = normalize(q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * q[..., 1:]


def from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternion rotating by ``angle`` (radians) about the unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(0.5 * angle), np.sin(0.5 * angle) * axis], axis=-1)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R_AB`` (..., 3, 3) of ``q_AB`` (a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    if q.size <= _SMALL:
        return np.einsum("ijkl,...k,...l->...ij", _ROT, q, q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q_AB`` (..., 4) of a rotation matrix ``R_AB`` (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Shepperd's method: pick the largest of four candidates for numerical stability.
    cands = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    idx = np.argmax(cands, axis=-1)
    r = R
    s = np.sqrt(np.maximum(np.take_along_axis(cands, idx[..., None], -1)[..., 0], 1e-300)) * 2
    q0 = np.stack(
        [
            0.25 * s,
            (r[..., 2, 1] - r[..., 1, 2]) / s,
            (r[..., 0, 2] - r[..., 2, 0]) / s,
            (r[..., 1, 0] - r[..., 0, 1]) / s,
        ],
        -1,
    )
    q1 = np.stack(
        [
            (r[..., 2, 1] - r[..., 1, 2]) / s,
            0.25 * s,
            (r[..., 0, 1] + r[..., 1, 0]) / s,
            (r[..., 0, 2] + r[..., 2, 0]) / s,
        ],
        -1,
    )
    q2 = np.stack(
        [
            (r[..., 0, 2] - r[..., 2, 0]) / s,
            (r[..., 0, 1] + r[..., 1, 0]) / s,
            0.25 * s,
            (r[..., 1, 2] + r[..., 2, 1]) / s,
        ],
        -1,
    )
    q3 = np.stack(
        [
            (r[..., 1, 0] - r[..., 0, 1]) / s,
            (r[..., 0, 2] + r[..., 2, 0]) / s,
            (r[..., 1, 2] + r[..., 2, 1]) / s,
            0.25 * s,
        ],
        -1,
    )
    out = np.choose(idx[..., None], [q0, q1, q2, q3])
    return normalize(out)


def angle_between(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (radians, [0, pi]) of ``p^-1 * q``."""
    d = np.abs(np.sum(np.asarray(p, float) * np.asarray(q, float), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest-arc quaternion that rotates direction ``a`` onto direction ``b``."""
    a = np.asarray(a, float) / np.linalg.norm(a, axis=-1, keepdims=True)
    b = np.asarray(b, float) / np.linalg.norm(b, axis=-1, keepdims=True)
    w = 1.0 + np.sum(a * b, axis=-1, keepdims=True)
    xyz = np.cross(a, b)
    # anti-parallel: rotate pi about any axis orthogonal to a
    anti = w[..., 0] < 1e-9
    if np.any(anti):
        ortho = np.cross(a, np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(ortho, axis=-1) < 1e-6
        ortho = np.where(small[..., None], np.cross(a, np.array([0.0, 1.0, 0.0])), ortho)
        xyz = np.where(anti[..., None], ortho, xyz)
        w = np.where(anti[..., None], 0.0, w)
    return normalize(np.concatenate([w, xyz], axis=-1))


def heading_of(q: np.ndarray) -> np.ndarray:
    """Heading angle (rotation about world z, radians) of ``q_WB``: the yaw of B's x axis,
    falling back to its y axis where x is near vertical."""
    x = rotate(q, np.array([1.0, 0.0, 0.0]))
    y = rotate(q, np.array([0.0, 1.0, 0.0]))
    use_y = np.hypot(x[..., 0], x[..., 1]) < 1e-3
    yaw_x = np.arctan2(x[..., 1], x[..., 0])
    yaw_y = np.arctan2(y[..., 1], y[..., 0]) - np.pi / 2
    return np.where(use_y, yaw_y, yaw_x)
