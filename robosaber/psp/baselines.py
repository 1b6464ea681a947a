"""Simple baselines with the :func:`robosaber.psp.fit.fit_predict` signature.

All work in the normalised space the DeepFM is scored in (:func:`robosaber.psp.fit.normalised_rows`:
human rows on the truth scale of the human training scores, agent rows on their own scale), so their
errors compare directly with the DeepFM's:

* :func:`global_mean`: the mean normalised human training score, for every pair;
* :func:`player_mean`: the player's mean over their training rows (global mean for unseen players) --
  the offset the DeepFM adds its output to, and the bar it must beat;
* :func:`map_agent_mean`: the mean of the agents' normalised scores on the map (on the agents' scale;
  global mean where no agent played it) -- what a designer would get from playtesting alone, without
  personalisation;
* :func:`player_plus_agent_map`: the player's mean plus ``beta`` times the map's agent-mean deviation
  (agent map mean minus the agents' mean over all maps), ``beta`` the least-squares slope of the
  humans' residuals (score minus own mean) on the human maps against that deviation -- the simplest
  use of the agents' signal, a yardstick for the DeepFM;
* :func:`player_plus_true_map` (headroom, an oracle that reads the held-out truth): the player's mean
  plus the mean residual of the *other* held-out players on the same map. It needs the targets, so it
  has its own signature and is never a predictor.

They are deterministic; ``config`` and ``seed`` are accepted only to match the predictor interface.
"""

from __future__ import annotations

import numpy as np

from robosaber.psp.fit import FitConfig, fit_yardstick, group_means, normalised_rows
from robosaber.psp.tables import TableLike, as_str, columns


def _lookup(means: dict[str, float], keys: np.ndarray, default: float) -> np.ndarray:
    return np.asarray([means.get(k, default) for k in keys.astype(str).tolist()], dtype=float)


def _pairs(predict_pairs: TableLike) -> dict[str, np.ndarray]:
    cols = columns(predict_pairs, ["player", "map"], source="predict_pairs")
    return {"player": as_str(cols["player"]), "map": as_str(cols["map"])}


def _scale(config: FitConfig | None) -> str:
    return config.scale if config is not None else "split"


def global_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """The mean normalised human training score for every pair."""
    _, z, human, _ = normalised_rows(train_rows, _scale(config))
    return np.full(len(_pairs(predict_pairs)["player"]), float(z[human].mean()))


def player_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """Each player's mean normalised training score."""
    cols, z, human, _ = normalised_rows(train_rows, _scale(config))
    pairs = _pairs(predict_pairs)
    return _lookup(group_means(as_str(cols["player"]), z), pairs["player"], float(z[human].mean()))


def _agent_map_means(cols: dict[str, np.ndarray], z: np.ndarray, human: np.ndarray) -> tuple[dict[str, float], float]:
    agent = ~human
    if not agent.any():
        return {}, 0.0
    return group_means(as_str(cols["map"])[agent], z[agent]), float(z[agent].mean())


def map_agent_mean(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None, seed: int = 0) -> np.ndarray:
    """The agents' mean normalised score on each map."""
    cols, z, human, _ = normalised_rows(train_rows, _scale(config))
    means, _ = _agent_map_means(cols, z, human)
    return _lookup(means, _pairs(predict_pairs)["map"], float(z[human].mean()))


def player_plus_agent_map(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig | None = None,
                          seed: int = 0) -> np.ndarray:
    """Player mean + ``beta`` x the map's agent-mean deviation (see the module docstring): the
    DeepFM's linear-yardstick offset (:func:`robosaber.psp.fit.fit_yardstick`) without its
    cross-validated shrinkage and without the network."""
    cols, z, human, _ = normalised_rows(train_rows, _scale(config))
    players = as_str(cols["player"])
    pairs = _pairs(predict_pairs)
    yard = fit_yardstick(FitConfig(yardstick_shrink=False), players, as_str(cols["map"]), z, human)
    assert yard is not None  # offset=True
    base = _lookup(yard.offsets, pairs["player"], float(z[human].mean()))
    effect = _lookup(yard.map_effect, pairs["map"], 0.0)
    return base + yard.slope * effect


def player_plus_true_map(train_rows: TableLike, targets: TableLike, truth_z: np.ndarray, config: FitConfig | None = None) -> np.ndarray:
    """Headroom oracle: player mean + leave-one-out mean residual of the held-out players on the map.

    ``targets``: the held-out ``player, map`` rows, ``truth_z`` their true normalised scores (same
    order). A map with a single held-out player gets no map effect.
    """
    cols, z, human, _ = normalised_rows(train_rows, _scale(config))
    pairs = _pairs(targets)
    base = _lookup(group_means(as_str(cols["player"]), z), pairs["player"], float(z[human].mean()))
    resid = np.asarray(truth_z, dtype=float) - base
    uniq, inv = np.unique(pairs["map"].astype(str), return_inverse=True)
    sums, counts = np.bincount(inv, weights=resid), np.bincount(inv)
    loo_n = counts[inv] - 1
    loo = np.where(loo_n > 0, (sums[inv] - resid) / np.maximum(loo_n, 1), 0.0)
    return base + loo


BASELINES = {"global mean": global_mean, "per-player mean": player_mean, "per-map agent mean": map_agent_mean,
             "player mean + agent map effect": player_plus_agent_map}
"""Baseline name -> predictor, in the order reports list them."""
