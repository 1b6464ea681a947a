"""TorchSaber against real recorded replays (MetaGuard/SimSaber fixtures)."""

from __future__ import annotations

import json

import pytest

from robosaber.formats.maps import read_map
from robosaber.formats.recording import read_recording
from robosaber.torchsaber import TorchSaberConfig
from robosaber.torchsaber.config import rule_set
from robosaber.torchsaber.validate import compare_with_recording, player_height


def _load(real_data, name):
    folder = real_data / "metaguard-simsaber" / name
    rec = read_recording(folder / "replay.bsor")
    return rec, read_map(folder / "map").difficulty(rec.difficulty, rec.mode)


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_small_replay_all_notes_agree(real_data, rules):
    rec, diff = _load(real_data, "naughty-little-demon")
    cfg = rule_set(rules)
    r = compare_with_recording(rec, diff, cfg)
    json.dumps(r)  # the CLI prints it as JSON
    for key in ("rules", "ts_score", "simulated_score", "stored_score", "recomputed_score", "note_agreement", "notes"):
        assert key in r
    assert r["rules"] == rules
    assert r["stored_score"] == r["recomputed_score"] == 11766
    assert r["n_notes"] == 21 and r["note_agreement"] == 1.0
    assert {"note_id", "time_s", "recorded", "simulated", "cut_time_error_s"} <= set(r["notes"][0])
    assert r["cut_time_error_s"]["median"] < 0.01
    if rules == "game":
        assert r["cut_time_error_s"]["median"] < 1e-3  # raw frames: the recorded cut frame itself
        assert abs(r["simulated_score"] - r["stored_score"]) / r["stored_score"] < 0.05
        assert r["points_exact"]["post"] > 0.9
        assert r["rating_corr_pre"] > 0.9
    else:
        assert r["simulated_score"] is None and 0.9 < r["ts_score"] <= 1.0


def test_real_mistakes_are_caught(real_data):
    rec, diff = _load(real_data, "king-for-a-day")
    assert player_height(rec) == pytest.approx(rec.height)
    r = compare_with_recording(rec, diff, TorchSaberConfig.game())
    assert r["mistakes"] == 13
    assert r["note_agreement"] >= 0.99
    assert r["confusion"]["bad"]["bad"] >= 3  # the 4 real bad cuts
    assert r["mistakes_caught"] >= 12
    assert r["good_flagged"] <= 1  # of 1317 real good cuts
    assert r["points_exact"]["all"] > 0.965
    assert abs(r["simulated_score"] - r["stored_score"]) / r["stored_score"] < 0.02


REPLAYS = ("as-it-was", "bang", "king-for-a-day", "naughty-little-demon")


def test_game_rules_meet_validation_numbers(real_data):
    """Totals over the four MetaGuard/SimSaber replays (1998 recorded notes, 13 real mistakes, 1985
    real good cuts), as ``benchmarks/torchsaber_validation.py`` prints them: a regression in the
    ``game`` rule set's geometry, cut rules or swing ratings fails here."""
    cfg = TorchSaberConfig.game()
    notes = agree = mistakes = caught = good = flagged = exact = pre = post = acc = 0
    for name in REPLAYS:
        rec, diff = _load(real_data, name)
        r = compare_with_recording(rec, diff, cfg)
        g = r["good_recorded"]
        notes += r["n_notes"]
        agree += round(r["note_agreement"] * r["n_notes"])
        mistakes += r["mistakes"]
        caught += r["mistakes_caught"]
        good += g
        flagged += r["good_flagged"]
        exact += round(r["points_exact"]["all"] * g)
        pre += round(r["points_exact"]["pre"] * g)
        post += round(r["points_exact"]["post"] * g)
        acc += round(r["points_exact"]["acc"] * g)
        assert r["cut_time_error_s"]["median"] < 1e-3
    assert (notes, mistakes, good) == (1998, 13, 1985)
    assert agree / notes >= 0.998  # target 0.99
    assert caught >= 12  # of 13 (target 85 %)
    assert flagged <= 1  # target <= 0.5 % of 1985
    assert exact / good >= 0.975  # pre + post + accuracy points all exact; target 0.90
    assert pre / good >= 0.998 and post / good >= 0.999 and acc / good >= 0.98


def test_smoothed_blade_speed_is_the_recorded_saber_speed(real_data):
    """The game's speed gate reads the smoothed blade speed BSOR stores as ``saberSpeed``."""
    import numpy as np
    import torch

    from robosaber.game.recording import EVENT_GOOD
    from robosaber.torchsaber import kernels as K
    from robosaber.torchsaber import reference as R
    from robosaber.torchsaber.swing import blade_frames
    from robosaber.torchsaber.validate import raw_frames

    rec, _ = _load(real_data, "bang")
    t, pos, quat = raw_frames(rec)
    hilt, u = blade_frames(torch.from_numpy(pos)[None], torch.from_numpy(quat)[None])
    times = torch.from_numpy(t - t[0]).float()[None]
    speed = K.launch_smoothed_speed(hilt + u, times, 24.0, 2.0, 100.0)[0].numpy()
    ev = rec.notes
    good = np.flatnonzero(ev.event_type == EVENT_GOOD)
    k = np.clip(np.searchsorted(t, ev.event_time[good] - 1e-5), 0, len(t) - 1)
    err = np.abs(speed[k, ev.saber_type[good].astype(int)] - ev.saber_speed[good])
    assert np.median(err) < 0.02 and np.percentile(err, 90) < 0.2
    ref = R.smoothed_speed((hilt + u)[:, :600], times[:, :600], 24.0, 2.0, 100.0)[0].numpy()
    np.testing.assert_allclose(ref, speed[:600], rtol=1e-4, atol=1e-4)


# Issue 15's bars, per replay: every cut component exact on >= 95 % of good cuts, note agreement
# >= 99.7 %, >= 95 % of recorded mistakes caught, the stored score reproduced exactly from the events,
# and the simulated score within 0.05 %.


@pytest.mark.parametrize("name", REPLAYS)
def test_each_real_replay_meets_the_issue_bars(real_data, name):
    rec, diff = _load(real_data, name)
    r = compare_with_recording(rec, diff, TorchSaberConfig.game())
    assert r["recomputed_score"] == r["stored_score"]
    pe = r["points_exact"]
    assert min(pe["pre"], pe["post"], pe["acc"]) >= 0.95, pe
    assert r["note_agreement"] >= 0.997
    assert r["mistakes_caught"] >= 0.95 * r["mistakes"]
    dev = abs(r["simulated_score"] - r["stored_score"]) / r["stored_score"]
    assert dev <= 0.0005, dev


def test_automatic_height_events_move_objects_by_their_jump_offset():
    """BSOR height events (automatic height): objects spawned after a change sit at the new offset."""
    import numpy as np

    from robosaber.game.recording import Heights
    from robosaber.players.maps import difficulty_from_rows
    from robosaber.torchsaber import kernels as K
    from robosaber.torchsaber.heights import height_at, with_height_events
    from robosaber.torchsaber.objects import prepare_objects

    heights = Heights(np.array([1.6, 2.0], np.float32), np.array([0.0, 10.0], np.float32))
    assert height_at(heights, np.array([-1.0, 5.0, 10.0, 30.0]), 1.8).tolist() == pytest.approx([1.6, 1.6, 2.0, 2.0])
    d = difficulty_from_rows([(5.0, 1, 1, 0, 1), (20.0, 1, 1, 0, 1)], walls=[(20.0, 1.0, 0, 0, 1, 5)])
    cfg = TorchSaberConfig.game(player_height=1.8, jump_distance=16.0)
    base = prepare_objects(d, cfg)
    moved = with_height_events(base, heights, cfg)
    dz = (moved.note_f[:, K.F_Z] - base.note_f[:, K.F_Z]).numpy()
    # jumpOffsetY: 1.6 m -> -0.1, 2.0 m -> +0.1 (1.8 m -> 0)
    np.testing.assert_allclose(dz, [-0.1, 0.1], atol=1e-6)
    assert float(moved.wall_f[0, K.W_ZMIN] - base.wall_f[0, K.W_ZMIN]) == pytest.approx(0.1, abs=1e-6)
    # still topping out at the hit height at the note's time: gravity follows the higher hit height
    assert float(moved.note_f[1, K.F_G]) > float(base.note_f[1, K.F_G])
    # a fixed height setting leaves the objects as placed
    assert with_height_events(base, Heights.empty(), cfg) is base


def test_beatleader_half_speedup_modifiers_slow_notes_per_song_second(real_data):
    """BSF (song x1.5, notes x1.25 in real time): 1.25 / 1.5 of the NJS per song second, events included."""
    from dataclasses import replace as dc_replace

    import numpy as np

    from robosaber.game.modifiers import njs_multiplier
    from robosaber.torchsaber import kernels as K
    from robosaber.torchsaber.objects import prepare_objects
    from robosaber.torchsaber.validate import config_for

    assert njs_multiplier(["BSF"]) == pytest.approx(1.25 / 1.5) and njs_multiplier(["BFS", "NF"]) == pytest.approx(1.1 / 1.2)
    assert njs_multiplier(["FS"]) == 1.0 and njs_multiplier(["BSF"], practice_speed=1.5) == 1.0
    rec, diff = _load(real_data, "naughty-little-demon")
    plain = config_for(rec, TorchSaberConfig.game())
    fast = config_for(dc_replace(rec, modifiers=["BSF"]), TorchSaberConfig.game())
    assert plain.njs_multiplier == 1.0 and fast.njs_multiplier == pytest.approx(1.25 / 1.5)
    a = prepare_objects(diff, plain).note_f[:, K.F_NJS].numpy()
    b = prepare_objects(diff, fast).note_f[:, K.F_NJS].numpy()
    np.testing.assert_allclose(b, a * 1.25 / 1.5, rtol=1e-6)
