"""Predicted scores of every human player on every map difficulty their own scores did not train.

This is the deliverable of the paper's Sec. 6 for a whole corpus (not an evaluation): after the map
split (:class:`~robosaber.psp.data.MapSplit`), a DeepFM is trained on the human scores of the human
maps plus the agent scores of every map (the full Robo-Saber population unless ``agent_runs``
narrows it), and predicts each human player seen in training on every map of the training table on
which none of that player's scores was a training row: the novel maps, and the human maps the
player never played.

Score units: predictions come out of the model in the quantile-normalised (standard-normal) space of
the pooled training scores (``predicted_z``) and are mapped back through the same distribution
(``predicted_score``), so they are in the units of the training scores -- the fraction of the
map's maximum score when human and agent scores are both given as such. ``observed_score`` is the
player's own (held-out) score on that map when there is one, in the same units.

:func:`skill_deciles` groups the players by their observed scores, for questions such as "mean
predicted score per difficulty for the weakest decile".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.data import HUMAN, MapSplit, human_key, training_rows
from robosaber.psp.fit import FitConfig, fit, pairs_table
from robosaber.psp.quantile import quantile_normalise
from robosaber.psp.tables import TableLike, as_str, columns

PREDICTION_SCHEMA = pa.schema(
    [
        ("player_id", pa.string()),
        ("map_id", pa.string()),
        ("map_split", pa.string()),
        ("predicted_z", pa.float64()),
        ("predicted_score", pa.float64()),
        ("observed_score", pa.float64()),
    ]
)

DECILE_SCHEMA = pa.schema([("player_id", pa.string()), ("skill_z", pa.float64()), ("n_scores", pa.int64()),
                           ("skill_decile", pa.int64())])


def skill_deciles(human_scores: TableLike, n_groups: int = 10, players: Sequence[str] | None = None) -> pa.Table:
    """Each human player's skill group from their observed scores, 1 = weakest.

    Skill is the mean over the player's scores of their normal scores (quantile-normalised over
    every score of ``human_scores``, so it is unit-free). The players (all of ``human_scores``, or
    only ``players``: e.g. those a model can predict; everyone's scores still shape the normal
    scores) are ranked by skill (ties by id) and rank ``k`` of ``n`` (0 = weakest) goes to group
    ``floor(n_groups * k / n) + 1``: equal-count groups, as many as there are players at most.
    Returns ``player_id, skill_z, n_scores, skill_decile``, weakest first.
    """
    if n_groups < 1:
        raise InputError("skill_deciles", f"n_groups must be >= 1, got {n_groups}")
    h = columns(human_scores, ["player_id", "score"], source="human_scores", numeric=["score"])
    if len(h["score"]) == 0:
        return DECILE_SCHEMA.empty_table()
    ids = as_str(h["player_id"]).astype(str)
    z = quantile_normalise(h["score"])
    uniq, inv = np.unique(ids, return_inverse=True)
    counts = np.bincount(inv)
    skill = np.bincount(inv, weights=z) / counts
    if players is not None:
        wanted = {str(p) for p in players}
        missing = wanted - set(uniq.tolist())
        if missing:
            raise InputError("skill_deciles", f"{len(missing)} player(s) without scores, e.g. {sorted(missing)[:3]}")
        keep = np.asarray([u in wanted for u in uniq.tolist()], dtype=bool)
        uniq, counts, skill = uniq[keep], counts[keep], skill[keep]
        if len(uniq) == 0:
            return DECILE_SCHEMA.empty_table()
    order = np.lexsort((uniq, skill))
    group = np.empty(len(uniq), dtype=np.int64)
    group[order] = np.floor(n_groups * np.arange(len(uniq)) / len(uniq)).astype(np.int64) + 1
    return pa.table({"player_id": pa.array(uniq[order].tolist(), pa.string()),
                     "skill_z": pa.array(skill[order], pa.float64()),
                     "n_scores": pa.array(counts[order].astype(np.int64)),
                     "skill_decile": pa.array(group[order])}, schema=DECILE_SCHEMA)


def predict_unseen(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0, 1, 2),
    agent_runs: TableLike | None = None,
) -> pa.Table:
    """Predictions for every (human player in training, map in training) pair that was not a training row.

    ``human_scores``: ``player_id, map_id, score`` (all of them: those on novel maps become
    ``observed_score``); ``agent_scores``: ``agent_id, map_id, seed, score``; ``agent_runs`` as in
    :func:`~robosaber.psp.data.training_rows` (``None``: every run, seeds averaged per map).
    One model per fit seed; ``predicted_z`` is their mean, ``predicted_score`` its inverse through
    the training-score distribution. Rows are sorted by player, then map; columns as
    :data:`PREDICTION_SCHEMA`. Human players with no score on a human map have no embedding and get
    no rows.
    """
    if len(fit_seeds) == 0:
        raise InputError("predict_unseen", "need at least one fit seed")
    train = training_rows(human_scores, agent_scores, split, agent_runs=agent_runs)
    player = np.asarray(train.column("player").to_pylist(), dtype=object)
    maps = np.asarray(train.column("map").to_pylist(), dtype=object)
    is_human = np.asarray([p.startswith(HUMAN) for p in player.tolist()], dtype=bool)
    humans = sorted(set(player[is_human].tolist()))
    all_maps = sorted(set(maps.tolist()))
    trained = set(zip(player[is_human].tolist(), maps[is_human].tolist()))
    pairs = [(p, m) for p in humans for m in all_maps if (p, m) not in trained]
    if not pairs:
        return PREDICTION_SCHEMA.empty_table()
    table = pairs_table([p for p, _ in pairs], [m for _, m in pairs])
    models = [fit(train, config, seed=int(s)) for s in fit_seeds]
    z = np.mean([m.predict_normal(table) for m in models], axis=0)
    score = models[0].normaliser.inverse(z)  # every fit normalises through the same training scores
    h = columns(human_scores, ["player_id", "map_id", "score"], source="human_scores", numeric=["score"])
    observed: dict[tuple[str, str], float] = {}
    for pid, mid, s in zip(as_str(h["player_id"]).tolist(), as_str(h["map_id"]).tolist(), h["score"].tolist()):
        key = (human_key(pid), mid)
        observed[key] = max(observed.get(key, -np.inf), float(s))  # a player's best score on the map
    return pa.table({
        "player_id": pa.array([p[len(HUMAN):] for p, _ in pairs], pa.string()),
        "map_id": pa.array([m for _, m in pairs], pa.string()),
        "map_split": pa.array(["human" if m in split.human_maps else "novel" for _, m in pairs], pa.string()),
        "predicted_z": pa.array(z, pa.float64()),
        "predicted_score": pa.array(score, pa.float64()),
        "observed_score": pa.array([observed.get(k) for k in pairs], pa.float64()),
    }, schema=PREDICTION_SCHEMA)
