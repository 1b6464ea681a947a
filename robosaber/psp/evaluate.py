"""Score a predictor on the novel maps: MSE and Pearson r, with standard errors over repeated fits.

The protocol of paper Sec. 6: train on human scores of the human maps plus agent scores of all maps,
predict the human players' scores on the novel maps, and compare in the truth scale of the split: the
quantile-normalised space of the human training scores only (:func:`robosaber.psp.fit.row_scales`),
the same for every configuration of agent runs trained on the same split. Each fit uses a different seed; the reported standard error is the standard
deviation over fits divided by sqrt(n_fits) (0 for a single fit or a deterministic predictor).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.data import MapSplit, SeedMode, target_pairs, training_rows
from robosaber.psp.fit import FitConfig, fit_predict, normalised_rows
from robosaber.psp.quantile import QuantileNormaliser
from robosaber.psp.tables import TableLike

Predictor = Callable[[pa.Table, pa.Table, FitConfig, int], np.ndarray]
"""``(train_rows, predict_pairs, config, seed) -> normalised predictions``, like :func:`fit_predict`."""


@dataclass(frozen=True)
class Evaluation:
    """Metrics over ``n_fits`` fits on ``n_pairs`` held-out (player, novel map) pairs."""

    mse: float
    mse_se: float
    pearson_r: float
    pearson_r_se: float
    n_fits: int
    n_pairs: int
    per_fit_mse: tuple[float, ...]
    per_fit_r: tuple[float, ...]


def pearson_r(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation; NaN when either side is constant."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or np.all(a == a[0]) or np.all(b == b[0]):
        return float("nan")
    da, db = a - a.mean(), b - b.mean()
    denom = np.sqrt((da * da).sum() * (db * db).sum())
    return float((da * db).sum() / denom)


def standard_error(values: Sequence[float]) -> float:
    """Standard error of the mean: ``sd(ddof=1) / sqrt(n)``; 0 for fewer than two values."""
    v = np.asarray(values, float)
    return float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


def truth_scale(train: TableLike, config: FitConfig = FitConfig()) -> QuantileNormaliser:
    """The truth scale of a training table: the normaliser of its human rows (every row when pooled)."""
    return normalised_rows(train, config.scale)[3].human


def evaluate_rows(
    train: pa.Table,
    targets: pa.Table,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0, 1, 2, 3, 4),
    predictor: Predictor = fit_predict,
) -> tuple[Evaluation, np.ndarray, np.ndarray]:
    """Evaluate on prepared tables; also returns the truth z and the mean prediction over fits."""
    if targets.num_rows == 0:
        raise InputError("evaluate", "no held-out pairs (no human scores on novel maps by training players)")
    if len(fit_seeds) == 0:
        raise InputError("evaluate", "need at least one fit seed")
    truth = truth_scale(train, config).transform(targets.column("score").to_numpy())
    pairs = targets.select(["player", "map"])
    mses, rs, preds = [], [], []
    for s in fit_seeds:
        p = np.asarray(predictor(train, pairs, config, int(s)), dtype=float)
        preds.append(p)
        mses.append(float(np.mean((p - truth) ** 2)))
        rs.append(pearson_r(p, truth))
    ev = Evaluation(
        mse=float(np.mean(mses)),
        mse_se=standard_error(mses),
        pearson_r=float(np.mean(rs)),
        pearson_r_se=standard_error(rs),
        n_fits=len(mses),
        n_pairs=targets.num_rows,
        per_fit_mse=tuple(mses),
        per_fit_r=tuple(rs),
    )
    return ev, truth, np.mean(preds, axis=0)


def evaluate(
    human_scores: TableLike,
    agent_scores: TableLike,
    split: MapSplit,
    config: FitConfig = FitConfig(),
    *,
    fit_seeds: Sequence[int] = (0, 1, 2, 3, 4),
    agent_runs: TableLike | None = None,
    seeds: SeedMode = "average",
    predictor: Predictor = fit_predict,
) -> Evaluation:
    """MSE and Pearson r of ``predictor`` on the humans' scores of ``split.novel_maps``.

    ``agent_runs`` selects the Robo-Saber runs used in training (see
    :func:`robosaber.psp.data.select_agent_runs`); ``seeds`` says whether runs of one variant are
    averaged per map or kept as separate rows.
    """
    train = training_rows(human_scores, agent_scores, split, agent_runs=agent_runs, seeds=seeds)
    targets = target_pairs(human_scores, split, train)
    return evaluate_rows(train, targets, config, fit_seeds=fit_seeds, predictor=predictor)[0]
