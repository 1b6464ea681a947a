"""Rule sets by name (RULE_SETS / rule_set) and the named rule fields the presets set."""

from __future__ import annotations

import pytest

from robosaber.torchsaber import TorchSaberConfig
from robosaber.torchsaber.config import RULE_SETS, rule_set


def test_registry_names_the_three_presets():
    assert list(RULE_SETS) == ["torchsaber", "torchsaber_paper", "game"]
    assert rule_set("torchsaber") == TorchSaberConfig.torchsaber()
    assert rule_set("torchsaber_paper") == TorchSaberConfig.torchsaber_paper()
    assert rule_set("game") == TorchSaberConfig.game()
    assert rule_set("game", player_height=1.7, device="cpu") == TorchSaberConfig.game(player_height=1.7)


def test_unknown_rule_set_names_the_known_ones():
    with pytest.raises(ValueError, match="unknown rule set 'arcade'; known: torchsaber, torchsaber_paper, game"):
        rule_set("arcade")


def test_presets_set_the_rule_fields():
    ts, paper, game = (rule_set(n) for n in RULE_SETS)
    for cfg in (ts, paper):
        assert cfg.rules == "torchsaber"
        assert (cfg.layer_base, cfg.njs_fallback, cfg.wall_heights, cfg.velocity_rule) == ("half_height", "bpm", "layer_steps", "smoothed_gradient")
        assert (cfg.wall_far_offsets, cfg.small_box_good, cfg.good_wins_tie) == (2.0, False, False)
    assert game.rules == "game"
    assert (game.layer_base, game.njs_fallback, game.wall_heights, game.velocity_rule) == ("jump_offset", "difficulty", "floor_heights", "backward_difference")
    assert (game.wall_far_offsets, game.small_box_good, game.good_wins_tie) == (1.0, True, True)


@pytest.mark.parametrize("field, value", [("rules", "arcade"), ("layer_base", "head"), ("velocity_rule", "central")])
def test_rule_fields_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        TorchSaberConfig(**{field: value})
