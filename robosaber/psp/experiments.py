"""The Fig. 6 diversity ablation's populations: which Robo-Saber runs each step trains on.

:func:`default_ablation_steps` gives the paper's cumulative steps (one kinematic player, + lookahead
variants, + physics, + hand mass, + seeds) as :class:`AblationStep` predicates over the agent-variant
table (``agent_id, lookahead_s, physics, hand_mass_scale[, seed]``). The experiments themselves -- the
ablation, the embedding sweep, the baselines and the Fig. 5 scatter -- run on the novel-map protocol's
repeated splits (:mod:`robosaber.psp.protocol`: :func:`~robosaber.psp.protocol.ablation_methods`,
:func:`~robosaber.psp.protocol.run_study`, :func:`~robosaber.psp.protocol.summarise`,
:func:`~robosaber.psp.protocol.scatter_table`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from robosaber.errors import InputError
from robosaber.psp.data import SeedMode
from robosaber.psp.tables import TableLike, columns

AgentPredicate = Callable[[Mapping[str, Any]], bool]


@dataclass(frozen=True)
class AblationStep:
    """One bar of Fig. 6: the agent runs whose variant row satisfies ``predicate``."""

    name: str
    predicate: AgentPredicate
    seeds: SeedMode = "average"


def _is_one(x: Any) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x)) or math.isclose(float(x), 1.0)


def default_ablation_steps(agents: TableLike) -> list[AblationStep]:
    """The paper's cumulative diversity steps (Fig. 6) for this agent-variant table.

    1. one kinematic player: no physics, the longest lookahead, the first seed;
    2. + lookahead variants: every kinematic lookahead, first seed;
    3. + physics: also physics players with the default hand mass (scale 1), first seed;
    4. + hand mass: also the heavier-hand physics players, first seed;
    5. + seeds: every run of every variant (averaged per map).
    Without a ``seed`` column, the seed conditions are dropped (and so is the last step).
    """
    cols = columns(agents, ["agent_id", "lookahead_s", "physics", "hand_mass_scale"], source="agents",
                   optional=["seed"], numeric=["lookahead_s"])
    physics = cols["physics"].astype(bool)
    if physics.all():
        raise InputError("agents", "no kinematic (physics=False) variant for the one-kinematic-player baseline")
    longest = float(cols["lookahead_s"][~physics].max())
    first_seed = int(cols["seed"].min()) if "seed" in cols else None

    def first(row: Mapping[str, Any]) -> bool:
        return first_seed is None or int(row["seed"]) == first_seed

    steps = [
        AblationStep("1 kinematic", lambda r: not r["physics"] and math.isclose(float(r["lookahead_s"]), longest) and first(r)),
        AblationStep("+ lookahead", lambda r: not r["physics"] and first(r)),
        AblationStep("+ physics", lambda r: (not r["physics"] or _is_one(r["hand_mass_scale"])) and first(r)),
        AblationStep("+ hand mass", lambda r: first(r)),
    ]
    if first_seed is not None:
        steps.append(AblationStep("+ seeds", lambda r: True))
    return steps
