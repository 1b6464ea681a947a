"""Geometric checks of a planned play (no simulator needed): used by tests and the quality benchmark.

TorchSaber frame, metres, seconds, degrees. All checks use the player's own planning geometry
(:mod:`robosaber.players.geometry`), i.e. the ``game`` layer heights for the player's height and the
note 0.9 m ahead at its hit time.
"""

from __future__ import annotations

import numpy as np

from robosaber.game.objects import Difficulty, lane_positions, layer_positions
from robosaber.motion.types import Motion3p
from robosaber.players import geometry as geo
from robosaber.players.avoid import BOMB_HALF_M
from robosaber.players.rot import rotate


def _interp_frames(motion: Motion3p, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fractional frame index and its floor for song times ``t``."""
    f = (np.asarray(t, dtype=np.float64) - motion.t0) * motion.fps
    return f, np.clip(np.floor(f).astype(np.int64), 0, len(motion) - 2)


def blades(motion: Motion3p, saber_length: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Hilts ``(N, 2, 3)`` and unit blade directions ``(N, 2, 3)`` of the left and right sabers."""
    hilt = motion.pos[:, 1:3].astype(np.float64)
    u = rotate(motion.quat[:, 1:3].astype(np.float64), np.array([1.0, 0.0, 0.0]))
    return hilt, u / np.linalg.norm(u, axis=-1, keepdims=True)


def note_hit_report(motion: Motion3p, difficulty: Difficulty, height: float, saber_length: float = 1.0) -> dict[str, np.ndarray]:
    """Per note at its nominal hit time: blade-to-centre distance, cut alignment and swing angles.

    * ``distance``: distance (m) from the note centre to the saber segment of its colour, minimised over
      the frames within +-2 frames of the hit time (a blade sweeping past counts);
    * ``align``: cosine between the tip velocity (y-z part, at the hit) and the cut direction (NaN for dots);
    * ``pre_deg`` / ``post_deg``: most negative TorchSaber angle in the 0.45 s before the hit and most
      positive in the 0.4 s after (cut direction up for dots), docs/beatsaber.md section 9.
    """
    n = difficulty.notes
    hilt, u = blades(motion, saber_length)
    tip = hilt + saber_length * u
    vel = np.gradient(tip, axis=0) * motion.fps
    centre = geo.note_positions(lane_positions(n), layer_positions(n), height)
    d = geo.cut_directions(n.direction, n.angle)
    dist = np.full(len(n), np.inf)
    align = np.full(len(n), np.nan)
    pre = np.full(len(n), np.nan)
    post = np.full(len(n), np.nan)
    f, k = _interp_frames(motion, n.time_s)
    for i in range(len(n)):
        s = int(n.colour[i])
        kk = int(np.rint(f[i]))
        if kk < 0 or kk >= len(motion):
            continue
        lo, hi = max(kk - 2, 0), min(kk + 3, len(motion))
        rel = centre[i][None] - hilt[lo:hi, s]
        along = np.clip(np.sum(rel * u[lo:hi, s], axis=1), 0.0, saber_length)
        dist[i] = float(np.min(np.linalg.norm(rel - along[:, None] * u[lo:hi, s], axis=1)))
        if np.any(d[i]):
            v = vel[kk, s].copy()
            v[0] = 0.0
            align[i] = float(v @ d[i] / max(np.linalg.norm(v), 1e-9))
        cd = d[i] if np.any(d[i]) else np.array([0.0, 0.0, 1.0])
        a0 = max(int(np.floor(f[i] - 0.45 * motion.fps)), 0)
        a1 = min(int(np.ceil(f[i] + 0.4 * motion.fps)) + 1, len(motion))
        th = np.rad2deg(np.arctan2(u[a0:a1, s] @ cd, u[a0:a1, s, 0]))
        split = min(max(kk - a0, 0), th.shape[0])
        if split > 0:
            pre[i] = float(th[:split].min())
        if split < th.shape[0]:
            post[i] = float(th[split:].max())
    return {"distance": dist, "align": align, "pre_deg": pre, "post_deg": post}


def head_in_walls(motion: Motion3p, difficulty: Difficulty, height: float, njs: float | None = None) -> np.ndarray:
    """Per wall: number of frames the head point is inside the wall volume (game geometry).

    The wall's near face reaches the head plane (x = head x) at ``t_wall + 0.9 / NJS`` and its far face
    leaves it ``duration`` later (``+ 0.9 / NJS`` again for the torchsaber double offset).
    """
    w = difficulty.walls
    out = np.zeros(len(w), dtype=np.int64)
    if not len(w):
        return out
    njs = njs or geo.effective_njs(difficulty)
    box = geo.wall_boxes(difficulty, height)
    t = motion.times
    head = motion.pos[:, 0].astype(np.float64)
    for i in range(len(w)):
        t_in = w.time_s[i] + geo.NOTE_FORWARD_M / njs
        t_out = w.time_s[i] + max(w.duration_s[i], 0.0) + 2 * geo.NOTE_FORWARD_M / njs
        m = (t >= t_in) & (t <= t_out)
        y, z = head[m, 1], head[m, 2]
        inside = (y > box[i, 0]) & (y < box[i, 1]) & (z > box[i, 2]) & (z < box[i, 3])
        out[i] = int(inside.sum())
    return out


def bomb_clearance(motion: Motion3p, difficulty: Difficulty, height: float, njs: float | None = None, saber_length: float = 1.0) -> np.ndarray:
    """Per bomb: smallest distance (m) from any of 11 points along either blade to the moving bomb centre.

    The bomb is at ``x = 0.9 + (t_bomb - t) NJS`` over the frames within 0.5 s of its time; a value
    below ``BOMB_HALF_M`` (0.2 m, the torchsaber cube's half size) means the blade is in the cube's
    inscribed sphere.
    """
    b = difficulty.bombs
    out = np.full(len(b), np.inf)
    if not len(b):
        return out
    njs = njs or geo.effective_njs(difficulty)
    hilt, u = blades(motion, saber_length)
    s = np.linspace(0.0, saber_length, 11)
    pts = hilt[:, :, None, :] + u[:, :, None, :] * s[None, None, :, None]  # (N, 2, P, 3)
    t = motion.times
    by = geo.lane_y(lane_positions(b))
    bz = geo.layer_z(layer_positions(b), height)
    for i in range(len(b)):
        m = np.abs(t - b.time_s[i]) < 0.5
        if not np.any(m):
            continue
        c = np.stack([geo.NOTE_FORWARD_M + (b.time_s[i] - t[m]) * njs, np.full(m.sum(), by[i]), np.full(m.sum(), bz[i])], axis=1)
        out[i] = float(np.min(np.linalg.norm(pts[m] - c[:, None, None, :], axis=-1)))
    return out


__all__ = ["BOMB_HALF_M", "blades", "bomb_clearance", "head_in_walls", "note_hit_report"]
