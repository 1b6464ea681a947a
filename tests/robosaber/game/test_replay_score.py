"""Score recomputation from note events reproduces the stored score exactly."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.formats.recording import read_recording
from robosaber.game.recording import EVENT_BOMB, EVENT_GOOD, EVENT_MISS
from robosaber.game.replay_score import (
    decode_note_id,
    match_map_notes,
    note_cut_scores,
    recompute_score,
    scoring_type_of,
)
from robosaber.synthetic.recording import make_synthetic_recording

REAL_SCORES = {
    "metaguard-xror/sample1.bsor": 1406415,
    "metaguard-xror/sample2.bsor": 2375176,
    "metaguard-xror/sample1.xror": 1406415,
    "metaguard-xror/sample2.xror": 2375176,
    "metaguard-simsaber/naughty-little-demon/replay.bsor": 11766,
    "metaguard-simsaber/as-it-was/replay.bsor": 209992,
    "metaguard-simsaber/king-for-a-day/replay.bsor": 1107043,
    "metaguard-simsaber/bang/replay.bsor": 352363,
}


@pytest.mark.parametrize("rel", sorted(REAL_SCORES))
def test_recomputed_equals_stored_on_real_replays(real_data, rel):
    rec = read_recording(real_data / rel)
    assert rec.stored_score == REAL_SCORES[rel]
    assert recompute_score(rec) == REAL_SCORES[rel]


def test_scoring_type_decoding():
    assert scoring_type_of(31016) == 3
    assert scoring_type_of(60233) == 6
    assert scoring_type_of(70233) == 7
    assert scoring_type_of(12_1200_013) == 12  # long form: 12*10^7 + lane 1, layer 2, colour 1, dir 3
    assert scoring_type_of(10_010_0013) == 10
    assert scoring_type_of(19999) == 1  # code 1 (Ignore): an old mod's bomb id
    assert scoring_type_of(-1) == 3  # unknown codes score as Normal
    assert scoring_type_of(1234) == 0  # code 0: not recorded (the table scores it as Normal)


def test_multiplier_rule_on_synthetic_events():
    rec = make_synthetic_recording(seed=0, n_notes=20)
    ev = rec.notes
    ev.event_type[:] = EVENT_GOOD
    ev.speed_ok[:] = ev.direction_ok[:] = ev.saber_type_ok[:] = True
    ev.was_cut_too_soon[:] = False
    ev.before_cut_rating[:] = 1.0
    ev.after_cut_rating[:] = 1.0
    ev.cut_distance_to_center[:] = 0.0
    rec.walls.time[:] = 1e9  # after every note
    assert (note_cut_scores(rec) == 115).all()
    # 20 perfect notes, then one wall hit at the end (no further notes): 115 * (8*20 - 63)
    assert recompute_score(rec) == 115 * (8 * 20 - 63)
    # a miss as the 2nd event: cut 1 at x1; miss (x1 stays 1); then 18 cuts: 1,2,2,2,2,4*8,8*5
    ev.event_type[1] = EVENT_MISS
    expected = 115 * (1 + (1 * 1 + 2 * 4 + 4 * 8 + 8 * 5))
    assert recompute_score(rec) == expected
    # a wall hit between events halves the multiplier like a miss
    rec.walls.time[:] = ev.event_time[19] - 1e-4
    assert recompute_score(rec) == expected - 115 * 8 + 115 * 4
    # a cut that is not allIsOK scores nothing but still counts as a positive event
    ev.was_cut_too_soon[0] = True
    assert note_cut_scores(rec)[0] == 0
    assert np.isclose(recompute_score(rec), expected - 115 * 8 + 115 * 4 - 115)


SIMSABER = ["naughty-little-demon", "as-it-was", "king-for-a-day", "bang"]


@pytest.mark.parametrize("name", SIMSABER)
def test_replay_joins_its_map(real_data, name):
    from robosaber.formats.maps.reader import read_map

    folder = real_data / "metaguard-simsaber" / name
    rec = read_recording(folder / "replay.bsor")
    bm = read_map(folder / "map")
    assert bm.hash == rec.map_hash
    diff = bm.difficulty(rec.difficulty, rec.mode)
    idx = match_map_notes(rec, diff)
    colour_events = rec.notes.event_type != EVENT_BOMB
    # every colour note appears exactly once as a good cut, bad cut or miss
    assert (idx[colour_events] >= 0).all() and (idx[~colour_events] == -1).all()
    assert sorted(idx[colour_events].tolist()) == list(range(len(diff.notes)))
    np.testing.assert_allclose(diff.notes.time_s[idx[colour_events]], rec.notes.spawn_time[colour_events], atol=1e-4)


def test_join_left_handed_and_old_mod_ids(real_data):
    from robosaber.formats.maps.reader import read_map
    from robosaber.game.mirror import mirror_difficulty

    folder = real_data / "metaguard-simsaber" / "as-it-was"
    rec = read_recording(folder / "replay.bsor")
    diff = read_map(folder / "map").difficulty(rec.difficulty, rec.mode)
    direct = match_map_notes(rec, diff)
    # the same play as seen by a left-handed player: ids of the mirrored map, leftHanded set
    mirrored = mirror_difficulty(diff)
    rec.notes.note_id[:] = mirrored.notes.note_id[direct]
    rec.left_handed = True
    np.testing.assert_array_equal(match_map_notes(rec, diff), direct)
    # an old mod (scoring type digit 0) still joins by position, colour and direction
    rec.left_handed = False
    rec.notes.note_id[:] = diff.notes.note_id[direct] % 10000
    np.testing.assert_array_equal(match_map_notes(rec, diff), direct)


def test_decode_note_id():
    assert decode_note_id(31016) == (3, 1, 0, 1, 6)
    assert decode_note_id(121200013) == (12, 1, 2, 1, 3)
    assert decode_note_id(100213, long_form=False) == (10, 0, 2, 1, 3)
    assert decode_note_id(19999, 3) == (2, 0, 0, -1, 9)
    assert decode_note_id(22999, 3) == (2, 3, 0, -1, 9)
    assert decode_note_id(21039, 3) == (2, 1, 0, -1, 9)
