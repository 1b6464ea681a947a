"""Benchmark: a trained generator on held-out maps vs its argmax policy vs the scripted expert.

For every Standard difficulty of the given maps (or the ``--hardest`` N per map) it plays:

* ``generator``: ``robosaber.generator.play`` with ``--candidates`` candidates per chunk ranked by
  TorchSaber's reward (the paper's loop), over ``--seeds`` seeds;
* ``argmax``: the most likely code each chunk (no sampling, no selection);
* ``expert``: the scripted player ``robosaber.players.player.play`` with ``Skill.expert`` at the
  generator's player height;

and scores each whole motion with TorchSaber (``ts``: r_TS, ``torchsaber`` rules) and the game rules
(score as a fraction of the difficulty's max score, good / bad / miss fractions of the notes, bombs
and walls hit). Prints the machine, versions and commit, one row per method (means over
difficulties and seeds) and, with ``--per-map``, one row per difficulty; ``--json FILE`` saves all.

    python benchmarks/generator_eval.py --model models/generator --maps /tmp/lake/raw/maps/demo-1{0,1,2,3}*
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.commands_generator import load_model, play_map, score_play  # noqa: E402


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _row(method: str, label: str, summary: dict, seed: int, wall: float) -> dict:
    n = max(summary["n_notes"], 1)
    return {
        "method": method,
        "map": label,
        "seed": seed,
        "ts": summary["ts_score"],
        "score_frac": summary["simulated_score"] / summary["max_score"] if summary.get("max_score") else float("nan"),
        "good": summary["good"] / n,
        "bad": summary["bad"] / n,
        "miss": summary["miss"] / n,
        "bombs_hit": summary["bombs_hit"],
        "walls_hit": summary["walls_hit"],
        "failed": summary["failed"],
        "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/generator", help="weights file or folder")
    ap.add_argument("--maps", nargs="+", required=True, help="map folders or zips (held out from training)")
    ap.add_argument("--hardest", type=int, default=0, help="only the N hardest Standard difficulties per map (0: all)")
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--lookahead", type=float, default=2.0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--per-map", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from robosaber.formats.maps import read_map
    from robosaber.players.player import play as scripted_play
    from robosaber.players.skill import Skill

    model, version = load_model(args.model, device=args.device)
    height = model.cfg.player_height_m
    diffs = []
    for m in args.maps:
        bm = read_map(m)
        ds = sorted((d for d in bm.difficulties if d.characteristic == "Standard"), key=lambda d: -d.rank)
        ds = ds[: args.hardest] if args.hardest else ds
        diffs.extend((Path(m).name, d) for d in ds)
    rows = []
    for name, d in diffs:
        label = f"{name}/{d.difficulty}"
        for seed in args.seeds:
            s, _, _ = play_map(model, d, lookahead_s=args.lookahead, n_candidates=args.candidates, seed=seed, device=args.device)
            rows.append(_row(f"generator ({args.candidates} cand.)", label, s, seed, s["wall_time_s"]))
        s, _, _ = play_map(model, d, lookahead_s=args.lookahead, argmax=True, device=args.device)
        rows.append(_row("argmax", label, s, 0, s["wall_time_s"]))
        t0 = time.perf_counter()
        motion = scripted_play(d, Skill.expert(height_m=height), 0)
        wall = time.perf_counter() - t0
        s, _ = score_play(motion, d, height)
        rows.append(_row("scripted expert", label, s, 0, wall))
        print(f"  {label}: " + "  ".join(f"{r['method']} ts={r['ts']:.3f} score={r['score_frac']:.3f}" for r in rows[-(len(args.seeds) + 2):]), flush=True)

    print()
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores ({platform.processor() or 'cpu'}), "
          f"device {args.device}, torch threads {args.threads}")
    print(f"python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}, commit {_git_commit()}")
    print(f"model {version}; {len(diffs)} held-out difficulties; seeds {args.seeds}; lookahead {args.lookahead} s")
    cols = ("ts", "score_frac", "good", "bad", "miss", "bombs_hit", "walls_hit", "wall_s")
    print(f"{'method':<26}" + "".join(f"{c:>11}" for c in cols) + f"{'failed':>8}")
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        print(f"{method:<26}" + "".join(f"{np.nanmean([r[c] for r in rs]):>11.3f}" for c in cols) + f"{sum(bool(r['failed']) for r in rs):>5}/{len(rs)}")
    if args.per_map:
        print()
        for r in rows:
            print(f"{r['method']:<26}{r['map']:<32}" + "".join(f"{r[c]:>9.3f}" for c in cols))
    if args.json:
        args.json.write_text(json.dumps({"model": version, "rows": rows}, indent=1, default=str))


if __name__ == "__main__":
    main()
