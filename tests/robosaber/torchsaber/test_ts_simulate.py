"""Scripted swings through single notes: good, bad (colour, direction), miss, bombs, walls, scores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robosaber.game.scoring import total_score
from robosaber.torchsaber import TorchSaberConfig, prepare_objects, simulate
from robosaber.torchsaber import score as S
from robosaber.torchsaber.config import rule_set
from robosaber.torchsaber.geometry import layer_z

T_NOTE = 2.0


def _cfg(rules):
    return rule_set(rules)


def _one_note(helpers, cfg, colour=1, direction=1, lane=1, layer=1):
    return helpers.make_difficulty([T_NOTE], [lane], [layer], [colour], [direction])


def _hilt(cfg, lane=1, layer=1):
    z = float(layer_z(np.array([layer]), cfg)[0])
    y = 0.6 * (1.5 - lane)
    return (0.3, y, z)


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_good_down_swing(helpers, rules):
    cfg = _cfg(rules)
    objs = prepare_objects(_one_note(helpers, cfg), cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg))
    r = simulate(pos, quat, t0, objs, cfg)
    assert r.outcome[0, 0] == S.GOOD
    assert r.saber[0, 0] == 1 and bool(r.direction_ok[0, 0])
    assert abs(float(r.hit_time[0, 0]) - T_NOTE) < 0.1
    if rules == "torchsaber":
        # 400 deg/s: the blade passes -100 deg well inside the 24 pre frames, +60 deg after the cut
        assert float(r.pre_rating[0, 0]) == pytest.approx(1.0)
        assert float(r.swing[0, 0]) > 0.7
        assert float(r.r_ts[0]) == pytest.approx(float(r.swing[0, 0]))
    else:
        assert float(r.pre_rating[0, 0]) > 0.9  # ~6.7 deg per frame over 24 frames = 160 deg
        assert int(r.pre_points[0, 0]) == 70 and int(r.post_points[0, 0]) == 30
        assert int(r.cut_score[0, 0]) == int(r.pre_points[0, 0] + r.post_points[0, 0] + r.acc_points[0, 0])
        assert int(r.score[0]) == int(r.cut_score[0, 0])
        assert float(r.energy[0]) == pytest.approx(0.51)


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_wrong_direction_is_bad(helpers, rules):
    cfg = _cfg(rules)
    objs = prepare_objects(_one_note(helpers, cfg), cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg), sign=-1.0)
    r = simulate(pos, quat, t0, objs, cfg)
    assert r.outcome[0, 0] == S.BAD
    assert not bool(r.direction_ok[0, 0])
    assert float(r.swing[0, 0]) == 0.0


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_wrong_colour_is_bad(helpers, rules):
    cfg = _cfg(rules)
    objs = prepare_objects(_one_note(helpers, cfg, colour=0), cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg))
    r = simulate(pos, quat, t0, objs, cfg)
    assert r.outcome[0, 0] == S.BAD and r.saber[0, 0] == 1


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_dot_any_direction(helpers, rules):
    cfg = _cfg(rules)
    objs = prepare_objects(_one_note(helpers, cfg, direction=8), cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg), sign=-1.0)
    assert simulate(pos, quat, t0, objs, cfg).outcome[0, 0] == S.GOOD


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_miss_and_pending(helpers, rules):
    cfg = _cfg(rules)
    objs = prepare_objects(_one_note(helpers, cfg, lane=3), cfg)  # far right lane, saber swings in lane 0
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg, lane=0))
    r = simulate(pos, quat, t0, objs, cfg)
    assert r.outcome[0, 0] == S.MISS and int(r.n_miss[0]) == 1 and float(r.r_ts[0]) == 0.0
    early = simulate(pos[:, :50], quat[:, :50], t0, objs, cfg)  # ends before the note arrives
    assert early.outcome[0, 0] == S.PENDING


def test_game_slow_swing_fails_speed_gate(helpers):
    cfg = TorchSaberConfig.game()
    objs = prepare_objects(_one_note(helpers, cfg), cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg), rate_deg=60.0)  # tip ~1 m/s
    r = simulate(pos, quat, t0, objs, cfg)
    assert r.outcome[0, 0] == S.BAD and not bool(r.speed_ok[0, 0])
    ts = TorchSaberConfig.torchsaber()
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(ts), rate_deg=60.0)
    assert simulate(pos, quat, t0, prepare_objects(_one_note(helpers, ts), ts), ts).outcome[0, 0] == S.GOOD


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_bomb_hit(helpers, rules):
    cfg = _cfg(rules)
    diff = helpers.make_difficulty([], [], [], [], [], bomb_times=[T_NOTE], bomb_lanes=[1], bomb_layers=[1])
    objs = prepare_objects(diff, cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg))
    r = simulate(pos, quat, t0, objs, cfg)
    assert bool(r.bomb_hit[0, 0]) and float(r.r_bomb[0]) > 0
    assert float(r.reward[0]) < cfg.reward_constant + cfg.lambda_obstacle * cfg.obstacle_default
    pos2, quat2, _ = helpers.swing_motion(T_NOTE, saber=1, hilt=_hilt(cfg, lane=3))
    assert not bool(simulate(pos2, quat2, t0, objs, cfg).bomb_hit[0, 0])


def test_wall_head_inside_and_distance(helpers):
    cfg = TorchSaberConfig.torchsaber()
    # full-height wall over lanes 1-2 from t = 2 s for 1 s: the head (y = 0, z = 1.5) is inside it
    diff = helpers.make_difficulty([], [], [], [], [], wall_times=[T_NOTE], wall_durations=[1.0], wall_lanes=[1], wall_layers=[0], wall_widths=[2], wall_heights=[5])
    objs = prepare_objects(diff, cfg)
    pos, quat, t0 = helpers.swing_motion(T_NOTE, saber=1, hilt=(0.3, 0.3, 1.2), n_frames=180)
    r = simulate(pos, quat, t0, objs, cfg)
    assert bool(r.wall_head_inside[0, 0])
    moved = pos.clone()
    moved[:, :, 0, 1] = 1.5  # head far to the left: never inside, distance = |1.5 - 0| lateral
    r2 = simulate(moved, quat, t0, objs, cfg)
    assert not bool(r2.wall_head_inside[0, 0])
    assert float(r2.r_obstacle[0]) == pytest.approx(1.5, abs=1e-5)
    assert float(r.r_obstacle[0]) < float(r2.r_obstacle[0])
    empty = simulate(pos, quat, t0, prepare_objects(helpers.make_difficulty([], [], [], [], []), cfg), cfg)
    assert float(empty.r_obstacle[0]) == cfg.obstacle_default


def test_game_multiplier_matches_shared_rule(helpers):
    """Several notes cut in a row: the score equals robosaber.game.scoring.total_score."""
    cfg = TorchSaberConfig.game()
    times = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    diff = helpers.make_difficulty(times, [1] * 7, [1] * 7, [1] * 7, [1] * 7)
    objs = prepare_objects(diff, cfg)
    parts_p, parts_q = [], []
    for t in times:
        p, q, _ = helpers.swing_motion(t, saber=1, hilt=_hilt(cfg), n_frames=60, t0=t - 0.5)
        parts_p.append(p)
        parts_q.append(q)
    pos, quat = torch.cat(parts_p, 1), torch.cat(parts_q, 1)
    r = simulate(pos, quat, 0.5, objs, cfg)
    assert (r.outcome[0] == S.GOOD).all()
    expect = total_score((True, int(c)) for c in r.cut_score[0])
    assert int(r.score[0]) == expect
    assert r.max_score == total_score((True, 115) for _ in times)
    assert int(r.max_combo[0]) == 7


def test_input_validation(helpers):
    cfg = TorchSaberConfig.torchsaber()
    objs = prepare_objects(_one_note(helpers, cfg), cfg)
    with pytest.raises(ValueError):
        simulate(torch.zeros(2, 10, 3), torch.zeros(2, 10, 3, 4), 0.0, objs, cfg)
    with pytest.raises(ValueError):
        simulate(torch.zeros(1, 1, 3, 3), torch.zeros(1, 1, 3, 4), 0.0, objs, cfg)
    with pytest.raises(ValueError):
        TorchSaberConfig(rules="arcade")


def test_game_misses_drain_energy_to_a_fail(helpers):
    cfg = TorchSaberConfig.game()
    times = [1.0 + 0.2 * i for i in range(6)]  # 6 misses: 0.5 - 4 x 0.15 < 0
    diff = helpers.make_difficulty(times, [3] * 6, [0] * 6, [1] * 6, [1] * 6)
    pos, quat, t0 = helpers.swing_motion(5.0, saber=1, hilt=(0.3, 0.9, 1.0), n_frames=360, t0=0.5)
    r = simulate(pos, quat, t0, prepare_objects(diff, cfg), cfg)
    assert (r.outcome[0] == S.MISS).all()
    assert bool(r.failed[0]) and float(r.energy[0]) == 0.0
    assert float(r.fail_time[0]) == pytest.approx(times[3] + cfg.miss_delay_s)
    assert int(r.score[0]) == 0
    nofail = simulate(pos, quat, t0, prepare_objects(diff, cfg.with_(no_fail=True)), cfg.with_(no_fail=True))
    assert not bool(nofail.failed[0])
