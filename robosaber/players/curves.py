"""Shape-preserving interpolation of key poses onto the frame grid.

Monotone piecewise-cubic Hermite interpolation (PCHIP, Fritsch and Carlson 1980): between two keys
the curve never overshoots, so a hold (two equal keys) stays exactly still and a swing never swings
past its planned extreme. scipy is not a dependency, so the few lines live here.
"""

from __future__ import annotations

import numpy as np


def _pchip_slopes(h: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Key slopes ``(K, D)`` from interval widths ``h (K-1,)`` and secants ``delta (K-1, D)``."""
    k = delta.shape[0] + 1
    m = np.zeros((k,) + delta.shape[1:])
    if k == 2:
        m[:] = delta[0]
        return m
    h0 = h[:-1, None]
    h1 = h[1:, None]
    d0 = delta[:-1]
    d1 = delta[1:]
    w1 = 2 * h1 + h0
    w2 = h1 + 2 * h0
    same = (d0 * d1) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harm = (w1 + w2) / (w1 / d0 + w2 / d1)
    m[1:-1] = np.where(same, harm, 0.0)
    # End slopes: the three-point formula, kept shape-preserving.
    for end, (hh0, hh1, dd0, dd1) in ((0, (h[0], h[1], delta[0], delta[1])), (-1, (h[-1], h[-2], delta[-1], delta[-2]))):
        s = ((2 * hh0 + hh1) * dd0 - hh0 * dd1) / (hh0 + hh1)
        s = np.where(np.sign(s) != np.sign(dd0), 0.0, s)
        s = np.where((np.sign(dd0) != np.sign(dd1)) & (np.abs(s) > np.abs(3 * dd0)), 3 * dd0, s)
        m[end] = s
    return m


def pchip(t_keys: np.ndarray, y_keys: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Interpolate keys ``y_keys (K, D)`` at strictly increasing ``t_keys (K,)`` onto times ``t (N,)``.

    Times outside the keys hold the first or last key.
    """
    tk = np.asarray(t_keys, dtype=np.float64)
    yk = np.asarray(y_keys, dtype=np.float64)
    if yk.ndim == 1:
        yk = yk[:, None]
    t = np.asarray(t, dtype=np.float64)
    if tk.shape[0] == 1:
        return np.repeat(yk, t.shape[0], axis=0)
    h = np.diff(tk)
    if np.any(h <= 0):
        raise ValueError("pchip keys must be strictly increasing in time")
    delta = np.diff(yk, axis=0) / h[:, None]
    m = _pchip_slopes(h, delta)
    tc = np.clip(t, tk[0], tk[-1])
    i = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, tk.shape[0] - 2)
    hh = h[i][:, None]
    s = ((tc - tk[i]) / h[i])[:, None]
    s2 = s * s
    s3 = s2 * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return h00 * yk[i] + h10 * hh * m[i] + h01 * yk[i + 1] + h11 * hh * m[i + 1]


def dedupe_keys(t: np.ndarray, y: np.ndarray, min_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Sort keys by time and drop any key closer than ``min_dt`` to the previous kept one.

    Keys are dropped in order of appearance, so callers list must-keep keys (hits) first among equals.
    """
    order = np.argsort(t, kind="stable")
    t = np.asarray(t)[order]
    y = np.asarray(y)[order]
    keep = np.ones(t.shape[0], dtype=bool)
    last = -np.inf
    for j in range(t.shape[0]):
        if t[j] - last < min_dt:
            keep[j] = False
        else:
            last = t[j]
    return t[keep], y[keep]
