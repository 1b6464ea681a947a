"""Score recomputation from note events reproduces the stored score exactly."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.formats.recording import EVENT_GOOD, EVENT_MISS, make_synthetic_recording, read_recording
from robosaber.game.replay_score import note_cut_scores, recompute_score, scoring_type_of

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
