"""The game's easing functions, by the integer codes maps use (v4.1 ``njsEventData.e`` and friends).

Codes follow the game's easing enum as open viewers reproduce it (AllPoland/ArcViewer,
``BeatSaberEasings.cs``): -1 none (a step at the end), 0 linear, then In / Out / InOut triples of
Quad (1-3), Sine (4-6), Cubic (7-9), Quart (10-12), Quint (13-15), Expo (16-18), Circ (19-21),
Back (22-24), Elastic (25-27), Bounce (28-30), and the game's own InOutBack / InOutElastic /
InOutBounce curves (100-102). The shapes are the usual Penner curves (easings.net); an unknown code
eases like none, as the viewer does. ``t`` is the fraction of the transition, 0 to 1.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

NONE, LINEAR = -1, 0

_C1 = 1.70158
_C2 = _C1 * 1.525
_C3 = _C1 + 1.0
_C4 = 2.0 * np.pi / 3.0
_C5 = 2.0 * np.pi / 4.5


def _pow_in(p: int) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: t**p


def _pow_out(p: int) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: 1.0 - (1.0 - t) ** p


def _pow_in_out(p: int) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: np.where(t < 0.5, 2.0 ** (p - 1) * t**p, 1.0 - (-2.0 * t + 2.0) ** p / 2.0)


def _bounce_out(t: np.ndarray) -> np.ndarray:
    n1, d1 = 7.5625, 2.75
    return np.select(
        [t < 1 / d1, t < 2 / d1, t < 2.5 / d1],
        [n1 * t * t, n1 * (t - 1.5 / d1) ** 2 + 0.75, n1 * (t - 2.25 / d1) ** 2 + 0.9375],
        n1 * (t - 2.625 / d1) ** 2 + 0.984375,
    )


def _expo_in(t: np.ndarray) -> np.ndarray:
    return np.where(t <= 0, 0.0, 2.0 ** (10.0 * t - 10.0))


def _expo_out(t: np.ndarray) -> np.ndarray:
    return np.where(t >= 1, 1.0, 1.0 - 2.0 ** (-10.0 * t))


def _expo_in_out(t: np.ndarray) -> np.ndarray:
    mid = np.where(t < 0.5, 2.0 ** (20.0 * t - 10.0) / 2.0, (2.0 - 2.0 ** (-20.0 * t + 10.0)) / 2.0)
    return np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, mid))


def _circ_in_out(t: np.ndarray) -> np.ndarray:
    return np.where(
        t < 0.5,
        (1.0 - np.sqrt(np.clip(1.0 - (2.0 * t) ** 2, 0, None))) / 2.0,
        (np.sqrt(np.clip(1.0 - (-2.0 * t + 2.0) ** 2, 0, None)) + 1.0) / 2.0,
    )


def _back_in_out(t: np.ndarray) -> np.ndarray:
    return np.where(
        t < 0.5,
        (2.0 * t) ** 2 * ((_C2 + 1.0) * 2.0 * t - _C2) / 2.0,
        ((2.0 * t - 2.0) ** 2 * ((_C2 + 1.0) * (2.0 * t - 2.0) + _C2) + 2.0) / 2.0,
    )


def _elastic_in(t: np.ndarray) -> np.ndarray:
    v = -(2.0 ** (10.0 * t - 10.0)) * np.sin((10.0 * t - 10.75) * _C4)
    return np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, v))


def _elastic_out(t: np.ndarray) -> np.ndarray:
    v = 2.0 ** (-10.0 * t) * np.sin((10.0 * t - 0.75) * _C4) + 1.0
    return np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, v))


def _elastic_in_out(t: np.ndarray) -> np.ndarray:
    s = np.sin((20.0 * t - 11.125) * _C5)
    v = np.where(t < 0.5, -(2.0 ** (20.0 * t - 10.0)) * s / 2.0, 2.0 ** (-20.0 * t + 10.0) * s / 2.0 + 1.0)
    return np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, v))


def _bs_in_out_back(t: np.ndarray) -> np.ndarray:
    u = 1.665 * (t - 0.4) - 1.0
    return np.where(t < 0.517, 5.014 * t**3, 1.0 + 2.70158 * u**3 + 1.70158 * u**2)


def _bs_in_out_elastic(t: np.ndarray) -> np.ndarray:
    return np.where(t < 0.3, 37.037 * t**3, 2.0 ** (-10.0 * (t - 0.2)) * np.sin(t * 10.0 * 2.0943952) + 1.0)


def _bs_in_out_bounce(t: np.ndarray) -> np.ndarray:
    return np.select(
        [t < 0.36363637, t < 0.72727275, t < 0.90909094],
        [20.796 * t**3, 7.5625 * (t - 0.54545456) ** 2 + 0.75, 7.5625 * (t - 0.8181818) ** 2 + 0.9375],
        7.5625 * (t - 0.95454544) ** 2 + 0.984375,
    )


_EASINGS: dict[int, Callable[[np.ndarray], np.ndarray]] = {
    LINEAR: lambda t: t,
    1: _pow_in(2), 2: _pow_out(2), 3: _pow_in_out(2),
    4: lambda t: 1.0 - np.cos(t * np.pi / 2.0), 5: lambda t: np.sin(t * np.pi / 2.0), 6: lambda t: -(np.cos(np.pi * t) - 1.0) / 2.0,
    7: _pow_in(3), 8: _pow_out(3), 9: _pow_in_out(3),
    10: _pow_in(4), 11: _pow_out(4), 12: _pow_in_out(4),
    13: _pow_in(5), 14: _pow_out(5), 15: _pow_in_out(5),
    16: _expo_in, 17: _expo_out, 18: _expo_in_out,
    19: lambda t: 1.0 - np.sqrt(np.clip(1.0 - t * t, 0, None)), 20: lambda t: np.sqrt(np.clip(1.0 - (t - 1.0) ** 2, 0, None)),
    21: _circ_in_out,
    22: lambda t: _C3 * t**3 - _C1 * t**2, 23: lambda t: 1.0 + _C3 * (t - 1.0) ** 3 + _C1 * (t - 1.0) ** 2, 24: _back_in_out,
    25: _elastic_in, 26: _elastic_out, 27: _elastic_in_out,
    28: lambda t: 1.0 - _bounce_out(1.0 - t), 29: _bounce_out,
    30: lambda t: np.where(t < 0.5, (1.0 - _bounce_out(1.0 - 2.0 * t)) / 2.0, (1.0 + _bounce_out(2.0 * t - 1.0)) / 2.0),
    100: _bs_in_out_back, 101: _bs_in_out_elastic, 102: _bs_in_out_bounce,
}  # fmt: skip


def ease(t: np.ndarray | float, code: int) -> np.ndarray:
    """Eased fraction of ``t`` (clamped to 0-1 first) for easing ``code``; none / unknown codes step at 1."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    f = _EASINGS.get(int(code))
    if f is None:
        return np.where(t >= 1.0, 1.0, 0.0)
    return np.asarray(f(t), dtype=np.float64)


def known(code: int) -> bool:
    """Whether ``code`` is one of the game's easings (none included)."""
    return int(code) == NONE or int(code) in _EASINGS
