"""Note jump timing: half-jump beats, reaction time, jump distance, NJS fallbacks (docs/beatsaber.md section 4).

Units: beats, seconds, metres, NJS in metres per second. All formulas use the **Info** BPM, also
for maps with BPM changes (the game does).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Rules = Literal["game", "torchsaber"]

#: The game's NJS when the map gives 0 or nothing (KivalEvan/BeatSaber-JSMap ``FallbackNJS``).
GAME_FALLBACK_NJS: dict[str, float] = {"Easy": 10.0, "Normal": 10.0, "Hard": 10.0, "Expert": 12.0, "ExpertPlus": 16.0}

#: Jump distance above which the game halves the half-jump duration (metres).
MAX_HALF_JUMP_DISTANCE = 17.999
MIN_HALF_JUMP_BEATS = 0.25


def fallback_njs(difficulty: str, bpm: float, rules: Rules = "game") -> float:
    """NJS used when a map gives none: ``game`` 10/10/10/12/16 by difficulty, ``torchsaber`` BPM/10."""
    if rules == "torchsaber":
        return bpm / 10.0
    if rules != "game":
        raise ValueError(f"unknown rule set {rules!r} (expected 'game' or 'torchsaber')")
    return GAME_FALLBACK_NJS.get(difficulty, GAME_FALLBACK_NJS["ExpertPlus"])


def effective_njs(njs: float | None, difficulty: str, bpm: float, rules: Rules = "game") -> float:
    """The NJS a player meets: the map's value, or the rule set's fallback when it is 0, negative or missing."""
    if njs is None or not njs > 0:
        return fallback_njs(difficulty, bpm, rules)
    return float(njs)


def half_jump_beats(bpm: float, njs: float, offset_beats: float = 0.0) -> float:
    """Half-jump duration in beats: 4, halved while ``NJS * oneBeat * hjd > 17.999``, plus the offset, >= 0.25."""
    one_beat = 60.0 / bpm
    hjd = 4.0
    while njs * one_beat * hjd > MAX_HALF_JUMP_DISTANCE:
        hjd /= 2.0
    return max(hjd + offset_beats, MIN_HALF_JUMP_BEATS)


def reaction_time_s(bpm: float, njs: float, offset_beats: float = 0.0) -> float:
    """Reaction time (half-jump time) in seconds: ``hjd * 60 / BPM``."""
    return half_jump_beats(bpm, njs, offset_beats) * 60.0 / bpm


def jump_distance_m(bpm: float, njs: float, offset_beats: float = 0.0) -> float:
    """Jump distance in metres: ``2 * NJS * reaction time``."""
    return 2.0 * njs * reaction_time_s(bpm, njs, offset_beats)


@dataclass(frozen=True)
class JumpParams:
    """Jump timing of one difficulty (NJS m/s after fallback, beats, seconds, metres)."""

    njs: float
    offset_beats: float
    half_jump_beats: float
    reaction_time_s: float
    jump_distance_m: float
    njs_fallback_used: bool


def jump_params(
    bpm: float, njs: float | None, offset_beats: float | None, difficulty: str, rules: Rules = "game"
) -> JumpParams:
    """All jump quantities of a difficulty, applying the rule set's NJS fallback."""
    used_fallback = njs is None or not njs > 0
    v = effective_njs(njs, difficulty, bpm, rules)
    off = float(offset_beats or 0.0)
    hjd = half_jump_beats(bpm, v, off)
    rt = hjd * 60.0 / bpm
    return JumpParams(v, off, hjd, rt, 2.0 * v * rt, used_fallback)
