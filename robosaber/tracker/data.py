"""Training and evaluation motions for the tracker from the scripted players (robosaber.players).

``player_motions`` plays generated alternating-hand maps (``robosaber.players.maps.alternating_map``)
with the novice, intermediate and expert skill presets, sized to the tracker's body: the player's
height setting is the body's head height plus the 0.1 m the players put between the HMD and the
height setting, so the 3p targets stay within the humanoid's reach without any rescaling. Output:
60 fps ``Motion3p`` in the TorchSaber frame (metres, z up), one per (map, skill) pair, in the order
generated. The lake's real motions can be mixed in by the caller (``train`` takes any list).
"""

from __future__ import annotations

import numpy as np

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M, Motion3p

SKILLS = ("novice", "intermediate", "expert")
#: The scripted players' HMD sits this far below their height setting (robosaber.players.skill).
HMD_BELOW_HEIGHT_M = 0.1


def player_motions(count: int, duration_s: float = 8.0, seed: int = 0, nps_range: tuple[float, float] = (1.5, 6.0),
                   head_height_m: float = REFERENCE_HEIGHT_M, skills: tuple[str, ...] = SKILLS) -> list[Motion3p]:
    """``count`` scripted-player motions of about ``duration_s`` seconds of play each (plus the
    players' lead-in and lead-out), notes per second drawn uniformly from ``nps_range``, skills cycled."""
    from robosaber.players.maps import alternating_map
    from robosaber.players.player import play
    from robosaber.players.skill import PRESETS

    if count < 1 or duration_s <= 0:
        raise InputError("player_motions", f"need count >= 1 and duration_s > 0, got {count}, {duration_s}")
    unknown = [s for s in skills if s not in PRESETS]
    if unknown:
        raise InputError("player_motions", f"unknown skill presets {unknown}; known: {sorted(PRESETS)}")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        nps = float(rng.uniform(*nps_range))
        skill = PRESETS[skills[i % len(skills)]](height_m=head_height_m + HMD_BELOW_HEIGHT_M)
        out.append(play(alternating_map(nps, duration_s, seed=seed + i), skill, seed=seed + i))
    return out
