"""Quality bar of the scripted players, scored by TorchSaber (both rule sets) on small maps."""

from __future__ import annotations

import tempfile

import pytest

from robosaber.players.player import play
from robosaber.players.skill import Skill

torchsaber = pytest.importorskip("robosaber.torchsaber.simulate")
mapgen = pytest.importorskip("robosaber.formats.mapgen")
maps_reader = pytest.importorskip("robosaber.formats.maps")
from robosaber.torchsaber.config import TorchSaberConfig  # noqa: E402

BACKEND = "warp"


def _demo(difficulty: str, nps: float | None, seed: int = 0, duration_s: float = 30.0):
    files = mapgen.generate_map(seed, difficulties=(difficulty,), duration_s=duration_s, nps=nps)
    with tempfile.TemporaryDirectory() as d:
        return maps_reader.read_map(mapgen.write_map_folder(files, d)).difficulties[0]


def _score(diff, skill: Skill, seed: int = 0) -> tuple[float, float, float]:
    """(r_TS under torchsaber rules, game good-cut rate, game score / max score)."""
    m = play(diff, skill, seed)
    ts = torchsaber.score_motion(m, diff, TorchSaberConfig.torchsaber(), backend=BACKEND).to_numpy()
    game = torchsaber.score_motion(m, diff, TorchSaberConfig.game(player_height=skill.height_m), backend=BACKEND).to_numpy()
    good = float(game["n_good"][0]) / max(len(diff.notes), 1)
    return float(ts["r_ts"][0]), good, float(game["score"][0]) / max(int(game["max_score"]), 1)


def test_expert_meets_the_quality_bar_and_novice_is_clearly_worse():
    diff = _demo("Expert", None)
    r_exp, good_exp, _ = _score(diff, Skill.expert())
    r_nov, good_nov, _ = _score(diff, Skill.novice())
    assert r_exp >= 0.9, r_exp
    assert good_exp >= 0.95, good_exp
    assert r_nov < r_exp - 0.2, (r_nov, r_exp)
    assert good_nov <= good_exp


def test_scores_fall_as_notes_per_second_rise():
    sk = Skill.intermediate()
    slow = _score(_demo("Expert", 3.0), sk)
    fast = _score(_demo("Expert", 7.0), sk)
    assert fast[0] < slow[0]
    assert fast[2] < slow[2]


def test_expert_on_a_real_map_scores_like_the_human_replay(real_data):
    # naughty-little-demon Easy: the human replay scored 11766 of 12075 (97.4 %).
    diff = maps_reader.read_map(real_data / "metaguard-simsaber" / "naughty-little-demon" / "map").difficulty("Easy")
    _, good, acc = _score(diff, Skill.expert())
    assert good == 1.0
    assert abs(acc - 11766 / 12075) < 0.04, acc
