"""Raw tracking frames -> uniformly sampled poses (any frame; no axis convention assumed).

Raw XROR/BSOR frames arrive at about 90 Hz with jitter, 3-5 leading t = 0 placeholders and runs of
repeated timestamps (docs/replay-formats.md sections 1.4 and 3.5). :func:`clean_times` keeps the usable
frames; :func:`resample_poses` puts them on a uniform grid (default 60 fps) with linear
interpolation of positions and spherical linear interpolation (slerp) of quaternions
``(x, y, z, w)``. Times are seconds of song time.
"""

from __future__ import annotations

import numpy as np


def clean_times(t: np.ndarray) -> np.ndarray:
    """Boolean mask of the frames to keep from raw frame times ``t`` (s).

    Drops the t = 0 placeholders, non-finite times, and every frame whose time is not strictly
    later than all kept frames before it: this keeps the first frame of a run of equal times and
    drops frames that go back in time.
    """
    t = np.asarray(t, dtype=np.float64)
    ok = np.isfinite(t) & (t != 0.0)
    prev_max = np.maximum.accumulate(np.where(ok, t, -np.inf))
    later = np.empty_like(ok)
    later[0] = True
    later[1:] = t[1:] > prev_max[:-1]
    return ok & later


#: Frames of slack when deciding whether the last grid point fits: float32 song times (the file
#: format) are only good to ~1e-5 s, so a grid point within this of ``t_end`` counts as inside.
GRID_SLACK_FRAMES = 1e-3


def uniform_grid(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """``t_start + k / fps`` for every k with a time not after ``t_end`` (float64, s)."""
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    n = int(np.floor((t_end - t_start) * fps + GRID_SLACK_FRAMES)) + 1 if t_end >= t_start else 0
    return t_start + np.arange(n, dtype=np.float64) / fps


def _normalise(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Shortest-path spherical interpolation of unit quaternions ``(..., 4)`` by ``alpha`` (...)."""
    q0 = _normalise(np.asarray(q0, np.float64))
    q1 = _normalise(np.asarray(q1, np.float64))
    alpha = np.asarray(alpha, np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)  # q and -q are the same rotation: take the short way round
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-6
    safe = np.where(small, 1.0, sin_t)
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / safe)
    w1 = np.where(small, alpha, np.sin(alpha * theta) / safe)
    return _normalise(w0 * q0 + w1 * q1)


def resample_poses(
    t: np.ndarray, pos: np.ndarray, quat: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sample poses at ``times`` from strictly increasing source times ``t``.

    ``pos``: ``(N, D, 3)``, ``quat``: ``(N, D, 4)``; returns ``(M, D, 3)`` float64 positions (linear)
    and ``(M, D, 4)`` unit quaternions (slerp, sign chosen per step). ``times`` outside ``[t[0],
    t[-1]]`` are clamped to the ends.
    """
    t = np.asarray(t, np.float64)
    times = np.clip(np.asarray(times, np.float64), t[0], t[-1])
    if len(t) == 1:
        return (
            np.repeat(pos[:1].astype(np.float64), len(times), 0),
            np.repeat(_normalise(quat[:1].astype(np.float64)), len(times), 0),
        )
    hi = np.clip(np.searchsorted(t, times, side="right"), 1, len(t) - 1)
    lo = hi - 1
    alpha = (times - t[lo]) / (t[hi] - t[lo])
    p = pos.astype(np.float64)
    out_pos = p[lo] + (p[hi] - p[lo]) * alpha[:, None, None]
    a = np.broadcast_to(alpha[:, None], (len(times), quat.shape[1]))
    out_quat = slerp(quat[lo], quat[hi], a)
    return out_pos, out_quat


def resample_motion(motion, fps: float):
    """A :class:`~robosaber.motion.types.Motion3p` on a uniform ``fps`` grid over its own time span
    (first frame kept; positions lerped, quaternions slerped), as float32. Used to bring motion
    simulated at the tracker's control rate back to the 60 fps that scoring expects."""
    from robosaber.motion.types import Motion3p

    t = motion.t0 + np.arange(len(motion)) / motion.fps
    grid = uniform_grid(float(t[0]), float(t[-1]), fps)
    pos, quat = resample_poses(t, motion.pos, motion.quat, grid)
    return Motion3p(pos=pos.astype(np.float32), quat=quat.astype(np.float32), t0=float(grid[0]), fps=fps)
