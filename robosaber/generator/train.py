"""Training loop of the generator: batches of windows, scheduled sampling, checkpoints and resume.

``train`` is library code with no Ray in it; the lead wraps it in a Ray Train stage. A checkpoint
directory holds ``config.json`` (the resolved configuration), ``step_XXXXXXXX.pt`` files (model,
optimiser, step, RNG states, data position, metrics so far) and ``metrics.json``. Resuming
restarts the data stream at the saved (epoch, offset): a ``WindowStream`` jumps there without
recomputing skipped windows; any other iterable must replay the same sequence on every ``iter()``
and is fast-forwarded.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from robosaber.errors import InputError
from robosaber.generator.config import GeneratorConfig
from robosaber.generator.dataset import Window, collate
from robosaber.generator.keyframes import orthonormalise
from robosaber.generator.model import GameBatch, Generator
from robosaber.weights import load_weights

ValFn = Callable[[Generator, int], dict[str, float]]
#: Fields that may change between a run and its resumption (they do not affect the numbers).
_RESUMABLE_CHANGES = {"log_every", "val_every", "checkpoint_every", "keep_checkpoints"}


@dataclass
class TrainResult:
    """What a training call ends with: the final step, the metric log and the last checkpoint."""

    step: int
    model: Generator
    metrics: list[dict[str, float]] = field(default_factory=list)
    checkpoint: Path | None = None

    def last(self, key: str) -> float:
        """The latest logged value of ``key``."""
        for row in reversed(self.metrics):
            if key in row:
                return row[key]
        raise KeyError(key)


class _Batcher:
    """Endless batches from a window iterable, re-iterated per epoch, with a resumable position.

    ``epoch`` and ``offset`` (windows of that epoch already consumed) locate the next window. A
    ``WindowStream`` is restarted with :meth:`~robosaber.generator.dataset.WindowStream.iter_from`
    (no recomputation of skipped windows); any other iterable is replayed and fast-forwarded.
    """

    def __init__(self, windows: Iterable[Window], batch_size: int, epoch: int = 0, offset: int = 0) -> None:
        self.windows, self.batch_size, self.epoch, self.offset = windows, batch_size, epoch, offset
        self._it = self._start()

    def _start(self) -> Iterator[Window]:
        w = self.windows
        if hasattr(w, "with_epoch") and hasattr(w, "iter_from"):
            return iter(w.with_epoch(self.epoch).iter_from(self.offset))
        it = iter(w)
        for _ in range(self.offset):
            next(it, None)
        return it

    def next_batch(self) -> list[Window]:
        batch: list[Window] = []
        while len(batch) < self.batch_size:
            w = next(self._it, None)
            if w is None:
                if self.offset == 0:  # a whole epoch without a window
                    raise InputError("train_windows", "the window stream yielded no windows")
                self.epoch, self.offset = self.epoch + 1, 0
                self._it = self._start()
                continue
            batch.append(w)
            self.offset += 1
        return batch


def _game_batch(batch: dict[str, torch.Tensor], k: int, history: torch.Tensor) -> GameBatch:
    return GameBatch(
        batch["notes"][:, k],
        batch["notes_mask"][:, k],
        batch["bombs"][:, k],
        batch["bombs_mask"][:, k],
        batch["walls"][:, k],
        batch["walls_mask"][:, k],
        history,
    )


def rollout_loss(
    model: Generator, batch: dict[str, torch.Tensor], ss_prob: float, generator: torch.Generator
) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean loss over the ``R`` chunks of a window batch, with scheduled sampling of the history.

    For chunk ``k >= 1`` each window independently takes, with probability ``ss_prob``, the last
    ``h`` keyframes of the model's own previous chunk (decoded from a code sampled from ``z_game``,
    as at inference) instead of the recorded ones.
    """
    cfg = model.cfg
    h, kf, r = cfg.history, cfg.keyframes, cfg.rollout_chunks
    keys = batch["keyframes"]
    hist = keys[:, :h]
    pred_hist = hist  # the model's own last keyframes, set after each chunk (scheduled sampling)
    total = torch.zeros((), device=keys.device)
    recon = match = 0.0
    for k in range(r):
        if k > 0:
            true_hist = keys[:, k * kf : k * kf + h]
            if ss_prob > 0:
                use = torch.rand(keys.shape[0], generator=generator, device=keys.device) < ss_prob
                hist = torch.where(use[:, None, None], pred_hist, true_hist)
            else:
                hist = true_hist
        target = keys[:, h + k * kf : h + (k + 1) * kf]
        loss, parts, zgame = model.chunk_loss(target, _game_batch(batch, k, hist), generator)
        total = total + loss / r
        recon += float(parts["recon"]) / r
        match += float(parts["match"]) / r
        if ss_prob > 0 and k < r - 1:
            pred = orthonormalise(model.sample_keys(zgame.detach(), 1, generator)[:, 0])
            pred_hist = torch.cat([hist, pred], dim=1)[:, -h:]
    return total, {"loss": float(total.detach()), "recon": recon, "match": match}


def _checkpoints(d: Path) -> list[Path]:
    return sorted(d.glob("step_*.pt"))


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _check_config(saved: GeneratorConfig, given: GeneratorConfig, path: Path) -> None:
    a, b = saved.to_dict(), given.to_dict()
    diff = sorted(k for k in a if a[k] != b[k] and k not in _RESUMABLE_CHANGES)
    if diff:
        raise InputError(str(path), f"checkpoint config differs from the given one in {diff}")


def train(
    config: GeneratorConfig,
    train_windows: Iterable[Window],
    val_fn: ValFn | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = True,
    max_steps: int = 1000,
    device: str | torch.device = "cpu",
    on_log: Callable[[dict[str, float]], None] | None = None,
    init_weights: dict | None = None,
) -> TrainResult:
    """Train a :class:`Generator` for ``max_steps`` optimiser steps (total, counting resumed ones).

    ``train_windows`` yields windows (``robosaber.generator.dataset`` layout), batched here by
    ``config.segments_per_batch``; it is re-iterated when exhausted. Every ``log_every`` steps a row
    ``{step, loss, recon, match, ss_prob, windows, wall_s}`` is logged (and passed to ``on_log``);
    every ``val_every`` steps ``val_fn(model, step)`` adds ``val_*`` keys (e.g. a held-out
    TorchSaber score). With ``checkpoint_dir``, checkpoints are written every ``checkpoint_every``
    steps and at the end; ``resume`` continues from the latest one there. ``init_weights`` (a model
    state dict of the same config) starts a fresh run from those weights (fine-tuning); a resumed
    run ignores it.
    """
    device = torch.device(device)
    ckdir = Path(checkpoint_dir) if checkpoint_dir is not None else None
    torch.manual_seed(config.seed)
    model = Generator(config).to(device)
    if init_weights is not None:
        model.load_state_dict(init_weights)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    gen = torch.Generator(device=device)
    gen.manual_seed(config.seed + 1)
    step, consumed, epoch, offset = 0, 0, 0, 0
    metrics: list[dict[str, float]] = []
    last_ck: Path | None = None

    if ckdir is not None:
        ckdir.mkdir(parents=True, exist_ok=True)
        cfg_path = ckdir / "config.json"
        existing = _checkpoints(ckdir)
        if resume and existing:
            _check_config(GeneratorConfig.load(cfg_path), config, cfg_path)
            state = load_weights(existing[-1], map_location=device)
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            gen.set_state(state["generator"].cpu())
            torch.random.set_rng_state(state["torch_rng"].cpu())
            if device.type == "cuda" and state.get("cuda_rng") is not None:
                torch.cuda.set_rng_state(state["cuda_rng"].cpu(), device)
            step, consumed, metrics = state["step"], state["windows"], list(state["metrics"])
            epoch, offset = state["data_epoch"], state["data_offset"]
            last_ck = existing[-1]
        config.save(cfg_path)

    def save() -> Path:
        assert ckdir is not None
        path = ckdir / f"step_{step:08d}.pt"
        _atomic_save(
            {
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "generator": gen.get_state(),
                "torch_rng": torch.random.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state(device) if device.type == "cuda" else None,
                "step": step,
                "windows": consumed,
                "data_epoch": batcher.epoch,
                "data_offset": batcher.offset,
                "metrics": metrics,
                "config": config.to_dict(),
            },
            path,
        )
        (ckdir / "metrics.json").write_text(json.dumps(metrics))
        for old in _checkpoints(ckdir)[: -config.keep_checkpoints]:
            old.unlink()
        return path

    bs = config.segments_per_batch
    batcher = _Batcher(train_windows, bs, epoch, offset)
    t_start = time.perf_counter()
    model.train()
    while step < max_steps:
        batch = collate(batcher.next_batch(), device)
        p = config.ss_prob(step)
        loss, parts = rollout_loss(model, batch, p, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        opt.step()
        step += 1
        consumed += bs
        row: dict[str, float] | None = None
        if step % config.log_every == 0 or step == max_steps:
            row = {"step": step, **parts, "ss_prob": p, "windows": consumed, "wall_s": time.perf_counter() - t_start}
        if val_fn is not None and step % config.val_every == 0:
            model.eval()
            with torch.no_grad():
                vals = val_fn(model, step)
            model.train()
            row = row or {"step": step}
            row.update({f"val_{k}": float(v) for k, v in vals.items()})
        if row is not None:
            metrics.append(row)
            if on_log is not None:
                on_log(row)
        if ckdir is not None and (step % config.checkpoint_every == 0 or step == max_steps):
            last_ck = save()
    model.eval()
    return TrainResult(step=step, model=model, metrics=metrics, checkpoint=last_ck)


def load_generator(path: str | Path, device: str | torch.device = "cpu") -> Generator:
    """A trained :class:`Generator` in eval mode from a checkpoint file or directory (its latest)."""
    p = Path(path)
    if p.is_dir():
        cks = _checkpoints(p)
        if not cks:
            raise InputError(str(p), "no step_*.pt checkpoint in this directory")
        p = cks[-1]
    if not p.is_file():
        raise InputError(str(p), "checkpoint file does not exist")
    state = load_weights(p, map_location=device)  # weights only: a crafted file runs no code
    try:
        cfg = GeneratorConfig.from_dict(state["config"], source=str(p))
    except (KeyError, TypeError) as e:
        raise InputError(str(p), f"not a generator checkpoint: {e}") from e
    model = Generator(cfg).to(device)
    model.load_state_dict(state["model"])
    model.eval()
    return model
