"""Procedural Beat Saber-like 3p motions for tests, smoke training and benchmarks.

Each motion stands at the origin facing +x (TorchSaber frame, metres, z up): the head sways a few
centimetres and bobs, and each hand swings its saber down and up (alternating hands) in front of
the body with randomised tempo, amplitude and lane offset, blade pointing forward-up at the top of
a swing and forward-down at the bottom. Real training data (lake motions, scripted players) use the
same ``Motion3p`` type; these only give a known, reproducible distribution where none is at hand.
"""

from __future__ import annotations

import numpy as np

from robosaber.motion.types import REFERENCE_HEIGHT_M, Motion3p, matrix_to_quat


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 2], m[..., 1, 1], m[..., 2, 0], m[..., 2, 2] = c, s, 1.0, -s, c
    return m


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1], m[..., 2, 2] = c, -s, s, c, 1.0
    return m


def swing_motion(duration_s: float = 4.0, seed: int = 0, fps: float = 60.0, intensity: float = 1.0,
                 height_m: float = REFERENCE_HEIGHT_M) -> Motion3p:
    """One synthetic motion of ``duration_s`` seconds; ``intensity`` scales swing amplitude and
    tempo (0 gives a still standing pose)."""
    rng = np.random.default_rng(seed)
    n = max(2, int(round(duration_s * fps)))
    t = np.arange(n) / fps
    k = height_m / REFERENCE_HEIGHT_M
    tempo = rng.uniform(0.6, 1.2) * intensity  # swings per second per hand
    sway = 0.03 * intensity * np.sin(2 * np.pi * rng.uniform(0.2, 0.5) * t + rng.uniform(0, 6.3))
    bob = 0.02 * intensity * np.sin(2 * np.pi * 2 * tempo * t)
    head = np.stack([0.02 * np.ones(n) * k, sway, height_m - 0.02 * intensity + bob], axis=-1)
    pos = np.empty((n, 3, 3))
    rot = np.empty((n, 3, 3, 3))
    rot[:, 0] = _rot_z(0.5 * sway) @ _rot_y(np.full(n, 0.1 * intensity))  # slight look-down
    pos[:, 0] = head
    for dev, side, phase in ((1, 1.0, 0.0), (2, -1.0, np.pi)):
        ph = 2 * np.pi * tempo * t + phase + rng.uniform(-0.3, 0.3)
        amp = rng.uniform(0.15, 0.3) * intensity * k
        lane = side * (0.22 + 0.06 * np.sin(2 * np.pi * rng.uniform(0.1, 0.3) * t)) * k
        pos[:, dev, 0] = 0.32 * k + 0.06 * intensity * np.cos(ph)
        pos[:, dev, 1] = head[:, 1] + lane
        pos[:, dev, 2] = height_m - 0.38 * k + amp * np.sin(ph)
        pitch = -0.5 * intensity * np.sin(ph) - 0.3  # negative about +y tilts the blade up
        rot[:, dev] = _rot_z(side * 0.15 * np.ones(n)) @ _rot_y(pitch)
    return Motion3p(pos=pos, quat=matrix_to_quat(rot), fps=fps)


def swing_motions(count: int, duration_s: float = 4.0, seed: int = 0, fps: float = 60.0,
                  intensity: float = 1.0) -> list[Motion3p]:
    """``count`` motions with seeds ``seed .. seed + count - 1``."""
    return [swing_motion(duration_s, seed + i, fps, intensity) for i in range(count)]
