"""The game's per-note score table, combo multiplier and max score (docs/beatsaber.md sections 7 and 8).

Shared by the map reader (max score), the replay readers (recomputing the stored score from note
events) and TorchSaber's ``game`` rule set (scoring simulated cuts).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from robosaber.game.objects import ScoringType


@dataclass(frozen=True)
class NoteScoreDef:
    """Points available for one scoring type: accuracy max, pre and post ranges, fixed points."""

    acc: int
    pre_min: int
    pre_max: int
    post_min: int
    post_max: int
    fixed: int

    @property
    def max_score(self) -> int:
        return self.acc + self.pre_max + self.post_max + self.fixed


_NORMAL = NoteScoreDef(15, 0, 70, 0, 30, 0)
SCORE_DEFS: dict[int, NoteScoreDef] = {
    ScoringType.NOT_RECORDED: _NORMAL,
    ScoringType.IGNORE: NoteScoreDef(0, 0, 0, 0, 0, 0),
    ScoringType.NO_SCORE: NoteScoreDef(0, 0, 0, 0, 0, 0),
    ScoringType.NORMAL: _NORMAL,
    ScoringType.ARC_HEAD: NoteScoreDef(15, 0, 70, 30, 30, 0),
    ScoringType.ARC_TAIL: NoteScoreDef(15, 70, 70, 0, 30, 0),
    ScoringType.CHAIN_HEAD: NoteScoreDef(15, 0, 70, 0, 0, 0),
    ScoringType.CHAIN_LINK: NoteScoreDef(0, 0, 0, 0, 0, 20),
    ScoringType.ARC_HEAD_ARC_TAIL: NoteScoreDef(15, 70, 70, 30, 30, 0),
    ScoringType.CHAIN_HEAD_ARC_TAIL: NoteScoreDef(15, 70, 70, 30, 30, 0),
    ScoringType.CHAIN_LINK_ARC_HEAD: NoteScoreDef(0, 0, 0, 0, 0, 20),
    ScoringType.CHAIN_HEAD_ARC_HEAD: NoteScoreDef(15, 0, 70, 30, 30, 0),
    ScoringType.CHAIN_HEAD_ARC_HEAD_ARC_TAIL: NoteScoreDef(15, 70, 70, 30, 30, 0),
}


def score_def(scoring_type: int) -> NoteScoreDef:
    """The score definition of a BSOR scoring-type code; unknown codes raise ``KeyError``."""
    return SCORE_DEFS[int(scoring_type)]


def round_half_even(x: float) -> int:
    """Round to nearest, ties to even, as C#'s ``Math.Round`` does."""
    return int(np.rint(x))


def cut_score(
    scoring_type: int,
    before_cut_rating: float,
    after_cut_rating: float,
    cut_distance_to_center: float,
    all_is_ok: bool = True,
) -> int:
    """Points of one cut (0-115 for a normal note, 20 for a chain link, 0 unless ``all_is_ok``).

    Ratings are the game's unclamped swing ratings (1.0 = full); distance in metres from the note
    centre to the cut plane.
    """
    if not all_is_ok:
        return 0
    sd = score_def(scoring_type)
    pre = min(max(round_half_even(70.0 * before_cut_rating), sd.pre_min), sd.pre_max)
    post = min(max(round_half_even(30.0 * after_cut_rating), sd.post_min), sd.post_max)
    acc = 0
    if sd.acc:
        acc = round_half_even(15.0 * (1.0 - min(max(cut_distance_to_center / 0.3, 0.0), 1.0)))
    return pre + post + acc + sd.fixed


class ComboMultiplier:
    """The game's score multiplier (1, 2, 4, 8): it halves on a negative event, never resets to 1."""

    def __init__(self) -> None:
        self.multiplier = 1
        self.progress = 0
        self.max_progress = 2

    def positive(self) -> int:
        """Register a good cut; returns the multiplier that applies to that cut."""
        if self.multiplier < 8:
            self.progress += 1
            if self.progress >= self.max_progress:
                self.multiplier *= 2
                self.progress = 0
                self.max_progress = 2 * self.multiplier
        return self.multiplier

    def negative(self) -> None:
        """Register a miss, bad cut, bomb hit or wall entry."""
        self.progress = 0
        if self.multiplier > 1:
            self.multiplier //= 2
            self.max_progress = 2 * self.multiplier


def total_score(events: Iterable[tuple[bool, int]]) -> int:
    """Sum a time-ordered stream of ``(is_good_cut, cut_score)`` events with the multiplier.

    A negative event (miss, bad cut, bomb, wall) is ``(False, 0)``.
    """
    combo = ComboMultiplier()
    total = 0
    for good, points in events:
        if good:
            total += points * combo.positive()
        else:
            combo.negative()
    return total


def max_score(times_s: np.ndarray, scoring_types: np.ndarray) -> int:
    """Max score of a difficulty: every scoring element cut perfectly, in time order.

    Ties in time are broken by the lower max cut score first, as BeatSaver does.
    """
    times = np.asarray(times_s, dtype=np.float64)
    maxes = np.array([score_def(int(s)).max_score for s in np.asarray(scoring_types)], dtype=np.int64)
    order = np.lexsort((maxes, times))
    return total_score((True, int(maxes[i])) for i in order)
