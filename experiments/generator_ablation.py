"""Benchmark: generator ablations from config (the paper's Fig. 12): JSD vs MSE matching, scheduled sampling.

Trains, from the same lake, preset and step budget, one generator per variant and training seed:

* ``jsd``: the preset as is (``matching: jsd``, eq. 4; scheduled sampling on);
* ``mse``: ``matching: mse`` (Starke et al.'s one-hot MSE matching);
* ``no_ss``: ``scheduled_sampling: false`` (the recorded pose history at every chunk);

each through ``stages.train_generator.train_job``, the function the ``train_generator`` stage runs
(same data selection ``select_data``, same config resolution ``generator_config``, same streamed
``LakeRecordingPairs``), with validation off during training. Checkpoints go to
``--work/<variant>-seed<k>-<model id>/``, so a rerun with a larger ``--steps`` resumes there.

Each trained model is then evaluated on the held-out map difficulties (default: every Standard
difficulty of the lake's maps nobody played, so none of their data trained any variant):

* ``ts_cand``: whole-play r_TS (``torchsaber`` rules) with ``--candidates`` candidates (eval seeds
  ``--eval-seeds``), and ``score_cand``: the game-rule score fraction of the same plays;
* ``ts_argmax``: r_TS of the argmax policy;
* ``z_dep``: how much the game encoder's code depends on the game (``generator_eval.game_dependence``
  ``std_t``: std over anchor times of the code probabilities on the held-out difficulties; 0 = the
  code ignores the map);
* ``recon``: eq. 3 reconstruction loss (VAE path, encoder code) and ``pred``: the same squared
  error when the code is the argmax of the game encoder's ``z_game`` (what matching trains), on
  a fixed set of ``--recon-windows`` windows of the training recordings (the held-out maps have
  no recordings, so these are in-sample; drawn with a stream seed the training did not use).

Prints the machine, versions, commit, training wall time per variant and a table of means with
standard errors (over held-out difficulties x training seeds; for ``recon``, ``pred``, ``z_dep`` over
training seeds, blank with one seed); ``--plot FILE.png`` draws the Fig. 12-style bars.

    python -m experiments.generator_ablation --lake /tmp/gen_lake --steps 1000 --plot /tmp/ablation.png
    python -m experiments.generator_ablation --lake L --steps 20000 --device cuda --train-seeds 0 1 2   # GPU
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from experiments.generator_eval import game_dependence, machine_lines, sem
from pipeline.commands_generator import load_model, play_map

#: Variant name -> generator-config overrides (``train_generator.overrides``).
VARIANTS: dict[str, dict] = {
    "jsd": {},
    "mse": {"matching": "mse"},
    "no_ss": {"scheduled_sampling": False},
}
METRICS = ("ts_cand", "score_cand", "ts_argmax", "recon", "pred", "z_dep")


def unplayed_map_sources(lake) -> list[str]:
    """Inbox-relative sources of the maps no usable replay links to."""
    played = {r["map_hash"] for r in lake.read("replay_links", columns=["map_hash", "usable"]).to_pylist() if r["usable"]}
    return sorted(r["source"] for r in lake.read("maps", columns=["map_hash", "source"]).to_pylist() if r["map_hash"] not in played)


def train_variant(lake, name: str, seed: int, args) -> dict:
    """Train one variant the way the ``train_generator`` stage does (``train_job``)."""
    from stages.train_generator import TrainGeneratorConfig, generator_config, make_job, train_job

    cfg = TrainGeneratorConfig(
        preset=args.preset,
        overrides=VARIANTS[name],
        max_steps=args.steps,
        device=args.device,
        seed=seed,
        val_every=0,
        log_every=50,
        checkpoint_every=max(args.steps // 4, 1),
        num_cpus=args.threads,
    )
    job = make_job(lake, cfg)
    job["checkpoint_dir"] = str(Path(args.work) / f"{name}-seed{seed}-{job['model_id']}")
    train_items = job["train_items"]
    gen_cfg = generator_config(cfg)
    out = train_job(job)
    out["train_items"] = train_items
    out["gen_cfg"] = gen_cfg
    return out


@torch.no_grad()
def recon_metrics(model, lake_root: str, train_items: list, n_windows: int, device: str) -> dict[str, float]:
    """``recon`` (eq. 3 through the encoder's code) and ``pred`` (through argmax ``z_game``) on fixed windows."""
    from robosaber.generator import WindowStream, collate
    from robosaber.generator.model import GameBatch, argmax_onehot
    from robosaber.generator.train import rollout_loss
    from stages.train_generator import LakeRecordingPairs

    cfg = model.cfg
    pairs = LakeRecordingPairs(lake_root, train_items, fps=cfg.fps)
    ws = []
    for w in WindowStream(pairs, cfg, seed=10_007):  # a stream seed no training run uses
        ws.append(w)
        if len(ws) >= n_windows:
            break
    batch = collate(ws, device)
    model.eval()
    gen = torch.Generator(device=device).manual_seed(0)
    _, parts = rollout_loss(model, batch, 0.0, gen)
    h, kf = cfg.history, cfg.keyframes
    keys = batch["keyframes"]
    pred = 0.0
    for k in range(cfg.rollout_chunks):
        g = GameBatch(*(batch[n][:, k] for n in ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")),
                      keys[:, k * kf : k * kf + h])
        target = keys[:, h + k * kf : h + (k + 1) * kf]
        out = model.vae.decode(argmax_onehot(model.game_logits(g)))
        pred += float(((out - target) ** 2).sum(-1).mean()) / cfg.rollout_chunks
    return {"recon": parts["recon"], "pred": pred, "windows": len(ws)}


def per_seed(rows: list[dict], runs: list[dict], variant: str, key: str) -> list[float]:
    """One value per training seed: the mean over held-out plays (play metrics) or the run's value."""
    if key in ("recon", "pred", "z_dep"):
        return [r[key] for r in runs if r["variant"] == variant]
    seeds = sorted({r["train_seed"] for r in rows if r["variant"] == variant})
    return [float(np.mean([r[key] for r in rows if r["variant"] == variant and r["train_seed"] == s])) for s in seeds]


def plot_fig12(table: dict, variants: list[str], path: Path, title: str, seed_values: dict | None = None) -> Path:
    """Bars per variant (mean, SE error bars) per metric; black dots: one per training seed."""
    from robosaber.psp.plots import new_figure, save_png

    panels = [("ts_cand", "held-out r_TS, candidates"), ("ts_argmax", "held-out r_TS, argmax"),
              ("score_cand", "held-out game score / max"), ("recon", "reconstruction loss (eq. 3)"),
              ("pred", "z_game argmax decode error"), ("z_dep", "code dependence on the map")]
    fig = new_figure(14.0, 3.0)
    axes = fig.subplots(1, len(panels))
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
    for ax, (key, label) in zip(axes, panels):
        mu = [table[v][key][0] for v in variants]
        se = [table[v][key][1] for v in variants]
        ax.bar(np.arange(len(variants)), mu, yerr=np.nan_to_num(se), capsize=4, color=colours[: len(variants)])
        for i, v in enumerate(variants):
            pts = (seed_values or {}).get((v, key), [])
            ax.plot(np.full(len(pts), i) + np.linspace(-0.15, 0.15, len(pts)) if len(pts) > 1 else [i] * len(pts),
                    pts, "k.", markersize=5)
        ax.set_xticks(np.arange(len(variants)), variants)
        ax.set_title(label, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=9)
    return save_png(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lake", required=True, help="lake with the demo corpus (or any corpus) ingested")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {list(VARIANTS)}")
    ap.add_argument("--steps", type=int, default=1000, help="optimiser steps per variant")
    ap.add_argument("--preset", choices=("tiny", "paper"), default="tiny")
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--eval-seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--candidates", type=int, default=16)
    ap.add_argument("--lookahead", type=float, default=2.0)
    ap.add_argument("--maps", nargs="*", default=None, help="held-out map folders/zips (default: the lake's unplayed maps)")
    ap.add_argument("--recon-windows", type=int, default=256)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--work", default="/tmp/generator_ablation", help="checkpoint folders")
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variants {unknown}; choose from {list(VARIANTS)}")

    from pipeline.lake import Lake
    from robosaber.formats.maps import read_map

    lake = Lake(args.lake)
    maps = args.maps if args.maps else [str(Path(lake.raw_dir) / s) for s in unplayed_map_sources(lake)]
    diffs = []
    for m in maps:
        bm = read_map(m)
        diffs.extend((f"{Path(m).name}/{d.difficulty}", d) for d in bm.difficulties if d.characteristic == "Standard")
    if not diffs:
        raise SystemExit("no held-out Standard difficulties")

    rows, runs = [], []
    for name in variants:
        for seed in args.train_seeds:
            t0 = time.perf_counter()
            res = train_variant(lake, name, seed, args)
            train_s = time.perf_counter() - t0
            model, version = load_model(res["weights"], device=args.device)
            t1 = time.perf_counter()
            rec = recon_metrics(model, lake.uri, res["train_items"], args.recon_windows, args.device)
            rec["z_dep"] = game_dependence(model, [d for _, d in diffs], [args.lookahead])[args.lookahead]["std_t"]
            for label, d in diffs:
                a, _, _ = play_map(model, d, lookahead_s=args.lookahead, argmax=True, device=args.device)
                for es in args.eval_seeds:
                    s, _, _ = play_map(model, d, lookahead_s=args.lookahead, n_candidates=args.candidates, seed=es, device=args.device,
                                      scorer="torchsaber")
                    rows.append({"variant": name, "train_seed": seed, "eval_seed": es, "map": label, "ts_cand": s["ts_score"],
                                 "score_cand": s["simulated_score"] / s["max_score"] if s.get("max_score") else float("nan"),
                                 "ts_argmax": a["ts_score"]})
            last = {k: v for m in res["metrics"] for k, v in m.items()}
            runs.append({"variant": name, "train_seed": seed, "version": version, "steps": res["step"],
                         "resumed_from": res["resumed_from"], "train_wall_s": res["train_wall_s"], "wall_s": train_s,
                         "eval_wall_s": time.perf_counter() - t1, "final_loss": last.get("loss"),
                         "final_train_recon": last.get("recon"), **rec})
            r = runs[-1]
            print(f"  {name} seed {seed}: {r['steps']} steps (from {r['resumed_from']}) in {r['train_wall_s']:.0f} s, "
                  f"recon {r['recon']:.4f}, pred {r['pred']:.4f}, ts_cand "
                  f"{np.mean([x['ts_cand'] for x in rows if x['variant'] == name and x['train_seed'] == seed]):.3f}", flush=True)

    table: dict[str, dict[str, tuple[float, float]]] = {}
    for v in variants:
        rs = [r for r in rows if r["variant"] == v]
        table[v] = {}
        for key in ("ts_cand", "score_cand", "ts_argmax"):
            # one value per (difficulty, training seed): mean over eval seeds
            cell: dict[tuple, list[float]] = {}
            for r in rs:
                cell.setdefault((r["map"], r["train_seed"]), []).append(r[key])
            vals = [float(np.mean(x)) for x in cell.values()]
            table[v][key] = (float(np.mean(vals)), sem(vals))
        for key in ("recon", "pred", "z_dep"):
            vals = [r[key] for r in runs if r["variant"] == v]
            table[v][key] = (float(np.mean(vals)), sem(vals))

    print()
    for line in machine_lines(args.device, args.threads):
        print(line)
    print(f"lake {args.lake}; preset {args.preset}; {args.steps} steps; training seeds {args.train_seeds}; "
          f"{len(diffs)} held-out difficulties of {len(maps)} maps; {args.candidates} candidates, eval seeds "
          f"{args.eval_seeds}; lookahead {args.lookahead} s; recon on {runs[0]['windows']} training windows")
    print()
    print("| variant | train seed | model version | steps | train s | final loss |")
    print("|---|---:|---|---:|---:|---:|")
    for r in runs:
        fl = f"{r['final_loss']:.4f}" if r["final_loss"] is not None else "-"
        print(f"| {r['variant']} | {r['train_seed']} | {r['version']} | {r['steps']} | {r['train_wall_s']:.0f} | {fl} |")
    print()
    print("| variant | " + " | ".join(METRICS) + " |")
    print("|---|" + "---:|" * len(METRICS))
    for v in variants:
        cells = []
        for key in METRICS:
            mu, se = table[v][key]
            fmt = ".2e" if key == "z_dep" else ".4f"
            cells.append(f"{mu:{fmt}} ± {se:{fmt}}" if np.isfinite(se) else f"{mu:{fmt}}")
        print(f"| {v} | " + " | ".join(cells) + " |")
    seeds_tab = {(v, k): per_seed(rows, runs, v, k) for v in variants for k in METRICS}
    if len(args.train_seeds) > 1:
        print()
        print("per training seed (" + ", ".join(str(s) for s in args.train_seeds) + "):")
        print("| variant | " + " | ".join(METRICS) + " |")
        print("|---|" + "---:|" * len(METRICS))
        for v in variants:
            print(f"| {v} | " + " | ".join(" / ".join(f"{x:.3g}" for x in seeds_tab[(v, k)]) for k in METRICS) + " |")
    if args.plot:
        title = (f"generator ablations ({args.preset} preset, {args.steps} steps, train seeds {args.train_seeds}); "
                 f"SE over {len(diffs)} held-out difficulties x seeds; dots: training seeds")
        print(f"\nFig. 12 plot: {plot_fig12(table, variants, args.plot, title, seeds_tab)}")
    if args.json:
        args.json.write_text(json.dumps({"runs": runs, "rows": rows, "table": table}, indent=1, default=str))


if __name__ == "__main__":
    main()
