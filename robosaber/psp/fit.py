"""Fit a DeepFM on quantile-normalised scores and predict (player, map) pairs.

Training follows the paper (Sec. 6, Table 1): RAdam with learning rate 1e-3, full-batch gradient
steps (one step per epoch), MSE on quantile-normalised scores. Fits are seeded and do not disturb
torch's global random state.

Scales (``FitConfig.scale``). With ``"split"`` (the default) human rows are normalised through the
distribution of the *human training scores only* (:func:`row_scales`) -- the truth scale every
evaluation of the same map split shares, whatever agent runs a configuration adds -- and agent rows
through the distribution of the agent training scores, their own scale (agents far above or below
the humans, or scored with another rule such as r_TS, do not distort the humans' scale). ``"pooled"``
is the old single normaliser over every training row.

Offset (``FitConfig.offset``). Each player's mean normalised training score is an offset the model
adds its output to: the DeepFM learns only deviations from the per-player mean (a map's effect and
the player x map interaction), so with heavy weight decay it falls back to the per-player mean
baseline and anything better is what the agents' scores taught it.

Linear-yardstick offset (``FitConfig.yardstick``, needs ``offset``). The model is a DeepFM *with a
linear-yardstick offset*: prediction = player mean + ``slope`` x the map's agent effect + ``blend`` x
DeepFM output (:class:`Yardstick`, :func:`fit_yardstick`).

* The map's agent effect is the agents' mean normalised score on the map minus their mean over every
  map (:func:`agent_map_effect`; 0 on a map no agent played).
* ``slope`` is, for human players, the least-squares slope of the human training rows' residuals
  (score minus own mean) on that effect, times a shrinkage factor in [0, 1] chosen by
  leave-one-map-out cross-validation on the human training maps (:func:`cv_shrink`,
  ``FitConfig.yardstick_shrink``); for agents it is 1 (the effect *is* their mean deviation). So the
  linear baseline ``player mean + agent map effect`` is inside the model structurally, and the
  network learns only what is left: the player x map interaction the agents' individual scores
  reveal (which agents a player resembles on which maps).
* On small data that residual can hurt, so ``blend`` (``FitConfig.blend``; 1 without early stopping)
  is the least-squares weight in [0, 1] of the network's output on the residuals of inner validation
  rows: the human rows of half of the early-stopping validation maps, disjoint from the half early
  stopping selects the epoch on (judged on the maps the epoch was chosen on, the residual looks
  better than it is). The network's deep head starts at zero, so the untrained state (the linear
  part plus the small FM term of the initial embeddings) is a candidate early stopping may keep.

Everything is fitted on the training rows -- the slope and its shrinkage on the human training rows,
the blend on inner validation maps -- never on the maps a caller holds out. Without agent signal
(agent scores unrelated to the maps, as the protocol's shuffled control) the shrinkage and the blend
come out near 0, and the model falls back to about the per-player mean.

Early stopping (``early_stopping_patience``) validates on held-out *human maps* by default: the human
rows of a random ``validation_fraction`` of the human training maps (agent rows stay in training, as
they do for novel maps), which is the prediction task itself; ``validation="rows"`` holds out random
rows instead.

Predictions are in the normalised space of the human training scores;
:meth:`FittedPSP.predict_scores` maps them back to score units through that distribution.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pyarrow as pa
import torch

from robosaber.errors import InputError
from robosaber.psp.data import HUMAN
from robosaber.psp.deepfm import DeepFM
from robosaber.psp.quantile import QuantileNormaliser
from robosaber.psp.tables import TableLike, as_str, columns
from robosaber.run_support import torch_threads


@dataclass(frozen=True)
class FitConfig:
    """DeepFM and training settings; defaults are the paper's where it gives them.

    ``epochs`` is the number of full-batch steps (the paper does not state it). With
    ``early_stopping_patience`` set, ``validation_fraction`` of the training rows are held out and
    training stops after that many epochs without a lower validation MSE, keeping the best weights.
    ``fields`` names the categorical columns of the training table used as model fields.
    ``threads`` is torch's intra-op thread count while fitting and predicting (restored afterwards;
    ``None`` leaves torch's setting alone). One thread is the default because the tensors are small
    and, on a shared machine, OpenMP workers spinning for busy cores made a fit 13x slower with two
    threads than with one (2-core VM, load ~8); raise it on a dedicated machine.
    ``scale``, ``offset``, ``yardstick``, ``yardstick_shrink``, ``blend`` and ``validation``: see the
    module docstring. ``weight_decay`` is RAdam's L2 penalty (per unit of squared weight).
    """

    embed_dim: int = 16
    mlp_dims: tuple[int, ...] = (8, 8)
    dropout: float = 0.5
    lr: float = 1e-3
    weight_decay: float = 0.0
    epochs: int = 2000
    early_stopping_patience: int | None = None
    validation_fraction: float = 0.1
    validation: Literal["human_maps", "rows"] = "human_maps"
    scale: Literal["split", "pooled"] = "split"
    offset: bool = True
    yardstick: bool = True
    yardstick_shrink: bool = True
    blend: bool = True
    fields: tuple[str, ...] = ("player", "map")
    device: str = "cpu"
    threads: int | None = 1

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise InputError("FitConfig", f"epochs must be >= 1, got {self.epochs}")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError("FitConfig", f"dropout must be in [0, 1), got {self.dropout}")
        if not 0.0 < self.validation_fraction < 1.0:
            raise InputError("FitConfig", f"validation_fraction must be in (0, 1), got {self.validation_fraction}")
        if len(self.fields) < 1:
            raise InputError("FitConfig", "need at least one field")
        if self.threads is not None and self.threads < 1:
            raise InputError("FitConfig", f"threads must be >= 1 or None, got {self.threads}")
        if self.scale not in ("split", "pooled") or self.validation not in ("human_maps", "rows"):
            raise InputError("FitConfig", f"unknown scale {self.scale!r} or validation {self.validation!r}")
        if self.weight_decay < 0:
            raise InputError("FitConfig", f"weight_decay must be >= 0, got {self.weight_decay}")


@dataclass(frozen=True)
class RowScales:
    """The normalisers of one training table: ``human`` (the truth scale: human training scores only)
    and ``agent`` (agent training scores; ``None`` when the table has no agent row or the scale is
    pooled, in which case ``human`` is fitted on every row)."""

    human: QuantileNormaliser
    agent: QuantileNormaliser | None = None


def human_mask(players: np.ndarray, source: np.ndarray | None = None) -> np.ndarray:
    """Rows that are human scores: ``source == "human"`` when the table has a ``source`` column, else
    player keys starting with ``"human:"``; a table with neither (e.g. bare player ids) is all human."""
    if source is not None:
        mask = np.asarray([str(x) == "human" for x in source.tolist()], dtype=bool)
    else:
        mask = np.asarray([str(p).startswith(HUMAN) for p in players.tolist()], dtype=bool)
    return mask if mask.any() else np.ones(len(players), dtype=bool)


def row_scales(scores: np.ndarray, human: np.ndarray, scale: str = "split") -> tuple[RowScales, np.ndarray]:
    """(the normalisers, each row's normalised score) of training scores ``scores`` with human mask ``human``."""
    scores = np.asarray(scores, dtype=np.float64)
    if scale == "pooled" or human.all():
        norm = QuantileNormaliser.fit(scores)
        return RowScales(norm), norm.transform(scores)
    hn = QuantileNormaliser.fit(scores[human])
    an = QuantileNormaliser.fit(scores[~human])
    z = np.empty(len(scores))
    z[human] = hn.transform(scores[human])
    z[~human] = an.transform(scores[~human])
    return RowScales(hn, an), z


def normalised_rows(train_rows: TableLike, scale: str = "split") -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, RowScales]:
    """(columns ``player, map, score[, source]``, normalised scores, human mask, scales) of a training table."""
    cols = columns(train_rows, ["player", "map", "score"], source="train_rows", numeric=["score"], optional=["source"])
    human = human_mask(as_str(cols["player"]), cols.get("source"))
    scales, z = row_scales(cols["score"], human, scale)
    return cols, z, human, scales


def group_means(keys: np.ndarray, z: np.ndarray) -> dict[str, float]:
    """The mean of ``z`` per key (of players: the per-player-mean offset; of maps: map means)."""
    uniq, inv = np.unique(keys.astype(str), return_inverse=True)
    return dict(zip(uniq.tolist(), (np.bincount(inv, weights=z) / np.bincount(inv)).tolist()))


def agent_map_effect(maps: np.ndarray, z: np.ndarray, human: np.ndarray) -> dict[str, float]:
    """Each map's agent effect: the agents' mean normalised score on it minus their mean over every
    agent row (empty without agent rows). Agent rows are on the agents' own scale, so the effect is in
    agent units; the yardstick's slope carries it to the humans' scale."""
    agent = ~human
    if not agent.any():
        return {}
    centre = float(z[agent].mean())
    return {m: v - centre for m, v in group_means(maps[agent], z[agent]).items()}


def ls_slope(effect: np.ndarray, resid: np.ndarray) -> float:
    """The least-squares slope (no intercept: residuals from own means are centred) of ``resid`` on ``effect``."""
    denom = float(effect @ effect)
    return float(effect @ resid) / denom if denom > 1e-12 else 0.0


def cv_shrink(effect: np.ndarray, resid: np.ndarray, maps: np.ndarray) -> float:
    """The shrinkage in [0, 1] of the slope by leave-one-map-out cross-validation on the human training
    rows: each map's rows are predicted with the slope of the other maps, and the factor is the
    least-squares weight of those predictions on the residuals (0 with fewer than two maps). An agent
    effect unrelated to the humans' map effects (e.g. shuffled agents) gets a factor near 0."""
    keys = maps.astype(str)
    uniq, inv = np.unique(keys, return_inverse=True)
    if len(uniq) < 2:
        return 0.0
    exy, exx = np.bincount(inv, weights=effect * resid), np.bincount(inv, weights=effect * effect)
    loo_xy, loo_xx = exy.sum() - exy, exx.sum() - exx
    slopes = np.where(loo_xx > 1e-12, loo_xy / np.maximum(loo_xx, 1e-12), 0.0)
    pred = slopes[inv] * effect
    denom = float(pred @ pred)
    return float(np.clip(float(pred @ resid) / denom, 0.0, 1.0)) if denom > 1e-12 else 0.0


@dataclass(frozen=True)
class Yardstick:
    """The linear part of the model: per-player offsets, each map's agent effect, the human slope on
    it (already multiplied by its cross-validated ``shrink``), and the agent players (slope 1).
    :meth:`of` gives the offset of (player, map) rows."""

    offsets: dict[str, float]
    map_effect: dict[str, float] = field(default_factory=dict)
    slope: float = 0.0
    agents: frozenset[str] = frozenset()
    shrink: float = 1.0

    def of(self, players: np.ndarray, maps: np.ndarray | None) -> np.ndarray:
        """Player offset + slope x map effect (agents: slope 1; a map without effect: 0)."""
        out = np.asarray([self.offsets[p] for p in players.tolist()], dtype=float)
        if not self.map_effect or maps is None:
            return out
        eff = np.asarray([self.map_effect.get(m, 0.0) for m in maps.astype(str).tolist()], dtype=float)
        slope = np.asarray([1.0 if p in self.agents else self.slope for p in players.tolist()], dtype=float)
        return out + slope * eff


def fit_yardstick(config: FitConfig, players: np.ndarray, maps: np.ndarray | None, z: np.ndarray,
                  human: np.ndarray) -> Yardstick | None:
    """The offsets of ``config`` (``None`` without ``offset``): player means, plus with ``yardstick``
    the agent map effect and the (with ``yardstick_shrink``: cross-validated, shrunk) least-squares
    slope of the human training rows' residuals on it."""
    if not config.offset:
        return None
    offsets = group_means(players, z)
    if not config.yardstick or maps is None or human.all():
        return Yardstick(offsets)
    effect = agent_map_effect(maps.astype(str), z, human)
    resid = z[human] - np.asarray([offsets[p] for p in players[human].tolist()])
    eff_h = np.asarray([effect.get(m, 0.0) for m in maps[human].astype(str).tolist()])
    agents = frozenset(str(p) for p in np.unique(players[~human].astype(str)).tolist())
    shrink = cv_shrink(eff_h, resid, maps[human]) if config.yardstick_shrink else 1.0
    return Yardstick(offsets, effect, shrink * ls_slope(eff_h, resid), agents, shrink)


@dataclass
class FittedPSP:
    """A trained model with its field vocabularies, score scales and player offsets.

    ``vocab[field]`` holds the sorted distinct keys of that field; ``normaliser`` is the truth scale
    (human training scores; every row when pooled), ``agent_normaliser`` the agents' own scale;
    ``offsets`` each player's mean normalised training score (empty without ``config.offset``) and
    ``yardstick`` the linear part (player offsets + slope x map effect; ``None`` without offsets),
    added to ``blend`` x the network's output; ``train_*`` keep the training rows (keys and normalised
    scores) for player profiles; ``history`` the per-epoch training loss; ``best_epoch`` the step whose
    weights were kept (-1: early stopping kept the untrained network).
    """

    model: DeepFM
    config: FitConfig
    seed: int
    vocab: dict[str, np.ndarray]
    normaliser: QuantileNormaliser
    train_player: np.ndarray
    train_map: np.ndarray
    train_z: np.ndarray
    history: list[float] = field(default_factory=list)
    best_epoch: int = -1
    agent_normaliser: QuantileNormaliser | None = None
    offsets: dict[str, float] = field(default_factory=dict)
    yardstick: Yardstick | None = None
    blend: float = 1.0

    def encode(self, pairs: TableLike, source: str = "predict_pairs") -> torch.Tensor:
        """Field indices (n, n_fields) of a table with the model's field columns; unknown keys raise."""
        cols = columns(pairs, list(self.config.fields), source=source)
        return _encode(cols, self.vocab, self.config.fields, source)

    def offset_of(self, pairs: TableLike) -> np.ndarray:
        """The linear part of the rows of ``pairs``: player offset + slope x map effect (zeros
        without offsets)."""
        if self.yardstick is None:
            return np.zeros(len(columns(pairs, [self.config.fields[0]], source="predict_pairs")[self.config.fields[0]]))
        cols = columns(pairs, ["player"], source="predict_pairs", optional=["map"])
        return self.yardstick.of(as_str(cols["player"]), as_str(cols["map"]) if "map" in cols else None)

    def predict_normal(self, pairs: TableLike) -> np.ndarray:
        """Predicted normalised scores (z) for the rows of ``pairs`` (columns as ``config.fields``)."""
        x = self.encode(pairs)
        if len(x) == 0:
            return np.zeros(0)
        self.model.eval()
        with torch.no_grad(), torch_threads(self.config.threads):
            out = self.model(x.to(self.config.device)).double().cpu().numpy()
        return self.blend * out + self.offset_of(pairs)

    def predict_scores(self, pairs: TableLike, reference: QuantileNormaliser | None = None) -> np.ndarray:
        """Predictions mapped back to score units through ``reference`` (default: the truth scale)."""
        z = self.predict_normal(pairs)
        if z.size == 0:
            return z
        return (reference or self.normaliser).inverse(z)


def _encode(cols: dict[str, np.ndarray], vocab: dict[str, np.ndarray], fields: Sequence[str], source: str) -> torch.Tensor:
    out = np.zeros((len(cols[fields[0]]), len(fields)), dtype=np.int64)
    for j, name in enumerate(fields):
        keys = as_str(cols[name]).astype(str)
        voc = vocab[name]
        idx = np.searchsorted(voc, keys)
        idx = np.clip(idx, 0, len(voc) - 1)
        unknown = voc[idx] != keys
        if np.any(unknown):
            examples = sorted(set(keys[unknown].tolist()))[:3]
            raise InputError(source, f"{int(unknown.sum())} row(s) with {name} unseen in training, e.g. {examples}")
        out[:, j] = idx
    return torch.from_numpy(out)


def _validation_split(config: FitConfig, rng: np.random.Generator, n: int, maps: np.ndarray | None,
                      human: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) row indices for early stopping (see the module docstring)."""
    if config.validation == "human_maps" and maps is not None and human.any() and not human.all():
        hmaps = np.unique(maps[human].astype(str))
        if len(hmaps) >= 2:
            n_val = min(len(hmaps) - 1, max(1, int(round(config.validation_fraction * len(hmaps)))))
            held = set(rng.permutation(hmaps)[:n_val].tolist())
            val = human & np.asarray([m in held for m in maps.astype(str).tolist()], dtype=bool)
            return np.flatnonzero(~val), np.flatnonzero(val)
    perm = rng.permutation(n)
    n_val = max(1, int(round(config.validation_fraction * n)))
    if n - n_val < 2:
        raise InputError("train_rows", f"{n} rows are too few to hold out a validation set")
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def _halve_by_map(val_idx: np.ndarray, maps: np.ndarray | None, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(early-stopping rows, blend rows): the validation rows split by map into two disjoint halves,
    so the blend is judged on maps the chosen epoch was not selected on (selecting the epoch on the
    same rows makes the residual look better there than it is). Both are all of ``val_idx`` when it
    spans fewer than two maps."""
    if maps is None:
        return val_idx, val_idx
    vmaps = np.unique(maps[val_idx].astype(str))
    if len(vmaps) < 2:
        return val_idx, val_idx
    blend_maps = set(rng.permutation(vmaps)[: len(vmaps) // 2].tolist())
    in_blend = np.asarray([m in blend_maps for m in maps[val_idx].astype(str).tolist()], dtype=bool)
    return val_idx[~in_blend], val_idx[in_blend]


def _train(model: DeepFM, config: FitConfig, x: torch.Tensor, y: torch.Tensor,
           split: tuple[np.ndarray, np.ndarray] | None) -> tuple[list[float], int]:
    """Full-batch RAdam steps with optional early stopping; returns (loss history, best epoch)."""
    dev = config.device
    train_idx = val_idx = None
    if split is not None:
        train_idx, val_idx = (torch.from_numpy(a).to(dev) for a in split)
    xt = x if train_idx is None else x[train_idx]
    yt = y if train_idx is None else y[train_idx]
    opt = torch.optim.RAdam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    losses = torch.zeros(config.epochs, device=dev)  # read once at the end: no per-step sync
    n_done = 0
    best_val, best_epoch, best_state, waited = float("inf"), -1, None, 0
    if val_idx is not None:  # the untrained model (a residual of about 0) is a candidate too
        model.eval()
        with torch.no_grad():
            best_val = float(torch.nn.functional.mse_loss(model(x[val_idx]), y[val_idx]))
        best_state = copy.deepcopy(model.state_dict())
    for epoch in range(config.epochs):
        model.train()
        opt.zero_grad(set_to_none=True)
        loss = torch.nn.functional.mse_loss(model(xt), yt)
        loss.backward()
        opt.step()
        losses[epoch] = loss.detach()
        n_done = epoch + 1
        if val_idx is not None:
            model.eval()
            with torch.no_grad():
                val = float(torch.nn.functional.mse_loss(model(x[val_idx]), y[val_idx]))
            if val < best_val:
                best_val, best_epoch, waited = val, epoch, 0
                best_state = copy.deepcopy(model.state_dict())
            else:
                waited += 1
                if waited >= config.early_stopping_patience:
                    break
    if best_state is not None:
        model.load_state_dict(best_state)
    else:
        best_epoch = n_done - 1
    return losses[:n_done].cpu().tolist(), best_epoch


def residual_blend(model: DeepFM, x: torch.Tensor, y: torch.Tensor, val_idx: np.ndarray, human: np.ndarray) -> float:
    """The least-squares weight in [0, 1] of the network's output on the validation rows' residual
    targets (their human rows, the novel-map task; every validation row when none is human)."""
    rows = val_idx[human[val_idx]] if human[val_idx].any() else val_idx
    model.eval()
    with torch.no_grad():
        out = model(x[torch.from_numpy(rows).to(x.device)]).double().cpu().numpy()
    target = y[torch.from_numpy(rows).to(y.device)].double().cpu().numpy()
    denom = float(out @ out)
    return float(np.clip(float(out @ target) / denom, 0.0, 1.0)) if denom > 1e-12 else 0.0


def fit(train_rows: TableLike, config: FitConfig = FitConfig(), seed: int = 0) -> FittedPSP:
    """Train a DeepFM on ``train_rows`` (columns ``config.fields`` + ``score``, optionally ``source``)."""
    cols = columns(train_rows, [*config.fields, "score"], source="train_rows", numeric=["score"], optional=["source"])
    n = len(cols["score"])
    if n < 2:
        raise InputError("train_rows", f"need at least 2 training rows, got {n}")
    if config.offset and "player" not in cols:
        raise InputError("FitConfig", "offset=True needs a 'player' field")
    vocab = {name: np.unique(as_str(cols[name]).astype(str)) for name in config.fields}
    x = _encode(cols, vocab, config.fields, "train_rows")
    players = as_str(cols["player"]) if "player" in cols else np.zeros(0, dtype=object)
    maps = as_str(cols["map"]) if "map" in cols else None
    human = human_mask(players, cols.get("source")) if len(players) else np.ones(n, dtype=bool)
    scales, z = row_scales(cols["score"], human, config.scale)
    yard = fit_yardstick(config, players, maps, z, human)
    target = z - yard.of(players, maps) if yard is not None else z
    y = torch.from_numpy(target.astype(np.float32))

    device = torch.device(config.device)
    fork = [device.index or 0] if device.type == "cuda" else []
    blend = 1.0
    with torch.random.fork_rng(devices=fork), torch_threads(config.threads):
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        model = DeepFM([len(vocab[f]) for f in config.fields], config.embed_dim, config.mlp_dims, config.dropout)
        model.to(config.device)
        split = blend_idx = None
        if config.early_stopping_patience is not None:
            split = _validation_split(config, rng, n, maps, human)
            if config.blend:
                stop_idx, blend_idx = _halve_by_map(split[1], maps, rng)
                split = (split[0], stop_idx)
        xd, yd = x.to(config.device), y.to(config.device)
        history, best_epoch = _train(model, config, xd, yd, split)
        if blend_idx is not None:
            blend = residual_blend(model, xd, yd, blend_idx, human)
    model.eval()
    return FittedPSP(
        model=model,
        config=config,
        seed=seed,
        vocab=vocab,
        normaliser=scales.human,
        train_player=players,
        train_map=maps if maps is not None else np.zeros(0, dtype=object),
        train_z=z,
        history=history,
        best_epoch=best_epoch,
        agent_normaliser=scales.agent,
        offsets=yard.offsets if yard is not None else {},
        yardstick=yard,
        blend=blend,
    )


def fit_predict(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig = FitConfig(), seed: int = 0) -> np.ndarray:
    """Fit on ``train_rows`` and return normalised-score predictions for the rows of ``predict_pairs``."""
    return fit(train_rows, config, seed).predict_normal(predict_pairs)


def pairs_table(players: Sequence[str], maps: Sequence[str]) -> pa.Table:
    """A ``player, map`` table (keys as strings) for :meth:`FittedPSP.predict_normal`."""
    return pa.table({"player": pa.array([str(p) for p in players], pa.string()), "map": pa.array([str(m) for m in maps], pa.string())})
