"""Scripted player: determinism, crops, limits, speed and the geometry of cuts."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.players import geometry as geo
from robosaber.players.checks import blades, bomb_clearance, head_in_walls, note_hit_report
from robosaber.players.limits import HEAD_MAX_SPEED, accelerations, angular_speeds_dps, speeds
from robosaber.players.maps import alternating_map, difficulty_from_rows
from robosaber.players.player import plan_play, play
from robosaber.players.skill import Skill

EXACT = Skill.expert(timing_noise_s=0.0, aim_noise_m=0.0, timing_bias_s=0.0, fatigue_per_min=0.0)


def test_same_seed_is_bit_identical_and_seeds_differ():
    d = alternating_map(3.0, 12.0, seed=1)
    a = play(d, Skill.intermediate(), 7)
    b = play(d, Skill.intermediate(), 7)
    c = play(d, Skill.intermediate(), 8)
    assert a.pos.tobytes() == b.pos.tobytes() and a.quat.tobytes() == b.quat.tobytes()
    assert not np.array_equal(a.pos, c.pos)


def test_sub_range_is_an_exact_crop():
    d = alternating_map(3.0, 10.0, seed=2)
    full = play(d, Skill.expert(), 3, t_start=0.0)
    part = play(d, Skill.expert(), 3, t_start=4.0, t_end=6.0)
    k = int(round(4.0 * 60))
    assert part.t0 == 4.0 and len(part) == 121
    np.testing.assert_array_equal(part.pos, full.pos[k : k + 121])
    np.testing.assert_array_equal(part.quat, full.quat[k : k + 121])


def test_bad_ranges_and_skills_raise_input_error():
    d = alternating_map(2.0, 4.0, seed=0)
    with pytest.raises(InputError):
        play(d, Skill.expert(), 0, t_start=5.0, t_end=4.0)
    with pytest.raises(InputError):
        Skill(max_hand_speed=-1.0)
    with pytest.raises(InputError):
        Skill(handedness="both")  # type: ignore[arg-type]


@pytest.mark.parametrize("preset", ["expert", "intermediate", "novice"])
def test_speed_and_acceleration_limits_hold(preset):
    skill = getattr(Skill, preset)()
    d = alternating_map(6.0, 15.0, seed=3)
    m = play(d, skill, 11)
    hands = m.pos[:, 1:3].astype(np.float64)
    # float32 storage rounds positions to ~1e-7 m: allow that much per frame.
    tol_v = 2e-7 * m.fps * 4
    assert speeds(hands, m.fps).max() <= skill.max_hand_speed + tol_v
    assert accelerations(hands, m.fps).max() <= skill.max_hand_accel * 1.001 + tol_v * m.fps
    assert speeds(m.pos[:, 0].astype(np.float64), m.fps).max() <= HEAD_MAX_SPEED + tol_v
    _, u = blades(m)
    assert angular_speeds_dps(u, m.fps).max() <= skill.max_swing_rate_dps * 1.001


def test_blade_passes_through_each_note_in_its_direction():
    d = alternating_map(2.0, 12.0, seed=4)
    perf = plan_play(d, EXACT, 0)
    rep = note_hit_report(perf.motion, d, EXACT.height_m)
    assert np.all(rep["distance"] < 0.05), rep["distance"]
    arrows = d.notes.direction != 8
    assert np.all(rep["align"][arrows] > 0.7)
    # Full wind-up and follow-through at 1 note per second per hand.
    assert np.all(rep["pre_deg"][arrows] <= -100.0)
    assert np.all(rep["post_deg"][arrows] >= 60.0)


def test_quaternions_are_unit_and_positions_plausible():
    d = alternating_map(4.0, 8.0, seed=5)
    m = play(d, Skill.novice(), 1)
    np.testing.assert_allclose(np.linalg.norm(m.quat, axis=-1), 1.0, atol=1e-5)
    assert np.all(np.isfinite(m.pos))
    head = m.pos[:, 0]
    assert np.all(np.abs(head[:, 0]) < 0.2) and np.all(head[:, 2] > 1.0)
    # each hand stays on the front half and within arm's reach of the head
    reach = np.linalg.norm(m.pos[:, 1:3] - head[:, None, :], axis=-1)
    assert reach.max() < 1.2


def test_dots_follow_the_flow_and_first_dots_cut_down():
    rows = [(2.0, 2, 0, 1, 0), (2.5, 2, 1, 1, 8), (4.5, 1, 1, 0, 8)]  # up arrow, then a dot; a lone dot
    d = difficulty_from_rows(rows)
    perf = plan_play(d, EXACT, 0)
    right, left = perf.hands[1], perf.hands[0]
    assert right.g_dir[1][2] < -0.99  # after an up cut the dot is cut down
    assert left.g_dir[0][2] < -0.99  # a middle-layer dot with no flow is cut down
    hilt, u = blades(perf.motion)
    k = int(round((2.5 - perf.motion.t0) * 60))
    tip_v = (hilt[k + 1, 1] + u[k + 1, 1]) - (hilt[k - 1, 1] + u[k - 1, 1])
    assert tip_v[2] < 0


def test_chain_is_one_sweeping_cut():
    rows = [(2.0, 1, 2, 1, 1)] + [(2.0 + 0.03 * i, 1, 2 - i * 0.5, 1, 1, 1) for i in range(1, 5)]
    rows = [(t, ln, int(round(ly)), c, dd, *rest) for (t, ln, ly, c, dd, *rest) in rows]
    d = difficulty_from_rows(rows)
    perf = plan_play(d, EXACT, 0)
    assert perf.hands[1].n_swings == 1
    rep = note_hit_report(perf.motion, d, EXACT.height_m)
    assert np.all(rep["distance"] < 0.12)


def test_off_hand_rests_low_and_dominant_hand_stays_ready():
    rows = [(2.0 + 1.0 * i, 2, 1, 1, i % 2) for i in range(8)]  # right hand only
    d = difficulty_from_rows(rows)
    m = play(d, Skill.expert(), 0)
    head_z = m.pos[:, 0, 2]
    assert np.all(m.pos[:, 1, 2] < head_z - 0.6)  # left (off) hand low the whole time
    assert np.all(m.pos[:, 1, 1] > 0.1)  # on its own side
    lefty = play(d, Skill.expert(handedness="left"), 0)
    assert np.all(lefty.pos[:, 1, 2] < lefty.pos[:, 0, 2] - 0.6)  # an idle hand rests even when dominant


def test_head_leans_and_ducks_out_of_walls():
    walls = [
        (3.0, 2.0, 1, 0, 1, 5),  # full-height wall over lane 1 (just left of centre)
        (7.0, 1.5, 0, 2, 4, 3),  # crouch wall over the whole width
        (10.0, 1.0, 2, 0, 2, 5),  # full height over lanes 2-3 (right half)
    ]
    rows = [(2.0, 0, 0, 0, 1), (2.0, 3, 0, 1, 1), (12.0, 0, 0, 0, 1), (12.0, 3, 0, 1, 1)]
    d = difficulty_from_rows(rows, walls=walls)
    skill = Skill.expert()
    perf = plan_play(d, skill, 0)
    assert np.all(head_in_walls(perf.motion, d, skill.height_m) == 0)
    head = perf.motion.pos[:, 0]
    t = perf.motion.times
    assert head[(t > 7.3) & (t < 8.4), 2].max() < geo.wall_boxes(d, skill.height_m)[1, 2]
    assert head[(t > 3.3) & (t < 5.0), 1].min() < -0.05 or head[(t > 3.3) & (t < 5.0), 1].max() > 0.35


def test_sabers_keep_clear_of_bombs_and_still_cut():
    rows = []
    bombs = []
    for i in range(10):
        t = 2.0 + 0.6 * i
        rows.append((t, 1, 1 if i % 2 == 0 else 0, 0, 1 if i % 2 == 0 else 0))
        rows.append((t, 2, 1 if i % 2 == 0 else 0, 1, 1 if i % 2 == 0 else 0))
        bombs.append((t + 0.3, 0, 2))
        bombs.append((t + 0.3, 3, 2))
    d = difficulty_from_rows(rows, bombs=bombs)
    perf = plan_play(d, EXACT, 0)
    clear = bomb_clearance(perf.motion, d, EXACT.height_m, njs=perf.njs)
    assert np.all(clear > 0.25), clear
    rep = note_hit_report(perf.motion, d, EXACT.height_m)
    assert np.all(rep["distance"] < 0.1)


def test_three_minute_song_plans_in_well_under_a_few_seconds():
    d = alternating_map(5.0, 180.0, seed=9)
    play(d, Skill.expert(), 0, t_end=5.0)  # warm caches
    t = time.process_time()  # CPU time of this process: the per-core cost, not the shared machine's load
    m = play(d, Skill.expert(), 1)
    elapsed = time.process_time() - t
    assert len(m) > 180 * 60
    assert elapsed < 3.0, elapsed


def test_empty_and_one_handed_maps():
    empty = difficulty_from_rows([])
    m = play(empty, Skill.expert(), 0)
    assert len(m) > 0 and np.all(np.isfinite(m.pos))
    one = difficulty_from_rows([(1.0, 2, 1, 1, 1), (1.6, 2, 0, 1, 0)], characteristic="OneSaber")
    assert np.all(np.isfinite(play(one, Skill.novice(), 0).pos))


@pytest.mark.parametrize("seed", range(6))
def test_odd_maps_give_finite_limited_motion(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    t = np.sort(np.round(rng.uniform(0.0, 12.0, n) * 8) / 8)  # many exact ties
    rows = [(float(t[i]), int(rng.integers(-2, 7)), int(rng.integers(-1, 5)), int(rng.integers(0, 2)), int(rng.integers(0, 10))) for i in range(n)]
    bombs = [(float(x), int(rng.integers(0, 4)), int(rng.integers(0, 3))) for x in rng.uniform(0, 12, 8)]
    walls = [(float(x), float(rng.uniform(-0.5, 3.0)), int(rng.integers(-1, 5)), int(rng.integers(0, 3)), int(rng.integers(-2, 5)), int(rng.integers(1, 6))) for x in rng.uniform(0, 12, 4)]
    d = difficulty_from_rows(rows, bombs=bombs, walls=walls, njs=float(rng.choice([0.0, 8.0, 22.0])))
    skill = Skill.novice() if seed % 2 else Skill.expert()
    m = play(d, skill, seed)
    assert np.all(np.isfinite(m.pos)) and np.all(np.isfinite(m.quat))
    assert speeds(m.pos[:, 1:3].astype(np.float64), m.fps).max() <= skill.max_hand_speed + 1e-4


@pytest.mark.parametrize("fps", [30.0, 90.0])
def test_other_frame_rates(fps):
    d = alternating_map(3.0, 6.0, seed=7)
    m = play(d, EXACT, 0, fps=fps)
    assert m.fps == fps and abs(m.duration_s - play(d, EXACT, 0).duration_s) < 0.05
    assert speeds(m.pos[:, 1:3].astype(np.float64), fps).max() <= EXACT.max_hand_speed + 1e-4
    rep = note_hit_report(m, d, EXACT.height_m)
    assert np.all(rep["distance"] < 0.1)


def test_grips_stay_within_an_arms_reach_of_the_shoulders(monkeypatch):
    """Crossed fast swings at the far lanes (the right hand's notes top left, the left hand's bottom
    right) keep each grip within MAX_REACH_FRAC of the head height from its shoulder (the planner's
    neutral shoulder moved by the torso's lean); without the clamp the expert's grips go beyond."""
    import robosaber.players.player as player
    from robosaber.players.planner import pull_within, shoulder
    from robosaber.players.player import MAX_REACH_FRAC

    rows = [r for i in range(24) for r in ((2.0 + 0.5 * i, 0, 2, 1, 2), (2.25 + 0.5 * i, 3, 0, 0, 3))]
    d = difficulty_from_rows(rows)

    def farthest(perf) -> float:
        m = perf.motion
        head_h = geo.head_height(perf.height_m)
        t = m.t0 + np.arange(len(m)) / m.fps
        return max(float(np.linalg.norm(m.pos[:, k] - shoulder(k, head_h)[None, :] - perf.head.offset(t), axis=-1).max())
                   for k in (1, 2)) / head_h

    assert farthest(plan_play(d, Skill.expert(), 4)) <= MAX_REACH_FRAC + 0.01  # the limiter may lag a little
    monkeypatch.setattr(player, "MAX_REACH_FRAC", 10.0)
    assert farthest(plan_play(d, Skill.expert(), 4)) > MAX_REACH_FRAC + 0.02
    # the clamp itself: radial, only beyond the sphere
    sh = np.zeros((3, 3))
    hand = np.array([[0.3, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -0.6, 0.8]])
    out = pull_within(hand, sh, 0.5)
    np.testing.assert_allclose(out[0], hand[0])
    np.testing.assert_allclose(out[1], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(out[2], [0.0, -0.3, 0.4])
