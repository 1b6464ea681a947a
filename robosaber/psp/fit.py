"""Fit a DeepFM on quantile-normalised scores and predict (player, map) pairs.

Training follows the paper (Sec. 6, Table 1): RAdam with learning rate 1e-3, full-batch gradient
steps (one step per epoch), MSE on scores quantile-normalised through the pooled training-score
distribution. Early stopping on a held-out fraction of the training rows is optional. Fits are
seeded and do not disturb torch's global random state.

Predictions are in the normalised (standard-normal) space; :meth:`FittedPSP.predict_scores` maps
them back to score units through the training distribution (or another reference).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import torch

from robosaber.errors import InputError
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
    """

    embed_dim: int = 16
    mlp_dims: tuple[int, ...] = (8, 8)
    dropout: float = 0.5
    lr: float = 1e-3
    weight_decay: float = 0.0
    epochs: int = 2000
    early_stopping_patience: int | None = None
    validation_fraction: float = 0.1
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


@dataclass
class FittedPSP:
    """A trained model with its field vocabularies and score normaliser.

    ``vocab[field]`` holds the sorted distinct keys of that field; ``train_*`` keep the training rows
    (keys and normalised scores) for player profiles; ``history`` the per-epoch training loss.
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

    def encode(self, pairs: TableLike, source: str = "predict_pairs") -> torch.Tensor:
        """Field indices (n, n_fields) of a table with the model's field columns; unknown keys raise."""
        cols = columns(pairs, list(self.config.fields), source=source)
        return _encode(cols, self.vocab, self.config.fields, source)

    def predict_normal(self, pairs: TableLike) -> np.ndarray:
        """Predicted normalised scores (z) for the rows of ``pairs`` (columns as ``config.fields``)."""
        x = self.encode(pairs)
        if len(x) == 0:
            return np.zeros(0)
        self.model.eval()
        with torch.no_grad(), torch_threads(self.config.threads):
            return self.model(x.to(self.config.device)).double().cpu().numpy()

    def predict_scores(self, pairs: TableLike, reference: QuantileNormaliser | None = None) -> np.ndarray:
        """Predictions mapped back to score units through ``reference`` (default: training scores)."""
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


def fit(train_rows: TableLike, config: FitConfig = FitConfig(), seed: int = 0) -> FittedPSP:
    """Train a DeepFM on ``train_rows`` (columns ``config.fields`` + ``score``)."""
    cols = columns(train_rows, [*config.fields, "score"], source="train_rows", numeric=["score"])
    n = len(cols["score"])
    if n < 2:
        raise InputError("train_rows", f"need at least 2 training rows, got {n}")
    vocab = {name: np.unique(as_str(cols[name]).astype(str)) for name in config.fields}
    x = _encode(cols, vocab, config.fields, "train_rows")
    normaliser = QuantileNormaliser.fit(cols["score"])
    z = normaliser.transform(cols["score"])
    y = torch.from_numpy(z.astype(np.float32))

    device = torch.device(config.device)
    fork = [device.index or 0] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=fork), torch_threads(config.threads):
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        model = DeepFM([len(vocab[f]) for f in config.fields], config.embed_dim, config.mlp_dims, config.dropout)
        model.to(config.device)
        x_dev, y_dev = x.to(config.device), y.to(config.device)
        train_idx = val_idx = None
        if config.early_stopping_patience is not None:
            perm = rng.permutation(n)
            n_val = max(1, int(round(config.validation_fraction * n)))
            if n - n_val < 2:
                raise InputError("train_rows", f"{n} rows are too few to hold out a validation set")
            val_idx = torch.from_numpy(perm[:n_val]).to(config.device)
            train_idx = torch.from_numpy(perm[n_val:]).to(config.device)
        xt = x_dev if train_idx is None else x_dev[train_idx]
        yt = y_dev if train_idx is None else y_dev[train_idx]
        opt = torch.optim.RAdam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        losses = torch.zeros(config.epochs, device=config.device)  # read once at the end: no per-step sync
        n_done = 0
        best_val, best_epoch, best_state, waited = float("inf"), -1, None, 0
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
                    val = float(torch.nn.functional.mse_loss(model(x_dev[val_idx]), y_dev[val_idx]))
                if val < best_val:
                    best_val, best_epoch, waited = val, epoch, 0
                    best_state = copy.deepcopy(model.state_dict())
                else:
                    waited += 1
                    if waited >= config.early_stopping_patience:
                        break
        history = losses[:n_done].cpu().tolist()
        if best_state is not None:
            model.load_state_dict(best_state)
        else:
            best_epoch = n_done - 1
    model.eval()
    return FittedPSP(
        model=model,
        config=config,
        seed=seed,
        vocab=vocab,
        normaliser=normaliser,
        train_player=as_str(cols["player"]) if "player" in cols else np.zeros(0, dtype=object),
        train_map=as_str(cols["map"]) if "map" in cols else np.zeros(0, dtype=object),
        train_z=z,
        history=history,
        best_epoch=best_epoch,
    )


def fit_predict(train_rows: TableLike, predict_pairs: TableLike, config: FitConfig = FitConfig(), seed: int = 0) -> np.ndarray:
    """Fit on ``train_rows`` and return normalised-score predictions for the rows of ``predict_pairs``."""
    return fit(train_rows, config, seed).predict_normal(predict_pairs)


def pairs_table(players: Sequence[str], maps: Sequence[str]) -> pa.Table:
    """A ``player, map`` table (keys as strings) for :meth:`FittedPSP.predict_normal`."""
    return pa.table({"player": pa.array([str(p) for p in players], pa.string()), "map": pa.array([str(m) for m in maps], pa.string())})
