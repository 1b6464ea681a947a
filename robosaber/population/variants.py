"""The registries of agent variants: where an agent's kinematic motion comes from (motion sources)
and what body plays it (body variants).

An agent is one motion source x one body variant x one lookahead (:mod:`robosaber.population.agents`).
Adding a player variant means registering one :class:`BodyVariant` or :class:`MotionSource` here
(and a test): the agent grid, the unit code, the stage and the CLI pick it up by name.

* Motion sources: ``scripted`` (the scripted player of :mod:`robosaber.players` with a skill preset
  at the agent's lookahead) and ``generator`` (the trained kinematic generator with candidate
  selection, :mod:`robosaber.generator.infer`). The generator plays when its model file resolves,
  the scripted player otherwise (:func:`motion_source_for`).
* Body variants: ``kinematic`` (the motion is scored as it is), ``physics`` (tracked by the physics
  humanoid's policy, hand mass x1) and ``physics_heavy`` (hand mass x ``heavy_hand_mass_scale``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

if TYPE_CHECKING:
    from robosaber.game.objects import Difficulty
    from robosaber.motion.types import Motion3p
    from robosaber.population.config import PopulationConfig


@dataclass(frozen=True)
class BodyVariant:
    """What plays the motion: the kinematic motion itself, or the physics humanoid tracking it."""

    name: str
    #: Tracked by the physics policy (MuJoCo); False scores the kinematic motion directly.
    physics: bool
    #: The body's hand-mass multiplier under a population config (1.0 for the default body).
    hand_mass_scale: Callable[["PopulationConfig"], float]


@dataclass(frozen=True)
class MotionSource:
    """Where an agent's kinematic motion comes from.

    ``describe(cfg, lookahead_s, model)`` gives the motion's identity (a JSON-able dict of content,
    no paths) and a version label; ``play(motion, lookahead_s, difficulty, seed, device)`` gives the
    3p motion (TorchSaber frame, metres, z up) and the player's height (m) it was made for.
    """

    name: str
    describe: Callable[["PopulationConfig", float, Path | None], tuple[dict[str, Any], str]]
    play: Callable[[dict[str, Any], float, "Difficulty", int, str], tuple["Motion3p", float]]


BODY_VARIANTS: dict[str, BodyVariant] = {}
MOTION_SOURCES: dict[str, MotionSource] = {}


def register_body(variant: BodyVariant) -> BodyVariant:
    BODY_VARIANTS[variant.name] = variant
    return variant


def register_source(source: MotionSource) -> MotionSource:
    MOTION_SOURCES[source.name] = source
    return source


# ------------------------------------------------------------------------------------ motion sources
def _skill_preset(name: str, lookahead_s: float):
    from robosaber.players.skill import Skill

    return {"expert": Skill.expert, "intermediate": Skill.intermediate, "novice": Skill.novice}[name](lookahead_s=float(lookahead_s))


def _describe_scripted(cfg: "PopulationConfig", lookahead_s: float, model: Path | None) -> tuple[dict[str, Any], str]:
    from robosaber.players.player import PLAYER_VERSION

    skill = _skill_preset(cfg.scripted_preset, lookahead_s)
    return ({"source": "scripted", "preset": cfg.scripted_preset, "skill": skill.to_dict(), "player": PLAYER_VERSION},
            f"scripted:{cfg.scripted_preset}")


def _play_scripted(motion: dict[str, Any], lookahead_s: float, diff: "Difficulty", seed: int, device: str):
    from robosaber.players.player import play
    from robosaber.players.skill import Skill

    skill = Skill(**motion["skill"])
    return play(diff, skill, int(seed)), float(skill.height_m)


def _describe_generator(cfg: "PopulationConfig", lookahead_s: float, model: Path | None) -> tuple[dict[str, Any], str]:
    from robosaber.population.models import model_fingerprint, model_label

    assert model is not None
    return ({"source": "generator", "sha256": model_fingerprint(model), "n_candidates": cfg.n_candidates,
             "scorer": cfg.generator_scorer if cfg.n_candidates > 1 else "none"},
            f"generator:{model_label(model)}")


@lru_cache(maxsize=2)
def _generator(path: str, device: str):
    from robosaber.generator.train import load_generator

    return load_generator(path, device=device)


def _play_generator(motion: dict[str, Any], lookahead_s: float, diff: "Difficulty", seed: int, device: str):
    from robosaber.generator.infer import play

    model = _generator(motion["path"], device)
    scorer = None  # proximity (play's default); with one candidate nothing is selected anyway
    if motion.get("scorer") == "torchsaber":
        from robosaber.generator.ts_scorer import TorchSaberScorer

        scorer = TorchSaberScorer.from_generator_config(model.cfg)
    res = play(model, diff, lookahead_s=float(lookahead_s), n_candidates=int(motion["n_candidates"]),
               seed=int(seed), scorer=scorer)
    return res.motion, float(model.cfg.player_height_m)


register_source(MotionSource("scripted", _describe_scripted, _play_scripted))
register_source(MotionSource("generator", _describe_generator, _play_generator))


def motion_source_for(generator_model: Path | None) -> MotionSource:
    """The generator when its model file resolved, else the scripted player."""
    return MOTION_SOURCES["generator" if generator_model is not None else "scripted"]


# ------------------------------------------------------------------------------------ body variants
register_body(BodyVariant("kinematic", physics=False, hand_mass_scale=lambda cfg: 1.0))
register_body(BodyVariant("physics", physics=True, hand_mass_scale=lambda cfg: 1.0))
register_body(BodyVariant("physics_heavy", physics=True, hand_mass_scale=lambda cfg: float(cfg.heavy_hand_mass_scale)))
