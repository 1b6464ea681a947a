"""Typed settings of a playtest population: which agent variants play, at which lookaheads and
seeds, with which models, on which device.

A pydantic model (unknown keys are refused) so the pipeline's ``playtest`` stage config can extend
it with its own fields (grid selection, checkpoints, batching) and the CLI and benchmarks can build
one from plain values. Paths of models are relative to the project root unless absolute.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator


class PopulationConfig(BaseModel):
    """The agents of a population (paper Sec. 6): variants x lookaheads x seeds, and their models."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    #: Lookahead times (s) of the variants, the paper's 2.0, 1.5, 1.0 and 0.5: the scripted player's
    #: planning horizon for reading the map (:mod:`robosaber.players.reading`), so the short ones lose
    #: notes on dense maps.
    lookaheads: list[float] = [2.0, 1.5, 1.0, 0.5]
    #: Body variants by registered name (:data:`robosaber.population.variants.BODY_VARIANTS`); the
    #: paper uses all three of ``kinematic``, ``physics`` and ``physics_heavy``.
    variants: list[str] = ["kinematic", "physics", "physics_heavy"]
    seeds: list[int] = [0, 1]
    #: Lookahead times (s) of the physics variants; ``None``: ``lookaheads``.
    physics_lookaheads: list[float] | None = [1.0]
    #: Seeds of the physics variants' runs; ``None``: ``seeds``.
    physics_seeds: list[int] | None = [0]
    #: Hand-mass multiplier of the ``physics_heavy`` variant (the paper's heavy hands use 20).
    heavy_hand_mass_scale: float = 20.0
    #: Skill preset of the scripted player used when no generator model is shipped. The intermediate
    #: player (not the expert, who sits at the ceiling, 0.97 of the maximum on every map) so that
    #: the agents' scores move with the map.
    scripted_preset: Literal["expert", "intermediate", "novice"] = "intermediate"
    #: Generator weights (file, or folder with ``generator.pt`` / ``step_*.pt``), relative to the project
    #: root; used when set and present. Off by default: a play of the shipped generator takes about 2 s
    #: on one CPU core with 64 candidates against 0.06 s for a scripted player (and it scores 0.93 of
    #: the scripted expert, models/generator/MODEL_CARD.md), so the demo's kinematic agents are scripted.
    #: ``--set playtest.generator_model=models/generator`` turns it on.
    generator_model: str | None = None
    #: Physics tracking policy (``policy.pt``), relative to the project root; used when it exists.
    tracker_policy: str | None = "models/tracker/policy.pt"
    #: Physics agents re-solve their arms' PD targets on the simulated body at every control step
    #: (``robosaber.tracker.env.with_online_arm_ik``): on real maps their hands were 0.05-0.08 m off
    #: the kinematic play against 0.10-0.12 m without, and they scored higher (the tracker's model
    #: card). Part of the agent's identity: the agent ids change with it.
    tracker_arm_ik: bool = True
    #: Physics agents add ankle and hip feedback on their centre of mass to the PD targets
    #: (``robosaber.tracker.env.with_balance``): on 11.9 minutes of held-out real replays, resets
    #: 24 -> 14, and with resets only on falls, falls 18 -> 9 (the tracker's model card). Part of
    #: the agent's identity, with its settings.
    tracker_balance: bool = True
    #: Candidates per chunk for the generator (paper: 64), and how they are ranked: TorchSaber's
    #: eq. 8 reward (the paper's loop, as ``robosaber play``) or the cheaper proximity scorer.
    n_candidates: int = 64
    generator_scorer: Literal["torchsaber", "proximity"] = "torchsaber"
    #: Torch device for the generator and the tracker (``cuda``: the tracker runs on MuJoCo Warp).
    device: str = "cpu"
    #: Torch CPU threads per unit: each Ray task holds one CPU, and more threads only oversubscribe
    #: the cores (a generator unit ran 12x slower with 2 threads than with 1 on 2 busy cores).
    torch_threads: int = Field(default=1, ge=1)

    @field_validator("variants")
    @classmethod
    def _known_variants(cls, names: list[str]) -> list[str]:
        from robosaber.population.variants import BODY_VARIANTS

        unknown = [n for n in names if n not in BODY_VARIANTS]
        if unknown:
            raise ValueError(f"unknown variant(s) {', '.join(map(repr, unknown))}; known: {', '.join(BODY_VARIANTS)}")
        return names
