"""Half-jump beats, reaction time and jump distance (docs/beatsaber.md section 4)."""

from __future__ import annotations

import pytest

from robosaber.game.jump import effective_njs, fallback_njs, half_jump_beats, jump_distance_m, jump_params, reaction_time_s


def test_worked_example():
    # BPM 120, NJS 18, offset 0 -> 9 m per beat; hjd 4 -> 2 -> 1; RT 0.5 s; JD 18 m.
    assert half_jump_beats(120, 18) == 1.0
    assert reaction_time_s(120, 18) == pytest.approx(0.5)
    assert jump_distance_m(120, 18) == pytest.approx(18.0)


def test_offset_and_floor():
    assert half_jump_beats(120, 10, 0.5) == pytest.approx(2.5)  # 10*0.5*4 = 20 > 18 -> 2, +0.5
    assert half_jump_beats(120, 18, -5.0) == 0.25


def test_fallbacks_for_both_rule_sets():
    assert [fallback_njs(d, 120) for d in ("Easy", "Normal", "Hard", "Expert", "ExpertPlus")] == [10, 10, 10, 12, 16]
    assert fallback_njs("Expert", 174, "torchsaber") == pytest.approx(17.4)
    assert effective_njs(0, "Expert", 120) == 12
    assert effective_njs(None, "ExpertPlus", 120) == 16
    assert effective_njs(19.5, "Easy", 120) == 19.5
    with pytest.raises(ValueError):
        fallback_njs("Expert", 120, "other")  # type: ignore[arg-type]


def test_jump_params_real_king_for_a_day_expert_plus():
    # Info BPM 226, NJS 23, offset 0: 23*60/226*4 = 24.4 > 18 -> hjd 2 (12.2 m).
    jp = jump_params(226, 23, 0, "ExpertPlus")
    assert jp.half_jump_beats == 2.0
    assert jp.reaction_time_s == pytest.approx(120 / 226)
    assert jp.jump_distance_m == pytest.approx(2 * 23 * 120 / 226)
    assert not jp.njs_fallback_used
    assert jump_params(226, 0, 0, "ExpertPlus").njs_fallback_used
