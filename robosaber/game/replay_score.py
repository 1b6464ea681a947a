"""Recompute a replay's stored (unmodified) score from its note events (docs/replay-formats.md section 4.2),
and join a replay's note events to its map's notes (s4.1).

The game's rule, as :mod:`robosaber.game.scoring` implements it: every note event (at its event
time) and every wall hit (at its hit time) is replayed in time order (stable: file order breaks
ties, note events before wall hits) through the combo multiplier; a good cut adds its cut score
(0 unless ``allIsOK``) times the multiplier, everything else is a negative event. The result equals
``info.score`` on every public sample replay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Optional

import numpy as np

from robosaber.game.objects import ScoringType
from robosaber.game.scoring import SCORE_DEFS, ComboMultiplier, cut_score

if TYPE_CHECKING:
    from robosaber.game.objects import Difficulty
    from robosaber.game.recording import Recording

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


def decode_note_id(
    note_id: int, event_type: int = 0, long_form: Optional[bool] = None
) -> tuple[int, int, int, int, int]:
    """``(scoring_type, lane, layer, colour, direction)`` of a BSOR note id (docs/replay-formats.md section 3.4).

    ``long_form`` None picks by value (>= 100000 is the extended form); force it to retry the other
    reading when a decoded id matches no map note. Bombs (``event_type`` 3) carry odd ids: with a
    colour digit of 3 (Quest, ``20039``) the digits are read as they are; otherwise an old mod wrote
    colour -1 (``19999`` = lane 0, layer 0) and the digits of ``id + 1`` give the position. Bombs
    decode with colour -1 and direction 9.
    """
    nid = int(note_id)
    if event_type == 3:
        base = nid if (nid // 10) % 10 == 3 else nid + 1
        s, lane, layer, _, _ = decode_note_id(base, 0, long_form)
        return s, lane, layer, -1, 9
    if long_form is None:
        long_form = nid >= 100_000
    if long_form:
        return nid // 10_000_000, (nid // 1_000_000) % 10, (nid // 100_000) % 10, (nid // 10) % 10, nid % 10
    return nid // 10_000, (nid // 1000) % 10, (nid // 100) % 10, (nid // 10) % 10, nid % 10


def match_map_notes(rec: "Recording", difficulty: "Difficulty", max_dt_s: float = 0.05) -> np.ndarray:
    """Index of the map note each note event belongs to, ``-1`` for bombs and unmatched events.

    The join of docs/replay-formats.md section 4.1: the difficulty is mirrored first for a left-handed replay;
    an event matches the not yet taken map note with the same id whose time is nearest its
    ``spawn_time`` (within ``max_dt_s``). Ids that match nothing are retried by position, colour
    and direction only (old mods record scoring type 0; codes >= 10 overflow the short form), in
    both id forms. On real replays every colour note appears exactly once.
    """
    if rec.left_handed:
        from robosaber.game.mirror import mirror_difficulty

        difficulty = mirror_difficulty(difficulty)
    notes = difficulty.notes
    times = np.asarray(notes.time_s, np.float64)
    by_id: dict[int, list[int]] = {}
    by_pos: dict[tuple[int, int, int, int], list[int]] = {}
    for j, nid in enumerate(np.asarray(notes.note_id).tolist()):
        by_id.setdefault(int(nid), []).append(j)
        key = (int(notes.lane[j]), int(notes.layer[j]), int(notes.colour[j]), int(notes.direction[j]))
        by_pos.setdefault(key, []).append(j)
    taken = np.zeros(len(notes), bool)
    out = np.full(len(rec.notes), -1, np.int64)

    def nearest(cands: list[int], t: float) -> int:
        free = [j for j in cands if not taken[j]]
        if not free:
            return -1
        j = min(free, key=lambda k: abs(times[k] - t))
        return j if abs(times[j] - t) <= max_dt_s else -1

    ev = rec.notes
    for i in range(len(ev)):
        etype = int(ev.event_type[i])
        if etype == 3:
            continue
        nid, t = int(ev.note_id[i]), float(ev.spawn_time[i])
        j = nearest(by_id.get(nid, []), t)
        if j < 0:
            for form in (nid >= 100_000, nid < 100_000):
                _, lane, layer, colour, direction = decode_note_id(nid, etype, form)
                j = nearest(by_pos.get((lane, layer, colour, direction), []), t)
                if j >= 0:
                    break
        if j >= 0:
            taken[j] = True
            out[i] = j
    return out
