"""The paper's score-prediction experiments as functions returning tidy tables.

Every experiment returns a ``pyarrow.Table`` with one row per (configuration, metric):
``experiment, configuration, metric, value, standard_error, n_fits, n_pairs`` where ``metric`` is
``"mse"`` or ``"pearson_r"`` (both on the novel maps, in quantile-normalised space) and the standard
error is over repeated fits with different seeds (:mod:`robosaber.psp.evaluate`). Rows keep the order
of the configurations, which the plots follow.

* :func:`diversity_ablation` -- Fig. 6: one kinematic player, + lookahead variants, + physics,
  + hand mass, + seeds;
* :func:`embedding_sweep` -- Fig. 13: MSE against the embedding size;
* :func:`baseline_comparison` -- global / per-player / per-map-agent means next to the DeepFM;
* :func:`scatter_data` -- Fig. 5: predicted vs true normalised scores of one configuration.

The agent-variant table (``agent_id, lookahead_s, physics, hand_mass_scale[, seed]``) selects the
Robo-Saber runs of each configuration through predicates over its rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.baselines import BASELINES
from robosaber.psp.data import MapSplit, SeedMode, select_agent_runs, target_pairs, training_rows
from robosaber.psp.evaluate import Evaluation, Predictor, evaluate_rows, pearson_r
from robosaber.psp.fit import FitConfig, fit_predict
from robosaber.psp.tables import TableLike, columns

RESULT_SCHEMA = pa.schema(
    [
        ("experiment", pa.string()),
        ("configuration", pa.string()),
        ("metric", pa.string()),
        ("value", pa.float64()),
        ("standard_error", pa.float64()),
        ("n_fits", pa.int64()),
        ("n_pairs", pa.int64()),
    ]
)

AgentPredicate = Callable[[Mapping[str, Any]], bool]


@dataclass(frozen=True)
class AblationStep:
    """One bar of Fig. 6: the agent runs whose variant row satisfies ``predicate``."""

    name: str
    predicate: AgentPredicate
    seeds: SeedMode = "average"


def _rows(experiment: str, configuration: str, ev: Evaluation) -> list[dict[str, Any]]:
    return [
        {"experiment": experiment, "configuration": configuration, "metric": "mse", "value": ev.mse,
         "standard_error": ev.mse_se, "n_fits": ev.n_fits, "n_pairs": ev.n_pairs},
        {"experiment": experiment, "configuration": configuration, "metric": "pearson_r", "value": ev.pearson_r,
         "standard_error": ev.pearson_r_se, "n_fits": ev.n_fits, "n_pairs": ev.n_pairs},
    ]


def _table(rows: list[dict[str, Any]]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=RESULT_SCHEMA)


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


def diversity_ablation(
    human_scores: TableLike,
    agent_scores: TableLike,
    agents: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0, 1, 2, 3, 4),
    steps: Sequence[AblationStep] | None = None,
) -> pa.Table:
    """Fig. 6: MSE / r on the novel maps for growing Robo-Saber populations."""
    rows: list[dict[str, Any]] = []
    for step in steps if steps is not None else default_ablation_steps(agents):
        runs = select_agent_runs(agents, step.predicate)
        if runs.num_rows == 0:
            raise InputError("agents", f"ablation step {step.name!r} selects no agent runs")
        train = training_rows(human_scores, agent_scores, split, agent_runs=runs, seeds=step.seeds)
        targets = target_pairs(human_scores, split, train)
        ev = evaluate_rows(train, targets, config, fit_seeds=fit_seeds)[0]
        rows += _rows("diversity_ablation", step.name, ev)
    return _table(rows)


def embedding_sweep(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    sizes: Sequence[int] = (2, 4, 8, 16, 32),
    fit_seeds: Sequence[int] = (0, 1, 2, 3, 4),
    agent_runs: TableLike | None = None,
) -> pa.Table:
    """Fig. 13: MSE / r against the embedding size (configuration = the size as text)."""
    train = training_rows(human_scores, agent_scores, split, agent_runs=agent_runs)
    targets = target_pairs(human_scores, split, train)
    rows: list[dict[str, Any]] = []
    for k in sizes:
        ev = evaluate_rows(train, targets, replace(config, embed_dim=int(k)), fit_seeds=fit_seeds)[0]
        rows += _rows("embedding_sweep", str(int(k)), ev)
    return _table(rows)


def baseline_comparison(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0, 1, 2, 3, 4),
    agent_runs: TableLike | None = None,
    baselines: Mapping[str, Predictor] = BASELINES,
) -> pa.Table:
    """The DeepFM (configuration ``"DeepFM"``) next to the baselines, on the same pairs."""
    train = training_rows(human_scores, agent_scores, split, agent_runs=agent_runs)
    targets = target_pairs(human_scores, split, train)
    rows: list[dict[str, Any]] = []
    for name, predictor in baselines.items():
        ev = evaluate_rows(train, targets, config, fit_seeds=fit_seeds[:1], predictor=predictor)[0]
        rows += _rows("baselines", name, ev)
    rows += _rows("baselines", "DeepFM", evaluate_rows(train, targets, config, fit_seeds=fit_seeds)[0])
    return _table(rows)


def scatter_data(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0,),
    agent_runs: TableLike | None = None,
    predictor: Predictor = fit_predict,
) -> pa.Table:
    """Fig. 5: ``player, map, predicted, truth`` on the novel maps (predictions averaged over fits).

    The table's schema metadata carries ``pearson_r`` of the averaged predictions.
    """
    train = training_rows(human_scores, agent_scores, split, agent_runs=agent_runs)
    targets = target_pairs(human_scores, split, train)
    _, truth, pred = evaluate_rows(train, targets, config, fit_seeds=fit_seeds, predictor=predictor)
    out = pa.table({"player": targets.column("player"), "map": targets.column("map"),
                    "predicted": pa.array(pred, pa.float64()), "truth": pa.array(truth, pa.float64())})
    return out.replace_schema_metadata({"pearson_r": repr(pearson_r(pred, truth))})
