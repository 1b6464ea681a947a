"""Simple baselines with the :func:`robosaber.psp.fit.fit_predict` signature.

All work in the quantile-normalised space of the training scores, so their errors compare directly
with the DeepFM's:

* :func:`global_mean`: the mean normalised training score, for every pair;
* :func:`player_mean`: the player's mean over their training rows (global mean for unseen players);
* :func:`map_agent_mean`: the mean of the agents' normalised scores on the map (global mean where no
  agent played it) -- what a designer would get from playtesting alone, without personalisation.

They are deterministic; ``config`` and ``seed`` are accepted only to match the predictor interface.
"""

from __future__ import annotations

import numpy as np

from robosaber.psp.data import AGENT
from robosaber.psp.fit import FitConfig
from robosaber.psp.quantile import QuantileNormaliser
from robosaber.psp.tables import TableLike, as_str, columns


def _train_z(train_rows: TableLike) -> tuple[dict[str, np.ndarray], np.ndarray]:
    cols = columns(train_rows, ["player", "map", "score"], source="train_rows", numeric=["score"])
    return cols, QuantileNormaliser.fit(cols["score"]).transform(cols["score"])


def _group_mean(keys: np.ndarray, z: np.ndarray) -> dict[str, float]:
    uniq, inv = np.unique(keys.astype(str), return_inverse=True)
    sums = np.bincount(inv, weights=z)
    counts = np.bincount(inv)
    return dict(zip(uniq.tolist(), (sums / counts).tolist()))


def _lookup(means: dict[str, float], keys: np.ndarray, default: float) -> np.ndarray:
    return np.asarray([means.get(k, default) for k in keys.astype(str).tolist()], dtype=float)


def global_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """The mean normalised training score for every pair."""
    _, z = _train_z(train_rows)
    n = len(columns(predict_pairs, ["player", "map"], source="predict_pairs")["player"])
    return np.full(n, float(z.mean()))


def player_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """Each player's mean normalised training score."""
    cols, z = _train_z(train_rows)
    pairs = columns(predict_pairs, ["player", "map"], source="predict_pairs")
    return _lookup(_group_mean(as_str(cols["player"]), z), as_str(pairs["player"]), float(z.mean()))


def map_agent_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """The agents' mean normalised score on each map."""
    cols, z = _train_z(train_rows)
    players = as_str(cols["player"])
    agent = np.asarray([p.startswith(AGENT) for p in players.tolist()], dtype=bool)
    pairs = columns(predict_pairs, ["player", "map"], source="predict_pairs")
    means = _group_mean(as_str(cols["map"])[agent], z[agent]) if agent.any() else {}
    return _lookup(means, as_str(pairs["map"]), float(z.mean()))


BASELINES = {"global mean": global_mean, "per-player mean": player_mean, "per-map agent mean": map_agent_mean}
"""Baseline name -> predictor, in the order reports list them."""
