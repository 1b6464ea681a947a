"""Benchmark: how well the scripted players play, scored by TorchSaber, per skill preset and map speed.

Maps: procedural demo maps (``robosaber.formats.mapgen``, v3, Expert, ``--duration`` s) at a range
of target notes per second, ``--maps`` seeds each; plus the real maps of
``../shared/data/real/metaguard-simsaber`` (when present) next to the stored score of the real human
replay. Each row: preset, nominal nps (and the measured nps), r_TS under the ``torchsaber`` rules
(released code), the game rule set's good-cut rate, bad cuts and misses per map, game score / max
score, and planning time per map (CPU seconds, one core).

    python -m benchmarks.players_quality [--duration 40] [--maps 2] [--backend warp] [--real-data PATH]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import git_commit
from robosaber.formats import mapgen
from robosaber.formats.maps import read_map
from robosaber.players.player import play
from robosaber.players.skill import PRESETS
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.simulate import score_motion

REPO = Path(__file__).resolve().parents[1]
#: Real maps with the human replay's difficulty and stored score (../shared/data/real/README.md).
REAL = {
    "naughty-little-demon": ("Easy", 11766),
    "as-it-was": ("Normal", 209992),
    "bang": ("Normal", 352363),
    "king-for-a-day": ("ExpertPlus", 1107043),
}


def _evaluate(diff, skill, backend: str, seed: int = 0) -> dict[str, float]:
    c0 = time.process_time()
    motion = play(diff, skill, seed)
    plan_s = time.process_time() - c0
    ts = score_motion(motion, diff, TorchSaberConfig.torchsaber(), backend=backend).to_numpy()
    game = score_motion(motion, diff, TorchSaberConfig.game(player_height=skill.height_m), backend=backend).to_numpy()
    n = max(len(diff.notes), 1)
    return {
        "r_ts": float(ts["r_ts"][0]),
        "good": float(game["n_good"][0]) / n,
        "bad": float(game["n_bad"][0]),
        "miss": float(game["n_miss"][0]),
        "score": float(game["score"][0]),
        "acc": float(game["score"][0]) / max(int(game["max_score"]), 1),
        "max_score": float(game["max_score"]),
        "plan_s": plan_s,
    }


def _demo(seed: int, nps: float, duration_s: float):
    files = mapgen.generate_map(seed, difficulties=("Expert",), duration_s=duration_s, nps=nps, version="3")
    with tempfile.TemporaryDirectory() as d:
        return read_map(mapgen.write_map_folder(files, d)).difficulties[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="length of each demo map (s)")
    ap.add_argument("--maps", type=int, default=2, help="demo map seeds per nps")
    ap.add_argument("--nps", type=float, nargs="+", default=[1.5, 3.0, 4.5, 6.0, 8.0])
    ap.add_argument("--backend", default="warp", choices=["warp", "reference"])
    ap.add_argument("--users", type=int, default=16, help="synthetic users played on one demo map (0: skip)")
    ap.add_argument("--real-data", type=Path, default=Path(os.environ.get("ROBOSABER_REAL_DATA", REPO.parent / "shared" / "data" / "real")))
    args = ap.parse_args()

    import warp  # noqa: PLC0415 (version only)

    print("# players_quality")
    print(f"machine: {platform.node()} {platform.machine()} {platform.processor() or ''} ({os.cpu_count()} logical CPUs)")
    print(f"python {platform.python_version()}, numpy {np.__version__}, torch {torch.__version__}, warp {warp.__version__}")
    print(f"git commit: {git_commit('robosaber/players')}; TorchSaber backend: {args.backend}; demo maps: v3 Expert, {args.duration:.0f} s, {args.maps} seeds per nps")
    print()
    print("| preset | nps target | nps actual | r_TS (torchsaber) | good cuts (game) | bad / map | miss / map | score / max (game) | plan s / map |")
    print("|---|---|---|---|---|---|---|---|---|")
    maps = {nps: [_demo(s, nps, args.duration) for s in range(args.maps)] for nps in args.nps}
    for name, make in PRESETS.items():
        skill = make()
        for nps, ds in maps.items():
            rows = [_evaluate(d, skill, args.backend) for d in ds]
            actual = np.mean([len(d.notes) / max(d.notes.time_s.max() - d.notes.time_s.min(), 1e-9) for d in ds])
            m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
            print(
                f"| {name} | {nps:.1f} | {actual:.1f} | {m['r_ts']:.3f} | {100 * m['good']:.1f} % | {m['bad']:.1f} | {m['miss']:.1f} "
                f"| {100 * m['acc']:.1f} % | {m['plan_s']:.2f} |"
            )
    if args.users > 0:
        from robosaber.players.population import sample_users  # noqa: PLC0415

        diff = maps[args.nps[len(args.nps) // 2]][0]
        users = sample_users(args.users, seed=0)
        res = [_evaluate(diff, u.skill, args.backend) for u in users]
        ab = np.array([u.ability for u in users])
        r = np.array([x["r_ts"] for x in res])
        acc = np.array([x["acc"] for x in res])
        print()
        print(f"synthetic users (sample_users({args.users}, seed=0)) on the {args.nps[len(args.nps) // 2]:.1f} nps demo map:")
        print("| quantity | min | median | max | Pearson r with ability |")
        print("|---|---|---|---|---|")
        for name, v in (("r_TS (torchsaber)", r), ("score / max (game)", acc)):
            print(f"| {name} | {v.min():.3f} | {np.median(v):.3f} | {v.max():.3f} | {np.corrcoef(ab, v)[0, 1]:.2f} |")
    base = args.real_data / "metaguard-simsaber"
    if base.is_dir():
        print()
        print("| real map | difficulty | notes | human score / max | preset | r_TS (torchsaber) | good cuts (game) | bad | miss | score / max (game) | plan s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for folder, (dname, human) in REAL.items():
            diff = read_map(base / folder / "map").difficulty(dname)
            for name, make in PRESETS.items():
                skill = make()
                r = _evaluate(diff, skill, args.backend)
                max_score = max(r["max_score"], 1.0)
                print(
                    f"| {folder} | {dname} | {len(diff.notes)} | {100 * human / max_score:.1f} % | {name} | {r['r_ts']:.3f} "
                    f"| {100 * r['good']:.1f} % | {r['bad']:.0f} | {r['miss']:.0f} | {100 * r['acc']:.1f} % | {r['plan_s']:.2f} |"
                )
    else:
        print(f"\n(real maps skipped: {base} is absent)")


if __name__ == "__main__":
    main()
