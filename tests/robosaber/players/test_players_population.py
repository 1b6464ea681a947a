"""Synthetic users and map choice."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.players.population import PASS_FACTOR, MapMeta, choice_weights, choose_maps, sample_users, skill_at
from robosaber.players.skill import Skill


def test_users_are_deterministic_unique_and_plausible():
    a = sample_users(300, seed=5)
    b = sample_users(300, seed=5)
    assert [u.skill for u in a] == [u.skill for u in b]
    assert len({u.user_id for u in a}) == 300
    assert sample_users(5, seed=6)[0].skill != a[0].skill
    h = np.array([u.height_m for u in a])
    assert h.min() >= 1.5 and h.max() <= 2.0 and 1.68 < h.mean() < 1.80
    left = np.mean([u.handedness == "left" for u in a])
    assert 0.04 < left < 0.18
    assert all(u.activity >= 1 for u in a)


def test_ability_drives_skill_and_comfort():
    users = sample_users(800, seed=1)
    ab = np.array([u.ability for u in users])
    aim = np.array([u.skill.aim_noise_m for u in users])
    speed = np.array([u.skill.max_hand_speed for u in users])
    comfort = np.array([u.comfort_nps for u in users])
    assert np.corrcoef(ab, np.log(aim))[0, 1] < -0.6
    assert np.corrcoef(ab, speed)[0, 1] > 0.6
    assert np.corrcoef(ab, np.log(comfort))[0, 1] > 0.8
    # traits vary beyond the latent ability
    assert np.corrcoef(np.log(aim), speed)[0, 1] > -0.95


def test_skill_at_reproduces_presets():
    assert skill_at({k: 1.0 for k in ["aim_noise_m"]}, 1.78, "right").aim_noise_m == pytest.approx(Skill.expert().aim_noise_m)
    nov = skill_at({k: 0.0 for k in ("aim_noise_m", "max_hand_speed")}, 1.7, "left")
    assert nov.aim_noise_m == pytest.approx(Skill.novice().aim_noise_m)
    assert nov.max_hand_speed == pytest.approx(Skill.novice().max_hand_speed)
    assert nov.handedness == "left"


def _catalogue(n: int = 200, seed: int = 0) -> list[MapMeta]:
    rng = np.random.default_rng(seed)
    nps = np.exp(rng.uniform(np.log(1.0), np.log(10.0), n))
    pop = np.floor(rng.pareto(1.1, n) * 50)
    return [MapMeta(f"m{i}", float(nps[i]), float(pop[i])) for i in range(n)]


def test_map_choice_follows_ability_and_popularity():
    maps = _catalogue()
    users = sample_users(600, seed=2)
    counts = np.zeros(len(maps))
    mean_nps, ability, above = [], [], 0
    for u in users:
        picked = choose_maps(u, maps, seed=3)
        ids = [m.map_id for m in picked]
        assert len(ids) == len(set(ids)) and len(ids) <= u.activity
        assert all(m.nps <= PASS_FACTOR * u.comfort_nps for m in picked)
        above += sum(m.nps > 1.3 * u.comfort_nps for m in picked)
        for m in picked:
            counts[int(m.map_id[1:])] += 1
        if picked:
            mean_nps.append(np.mean([m.nps for m in picked]))
            ability.append(u.ability)
    assert np.corrcoef(ability, np.log(mean_nps))[0, 1] > 0.45  # a wide spread around the comfort level (issue 16)
    # players also try maps well above their level (and score badly on them)
    assert above > 0.05 * counts.sum()
    pop = np.array([m.popularity for m in maps])
    assert np.corrcoef(np.log1p(pop), np.log1p(counts))[0, 1] > 0.3
    assert (counts == 0).sum() > 0 and counts.max() > 10 * max(np.median(counts), 1)
    # deterministic
    assert choose_maps(users[0], maps, seed=3) == choose_maps(users[0], maps, seed=3)


def test_map_choice_accepts_mappings_and_rejects_bad_rows():
    u = sample_users(1, seed=4)[0]
    rows = [{"map_id": "a", "nps": 2.0, "popularity": 3}, {"map_id": "b", "nps": 3.0}]
    assert choice_weights(u, rows).shape == (2,)
    assert choose_maps(u, [], seed=0) == []
    with pytest.raises(InputError):
        choose_maps(u, [{"map_id": "x", "nps": -1.0}], seed=0)
    with pytest.raises(InputError):
        choose_maps(u, [{"map_id": "x"}], seed=0)


def test_every_sampled_user_can_play():
    from robosaber.players.maps import alternating_map
    from robosaber.players.player import play

    d = alternating_map(3.0, 4.0, seed=0)
    for u in sample_users(25, seed=9):
        m = play(d, u.skill, 0)
        assert np.all(np.isfinite(m.pos)) and np.all(np.isfinite(m.quat))
