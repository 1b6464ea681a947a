"""Keeping the head out of walls and bombs and the sabers away from bombs.

TorchSaber frame, metres, seconds. Objects move toward the player along -x at NJS and sit at
``x = NOTE_FORWARD_M + (t_object - t) * NJS``; only their lateral and vertical extents and the time
window in which they sweep past the player matter here, so obstacles are rectangles in (y, z) with a
time interval.

* Walls: the head is inside a wall's forward span from about its time until ``duration + 1.8 / NJS``
  after it (the torchsaber far face has the 0.9 m offset twice); the window is padded by
  ``WALL_PAD_S`` on both sides.
* Bombs: a 0.4 m cube (torchsaber) or a 0.18 m sphere (game); the player treats it as a
  ``BOMB_HALF_M`` half-size square and keeps every blade point ``BOMB_CLEARANCE_M`` from its centre
  (in y-z, ignoring x, which is conservative) while it can reach the blade:
  ``t_bomb - 1.0/NJS`` to ``t_bomb + 1.3/NJS`` (blade tips reach x = 1.4 m, hilts sit near x = 0.3 m).
"""

from __future__ import annotations

import numpy as np

from robosaber.game.objects import Difficulty, lane_positions, layer_positions
from robosaber.players import geometry as geo

WALL_PAD_S = 0.08
BOMB_HALF_M = 0.2
#: Lateral/vertical distance (m) every blade point keeps from a bomb centre: cube half-diagonal + margin.
BOMB_CLEARANCE_M = 0.2 * np.sqrt(2.0) + 0.08
#: Distance (m) the head keeps from wall faces and bomb boxes.
HEAD_MARGIN_M = 0.15
BLADE_POINTS = np.linspace(0.0, 1.0, 6)


def head_obstacles(difficulty: Difficulty, height: float, njs: float) -> np.ndarray:
    """``(M, 6)`` rows ``t_in, t_out, y_min, y_max, z_min, z_max`` of walls and bombs near the head."""
    rows = []
    w = difficulty.walls
    if len(w):
        box = geo.wall_boxes(difficulty, height)
        t_in = np.asarray(w.time_s) - WALL_PAD_S
        t_out = np.asarray(w.time_s) + np.maximum(np.asarray(w.duration_s), 0.0) + 1.8 / njs + WALL_PAD_S
        rows.append(np.column_stack([t_in, t_out, box]))
    b = difficulty.bombs
    if len(b):
        y = geo.lane_y(lane_positions(b))
        z = geo.layer_z(layer_positions(b), height)
        t = np.asarray(b.time_s)
        rows.append(
            np.column_stack([t - 0.05, t + 1.2 / njs, y - BOMB_HALF_M, y + BOMB_HALF_M, z - BOMB_HALF_M, z + BOMB_HALF_M])
        )
    if not rows:
        return np.zeros((0, 6))
    return np.concatenate(rows, axis=0)


def best_head_offset(boxes: np.ndarray, neutral: np.ndarray, max_lean: float, max_duck: float) -> np.ndarray:
    """Smallest ``(0, dy, dz)`` that puts the head point ``HEAD_MARGIN_M`` outside every box.

    ``boxes``: ``(M, 4)`` y-z rectangles active at once. Candidates on a 2.5 cm grid within
    ``|dy| <= max_lean`` and ``-max_duck <= dz <= 0``; cost ``dy^2 + 1.5 dz^2`` (ducking is harder than
    leaning). Where nothing is free the candidate with the least penetration is taken.
    """
    dy = np.arange(-max_lean, max_lean + 1e-9, 0.025)
    dz = -np.arange(0.0, max_duck + 1e-9, 0.025)
    gy, gz = np.meshgrid(dy, dz, indexing="ij")
    y = neutral[1] + gy.ravel()
    z = neutral[2] + gz.ravel()
    m = HEAD_MARGIN_M
    # Penetration depth into each expanded box (<= 0 outside).
    pen_y = np.minimum(y[:, None] - (boxes[None, :, 0] - m), (boxes[None, :, 1] + m) - y[:, None])
    pen_z = np.minimum(z[:, None] - (boxes[None, :, 2] - m), (boxes[None, :, 3] + m) - z[:, None])
    pen = np.maximum(np.minimum(pen_y, pen_z), 0.0).sum(axis=1)
    cost = gy.ravel() ** 2 + 1.5 * gz.ravel() ** 2 + 100.0 * pen
    i = int(np.argmin(cost))
    return np.array([0.0, gy.ravel()[i], gz.ravel()[i]])


def bomb_pushes(
    hilt: np.ndarray,
    blade: np.ndarray,
    times: np.ndarray,
    bomb_t: np.ndarray,
    bomb_yz: np.ndarray,
    njs: float,
    blade_len: float = 1.0,
) -> np.ndarray:
    """Per-frame ``(N, 3)`` hand displacement (y-z) that clears the blade of nearby bombs.

    ``hilt`` ``(N, 3)`` hand positions, ``blade`` ``(N, 3)`` unit blade directions at ``times`` (s).
    For each bomb, over its danger window, the deepest intrusion of any blade point into the clearance
    disc is found; the push moves the hand away from the bomb by that depth, ramped in and out over
    ``RAMP_S`` with a smoothstep so the motion stays smooth. Pushes of several bombs add up.
    """
    n = times.shape[0]
    out = np.zeros((n, 3))
    if bomb_t.shape[0] == 0 or n < 2:
        return out
    fps = 1.0 / float(times[1] - times[0])
    ramp = 0.15
    t_lo = bomb_t - 1.0 / njs - 1.0 / fps
    t_hi = bomb_t + 1.3 / njs + 1.0 / fps
    i_lo = np.searchsorted(times, t_lo)
    i_hi = np.searchsorted(times, t_hi, side="right")
    width = int(np.max(i_hi - i_lo)) if bomb_t.shape[0] else 0
    if width <= 0:
        return out
    # All windows at once: (B, W) frame indices, masked past each window's end.
    idx = i_lo[:, None] + np.arange(width)[None, :]
    valid = (idx < i_hi[:, None]) & (idx < n)
    idx = np.clip(idx, 0, n - 1)
    pts = hilt[idx][:, :, None, 1:] + blade[idx][:, :, None, 1:] * (BLADE_POINTS[None, None, :, None] * blade_len)  # (B, W, P, 2)
    rel = pts - bomb_yz[:, None, None, :]
    dist = np.linalg.norm(rel, axis=-1)
    deficit = np.where(valid[:, :, None], BOMB_CLEARANCE_M - dist, -np.inf)
    flat = deficit.reshape(deficit.shape[0], -1)
    j = np.argmax(flat, axis=1)
    depth = flat[np.arange(flat.shape[0]), j]
    for b in np.nonzero(depth > 0)[0]:
        jw, jp = divmod(int(j[b]), BLADE_POINTS.shape[0])
        away = rel[b, jw, jp]
        nrm = float(np.linalg.norm(away))
        # A point dead on the bomb: push the hand out toward its own side of the bomb.
        k = int(idx[b, jw])
        away = away / nrm if nrm > 1e-6 else np.array([np.sign(hilt[k, 1] - bomb_yz[b][0]) or 1.0, 0.0])
        w = _plateau(times, times[i_lo[b]], times[min(i_hi[b], n) - 1], ramp)
        out[:, 1:] += (float(depth[b]) + 0.02) * w[:, None] * away[None, :]
    return out


def _plateau(t: np.ndarray, t0: float, t1: float, ramp: float) -> np.ndarray:
    """1 on ``[t0, t1]``, smoothstep down to 0 over ``ramp`` seconds either side."""
    x = np.clip(np.minimum((t - (t0 - ramp)) / ramp, ((t1 + ramp) - t) / ramp), 0.0, 1.0)
    return x * x * (3 - 2 * x)
