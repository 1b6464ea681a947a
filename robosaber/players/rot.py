"""Vectorised rotation helpers for planning (quaternions ``(x, y, z, w)``, scalar last).

Frame conventions follow :mod:`robosaber.motion.types`; a controller frame is a rotation matrix whose
first column is the blade direction (local +x).
"""

from __future__ import annotations

import numpy as np


def normalize(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Unit vectors along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps)


def frame_from(blade: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` with columns ``x = blade``, ``z = axis`` made orthogonal, ``y = z x x``."""
    x = normalize(blade)
    z = axis - np.sum(axis * x, axis=-1, keepdims=True) * x
    z = normalize(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` with ``w >= 0`` from rotation matrices (Shepperd's method, vectorised)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    r = m.reshape(-1, 3, 3)
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    cand = np.stack([tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((r.shape[0], 4))
    s0 = np.sqrt(np.maximum(1.0 + cand[:, 0], 1e-12)) * 2
    s1 = np.sqrt(np.maximum(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2], 1e-12)) * 2
    s2 = np.sqrt(np.maximum(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2], 1e-12)) * 2
    s3 = np.sqrt(np.maximum(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1], 1e-12)) * 2
    q0 = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s0, (r[:, 0, 2] - r[:, 2, 0]) / s0, (r[:, 1, 0] - r[:, 0, 1]) / s0, 0.25 * s0], 1)
    q1 = np.stack([0.25 * s1, (r[:, 0, 1] + r[:, 1, 0]) / s1, (r[:, 0, 2] + r[:, 2, 0]) / s1, (r[:, 2, 1] - r[:, 1, 2]) / s1], 1)
    q2 = np.stack([(r[:, 0, 1] + r[:, 1, 0]) / s2, 0.25 * s2, (r[:, 1, 2] + r[:, 2, 1]) / s2, (r[:, 0, 2] - r[:, 2, 0]) / s2], 1)
    q3 = np.stack([(r[:, 0, 2] + r[:, 2, 0]) / s3, (r[:, 1, 2] + r[:, 2, 1]) / s3, 0.25 * s3, (r[:, 1, 0] - r[:, 0, 1]) / s3], 1)
    q = np.choose(k[:, None], [q0, q1, q2, q3])
    q = normalize(q)
    q[q[:, 3] < 0] *= -1
    return q.reshape(shape + (4,))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_z(angle_rad: np.ndarray) -> np.ndarray:
    """Rotations about the local z axis by ``angle_rad``."""
    h = 0.5 * np.asarray(angle_rad, dtype=np.float64)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between unit quaternions ``a`` and ``b``."""
    d = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def slerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``a`` (w = 0) to ``b`` (w = 1) along the shorter arc."""
    w = np.asarray(w, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-6
    s_safe = np.where(small, 1.0, s)
    wa = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / s_safe)
    wb = np.where(small, w, np.sin(w * theta) / s_safe)
    return normalize(wa * a + wb * b)


def align_signs(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along axis 0 so consecutive entries have a non-negative dot product."""
    q = np.array(q, dtype=np.float64)
    if len(q) < 2:
        return q
    d = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.concatenate([np.zeros((1,) + d.shape[1:], dtype=bool), d < 0], axis=0)
    sign = np.where(np.cumsum(flips, axis=0) % 2 == 1, -1.0, 1.0)
    return q * sign[..., None]


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` by unit quaternions ``q`` (broadcasting)."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
