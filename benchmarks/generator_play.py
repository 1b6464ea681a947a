"""Benchmark: time for the generator to play a whole map with candidate selection.

Plays a procedurally generated 3-minute Expert map (``robosaber.formats.mapgen``; or a real map
folder with ``--map``) with the default (Table 1) model, randomly initialised (timing does not
depend on the weights; ``--model PATH`` times a trained model instead, e.g. the shipped tiny one in
``models/generator``), 64 candidates per chunk, and prints one row per setting: wall time, ms per
chunk step and the real-time factor (song seconds played per wall second). ``--maps`` plays that
many rollouts batched in one call (seeds 0..M-1). ``--scorer torchsaber`` scores with TorchSaber
when ``robosaber.torchsaber`` is importable (needs warp-lang), else the proximity scorer is used.

    python -m benchmarks.generator_play                     # CPU
    python -m benchmarks.generator_play --device cuda --maps 1 8 32
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import ResultFile, git_commit, machine_info
from robosaber.generator.config import GeneratorConfig
from robosaber.generator.infer import Selection, map_end_s, play_many
from robosaber.generator.model import Generator
from robosaber.generator.scorer import ProximityScorer


def _load_difficulty(map_path: str | None, duration_s: float, seed: int):
    from robosaber.formats.maps.reader import read_map

    if map_path:
        bm = read_map(map_path)
        return max(bm.difficulties, key=lambda d: len(d.notes)), f"{Path(map_path).name}"
    from robosaber.formats.mapgen import generate_map, write_map_folder

    files = generate_map(seed, difficulties=("Expert",), duration_s=duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        write_map_folder(files, tmp)
        bm = read_map(tmp)
    return bm.difficulty("Expert"), f"mapgen seed {seed}, {duration_s:.0f} s Expert"


def _make_scorer(kind: str, cfg: GeneratorConfig):
    if kind == "player":
        from robosaber.generator.ts_scorer import PlayerScorer

        return PlayerScorer.from_generator_config(cfg), "player"
    if kind == "torchsaber":
        try:
            from robosaber.generator.ts_scorer import TorchSaberScorer

            return TorchSaberScorer.from_generator_config(cfg), "torchsaber"
        except ImportError as e:
            print(f"# torchsaber unavailable ({e}); using the proximity scorer", file=sys.stderr)
    return ProximityScorer(cfg.player_height_m, lambda_bomb=cfg.lambda_bomb), "proximity"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--maps", type=int, nargs="+", default=[1], help="rollouts batched per call")
    ap.add_argument("--duration", type=float, default=180.0, help="generated map length (s)")
    ap.add_argument("--map", default=None, help="a map folder or zip instead of a generated map")
    ap.add_argument("--scorer", choices=("proximity", "torchsaber", "player"), default="proximity")
    ap.add_argument("--rescue", type=int, default=0, help="rescue rounds (robosaber.generator.infer.Selection)")
    ap.add_argument("--plan-top", type=int, default=0, help="two-chunk planning over this many candidates")
    ap.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = leave)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--model", default=None, help="trained weights file or folder (default: random Table-1 model)")
    ap.add_argument("--json", default="", help="write the result file here (rewritten after every row), "
                    "e.g. benchmarks/results/generator_play_cuda.json; an existing file of the same "
                    "benchmark gets these rows appended")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    dev = torch.device(args.device)
    if args.model:
        from robosaber.generator import load_generator

        p = Path(args.model)
        model = load_generator(p / "generator.pt" if (p / "generator.pt").is_file() else p, device=dev)
        cfg = model.cfg
        model_label = f"{args.model} ("
    else:
        cfg = GeneratorConfig()
        torch.manual_seed(0)
        model = Generator(cfg).to(dev).eval()
        model_label = "default config, random weights ("
    diff, label = _load_difficulty(args.map, args.duration, seed=1)
    scorer, scorer_name = _make_scorer(args.scorer, cfg)
    song_s = map_end_s(diff) + 1.0
    steps = int(np.ceil(song_s * cfg.fps / cfg.chunk_frames))

    gpu = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "-"
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"# machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs (load {load}), torch threads {torch.get_num_threads()}, GPU {gpu}")
    print(f"# versions: python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}")
    print(f"# commit: {git_commit('robosaber/generator')}")
    print(f"# model: {model_label}T {cfg.chunk_frames}, C x D {cfg.channels} x {cfg.categories}, d_model {cfg.d_model}, "
          f"{sum(p.numel() for p in model.parameters()) / 1e6:.1f} M parameters)")
    print(f"# map: {label}: {len(diff.notes)} notes, {len(diff.bombs)} bombs, {len(diff.walls)} walls, {song_s:.1f} s played, {steps} chunk steps")
    out = ResultFile(args.json, "generator_play", machine_info(str(dev), "robosaber/generator"), append=True)
    print()
    print(f"# selection: rescue rounds {args.rescue}, plan top {args.plan_top}")
    print("| device | scorer | rollouts | candidates | wall s | ms / step | song s / wall s (all rollouts) | notes cut (rollout 0) |")
    print("|---|---|---|---|---|---|---|---|")
    # warm-up (kernel caches, allocator)
    play_many(model, [diff], [0], n_candidates=args.candidates, scorer=scorer, device=dev, end_s=5.0)
    for m in args.maps:
        for _ in range(args.repeat):
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            t = time.perf_counter()
            res = play_many(model, [diff] * m, list(range(m)), n_candidates=args.candidates, scorer=scorer, device=dev,
                            selection=Selection(rescue_rounds=args.rescue, plan_top=args.plan_top))
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            wall = time.perf_counter() - t
            out.add({"device": args.device, "scorer": scorer_name, "rescue": args.rescue, "plan_top": args.plan_top, "model": model_label.rstrip(" ("),
                     "parameters_m": sum(p.numel() for p in model.parameters()) / 1e6, "map": label,
                     "song_s": song_s, "notes": len(diff.notes), "rollouts": m, "candidates": args.candidates,
                     "wall_s": wall, "ms_per_step": 1000 * wall / steps, "song_s_per_wall_s": m * song_s / wall,
                     "notes_cut_rollout0": int(res[0].note_dead.sum())})
            print(
                f"| {args.device} | {scorer_name} | {m} | {args.candidates} | {wall:.2f} | {1000 * wall / steps:.1f} | "
                f"{m * song_s / wall:.1f} | {int(res[0].note_dead.sum())}/{len(diff.notes)} |"
            )
    out.finish()


if __name__ == "__main__":
    main()
