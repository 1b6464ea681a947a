"""Scripted (procedural) Beat Saber players and a synthetic user population.

* :func:`play` / :func:`plan_play`: 3p motion (TorchSaber frame) of a player with a :class:`Skill`
  playing a normalised :class:`~robosaber.game.objects.Difficulty`;
* :class:`Skill` with presets :meth:`Skill.expert`, :meth:`Skill.intermediate`, :meth:`Skill.novice`;
* :func:`sample_users` and :func:`choose_maps`: synthetic users and the maps they play.
"""

from robosaber.players.player import Performance, plan_play, play
from robosaber.players.population import MapMeta, SyntheticUser, choose_maps, sample_users
from robosaber.players.skill import PRESETS, Skill

__all__ = ["MapMeta", "PRESETS", "Performance", "Skill", "SyntheticUser", "choose_maps", "plan_play", "play", "sample_users"]
