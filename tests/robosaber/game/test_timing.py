"""Beat -> seconds conversion (docs/map-formats.md section 7)."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.game.timing import BeatTimer


def test_constant_bpm():
    t = BeatTimer.constant(120.0)
    np.testing.assert_allclose(t.seconds([0, 1, 4, -2]), [0.0, 0.5, 2.0, -1.0])
    assert t.is_constant


def test_events_from_info_bpm_then_change():
    # Info 120 until beat 8 (4 s), then 240 (0.25 s per beat).
    t = BeatTimer.from_bpm_events(120.0, [(8.0, 240.0)])
    np.testing.assert_allclose(t.seconds([0, 4, 8, 10]), [0.0, 2.0, 4.0, 4.5])
    assert t.bpm_at(8.0) == pytest.approx(240.0)  # right-sided: the boundary belongs to the new segment
    assert t.bpm_at(7.999) == pytest.approx(120.0)


def test_event_at_beat_zero_overrides_info_bpm():
    # benzhenwen/Cascade: Info 130, first event {b: 0, m: 128}.
    t = BeatTimer.from_bpm_events(130.0, [(0.0, 128.0)])
    assert t.second(128.0) == pytest.approx(60.0)
    # An object exactly at beat 0 must not wrap to the last segment (Robo-Saber's left search bug).
    t2 = BeatTimer.from_bpm_events(130.0, [(0.0, 128.0), (64.0, 64.0)])
    assert t2.second(0.0) == 0.0
    assert t2.bpm_at(0.0) == pytest.approx(128.0)


def test_unsorted_events_and_nonpositive_bpm():
    t = BeatTimer.from_bpm_events(100.0, [(20.0, 50.0), (10.0, 0.0)])
    # 0 BPM -> Info BPM: beats 0-20 at 100 BPM (12 s), then 50 BPM.
    assert t.second(20.0) == pytest.approx(12.0)
    assert t.second(21.0) == pytest.approx(13.2)


def test_duplicate_beats_last_event_wins():
    t = BeatTimer.from_bpm_events(100.0, [(4.0, 200.0), (4.0, 50.0)])
    assert t.bpm_at(5.0) == pytest.approx(50.0)


def test_durations_convert_both_ends():
    t = BeatTimer.from_bpm_events(120.0, [(8.0, 240.0)])
    # A wall from beat 6 lasting 4 beats: 2 beats at 120 (1 s) + 2 beats at 240 (0.5 s).
    assert t.durations([6.0], [4.0])[0] == pytest.approx(1.5)
    # After the change the intercept must not leak into durations.
    assert t.durations([10.0], [2.0])[0] == pytest.approx(0.5)


def test_regions_and_extrapolation():
    # Undeceiver/BeatMap_Cicadidae: 740.32 beats over 8,162,030 samples at 44.1 kHz = 240 BPM.
    t = BeatTimer.from_regions(240.0, [(0, 8_162_030, 0.0, 740.32)], 44_100)
    assert float(t.bpm_at(100.0)) == pytest.approx(60 * 44_100 * 740.32 / 8_162_030)
    two = BeatTimer.from_regions(120.0, [(0, 88_200, 0.0, 4.0), (88_200, 132_300, 4.0, 8.0)], 44_100)
    np.testing.assert_allclose(two.seconds([0, 4, 6, 8, 10, -1]), [0, 2, 2.5, 3, 3.5, -0.5])


def test_regions_agree_with_events():
    ev = BeatTimer.from_bpm_events(120.0, [(4.0, 240.0)])
    reg = BeatTimer.from_regions(120.0, [(0, 88_200, 0.0, 4.0), (88_200, 176_400, 4.0, 12.0)], 44_100)
    b = np.linspace(0, 12, 49)
    np.testing.assert_allclose(ev.seconds(b), reg.seconds(b))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_info_bpm(bad):
    with pytest.raises(ValueError):
        BeatTimer.constant(bad)


def test_bad_regions():
    with pytest.raises(ValueError):
        BeatTimer.from_regions(120.0, [(0, 100, 4.0, 4.0)], 44_100)
