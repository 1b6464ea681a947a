"""Assemble score-prediction training rows from human and agent scores.

Inputs (plain tables, see :mod:`robosaber.psp.tables`):

* human scores: ``player_id, map_id, score``;
* agent scores: ``agent_id, map_id, seed, score`` (one row per Robo-Saber run);
* optionally an agent-variant table ``agent_id, lookahead_s, physics, hand_mass_scale[, seed]`` used to
  select which runs enter training (:func:`select_agent_runs`).

Maps are split (:class:`MapSplit`) into *human maps*, whose human scores are used for training, and
*novel maps*, where training sees only agent scores and the humans' true scores are the targets
(paper Sec. 6: 100 human maps, 241 novel maps). Every agent variant is one extra "player". Player keys
are strings ``"human:<player_id>"`` / ``"agent:<agent_id>"`` so the two id spaces can never collide;
map keys are ``str(map_id)``.

Score units are whatever the caller uses (e.g. fraction of the maximum score); only their ranks matter
to the model, through quantile normalisation.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from robosaber.errors import InputError
from robosaber.psp.tables import TableLike, as_str, column_names, columns

HUMAN = "human:"
AGENT = "agent:"

SeedMode = Literal["average", "separate"]


def human_key(player_id: Any) -> str:
    """Player key of a human player."""
    return f"{HUMAN}{player_id}"


def agent_key(agent_id: Any) -> str:
    """Player key of a Robo-Saber variant."""
    return f"{AGENT}{agent_id}"


def _member(values: np.ndarray, allowed: Iterable[str]) -> np.ndarray:
    """Boolean mask of ``values`` (strings) found in ``allowed`` (hash lookups; ``np.isin`` sorts
    object arrays, which is slow)."""
    wanted = set(allowed)
    return np.fromiter((v in wanted for v in values.tolist()), dtype=bool, count=len(values))


def is_human_key(keys: np.ndarray) -> np.ndarray:
    """Boolean mask of the human player keys in ``keys``."""
    return np.asarray([str(k).startswith(HUMAN) for k in keys], dtype=bool)


@dataclass(frozen=True)
class MapSplit:
    """Which maps contribute human scores to training (``human_maps``) and which are scored."""

    human_maps: frozenset[str]
    novel_maps: frozenset[str]

    def __post_init__(self) -> None:
        both = self.human_maps & self.novel_maps
        if both:
            raise InputError("MapSplit", f"{len(both)} map(s) are both human and novel, e.g. {sorted(both)[:3]}")


def split_maps(human_scores: TableLike, n_human_maps: int = 100, all_maps: Iterable[Any] | None = None) -> MapSplit:
    """The ``n_human_maps`` maps with the most distinct human players are human maps, the rest novel.

    Ties are broken by map key so the split is deterministic. ``all_maps`` (default: maps of
    ``human_scores``) lists every map of the study, including ones no human played.
    """
    cols = columns(human_scores, ["player_id", "map_id"], source="human_scores")
    maps = as_str(cols["map_id"])
    pairs = np.unique(np.stack([maps, as_str(cols["player_id"])], axis=1).astype(str), axis=0)
    uniq, counts = np.unique(pairs[:, 0], return_counts=True)
    order = sorted(range(len(uniq)), key=lambda i: (-counts[i], uniq[i]))
    human = frozenset(str(uniq[i]) for i in order[:n_human_maps])
    everything = set(str(m) for m in uniq) | (set(str(m) for m in all_maps) if all_maps is not None else set())
    return MapSplit(human_maps=human, novel_maps=frozenset(everything - human))


def select_agent_runs(agents: TableLike, predicate: Callable[[Mapping[str, Any]], bool]) -> pa.Table:
    """Rows of the agent-variant table for which ``predicate(row_dict)`` is true.

    The result keeps ``agent_id`` and, when the variant table has one, ``seed``; pass it to
    :func:`training_rows` as ``agent_runs``.
    """
    names = column_names(agents)
    cols = columns(agents, ["agent_id"], source="agents", optional=[n for n in names if n != "agent_id"])
    n = len(cols["agent_id"])
    keep = [i for i in range(n) if predicate({k: v[i].item() if hasattr(v[i], "item") else v[i] for k, v in cols.items()})]
    out = {"agent_id": pa.array(as_str(cols["agent_id"][keep]).tolist(), pa.string())}
    if "seed" in cols:
        out["seed"] = pa.array(cols["seed"][keep].astype(np.int64))
    return pa.table(out)


def _filter_agent_scores(agent_scores: dict[str, np.ndarray], agent_runs: TableLike | None) -> np.ndarray:
    n = len(agent_scores["agent_id"])
    if agent_runs is None:
        return np.ones(n, dtype=bool)
    runs = columns(agent_runs, ["agent_id"], source="agent_runs", optional=["seed"])
    ids = as_str(agent_scores["agent_id"])
    if "seed" in runs:
        wanted = {(a, int(s)) for a, s in zip(as_str(runs["agent_id"]).tolist(), runs["seed"].tolist())}
        seeds = agent_scores["seed"].astype(np.int64).tolist()
        return np.asarray([(a, s) in wanted for a, s in zip(ids.tolist(), seeds)], dtype=bool)
    wanted_ids = set(as_str(runs["agent_id"]).tolist())
    return np.asarray([a in wanted_ids for a in ids.tolist()], dtype=bool)


def training_rows(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    *,
    agent_runs: TableLike | None = None,
    seeds: SeedMode = "average",
) -> pa.Table:
    """Training table ``player, map, score, source`` (source ``"human"`` or ``"agent"``).

    Human rows: human scores on ``split.human_maps`` only. Agent rows: the runs in ``agent_runs``
    (all runs when ``None``) on every map of the split; with ``seeds="average"`` each (agent, map)
    gives one row with the mean over seeds, with ``"separate"`` one row per run.
    """
    h = columns(human_scores, ["player_id", "map_id", "score"], source="human_scores", numeric=["score"])
    a = columns(agent_scores, ["agent_id", "map_id", "seed", "score"], source="agent_scores", numeric=["score"])
    if seeds not in ("average", "separate"):
        raise InputError("training_rows", f"seeds must be 'average' or 'separate', got {seeds!r}")
    h_maps = as_str(h["map_id"])
    h_keep = _member(h_maps, split.human_maps)
    a_maps = as_str(a["map_id"])
    a_keep = _filter_agent_scores(a, agent_runs) & _member(a_maps, split.human_maps | split.novel_maps)
    agent = pa.table(
        {
            "player": pa.array([agent_key(x) for x in as_str(a["agent_id"][a_keep]).tolist()], pa.string()),
            "map": pa.array(a_maps[a_keep].tolist(), pa.string()),
            "score": pa.array(a["score"][a_keep], pa.float64()),
        }
    )
    if seeds == "average" and agent.num_rows:
        agent = agent.group_by(["player", "map"], use_threads=False).aggregate([("score", "mean")])
        agent = agent.rename_columns(["player", "map", "score"]).sort_by([("player", "ascending"), ("map", "ascending")])
    human = pa.table(
        {
            "player": pa.array([human_key(x) for x in as_str(h["player_id"][h_keep]).tolist()], pa.string()),
            "map": pa.array(h_maps[h_keep].tolist(), pa.string()),
            "score": pa.array(h["score"][h_keep], pa.float64()),
        }
    )
    human = human.append_column("source", pa.array(["human"] * human.num_rows, pa.string()))
    agent = agent.select(["player", "map", "score"]).append_column("source", pa.array(["agent"] * agent.num_rows, pa.string()))
    rows = pa.concat_tables([human, agent])
    if rows.num_rows == 0:
        raise InputError("training_rows", "no training rows (empty split or no matching scores)")
    return rows


def target_pairs(human_scores: TableLike, split: MapSplit, train_rows: pa.Table) -> pa.Table:
    """Held-out targets ``player, map, score``: human scores on novel maps by players seen in training.

    Players with no training row (no score on any human map) cannot be predicted and are dropped.
    """
    h = columns(human_scores, ["player_id", "map_id", "score"], source="human_scores", numeric=["score"])
    maps = as_str(h["map_id"])
    players = np.asarray([human_key(x) for x in as_str(h["player_id"]).tolist()], dtype=object)
    known = pc.unique(train_rows.column("player")).to_pylist()
    keep = _member(maps, split.novel_maps) & _member(players, known)
    return pa.table(
        {
            "player": pa.array(players[keep].tolist(), pa.string()),
            "map": pa.array(maps[keep].tolist(), pa.string()),
            "score": pa.array(h["score"][keep], pa.float64()),
        }
    )
