"""Gameplay modifiers that change how fast notes move in song time (docs/beatsaber.md section 4).

BSOR frames and note times are in song seconds. The game's own song-speed modifiers (FS, SF, SS)
speed the song up or down and leave the note jump speed per song second as the map gives it.
BeatLeader's "better" speed modifiers give notes only half of the speed-up: ``BFS`` (song x1.2,
notes x1.1) and ``BSF`` (song x1.5, notes x1.25) set the NJS to ``NJS * (1 + (s - 1) / 2) / s``
per song second, NJS events included (BeatLeader's modifiers mod, ``NJSPatch`` /
``NJSEventPatch``, and ``SpeedModifiers.GetSongSpeedMultiplier``). Practice mode (BSOR ``speed``
not 0) replaces the modifiers' song speed, and nothing is compensated then.
"""

from __future__ import annotations

from collections.abc import Iterable

#: BeatLeader's half-speed-up modifiers -> song speed.
HALF_SPEEDUP_MODIFIERS = {"BFS": 1.2, "BSF": 1.5}


def njs_multiplier(modifiers: Iterable[str], practice_speed: float = 0.0) -> float:
    """Factor on every NJS (per song second) of a play with these modifiers; 1 for most plays."""
    if practice_speed and practice_speed > 0:
        return 1.0
    speeds = [HALF_SPEEDUP_MODIFIERS[m.strip().upper()] for m in modifiers if m.strip().upper() in HALF_SPEEDUP_MODIFIERS]
    if not speeds:
        return 1.0
    s = max(speeds)
    return (1.0 + (s - 1.0) / 2.0) / s
