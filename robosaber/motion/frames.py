"""Unity <-> TorchSaber coordinate conversion (docs/beatsaber.md section 1).

* **Unity** (game, BSOR, XROR, BOXRR-23): left-handed, +x right, +y up, +z forward (the player faces
  +z, toward where notes come from), metres; quaternions ``(x, y, z, w)``; a saber's blade is the
  controller's local +z.
* **TorchSaber**: right-handed, +x forward, +y left, +z up, metres; quaternions ``(x, y, z, w)``;
  the blade is the controller's local +x.

Positions map by ``p_ts = M @ p_unity`` with ``M = [[0, 0, 1], [-1, 0, 0], [0, 1, 0]]`` (det -1: a
reflection, which is what turns a left-handed frame into a right-handed one). Rotations map as
``R_ts = M @ R @ M.T``; because ``M`` is a reflection the rotation axis maps to ``-M @ a`` (the angle
keeps its sign), so ``q_ts = (-qz, qx, -qy, qw)``. Consequently ``R_ts(q_ts) @ (M @ v) ==
M @ (R(q) @ v)`` for every vector ``v`` (tested), and the Unity blade axis +z maps to +x.
"""

from __future__ import annotations

import numpy as np

#: Unity -> TorchSaber position matrix (a reflection, det -1).
M_UNITY_TO_TS = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
M_TS_TO_UNITY = M_UNITY_TO_TS.T


def unity_to_ts_pos(p: np.ndarray) -> np.ndarray:
    """``(..., 3)`` Unity positions ``(x, y, z)`` -> TorchSaber ``(z, -x, y)``."""
    p = np.asarray(p)
    return np.stack([p[..., 2], -p[..., 0], p[..., 1]], axis=-1)


def ts_to_unity_pos(p: np.ndarray) -> np.ndarray:
    """``(..., 3)`` TorchSaber positions ``(x, y, z)`` -> Unity ``(-y, z, x)``."""
    p = np.asarray(p)
    return np.stack([-p[..., 1], p[..., 2], p[..., 0]], axis=-1)


def unity_to_ts_quat(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` Unity quaternions ``(x, y, z, w)`` -> TorchSaber ``(-z, x, -y, w)``."""
    q = np.asarray(q)
    return np.stack([-q[..., 2], q[..., 0], -q[..., 1], q[..., 3]], axis=-1)


def ts_to_unity_quat(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` TorchSaber quaternions ``(x, y, z, w)`` -> Unity ``(y, -z, -x, w)``."""
    q = np.asarray(q)
    return np.stack([q[..., 1], -q[..., 2], -q[..., 0], q[..., 3]], axis=-1)


def split_frames(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw ``(N, 22)`` Unity frames -> ``t (N,)``, ``pos (N, 3, 3)``, ``quat (N, 3, 4)`` (Unity).

    Device order head, left, right; columns ``t, [x, y, z, qx, qy, qz, qw] * 3``.
    """
    frames = np.asarray(frames)
    if frames.ndim != 2 or frames.shape[1] != 22:
        raise ValueError(f"frames must be (N, 22), got {frames.shape}")
    dev = frames[:, 1:].reshape(-1, 3, 7)
    return frames[:, 0], dev[..., 0:3], dev[..., 3:7]


def join_frames(t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Inverse of :func:`split_frames`: ``(N, 22)`` float32 Unity frames."""
    n = len(t)
    out = np.empty((n, 22), np.float32)
    out[:, 0] = t
    out[:, 1:] = np.concatenate([pos, quat], axis=-1).reshape(n, 21)
    return out
