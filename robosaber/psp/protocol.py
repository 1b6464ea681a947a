"""The novel-map protocol: repeated map splits x fit seeds, paired bootstrap intervals, controls.

One *split* holds out a random ``held_out_fraction`` of the maps humans played (whole songs when map
keys are ``<hash>|<characteristic>/<difficulty>``: every difficulty of a held-out song is held out);
the other human-played maps are the split's human maps, and maps nobody played are novel in every
split. On each split every method trains on the human scores of the human maps plus the agent scores
of every map, and predicts the held-out humans' scores on the held-out maps. All methods of a split
share one truth scale -- the quantile normaliser of that split's human training scores
(:func:`robosaber.psp.evaluate.truth_scale`) -- so MSEs of baselines and of every ablation step
compare directly.

Methods (:class:`Method`): a predictor (the DeepFM or a baseline) with the agent runs it trains on,
optionally with the agents' map labels *shuffled* (one random permutation of the maps, the same for
every agent: the agents' structure is kept, its link to the maps broken -- a negative control that
must not beat the per-player mean), or the headroom *oracle* (player mean + the other held-out
players' mean residual on the map, :func:`robosaber.psp.baselines.player_plus_true_map`), which
reads the truth and bounds what a map effect can add.

Uncertainty (:func:`summarise`). The point estimate is the MSE over every (split, held-out pair) row,
each row's squared error averaged over fit seeds. Intervals come from a two-way paired bootstrap:
players and maps are resampled independently with replacement (a row's weight is the product of its
player's and its map's draw counts), the same draws for every method, so the interval of the
difference of two methods' MSEs accounts for both being measured on the same players and maps.
``standard_error`` is the SD over (split, fit seed) fits / sqrt(fits), as in the paper's Fig. 6.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.baselines import player_mean, player_plus_true_map
from robosaber.psp.data import MapSplit, SeedMode, target_pairs, training_rows
from robosaber.psp.evaluate import Predictor, pearson_r, standard_error, truth_scale
from robosaber.psp.fit import FitConfig, fit_predict
from robosaber.psp.tables import TableLike, as_str, columns

REFERENCE = "per-player mean"
"""The method every other is compared with (the offset the DeepFM must improve on)."""

METRICS_SCHEMA = pa.schema([
    ("experiment", pa.string()), ("configuration", pa.string()), ("metric", pa.string()), ("value", pa.float64()),
    ("standard_error", pa.float64()), ("n_fits", pa.int64()), ("n_pairs", pa.int64()), ("ci_low", pa.float64()),
    ("ci_high", pa.float64()), ("n_splits", pa.int64()),
])


@dataclass(frozen=True)
class ProtocolConfig:
    """Splits, fits and bootstrap of the protocol (see the module docstring).

    ``held_out_fraction``: share of the human-played map groups held out per split;
    ``n_boot`` bootstrap draws; ``level`` the interval's coverage; ``seed`` the splits' and the
    bootstrap's random stream.
    """

    n_splits: int = 5
    held_out_fraction: float = 0.3
    fit_seeds: tuple[int, ...] = (0, 1)
    n_boot: int = 2000
    level: float = 0.95
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_splits < 1 or not self.fit_seeds:
            raise InputError("ProtocolConfig", "need at least one split and one fit seed")
        if not 0.0 < self.held_out_fraction < 1.0 or not 0.0 < self.level < 1.0:
            raise InputError("ProtocolConfig", "held_out_fraction and level must lie in (0, 1)")


@dataclass(frozen=True)
class Method:
    """One row of a comparison: ``predictor`` trained on ``agent_runs`` (``None``: every run).

    ``deterministic`` predictors are fitted once per split; ``shuffle`` permutes the agents' map
    labels; ``oracle`` ignores ``predictor`` and computes the headroom row; ``config`` replaces the
    study's fit settings for this method (e.g. another embedding size).
    """

    name: str
    predictor: Predictor | None = fit_predict
    agent_runs: TableLike | None = None
    seeds: SeedMode = "average"
    deterministic: bool = False
    shuffle: bool = False
    oracle: bool = False
    config: FitConfig | None = None


@dataclass
class StudyResult:
    """Per-row predictions of every method on every split, plus per-fit metrics.

    ``pairs``: ``split, method, player, map, truth_z, pred_z, sq_err`` (``pred_z`` the mean and
    ``sq_err`` the mean squared error over the method's fit seeds); ``fit_mse`` / ``fit_r``: per
    method, the MSE and Pearson r of each (split, fit seed); ``n_splits`` the splits scored.
    """

    pairs: pa.Table
    methods: list[str]
    n_splits: int
    fit_mse: dict[str, list[float]] = field(default_factory=dict)
    fit_r: dict[str, list[float]] = field(default_factory=dict)
    #: splits without a held-out human score by a player seen in training (not scored)
    skipped_splits: list[int] = field(default_factory=list)


def map_group(map_key: str) -> str:
    """The song a map key belongs to: the part before ``|`` (the whole key without one)."""
    return str(map_key).split("|", 1)[0]


def repeated_splits(human_scores: TableLike, all_maps: Sequence[Any], cfg: ProtocolConfig) -> list[MapSplit]:
    """``cfg.n_splits`` random splits of the human-played map groups (see the module docstring)."""
    cols = columns(human_scores, ["map_id"], source="human_scores")
    played = sorted(set(as_str(cols["map_id"]).tolist()))
    everything = set(played) | {str(m) for m in all_maps}
    groups = sorted({map_group(m) for m in played})
    if len(groups) < 2:
        raise InputError("repeated_splits", f"need at least 2 human-played songs to hold some out, got {len(groups)}")
    n_out = min(len(groups) - 1, max(1, int(round(cfg.held_out_fraction * len(groups)))))
    rng = np.random.default_rng([int(cfg.seed), 0x5B11])
    out = []
    for _ in range(cfg.n_splits):
        held = set(rng.permutation(groups)[:n_out].tolist())
        human = frozenset(m for m in played if map_group(m) not in held)
        out.append(MapSplit(human_maps=human, novel_maps=frozenset(everything - human)))
    return out


def shuffle_agent_maps(agent_scores: TableLike, seed: int) -> pa.Table:
    """Agent scores with their map labels permuted (one permutation of the maps for every agent)."""
    a = columns(agent_scores, ["agent_id", "map_id", "seed", "score"], source="agent_scores", numeric=["score"])
    maps = as_str(a["map_id"])
    uniq = np.unique(maps.astype(str))
    rng = np.random.default_rng([int(seed), 0x5F0F])
    perm = uniq[rng.permutation(len(uniq))]
    if len(uniq) > 1 and np.all(perm == uniq):
        perm = np.roll(uniq, 1)
    relabel = dict(zip(uniq.tolist(), perm.tolist()))
    return pa.table({"agent_id": pa.array(as_str(a["agent_id"]).tolist(), pa.string()),
                     "map_id": pa.array([relabel[m] for m in maps.tolist()], pa.string()),
                     "seed": pa.array(a["seed"].astype(np.int64)), "score": pa.array(a["score"], pa.float64())})


def _method_preds(m: Method, train: pa.Table, pairs: pa.Table, truth: np.ndarray, config: FitConfig,
                  seeds: Sequence[int]) -> list[np.ndarray]:
    if m.oracle:
        return [player_plus_true_map(train, pairs, truth, config)]
    assert m.predictor is not None
    use = seeds[:1] if m.deterministic else seeds
    return [np.asarray(m.predictor(train, pairs, config, int(s)), dtype=float) for s in use]


def run_study(human_scores: TableLike, agent_scores: TableLike, splits: Sequence[MapSplit], methods: Sequence[Method],
              config: FitConfig = FitConfig(), *, fit_seeds: Sequence[int] = (0, 1), shuffle_seed: int = 0,
              on_split: Callable[[int], None] | None = None) -> StudyResult:
    """Every method on every split (see the module docstring); ``on_split(i)`` after each split."""
    if not methods:
        raise InputError("run_study", "no methods")
    shuffled = shuffle_agent_maps(agent_scores, shuffle_seed) if any(m.shuffle for m in methods) else None
    recs: dict[str, list] = {k: [] for k in ("split", "method", "player", "map", "truth_z", "pred_z", "sq_err")}
    res = StudyResult(pa.table({}), [m.name for m in methods], len(splits))
    for si, split in enumerate(splits):
        cache: dict[tuple[int, bool, str], pa.Table] = {}
        base = training_rows(human_scores, agent_scores, split)
        targets = target_pairs(human_scores, split, base)
        if targets.num_rows == 0:  # nothing to score on this split (tiny corpora): skip it
            res.skipped_splits.append(si)
            continue
        truth = truth_scale(base, config).transform(targets.column("score").to_numpy())
        pairs = targets.select(["player", "map"])
        for m in methods:
            key = (id(m.agent_runs), m.shuffle, m.seeds)
            if key not in cache:
                cache[key] = training_rows(human_scores, shuffled if m.shuffle else agent_scores, split,
                                           agent_runs=m.agent_runs, seeds=m.seeds)
            preds = _method_preds(m, cache[key], pairs, truth, m.config or config, fit_seeds)
            res.fit_mse.setdefault(m.name, []).extend(float(np.mean((p - truth) ** 2)) for p in preds)
            res.fit_r.setdefault(m.name, []).extend(pearson_r(p, truth) for p in preds)
            n = len(truth)
            recs["split"] += [si] * n
            recs["method"] += [m.name] * n
            recs["player"] += targets.column("player").to_pylist()
            recs["map"] += targets.column("map").to_pylist()
            recs["truth_z"] += truth.tolist()
            recs["pred_z"] += np.mean(preds, axis=0).tolist()
            recs["sq_err"] += np.mean([(p - truth) ** 2 for p in preds], axis=0).tolist()
        if on_split is not None:
            on_split(si)
    if len(res.skipped_splits) == len(splits):
        raise InputError("run_study", "no split has a held-out human score by a player seen in training")
    res.n_splits = len(splits) - len(res.skipped_splits)
    res.pairs = pa.table(recs)
    return res


def _bootstrap_mse(result: StudyResult, cfg: ProtocolConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """(point MSE per method, bootstrap MSE draws (n_boot, n_methods), rows per method)."""
    t = result.pairs
    methods = result.methods
    method = np.asarray(t.column("method").to_pylist(), dtype=object)
    first = method == methods[0]
    players = np.asarray(t.column("player").to_pylist(), dtype=object)[first]
    maps = np.asarray(t.column("map").to_pylist(), dtype=object)[first]
    sq = np.asarray(t.column("sq_err").to_numpy(), dtype=float)
    se = np.stack([sq[method == name] for name in methods], axis=1)  # rows in the same order per method
    _, pi = np.unique(players.astype(str), return_inverse=True)
    _, mi = np.unique(maps.astype(str), return_inverse=True)
    rng = np.random.default_rng([int(cfg.seed), 0xB007])
    n_p, n_m = pi.max() + 1, mi.max() + 1
    draws = np.empty((cfg.n_boot, len(methods)))
    for b0 in range(0, cfg.n_boot, 500):
        nb = min(500, cfg.n_boot - b0)
        wp = np.stack([np.bincount(rng.integers(0, n_p, n_p), minlength=n_p) for _ in range(nb)])
        wm = np.stack([np.bincount(rng.integers(0, n_m, n_m), minlength=n_m) for _ in range(nb)])
        w = (wp[:, pi] * wm[:, mi]).astype(float)
        tot = w.sum(axis=1, keepdims=True)
        draws[b0:b0 + nb] = (w @ se) / np.where(tot > 0, tot, 1.0)
        draws[b0:b0 + nb][tot[:, 0] == 0] = np.nan
    return se.mean(axis=0), draws, se.shape[0]


def _ci(x: np.ndarray, level: float) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    return float(np.quantile(x, a)), float(np.quantile(x, 1.0 - a))


def _row(experiment: str, conf: str, metric: str, value: float, se: float | None, n_fits: int, n_pairs: int,
         ci: tuple[float, float] | None, n_splits: int) -> dict[str, Any]:
    return {"experiment": experiment, "configuration": conf, "metric": metric, "value": value, "standard_error": se,
            "n_fits": n_fits, "n_pairs": n_pairs, "ci_low": None if ci is None else ci[0],
            "ci_high": None if ci is None else ci[1], "n_splits": n_splits}


def summarise(result: StudyResult, experiment: str, cfg: ProtocolConfig = ProtocolConfig(),
              reference: str | None = REFERENCE) -> pa.Table:
    """Tidy rows (:data:`METRICS_SCHEMA`): per method ``mse`` and ``pearson_r``, and for each method
    other than ``reference`` (when it is one of them) ``mse_minus_reference`` and
    ``mse_ratio_to_reference`` with paired bootstrap intervals over players and maps."""
    point, draws, n_rows = _bootstrap_mse(result, cfg)
    rows: list[dict[str, Any]] = []
    ref = result.methods.index(reference) if reference in result.methods else None
    for j, name in enumerate(result.methods):
        n_fits = len(result.fit_mse[name])
        rs = [r for r in result.fit_r[name] if not math.isnan(r)]
        rows.append(_row(experiment, name, "mse", float(point[j]), standard_error(result.fit_mse[name]), n_fits, n_rows,
                         _ci(draws[:, j], cfg.level), result.n_splits))
        rows.append(_row(experiment, name, "pearson_r", float(np.mean(rs)) if rs else float("nan"),
                         standard_error(rs), n_fits, n_rows, _ci(np.asarray(rs), cfg.level) if len(rs) > 1 else None,
                         result.n_splits))
        if ref is not None and j != ref:
            rows.append(_row(experiment, name, "mse_minus_reference", float(point[j] - point[ref]), float("nan"), n_fits, n_rows,
                             _ci(draws[:, j] - draws[:, ref], cfg.level), result.n_splits))
            # a draw whose reference MSE is 0 (tiny corpora) has no ratio: _ci leaves it out
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio, ratio_draws = point[j] / point[ref], draws[:, j] / draws[:, ref]
            rows.append(_row(experiment, name, "mse_ratio_to_reference", float(ratio), float("nan"), n_fits,
                             n_rows, _ci(ratio_draws, cfg.level), result.n_splits))
    return pa.Table.from_pylist(rows, schema=METRICS_SCHEMA)


def baseline_methods(baselines: dict[str, Predictor], *, shuffled_control: bool = True, headroom: bool = True) -> list[Method]:
    """The baselines experiment's methods: the baselines, the DeepFM, the shuffled control, the headroom."""
    out = [Method(name, p, deterministic=True) for name, p in baselines.items()]
    out.append(Method("DeepFM"))
    if shuffled_control:
        out.append(Method("DeepFM, agent scores shuffled across maps", shuffle=True))
    if headroom:
        out.append(Method("headroom: player mean + true held-out map mean", predictor=None, oracle=True))
    return out


def ablation_methods(steps: Sequence[Any], runs_of: Callable[[Any], TableLike]) -> list[Method]:
    """The Fig. 6 methods: the per-player mean (reference, no agents needed) then one DeepFM per step."""
    out = [Method(REFERENCE, player_mean, deterministic=True)]
    out += [Method(s.name, agent_runs=runs_of(s), seeds=s.seeds) for s in steps]
    return out


def verdict(table: pa.Table, method: str = "DeepFM", reference: str = REFERENCE, ratio_bar: float = 0.9) -> str:
    """One plain sentence on whether ``method`` beats ``reference``: the MSEs, the difference with its
    interval, and whether the ratio is below ``ratio_bar`` with the interval of the difference below zero."""
    rows = {(r["configuration"], r["metric"]): r for r in table.to_pylist()}
    m, ref, d = rows.get((method, "mse")), rows.get((reference, "mse")), rows.get((method, "mse_minus_reference"))
    if m is None or ref is None or d is None:
        return f"{method} vs {reference}: not measured"
    ratio = m["value"] / ref["value"] if ref["value"] else float("nan")
    beats = d["ci_high"] is not None and d["ci_high"] < 0 and ratio < ratio_bar
    level = "95%"
    text = (f"{method} novel-map MSE {m['value']:.3f} vs {reference} {ref['value']:.3f} (ratio {ratio:.2f}); "
            f"difference {d['value']:+.3f}, {level} interval [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}] over players and maps, "
            f"{m['n_splits']} map splits x fit seeds, {m['n_pairs']} held-out rows. ")
    if beats:
        return text + f"{method} beats {reference}."
    if d["ci_low"] is not None and d["ci_low"] > 0:
        return text + f"{method} is WORSE than {reference}: the agents' scores do not help here."
    return text + f"{method} does NOT beat {reference} (the interval includes zero or the ratio is above {ratio_bar})."


def select_methods(result: StudyResult, names: dict[str, str]) -> StudyResult:
    """A sub-study of ``result``: ``{new name: method name}`` in order (a method may appear under
    another name, e.g. the full-population ablation step as the ``"DeepFM"`` fits)."""
    t = result.pairs
    method = np.asarray(t.column("method").to_pylist(), dtype=object)
    parts = []
    for new, old in names.items():
        if old not in result.methods:
            raise InputError("select_methods", f"no method {old!r} in the study")
        idx = np.flatnonzero(method == old)
        part = t.take(pa.array(idx))
        parts.append(part.set_column(part.schema.get_field_index("method"), "method", pa.array([new] * len(idx), pa.string())))
    out = StudyResult(pa.concat_tables(parts), list(names), result.n_splits)
    out.fit_mse = {new: result.fit_mse[old] for new, old in names.items()}
    out.fit_r = {new: result.fit_r[old] for new, old in names.items()}
    return out


def scatter_table(result: StudyResult, method: str = "DeepFM", split: int | None = None) -> pa.Table:
    """Fig. 5 data of one split (default: the first scored): ``player, map, predicted, truth``
    (schema metadata: ``pearson_r``)."""
    t = result.pairs
    if split is None:
        split = min(t.column("split").to_pylist())
    keep = [i for i, (m, s) in enumerate(zip(t.column("method").to_pylist(), t.column("split").to_pylist()))
            if m == method and s == split]
    sub = t.take(pa.array(keep, pa.int64()))
    out = pa.table({"player": sub.column("player"), "map": sub.column("map"),
                    "predicted": sub.column("pred_z"), "truth": sub.column("truth_z")})
    r = pearson_r(np.asarray(out.column("predicted").to_numpy(), float), np.asarray(out.column("truth").to_numpy(), float))
    return out.replace_schema_metadata({"pearson_r": repr(r)})
