"""Head (HMD) motion: a neutral stance with small sway and beat bob, plus leans and ducks for walls.

TorchSaber frame, metres, seconds. The neutral head is at ``(0, 0, height - 0.1)`` looking along +x,
pitched ``PITCH_DEG`` down toward the incoming notes. Obstacles (:func:`robosaber.players.avoid.head_obstacles`)
give, for each stretch of time with the same set of walls/bombs at the head, the smallest lean
(``|dy| <= MAX_LEAN_M``) or duck (``dz >= -max_duck``) that keeps the head point
``HEAD_MARGIN_M`` outside them. The head moves there before the stretch starts, at a mean speed of
``LEAN_SPEED_MPS`` (at least ``MIN_RAMP_S``), holds, and comes back. The upper body follows the same
offset, so the shoulders (and the hands' anchors) move with the head.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robosaber.players.avoid import best_head_offset
from robosaber.players.curves import pchip
from robosaber.players.rot import normalize, quat_mul

MAX_LEAN_M = 0.75
#: Deepest duck (m below neutral) and the lowest head height (m above the floor) allowed.
MAX_DUCK_M = 0.8
MIN_HEAD_Z_M = 0.85
LEAN_SPEED_MPS = 1.1
MIN_RAMP_S = 0.3
PITCH_DEG = 10.0
#: Head roll (rad) per metre of lateral lean (the head tilts into the lean).
ROLL_PER_M = 0.5
SWAY_M = 0.025
BOB_M = 0.012


@dataclass
class HeadPlan:
    """Obstacle offsets as keys (``t`` (K,), ``offset`` (K, 3)), evaluated by :meth:`offset`."""

    t: np.ndarray
    off: np.ndarray

    def offset(self, times: np.ndarray) -> np.ndarray:
        """``(N, 3)`` lean/duck displacement of the head and upper body at ``times`` (s)."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if self.t.shape[0] == 0:
            return np.zeros((times.shape[0], 3))
        return pchip(self.t, self.off, times)


def plan_head_offsets(obstacles: np.ndarray, neutral: np.ndarray, fps: float = 60.0) -> HeadPlan:
    """Lean/duck keys for obstacle rows ``t_in, t_out, y_min, y_max, z_min, z_max`` (see module doc)."""
    if obstacles.shape[0] == 0:
        return HeadPlan(np.zeros(0), np.zeros((0, 3)))
    max_duck = max(0.0, min(MAX_DUCK_M, neutral[2] - MIN_HEAD_Z_M))
    # Elementary intervals between all window edges; each has a fixed active set.
    edges = np.unique(np.concatenate([obstacles[:, 0], obstacles[:, 1]]))
    runs: list[tuple[float, float, np.ndarray]] = []
    cache: dict[tuple[int, ...], np.ndarray] = {}
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        act = np.nonzero((obstacles[:, 0] <= mid) & (obstacles[:, 1] >= mid))[0]
        if act.size == 0:
            continue
        key = tuple(act.tolist())
        if key not in cache:
            cache[key] = best_head_offset(obstacles[act, 2:6], neutral, MAX_LEAN_M, max_duck)
        target = cache[key]
        if not np.any(np.abs(target) > 1e-9):
            continue
        if runs and abs(runs[-1][1] - a) < 1e-9 and np.allclose(runs[-1][2], target):
            runs[-1] = (runs[-1][0], b, target)
        else:
            runs.append((float(a), float(b), target))
    if not runs:
        return HeadPlan(np.zeros(0), np.zeros((0, 3)))
    kt: list[float] = []
    ko: list[np.ndarray] = []
    zero = np.zeros(3)
    dt = 1.0 / fps
    prev_end, prev_target = -np.inf, zero
    for s, e, target in runs:
        ramp_from_zero = max(MIN_RAMP_S, float(np.linalg.norm(target)) / LEAN_SPEED_MPS)
        ramp_back = max(MIN_RAMP_S, float(np.linalg.norm(prev_target)) / LEAN_SPEED_MPS)
        if not kt or s - prev_end >= ramp_back + ramp_from_zero:
            if kt:
                kt.append(prev_end + ramp_back)
                ko.append(zero)
            kt.append(s - ramp_from_zero)
            ko.append(zero)
        else:
            # Move straight from the previous stretch's pose; if the gap is too short, leave earlier.
            ramp_in = max(MIN_RAMP_S, float(np.linalg.norm(target - prev_target)) / LEAN_SPEED_MPS)
            if s - kt[-1] < ramp_in:
                floor = kt[-2] + dt if len(kt) >= 2 else -np.inf
                kt[-1] = max(floor, s - ramp_in)
        if s <= kt[-1]:
            s = kt[-1] + dt
        kt.append(s)
        ko.append(target)
        if e > s + dt:
            kt.append(e)
            ko.append(target)
        prev_end, prev_target = kt[-1], target
    kt.append(prev_end + max(MIN_RAMP_S, float(np.linalg.norm(prev_target)) / LEAN_SPEED_MPS))
    ko.append(zero)
    t = np.array(kt)
    o = np.array(ko)
    keep = np.ones(t.shape[0], dtype=bool)
    last = -np.inf
    for i in range(t.shape[0]):
        if t[i] <= last + 1e-6:
            keep[i] = False
        else:
            last = t[i]
    return HeadPlan(t[keep], o[keep])


def head_motion(
    plan: HeadPlan, neutral: np.ndarray, times: np.ndarray, bpm: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Head positions ``(N, 3)`` and quaternions ``(N, 4)`` at ``times`` (s)."""
    n = times.shape[0]
    off = plan.offset(times)
    # Sway: two slow sines per axis with random phases; bob: a small dip on every beat.
    ph = rng.uniform(0, 2 * np.pi, size=(2, 3))
    freq = np.array([0.13, 0.31])
    sway = np.zeros((n, 3))
    for k in range(2):
        sway += SWAY_M * 0.5 * np.sin(2 * np.pi * freq[k] * times[:, None] + ph[k][None, :])
    beat_hz = max(bpm, 1.0) / 60.0
    sway[:, 2] += BOB_M * np.cos(2 * np.pi * beat_hz * times)
    pos = neutral[None, :] + off + sway
    pos[:, 2] = np.maximum(pos[:, 2], MIN_HEAD_Z_M - 0.05)
    # Orientation: pitch down about +y, then roll about +x into the lean.
    pitch = np.deg2rad(PITCH_DEG) + 0.3 * np.clip(-off[:, 2], 0.0, None)
    roll = -ROLL_PER_M * off[:, 1]
    qp = np.stack([np.zeros(n), np.sin(pitch / 2), np.zeros(n), np.cos(pitch / 2)], axis=1)
    qr = np.stack([np.sin(roll / 2), np.zeros(n), np.zeros(n), np.cos(roll / 2)], axis=1)
    quat = normalize(quat_mul(qr, qp))
    return pos, quat
