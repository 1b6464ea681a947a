"""Experiment: does a short CPU training run leave the game encoder blind to the map (issue 18)?

Trains a fresh generator of a preset (``tiny`` or ``paper``; ``--set field=value`` on top)
for ``--steps`` steps on ``--pairs`` scripted plays of procedural maps
(``robosaber.generator.scripted_data``), for every seed of ``--seeds``, and prints the map
dependence of the final model (``robosaber.generator.evaluate.map_dependence``, on the held-out
procedural difficulties; the stage refuses to ship below ``stages.train_generator.MIN_MAP_DEPENDENCE``),
its last loss and the wall time. Used to pick the demo's training length (``train_generator.max_steps``).

    python -m experiments.generator_collapse --preset tiny --steps 200 --seeds 0 1
    python -m experiments.generator_collapse --preset tiny --steps 600 --seeds 0 1
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def main() -> None:
    from experiments.generator_gpu_train import _config
    from robosaber.generator import WindowStream, train
    from robosaber.generator.evaluate import map_dependence
    from robosaber.generator.scripted_data import ScriptedDataSpec, held_out_difficulties, scripted_pairs
    from stages.train_generator import MIN_MAP_DEPENDENCE

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", choices=("tiny", "paper"), default="tiny")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    spec = ScriptedDataSpec(duration_s=30.0)
    pairs = list(scripted_pairs(spec, 0, a.pairs))
    val = [d for _, d in held_out_difficulties(spec)]
    deps = []
    for seed in a.seeds:
        cfg = _config(a.preset, a.set, seed)
        cfg = cfg.replace(val_every=1 << 62, log_every=max(a.steps // 4, 1), checkpoint_every=1 << 62)
        t0 = time.perf_counter()
        res = train(cfg, WindowStream(pairs, cfg, seed=seed), max_steps=a.steps)
        wall = time.perf_counter() - t0
        dep = map_dependence(res.model.eval(), val)
        deps.append(dep)
        loss = [m["loss"] for m in res.metrics if "loss" in m]
        print(f"preset {a.preset} {a.set} seed {seed}: {a.steps} steps in {wall:.0f} s, loss {loss[-1]:.4f}, "
              f"map dependence {dep:.4g} ({'ok' if dep >= MIN_MAP_DEPENDENCE else 'COLLAPSED: would not ship'})", flush=True)
    print(f"mean map dependence {np.mean(deps):.4g} over {len(deps)} seeds; min {np.min(deps):.4g}; "
          f"threshold {MIN_MAP_DEPENDENCE:g}")


if __name__ == "__main__":
    main()
