"""Tracking metrics of a :class:`robosaber.tracker.track.TrackResult`.

Per tracked point (head, left saber, right saber): mean and 95th-percentile position error
(metres) and mean rotation error (degrees) over all frames of all motions; falls and resets in
total and per minute of simulated time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from robosaber.errors import InputError
from robosaber.motion.types import DEVICE_NAMES
from robosaber.tracker.track import TrackResult


@dataclass
class TrackMetrics:
    """``pos_mean_m``/``pos_p95_m``/``rot_mean_deg``: dicts keyed head, left, right."""

    pos_mean_m: dict[str, float]
    pos_p95_m: dict[str, float]
    rot_mean_deg: dict[str, float]
    falls: int
    resets: int
    falls_per_min: float
    resets_per_min: float
    minutes: float
    frames: int

    def to_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        """Plain-text table of the metrics."""
        rows = [f"{'point':<6} {'mean m':>8} {'p95 m':>8} {'rot deg':>8}"]
        for k in DEVICE_NAMES:
            rows.append(f"{k:<6} {self.pos_mean_m[k]:>8.4f} {self.pos_p95_m[k]:>8.4f} {self.rot_mean_deg[k]:>8.2f}")
        rows.append(f"falls {self.falls} ({self.falls_per_min:.2f}/min), resets {self.resets} "
                    f"({self.resets_per_min:.2f}/min) over {self.minutes:.2f} min")
        return "\n".join(rows)


def evaluate(result: TrackResult) -> TrackMetrics:
    """Metrics over every frame of every motion in ``result``."""
    if not result.pos_err:
        raise InputError("evaluate", "empty TrackResult")
    pe = np.concatenate(result.pos_err)
    re = np.degrees(np.concatenate(result.rot_err))
    frames = int(pe.shape[0])
    minutes = frames / result.fps / 60.0
    falls, resets = int(np.sum(result.falls)), int(np.sum(result.resets))
    return TrackMetrics(
        pos_mean_m={k: float(pe[:, i].mean()) for i, k in enumerate(DEVICE_NAMES)},
        pos_p95_m={k: float(np.percentile(pe[:, i], 95)) for i, k in enumerate(DEVICE_NAMES)},
        rot_mean_deg={k: float(re[:, i].mean()) for i, k in enumerate(DEVICE_NAMES)},
        falls=falls, resets=resets, falls_per_min=falls / minutes, resets_per_min=resets / minutes,
        minutes=minutes, frames=frames,
    )
