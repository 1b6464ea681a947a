"""Benchmark: DeepFM fit time at the paper's size (341 maps, thousands of players) on CPU.

Synthetic data (robosaber.psp.synthetic) shaped like the paper's study: 100 human maps, 241 novel
maps, 12 Robo-Saber variants x 5 seeds on every map. Times training-row assembly, the full-batch fit
(paper settings unless overridden), prediction on the novel maps, and reports MSE / Pearson r next to
the global-mean baseline. Prints one table; not part of the test run.

    python -m benchmarks.psp_fit [--players 3000] [--epochs 2000] [--threads N] [--device cpu]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch

from benchmarks._common import git_commit
from robosaber.psp.data import target_pairs, training_rows
from robosaber.psp.evaluate import pearson_r
from robosaber.psp.fit import FitConfig, fit
from robosaber.psp.quantile import QuantileNormaliser
from robosaber.psp.synthetic import synthetic_psp


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--players", type=int, default=3000)
    ap.add_argument("--maps", type=int, default=341)
    ap.add_argument("--human-maps", type=int, default=100)
    ap.add_argument("--p-human", type=float, default=0.3, help="chance a player played a given human map")
    ap.add_argument("--p-novel", type=float, default=0.05, help="chance a player played a given novel map")
    ap.add_argument("--epochs", type=int, default=FitConfig().epochs)
    ap.add_argument("--embed-dim", type=int, default=FitConfig().embed_dim)
    ap.add_argument("--threads", type=int, default=FitConfig().threads, help="torch intra-op threads of the fit")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    t0 = time.perf_counter()
    study = synthetic_psp(args.players, args.maps, args.human_maps, p_play_human_map=args.p_human,
                          p_play_novel_map=args.p_novel, seed=args.seed)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    train = training_rows(study.human_scores, study.agent_scores, study.split)
    targets = target_pairs(study.human_scores, study.split, train)
    t_rows = time.perf_counter() - t0

    config = replace(FitConfig(), epochs=args.epochs, embed_dim=args.embed_dim, device=args.device, threads=args.threads)
    t0 = time.perf_counter()
    model = fit(train, config, seed=args.seed)
    if args.device.startswith("cuda"):
        torch.cuda.synchronize()
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    pred = model.predict_normal(targets)
    t_pred = time.perf_counter() - t0

    norm = QuantileNormaliser.fit(train.column("score").to_numpy())
    truth = norm.transform(targets.column("score").to_numpy())
    z_train = norm.transform(train.column("score").to_numpy())
    mse = float(np.mean((pred - truth) ** 2))
    mse_global = float(np.mean((truth - z_train.mean()) ** 2))

    n_players = len(model.vocab["player"])
    rows = [
        ("machine", f"{platform.node()} / {_cpu_name()} / {os.cpu_count()} logical CPUs"),
        ("python / torch / numpy / pyarrow", f"{platform.python_version()} / {torch.__version__} / {np.__version__} / {pa.__version__}"),
        ("git commit", git_commit('robosaber/psp', 'benchmarks/psp_fit.py')),
        ("device / torch threads", f"{args.device} / {config.threads}"),
        ("maps (human / novel)", f"{args.maps} ({len(study.split.human_maps)} / {len(study.split.novel_maps)})"),
        ("players in model (humans + 12 agents)", str(n_players)),
        ("training rows (human + agent)", f"{train.num_rows} ({int(np.sum(np.char.startswith(train.column('player').to_numpy().astype(str), 'human:')))} human)"),
        ("held-out pairs (novel maps)", str(targets.num_rows)),
        ("embedding / MLP / dropout", f"{config.embed_dim} / {config.mlp_dims} / {config.dropout}"),
        ("epochs (full batch, RAdam lr)", f"{config.epochs} ({config.lr:g})"),
        ("synthetic data generation (s)", f"{t_gen:.2f}"),
        ("training-row assembly (s)", f"{t_rows:.2f}"),
        ("fit (s)", f"{t_fit:.2f}"),
        ("fit per epoch (ms)", f"{1e3 * t_fit / max(1, len(model.history)):.2f}"),
        ("predict held-out pairs (s)", f"{t_pred:.3f}"),
        ("final training loss", f"{model.history[-1]:.4f}"),
        ("MSE novel maps (DeepFM / global mean)", f"{mse:.4f} / {mse_global:.4f}"),
        ("Pearson r novel maps", f"{pearson_r(pred, truth):.4f}"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"{'quantity'.ljust(width)} | value")
    print(f"{'-' * width}-+-{'-' * 40}")
    for k, v in rows:
        print(f"{k.ljust(width)} | {v}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
