"""Recompute a replay's stored (unmodified) score from its note events (replay-formats.md s4.2).

The game's rule, as :mod:`robosaber.game.scoring` implements it: every note event (at its event
time) and every wall hit (at its hit time) is replayed in time order (stable: file order breaks
ties, note events before wall hits) through the combo multiplier; a good cut adds its cut score
(0 unless ``allIsOK``) times the multiplier, everything else is a negative event. The result equals
``info.score`` on every public sample replay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from robosaber.game.objects import ScoringType
from robosaber.game.scoring import SCORE_DEFS, ComboMultiplier, cut_score

if TYPE_CHECKING:
    from robosaber.formats.recording import Recording

_EVENT_GOOD = 0


def scoring_type_of(note_id: int) -> int:
    """BSOR scoring-type digit of a note id (short form below 100000, long form above).

    Codes the score table does not know (old mods' bombs, negative ids) count as ``Normal``.
    """
    nid = int(note_id)
    code = nid // 10_000_000 if nid >= 100_000 else nid // 10_000
    return code if code in SCORE_DEFS else int(ScoringType.NORMAL)


def note_cut_scores(rec: "Recording") -> np.ndarray:
    """Points of every note event before the multiplier (int64; 0 for non-good events)."""
    ev = rec.notes
    ok = ev.all_is_ok
    out = np.zeros(len(ev), np.int64)
    for i in np.flatnonzero(ev.event_type == _EVENT_GOOD):
        out[i] = cut_score(
            scoring_type_of(ev.note_id[i]),
            float(ev.before_cut_rating[i]),
            float(ev.after_cut_rating[i]),
            float(ev.cut_distance_to_center[i]),
            bool(ok[i]),
        )
    return out


def recompute_score(rec: "Recording") -> int:
    """The unmodified score the game would store for this replay (modifier multipliers excluded)."""
    points = note_cut_scores(rec)
    times = np.concatenate(
        [rec.notes.event_time.astype(np.float64), rec.walls.time.astype(np.float64)]
    )
    good = np.concatenate([rec.notes.event_type == _EVENT_GOOD, np.zeros(len(rec.walls), bool)])
    points = np.concatenate([points, np.zeros(len(rec.walls), np.int64)])
    combo = ComboMultiplier()
    total = 0
    for i in np.argsort(times, kind="stable"):
        if good[i]:
            total += int(points[i]) * combo.positive()
        else:
            combo.negative()
    return total
