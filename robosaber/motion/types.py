"""The 3-point (3p) motion container shared by readers, TorchSaber, players, generator and tracker.

Frame conventions (docs/beatsaber.md section 1):

* TorchSaber frame: right-handed, +x forward (toward where the notes come from), +y left, +z up,
  metres. Quaternions ``(x, y, z, w)``, scalar last. A saber's blade points along the controller's
  local +x; ``tip = hilt + R @ (L, 0, 0)``.
* Device order on axis 1: 0 head (HMD), 1 left controller, 2 right controller.
* Time: song time in seconds; frame ``k`` is at ``t0 + k / fps``.

``Motion3p`` is always uniformly sampled (60 fps unless stated); readers resample raw frames into it
(``robosaber.motion``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HEAD, LEFT, RIGHT = 0, 1, 2
DEVICE_NAMES = ("head", "left", "right")
DEFAULT_FPS = 60.0
#: Head height of the PHC SMPL character the paper normalises every player to (metres).
REFERENCE_HEIGHT_M = 1.5044


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)`` in ``(x, y, z, w)``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3), dtype=np.float64)
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """6-D rotation (Zhou et al. 2019): the first two columns, column by column -> ``(..., 6)``."""
    m = np.asarray(m)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def sixd_to_matrix(r6: np.ndarray) -> np.ndarray:
    """Rotation matrices from 6-D rotations by Gram-Schmidt (inverse of :func:`matrix_to_6d`)."""
    r6 = np.asarray(r6, dtype=np.float64)
    a, b = r6[..., 0:3], r6[..., 3:6]
    c0 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(c0 * b, axis=-1, keepdims=True) * c0
    c1 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    c2 = np.cross(c0, c1)
    return np.stack([c0, c1, c2], axis=-1)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` with ``w >= 0`` from rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4), dtype=np.float64)
    for i, r in enumerate(flat):
        tr = r[0, 0] + r[1, 1] + r[2, 2]
        if tr > 0:
            s = np.sqrt(tr + 1.0) * 2
            out[i] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            out[i] = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            out[i] = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    out[out[:, 3] < 0] *= -1
    return out.reshape(m.shape[:-2] + (4,))


@dataclass
class Motion3p:
    """Uniformly sampled head + two controller poses in the TorchSaber frame.

    ``pos``: ``(N, 3, 3)`` float32 metres; ``quat``: ``(N, 3, 4)`` float32 ``(x, y, z, w)``;
    ``t0``: song time of frame 0 (s); ``fps``: frames per second.
    """

    pos: np.ndarray
    quat: np.ndarray
    t0: float = 0.0
    fps: float = DEFAULT_FPS

    def __post_init__(self) -> None:
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float32)
        self.quat = np.ascontiguousarray(self.quat, dtype=np.float32)
        if self.pos.ndim != 3 or self.pos.shape[1:] != (3, 3):
            raise ValueError(f"pos must be (N, 3, 3), got {self.pos.shape}")
        if self.quat.shape != self.pos.shape[:1] + (3, 4):
            raise ValueError(f"quat must be (N, 3, 4) matching pos, got {self.quat.shape}")

    def __len__(self) -> int:
        return int(self.pos.shape[0])

    @property
    def times(self) -> np.ndarray:
        """Song time of every frame (s), float64."""
        return self.t0 + np.arange(len(self), dtype=np.float64) / self.fps

    @property
    def duration_s(self) -> float:
        return len(self) / self.fps

    def first_seconds(self, seconds: float) -> "Motion3p":
        """The motion's first ``seconds`` (s; whole frames, at least two), same start and rate."""
        n = max(2, int(seconds * self.fps))
        return Motion3p(self.pos[:n], self.quat[:n], self.t0, self.fps)

    def to_pose27(self) -> np.ndarray:
        """``(N, 27)`` float32: per device xyz then 6-D rotation (head, left, right)."""
        r6 = matrix_to_6d(quat_to_matrix(self.quat))
        return np.concatenate([self.pos, r6], axis=-1).reshape(len(self), 27).astype(np.float32)

    @classmethod
    def from_pose27(cls, pose: np.ndarray, t0: float = 0.0, fps: float = DEFAULT_FPS) -> "Motion3p":
        """Inverse of :meth:`to_pose27`."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1, 3, 9)
        quat = matrix_to_quat(sixd_to_matrix(p[..., 3:9]))
        return cls(pos=p[..., 0:3], quat=quat, t0=t0, fps=fps)

    def blade(self, saber_length_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Hilt and tip positions ``(N, 2, 3)`` of the left and right sabers (metres)."""
        hilt = self.pos[:, 1:3].astype(np.float64)
        rot = quat_to_matrix(self.quat[:, 1:3])
        tip = hilt + rot[..., :, 0] * saber_length_m
        return hilt, tip
