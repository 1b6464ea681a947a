"""Benchmark: DeepFM fit time at the paper's size (341 maps, thousands of players) on CPU, or the
novel-map protocol on demo lakes.

Synthetic data (robosaber.psp.synthetic) shaped like the paper's study: 100 human maps, 241 novel
maps, 12 Robo-Saber variants x 5 seeds on every map. Times training-row assembly, the full-batch fit
(paper settings unless overridden), prediction on the novel maps, and reports MSE / Pearson r next to
the global-mean baseline. Prints one table; not part of the test run.

    python -m benchmarks.psp_fit [--players 3000] [--epochs 2000] [--threads N] [--device cpu]

With ``--lake PATH`` (repeatable: e.g. the default demo and a larger one, ``robosaber --lake L demo
--set demo.n_users=200 --set demo.n_maps=40``) it instead runs ``psp_eval``'s protocol
(:func:`stages.psp_eval.study_tables`: repeated map splits x fit seeds, paired bootstrap intervals,
shuffled control, headroom, Fig. 6 ablation) on each lake's scores and prints, per lake, its size, the
time of the protocol and the MSE table with intervals; ``--json`` writes the rows.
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
from robosaber.psp.synthetic import synthetic_psp


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def lake_tables(lakes: list[str], json_path: str | None, settings: dict) -> None:
    """The protocol on each demo lake: size, time and the MSE table (see the module docstring)."""
    from benchmarks._common import ResultFile, machine_info
    from pipeline.lake import Lake
    from pipeline.queries import psp_inputs
    from stages.psp_eval import PspEvalConfig, make_split, study_tables

    cfg = PspEvalConfig(**settings)
    res = ResultFile(json_path, "psp_fit_lakes", machine_info("cpu", "robosaber/psp", "stages/psp_eval.py"),
                     {"lakes": lakes, "settings": settings})
    for path in lakes:
        data = psp_inputs(Lake(path), cfg.usable_only, cfg.agent_score)
        human, agent, runs = data["human_scores"], data["agent_scores"], data["agent_runs"]
        _, human = make_split(human, agent, cfg.n_human_maps, cfg.human_map_fraction)
        h = human.select(["player_id", "map_id", "score"])
        size = {"lake": path, "players": len(set(h.column("player_id").to_pylist())),
                "maps": len(set(h.column("map_id").to_pylist()) | set(agent.column("map_id").to_pylist())),
                "human_scores": h.num_rows, "agent_runs": agent.num_rows}
        t0 = time.perf_counter()
        tables = study_tables(cfg, h, agent, runs, [])
        seconds = time.perf_counter() - t0
        print(f"\n{path}: {size['players']} players, {size['maps']} map difficulties, {size['human_scores']} human "
              f"scores, {size['agent_runs']} agent runs; protocol {cfg.n_splits} splits x {len(cfg.fit_seeds)} "
              f"seeds in {seconds:.1f} s")
        print(f"{'experiment':18s} {'configuration':48s} {'MSE':>7s} {'95% interval':>17s} {'- player mean':>14s} "
              f"{'95% interval':>17s} {'ratio':>6s} {'r':>6s}")
        for key in ("baselines", "ablation"):
            if key not in tables:
                continue
            by = {(r["configuration"], r["metric"]): r for r in tables[key].to_pylist()}
            for conf in dict.fromkeys(c for c, _ in by):
                m, d = by[(conf, "mse")], by.get((conf, "mse_minus_reference"))
                q, r = by.get((conf, "mse_ratio_to_reference")), by[(conf, "pearson_r")]
                diff = f"{d['value']:+14.3f} [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]" if d else " " * 32
                print(f"{key:18s} {conf[:48]:48s} {m['value']:7.3f} [{m['ci_low']:6.3f}, {m['ci_high']:6.3f}] {diff} "
                      f"{q['value'] if q else 1.0:6.2f} {r['value']:6.3f}")
                res.add({**size, "experiment": key, "configuration": conf, "mse": m["value"], "mse_ci": [m["ci_low"], m["ci_high"]],
                         "mse_minus_player_mean": d["value"] if d else 0.0,
                         "mse_minus_player_mean_ci": [d["ci_low"], d["ci_high"]] if d else None,
                         "pearson_r": r["value"], "protocol_s": seconds})
    res.finish()
    sys.stdout.flush()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lake", action="append", default=None, help="a demo lake: run the novel-map protocol on it")
    ap.add_argument("--json", default=None, help="with --lake: write the rows here")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON", help="with --lake: a psp_eval setting")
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
    if args.lake:
        import json

        lake_tables(args.lake, args.json, {k: json.loads(v) for k, v in (x.split("=", 1) for x in args.set)})
        return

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

    norm = model.normaliser  # the truth scale: the human training scores
    truth = norm.transform(targets.column("score").to_numpy())
    mse = float(np.mean((pred - truth) ** 2))
    mse_global = float(np.mean(truth ** 2))  # human training scores have normal scores of mean 0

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
