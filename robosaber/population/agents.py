"""The agents of a population: every (motion source, body variant, lookahead) of a config, with a
readable, content-addressed id.

The ``agent_id`` is readable (``scripted-kin-la2``, ``generator-phys-la1-hm20``) plus 8 hex of the
SHA-1 of the definition (motion identity, lookahead, body, scoring, tracker hash), so a changed model,
preset or policy is a different agent, and one agent has one id on every machine (no paths hashed).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from robosaber.population.config import PopulationConfig
from robosaber.population.models import model_fingerprint, resolve_model
from robosaber.population.variants import BODY_VARIANTS, motion_source_for

#: Columns of an agent's row in the lake's ``agents`` table.
AGENT_COLUMNS = ("agent_id", "kind", "lookahead_s", "physics", "hand_mass_scale", "model_version", "definition_json")


@dataclass(frozen=True, eq=False)
class Agent:
    """One agent of the population and the seeds it runs with.

    ``definition``: the identity (``definition_json``) plus the local paths of its model files
    (``motion.path`` for a generator, ``tracker.path`` for physics), which the unit code loads.
    """

    agent_id: str
    kind: str
    lookahead_s: float
    physics: bool
    hand_mass_scale: float
    model_version: str
    definition_json: str
    definition: dict[str, Any]
    seeds: tuple[int, ...]

    def row(self) -> dict[str, Any]:
        """The agent's row of the ``agents`` table."""
        return {k: getattr(self, k) for k in AGENT_COLUMNS}


def build_agents(cfg: PopulationConfig) -> tuple[list[Agent], list[str]]:
    """The agents of ``cfg`` (variants in config order, then lookaheads) and a message per variant
    that cannot play (a physics variant without a tracker policy is skipped, never replaced)."""
    gen = resolve_model(cfg.generator_model)
    pol = resolve_model(cfg.tracker_policy)
    pol_version = model_fingerprint(pol) if pol else None
    source = motion_source_for(gen)
    agents: list[Agent] = []
    skipped: list[str] = []
    for name in dict.fromkeys(cfg.variants):
        body = BODY_VARIANTS[name]
        physics = body.physics
        hand_mass = body.hand_mass_scale(cfg)
        if physics and pol is None:
            skipped.append(f"{name} variants skipped: no tracker policy at {cfg.tracker_policy!r}")
            continue
        lookaheads = cfg.physics_lookaheads if physics and cfg.physics_lookaheads is not None else cfg.lookaheads
        seeds = cfg.physics_seeds if physics and cfg.physics_seeds is not None else cfg.seeds
        for la in dict.fromkeys(float(x) for x in lookaheads):
            motion, version = source.describe(cfg, la, gen)
            definition: dict[str, Any] = {"motion": motion, "lookahead_s": la, "physics": physics,
                                          "hand_mass_scale": hand_mass, "scoring": ["torchsaber", "game"]}
            if physics:
                from robosaber.tracker.env import EnvConfig
                from robosaber.tracker.retarget import REFERENCE_VERSION
                from robosaber.tracker.track import HAND_RESET_DIST_M, RESET_DIST_M

                # the reset rule and the controller settings that change what the body does name the agent
                definition["tracker"] = {"sha256": pol_version, "body_height": "head height of the motion",
                                         "reference": REFERENCE_VERSION,
                                         "reset_m": {"head": RESET_DIST_M, "hands": HAND_RESET_DIST_M},
                                         "fall": {"head_frac": EnvConfig.fall_head_frac,
                                                  "below_target_m": EnvConfig.fall_below_target_m}}
                if cfg.tracker_arm_ik:  # recorded only when on
                    definition["tracker"]["arm_ik"] = True
                    definition["tracker"]["arm_ik_shoulder_y_max_rad"] = EnvConfig.arm_ik_shoulder_y_max_rad
                if cfg.tracker_balance:  # recorded only when on, with its settings (they name the agent)
                    from robosaber.tracker.env import BALANCE_SETTINGS

                    definition["tracker"]["balance"] = dict(BALANCE_SETTINGS)
                version += f"+tracker:{pol_version}"
            text = json.dumps(definition, sort_keys=True)
            if gen is not None:
                definition = {**definition, "motion": {**motion, "path": str(gen)}}
            if physics:
                definition = {**definition, "tracker": {**definition["tracker"], "path": str(pol)}}
            readable = f"{motion['source']}-{'phys' if physics else 'kin'}-la{la:g}" + (f"-hm{hand_mass:g}" if physics else "")
            agents.append(Agent(
                agent_id=f"{readable}-{hashlib.sha1(text.encode()).hexdigest()[:8]}",
                kind=f"{motion['source']}-{'physics' if physics else 'kinematic'}",
                lookahead_s=la,
                physics=physics,
                hand_mass_scale=float(hand_mass),
                model_version=version,
                definition_json=text,
                definition=definition,
                seeds=tuple(int(x) for x in dict.fromkeys(seeds)),
            ))
    return agents, skipped
