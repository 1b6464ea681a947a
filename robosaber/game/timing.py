"""Beat -> song-time conversion (docs/map-formats.md section 7).

A :class:`BeatTimer` is a piecewise-linear, monotone map from beats (as written in a difficulty file)
to seconds of song time. It is built from one of three sources:

* a single BPM (``t = b * 60 / BPM``),
* BPM-change events ``(beat, bpm)`` (v2.5+ ``_events`` type 100, v3 ``bpmEvents``): segment 0 starts
  at beat 0 with the Info BPM unless an event sits at beat 0, and ``t(0) = 0``,
* audio regions ``(start_sample, end_sample, start_beat, end_beat)`` (v2 ``BPMInfo.dat``, v4
  ``AudioData.dat`` ``bpmData``), where the sample clock is absolute song time.

Segment lookup is a right-sided binary search, so an object exactly on a segment boundary (including
beat 0) belongs to the segment that starts there. Beats before the first segment or after the last
extrapolate with that segment's rate. Durations convert both ends: ``t(b + d) - t(b)``.

Editor-only ``_BPMChanges`` (v2 ``_customData``) are grid aids the game ignores; they never reach
this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np


@dataclass(frozen=True)
class BeatTimer:
    """Piecewise-linear beats -> seconds map.

    ``start_beats[k]`` is where segment ``k`` begins (ascending), ``start_s[k]`` its song time in
    seconds and ``s_per_beat[k]`` its slope (seconds per beat). ``info_bpm`` is the map's base BPM,
    which also sets jump timing (``robosaber.game.jump``), whatever the segments say.
    """

    start_beats: np.ndarray
    start_s: np.ndarray
    s_per_beat: np.ndarray
    info_bpm: float

    @classmethod
    def constant(cls, bpm: float) -> "BeatTimer":
        """One BPM for the whole song."""
        _check_bpm(bpm)
        return cls(np.zeros(1), np.zeros(1), np.array([60.0 / bpm]), float(bpm))

    @classmethod
    def from_bpm_events(cls, info_bpm: float, events: Iterable[tuple[float, float]]) -> "BeatTimer":
        """Tempo from BPM-change events ``(beat, bpm)``.

        An event BPM <= 0 means the Info BPM (as Robo-Saber does for 0). Several events on one beat:
        the last in file order wins. Events at negative beats shape only negative beats.
        """
        _check_bpm(info_bpm)
        # Stable sort keeps file order among equal beats, and the right-sided lookup then picks the
        # last one; the implicit Info-BPM segment at beat 0 comes first so an event at 0 overrides it.
        pairs = [(0.0, float(info_bpm))] + [
            (float(b), float(m) if m > 0 else float(info_bpm)) for b, m in events
        ]
        order = sorted(range(len(pairs)), key=lambda k: pairs[k][0])
        beats = np.array([pairs[k][0] for k in order], dtype=np.float64)
        spb = np.array([60.0 / pairs[k][1] for k in order], dtype=np.float64)
        if not np.all(np.isfinite(spb)):
            raise ValueError("a BPM event is too close to 0 to convert beats to seconds")
        starts = np.zeros_like(beats)
        if len(beats) > 1:
            starts[1:] = np.cumsum(np.diff(beats) * spb[:-1])
        # Anchor t(0) = 0: evaluate the un-anchored map at beat 0 and shift.
        k0 = max(int(np.searchsorted(beats, 0.0, side="right")) - 1, 0)
        starts -= starts[k0] + (0.0 - beats[k0]) * spb[k0]
        return cls(beats, starts, spb, float(info_bpm))

    @classmethod
    def from_regions(
        cls, info_bpm: float, regions: Sequence[tuple[float, float, float, float]], frequency: float
    ) -> "BeatTimer":
        """Tempo from audio regions ``(start_sample, end_sample, start_beat, end_beat)``.

        ``frequency`` is the song's sample rate (Hz). Regions must have ``end_beat > start_beat``
        and ``end_sample >= start_sample`` (checked by the reader); they are used in beat order.
        """
        _check_bpm(info_bpm)
        if not regions:
            return cls.constant(info_bpm)
        if not frequency > 0:
            raise ValueError(f"sample frequency must be positive, got {frequency}")
        reg = sorted(regions, key=lambda r: r[2])
        si = np.array([r[0] for r in reg], dtype=np.float64)
        ei = np.array([r[1] for r in reg], dtype=np.float64)
        sb = np.array([r[2] for r in reg], dtype=np.float64)
        eb = np.array([r[3] for r in reg], dtype=np.float64)
        if np.any(eb <= sb) or np.any(ei < si):
            raise ValueError("every region needs end_beat > start_beat and end_sample >= start_sample")
        return cls(sb, si / frequency, (ei - si) / (eb - sb) / frequency, float(info_bpm))

    def seconds(self, beats: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """Song time (s) of each beat."""
        b = np.asarray(beats, dtype=np.float64)
        k = np.searchsorted(self.start_beats, b, side="right") - 1
        k = np.clip(k, 0, len(self.start_beats) - 1)
        # Absurd inputs may overflow to inf; callers that need finite times check for it.
        with np.errstate(over="ignore", invalid="ignore"):
            return self.start_s[k] + (b - self.start_beats[k]) * self.s_per_beat[k]

    def second(self, beat: float) -> float:
        """Song time (s) of one beat."""
        return float(self.seconds(np.array([beat]))[0])

    def durations(self, beats: np.ndarray | Sequence[float], dur_beats: np.ndarray | Sequence[float]) -> np.ndarray:
        """Duration in seconds of spans starting at ``beats`` lasting ``dur_beats``: both ends converted."""
        b = np.asarray(beats, dtype=np.float64)
        d = np.asarray(dur_beats, dtype=np.float64)
        return self.seconds(b + d) - self.seconds(b)

    def bpm_at(self, beats: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """The tempo (BPM) in force at each beat."""
        b = np.asarray(beats, dtype=np.float64)
        k = np.clip(np.searchsorted(self.start_beats, b, side="right") - 1, 0, len(self.start_beats) - 1)
        return 60.0 / self.s_per_beat[k]

    @property
    def is_constant(self) -> bool:
        """True when one tempo rules the whole song."""
        return bool(np.all(self.s_per_beat == self.s_per_beat[0]))


def _check_bpm(bpm: float) -> None:
    if not (np.isfinite(bpm) and bpm > 0):
        raise ValueError(f"BPM must be a positive finite number, got {bpm}")
