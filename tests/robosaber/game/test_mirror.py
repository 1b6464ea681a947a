"""Left-handed mirroring (docs/map-formats.md section 11)."""

from __future__ import annotations

import numpy as np

from robosaber.formats.maps.normalise import build_difficulty
from robosaber.formats.maps.raw import RawArc, RawBomb, RawChain, RawDifficulty, RawNote, RawWall
from robosaber.game.mirror import mirror_difficulty
from robosaber.game.objects import note_id
from robosaber.game.timing import BeatTimer


def _difficulty(characteristic="Standard"):
    raw = RawDifficulty(
        version="3.3.0",
        notes=[RawNote(1.0, 0, 0, 0, 2, 10.0), RawNote(2.0, 3, 1, 1, 6), RawNote(3.0, 1, 2, 0, 8), RawNote(4.0, 2, 2, 1, 0)],
        bombs=[RawBomb(1.5, 0, 2)],
        walls=[RawWall(5.0, 1.0, 0, 0, 2, 5), RawWall(6.0, 1.0, 3, 2, 1, 3)],
        arcs=[RawArc(0, 1.0, 0, 0, 2, 3.0, 1, 2, 8, 1)],
        chains=[RawChain(1, 4.0, 2, 2, 0, 4.5, 3, 0, 3, 0.5)],
    )
    return build_difficulty(
        raw, BeatTimer.constant(120), source="t", characteristic=characteristic, difficulty="Expert", rank=7,
        filename="x.dat", njs=16, njs_offset=0,
    )


def test_mirror_rules():
    d = _difficulty()
    m = mirror_difficulty(d)
    notes = d.notes.kind == 0
    np.testing.assert_array_equal(m.notes.lane, 3 - d.notes.lane)
    np.testing.assert_array_equal(m.notes.colour, 1 - d.notes.colour)
    assert m.notes.direction[notes].tolist() == [3, 7, 8, 0]
    np.testing.assert_array_equal(m.notes.angle, -d.notes.angle)
    np.testing.assert_array_equal(m.notes.time_s, d.notes.time_s)
    np.testing.assert_array_equal(m.notes.scoring_type, d.notes.scoring_type)
    assert m.bombs.lane.tolist() == [3]
    # Walls: 4 - x - w keeps wide walls in the grid.
    assert m.walls.lane.tolist() == [2, 0]
    assert m.walls.width.tolist() == [2, 1]
    a = m.arcs[0]
    assert (a.colour, a.head_lane, a.head_direction, a.tail_lane, a.mid_anchor) == (1, 3, 3, 2, 2)
    c = m.chains[0]
    assert (c.colour, c.head_lane, c.tail_lane, c.head_direction) == (0, 1, 0, 0)
    ids = [note_id(int(s), int(x), int(y), int(cc), int(dd)) for s, x, y, cc, dd in zip(m.notes.scoring_type, m.notes.lane, m.notes.layer, m.notes.colour, m.notes.direction)]
    assert m.notes.note_id.tolist() == ids


def test_mirror_twice_is_identity_and_original_untouched():
    d = _difficulty()
    before = d.notes.lane.copy()
    mm = mirror_difficulty(mirror_difficulty(d))
    np.testing.assert_array_equal(d.notes.lane, before)
    for f in ("lane", "colour", "direction", "angle", "note_id"):
        np.testing.assert_array_equal(getattr(mm.notes, f), getattr(d.notes, f))
    np.testing.assert_array_equal(mm.walls.lane, d.walls.lane)
    assert mm.arcs == d.arcs and mm.chains == d.chains


def test_characteristic_kept_and_flagged():
    m = mirror_difficulty(_difficulty("OneSaber"))
    assert m.characteristic == "OneSaber" and not m.is_standard
    assert mirror_difficulty(_difficulty()).is_standard
