"""Two plays of one map compared note by note: how far a second motion (a physics agent's tracked
motion, say) keeps the cuts of the motion it follows.

:func:`compare_plays` scores both motions under one rule set and reports, for every note decided in
both (not still pending at the end of a cut-short motion), the outcome of each (good / bad / miss),
the flips between them (counts per ``"good->miss"`` pair, and the notes),
and two measures of the sabers themselves, where cuts are won or lost:

* the **blade direction error** (degrees between the two blades' axes, frame by frame), over all
  frames and over the frames where the first motion's blade turns faster than ``FAST_BLADE_DPS``
  (the swings);
* the **blade time offset**: the shift of the first motion's blade directions (seconds) that best
  matches the second's, to a fraction of a frame (parabola through the error curve's minimum);
  positive: the second motion lags.

A tracked motion that keeps its hands within 5 cm can still turn its blade 10-20 degrees late in a
fast swing, and that decides cuts; the hand error alone does not show it.

Frames: TorchSaber's (x forward, y left, z up, metres); the blade is each saber's local x axis. Both
motions must share ``t0`` (to half a frame) and frame rate: resample first. Why our own code: no
library compares two Beat Saber plays; the outcome rules are TorchSaber's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty
from robosaber.motion.types import Motion3p, quat_to_matrix
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.score import BAD, GOOD, MISS, PLAYER_OUTCOMES
from robosaber.torchsaber.simulate import score_motion

#: Blade angular speed (deg/s, of the first motion) above which a frame counts as part of a swing.
FAST_BLADE_DPS = 600.0
#: Outcome codes compared: a note still pending at the motions' end (cut off by a short window) is
#: left out rather than counted as a miss.
DECIDED = (GOOD, BAD, MISS)
#: Largest blade time offset searched, in frames each way.
MAX_SHIFT_FRAMES = 6


@dataclass
class PlayComparison:
    """What :func:`compare_plays` measured. Outcomes are ``'good' | 'bad' | 'miss'`` per note index
    of the difficulty (notes outside the motions' window, or still pending at its end, are absent)."""

    outcomes_a: dict[int, str]
    outcomes_b: dict[int, str]
    flips: dict[str, int]
    flipped_notes: list[tuple[int, float, str, str]]
    blade_error_deg: float
    blade_error_fast_deg: float | None
    blade_offset_s: float
    n_frames: int
    counts_a: dict[str, int] = field(default_factory=dict)
    counts_b: dict[str, int] = field(default_factory=dict)

    @property
    def lost(self) -> int:
        """Good cuts of ``a`` that are not good in ``b``."""
        return sum(v for k, v in self.flips.items() if k.startswith("good->"))

    @property
    def won(self) -> int:
        """Mistakes of ``a`` (bad cuts, misses) that are good cuts in ``b``."""
        return sum(v for k, v in self.flips.items() if k.endswith("->good"))

    @property
    def kept_fraction(self) -> float:
        """Fraction of the compared notes with the same outcome in both plays (1 with none)."""
        n = len(self.outcomes_a)
        return 1.0 - len(self.flipped_notes) / n if n else 1.0

    def to_dict(self) -> dict:
        """JSON-ready summary (the per-note outcomes left out; the flipped notes kept)."""
        return {"counts_a": self.counts_a, "counts_b": self.counts_b, "flips": self.flips,
                "flipped_notes": [{"note": n, "time_s": t, "a": a, "b": b} for n, t, a, b in self.flipped_notes],
                "blade_error_deg": self.blade_error_deg, "blade_error_fast_deg": self.blade_error_fast_deg,
                "blade_offset_s": self.blade_offset_s, "n_frames": self.n_frames}


def _outcomes(motion: Motion3p, difficulty: Difficulty, config: TorchSaberConfig, objs: SimObjects) -> dict[int, str]:
    t_end = motion.t0 + (len(motion) - 1) / motion.fps
    first = objs.window(motion.t0, t_end).note_slice.start or 0
    out = score_motion(motion, difficulty, config, objects=objs).outcome[0].cpu().numpy()
    # a note still cuttable after the last frame (pending) is undecided here, not a miss
    return {first + j: PLAYER_OUTCOMES[int(o)] for j, o in enumerate(out.tolist()) if int(o) in DECIDED}


def blade_axes(motion: Motion3p) -> np.ndarray:
    """Unit blade axes ``(F, 2, 3)`` of the left and right sabers."""
    return quat_to_matrix(motion.quat[:, 1:])[..., 0]


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def blade_offset_s(a: np.ndarray, b: np.ndarray, fps: float, max_shift: int = MAX_SHIFT_FRAMES) -> float:
    """Seconds by which blade axes ``b`` ``(F, 2, 3)`` trail ``a`` (negative: lead): the shift of
    ``a`` with the least mean angle to ``b``, refined by a parabola through the three errors around
    the best whole-frame shift."""
    n = min(len(a), len(b))
    if n <= 2 * max_shift + 2:
        return 0.0
    i = np.arange(max_shift, n - max_shift)
    shifts = np.arange(-max_shift, max_shift + 1)
    err = np.array([_angles(a[i - s], b[i]).mean() for s in shifts])
    k = int(np.argmin(err))
    best = float(shifts[k])
    if 0 < k < len(shifts) - 1:
        den = err[k - 1] - 2 * err[k] + err[k + 1]
        if den > 0:
            best += 0.5 * (err[k - 1] - err[k + 1]) / den
    return float(best / fps)


def compare_plays(a: Motion3p, b: Motion3p, difficulty: Difficulty, config: TorchSaberConfig) -> PlayComparison:
    """Score motions ``a`` and ``b`` on ``difficulty`` under ``config`` and compare them (see the
    module docstring). Raises :class:`InputError` when their frame rates or start times differ, or
    their frame rate is not the rules' ``config.fps``."""
    if abs(a.fps - b.fps) > 1e-9:
        raise InputError("compare_plays", f"frame rates differ ({a.fps} vs {b.fps} fps): resample one")
    if abs(a.fps - config.fps) > 1e-9:
        raise InputError("compare_plays", f"the motions are at {a.fps} fps but the rules simulate {config.fps} fps")
    if abs(a.t0 - b.t0) > 0.5 / a.fps:
        raise InputError("compare_plays", f"start times differ ({a.t0:.4f} vs {b.t0:.4f} s)")
    n = min(len(a), len(b))
    if n < 2:
        raise InputError("compare_plays", "the motions share fewer than two frames")
    a = Motion3p(pos=a.pos[:n], quat=a.quat[:n], t0=a.t0, fps=a.fps)
    b = Motion3p(pos=b.pos[:n], quat=b.quat[:n], t0=a.t0, fps=a.fps)
    objs = prepare_objects(difficulty, config)  # one placement for both plays
    oa, ob = _outcomes(a, difficulty, config, objs), _outcomes(b, difficulty, config, objs)
    both = set(oa) & set(ob)  # a note decided in one play and pending at the end of the other: left out
    oa, ob = {k: oa[k] for k in sorted(both)}, {k: ob[k] for k in sorted(both)}
    times = np.asarray(difficulty.notes.time_s, dtype=np.float64)
    flips: dict[str, int] = {}
    flipped = []
    for note in oa:
        if oa[note] != ob[note]:
            key = f"{oa[note]}->{ob[note]}"
            flips[key] = flips.get(key, 0) + 1
            flipped.append((note, float(times[note]), oa[note], ob[note]))
    ba, bb = blade_axes(a), blade_axes(b)
    err = _angles(ba, bb)
    turn = np.zeros((n, 2), dtype=bool)  # per saber: that blade is swinging
    turn[1:] = _angles(ba[1:], ba[:-1]) * a.fps > FAST_BLADE_DPS
    fast = err[turn]

    def counts(o: dict[int, str]) -> dict[str, int]:
        return {k: sum(v == k for v in o.values()) for k in ("good", "bad", "miss")}

    return PlayComparison(outcomes_a=oa, outcomes_b=ob, flips=flips, flipped_notes=flipped,
                          blade_error_deg=float(err.mean()),
                          blade_error_fast_deg=float(fast.mean()) if fast.size else None,
                          blade_offset_s=blade_offset_s(ba, bb, a.fps), n_frames=n,
                          counts_a=counts(oa), counts_b=counts(ob))
