"""Benchmark: a trained generator on held-out maps vs its argmax policy vs the scripted expert.

For every Standard difficulty of the given maps (or the ``--hardest`` N per map) it plays:

* ``generator (N cand.)``: ``robosaber.generator.play`` with N candidates per chunk ranked by
  TorchSaber's reward (the paper's loop), for every N of ``--candidates`` and every seed of
  ``--seeds``;
* ``argmax``: the most likely code each chunk (no sampling, no selection; deterministic);
* ``scripted expert``: the scripted player ``robosaber.players.player.play`` with ``Skill.expert`` at
  the generator's player height (its own lookahead; once per difficulty);

at every lookahead of ``--lookaheads`` (objects further ahead are masked from the generator), and
scores each whole motion with TorchSaber (``ts``: r_TS, ``torchsaber`` rules) and the game rules
(score as a fraction of the difficulty's max score, good / bad / miss fractions of the notes, bombs
and walls hit). Prints the machine, versions and commit, one row per method and lookahead (means
over difficulties and seeds, with the standard error of ``ts`` over difficulties), the ratio
generator / expert, and on how many difficulties each candidate count beats argmax (the paper's
Fig. 4 comparison; ties, e.g. two failed plays both scoring 0, are counted apart).

* ``--plot FILE.png``: Fig. 4, one bar group per held-out difficulty (argmax, each candidate count
  with the standard error over seeds, the expert as a tick), r_TS and game score fraction, at the
  first lookahead;
* ``--lookahead-plot FILE.png``: r_TS (and score fraction) against the lookahead, mean and standard
  error over difficulties x seeds; with several lookaheads the table also gives each player's
  least-squares slope of r_TS per second of lookahead (mean and standard error over
  difficulties x seeds; positive: more lookahead, higher score);
* ``--per-map`` prints one row per play; ``--json FILE`` saves every row.

    python -m experiments.generator_eval --model models/generator --maps /tmp/lake/raw/maps/demo-1{0,1,2,3}* \\
        --candidates 16 64 --plot /tmp/fig4.png
    python -m experiments.generator_eval --maps ... --candidates 16 --lookaheads 2.0,1.5,1.0,0.5 --seeds 0 1 2 \\
        --lookahead-plot /tmp/lookahead.png
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import git_commit
from pipeline.commands_generator import load_model, play_map, score_play

EXPERT = "scripted expert"
ARGMAX = "argmax"


def machine_lines(device: str, threads: int) -> list[str]:
    import matplotlib

    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return [
        f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores ({platform.processor() or 'cpu'}, "
        f"load {load}), device {device}, torch threads {threads}",
        f"python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}, "
        f"matplotlib {matplotlib.__version__}, commit {git_commit('robosaber/generator')}",
    ]


def gen_method(n: int) -> str:
    return f"generator ({n} cand.)"


ROWS = ("bottom", "middle", "top")  # note layers 0, 1, 2


def row_misses(difficulty, game: dict) -> dict[str, float]:
    """Fraction of each row's notes (layer 0 bottom .. 2 top) the game rules count as missed
    (``miss`` or never cut); NaN for a row without notes."""
    from robosaber.torchsaber import score as S

    missed = S.missed(np.asarray(game["outcome"])[0])
    layer = np.asarray(difficulty.notes.layer)
    return {f"miss_{name}": float(missed[layer == k].mean()) if (layer == k).any() else float("nan")
            for k, name in enumerate(ROWS)}


def _row(method: str, label: str, summary: dict, seed: int, lookahead: float, wall: float,
         misses: dict[str, float] | None = None) -> dict:
    n = max(summary["n_notes"], 1)
    return {**(misses or {}),
        "method": method,
        "map": label,
        "seed": seed,
        "lookahead": lookahead,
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


def sem(x) -> float:
    """Standard error of the mean (nan for fewer than 2 values)."""
    x = np.asarray([v for v in x if np.isfinite(v)], float)
    return float(x.std(ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")


def per_map_mean(rows: list[dict], method: str, key: str, lookahead: float | None = None) -> dict[str, float]:
    """``{map label: mean of key over seeds}`` for one method (and lookahead)."""
    out: dict[str, list[float]] = {}
    for r in rows:
        if r["method"] == method and (lookahead is None or r["method"] == EXPERT or r["lookahead"] == lookahead):
            out.setdefault(r["map"], []).append(r[key])
    return {k: float(np.mean(v)) for k, v in out.items()}


def beats(rows: list[dict], method: str, key: str, lookahead: float) -> tuple[int, int, int]:
    """(difficulties where ``method`` (mean over seeds) beats argmax, ties, total) on ``key``."""
    a = per_map_mean(rows, ARGMAX, key, lookahead)
    g = per_map_mean(rows, method, key, lookahead)
    common = [m for m in g if m in a]
    win = sum(g[m] > a[m] + 1e-9 for m in common)
    tie = sum(abs(g[m] - a[m]) <= 1e-9 for m in common)
    return win, tie, len(common)


def lookahead_slope(rows: list[dict], method: str, key: str = "ts") -> tuple[float, float, int]:
    """Least-squares slope of ``key`` over the lookahead per (difficulty, seed); mean, SE, count."""
    groups: dict[tuple, list[tuple[float, float]]] = {}
    for r in rows:
        if r["method"] == method:
            groups.setdefault((r["map"], r["seed"]), []).append((r["lookahead"], r[key]))
    slopes = []
    for pts in groups.values():
        x = np.array([p[0] for p in pts])
        y = np.array([p[1] for p in pts])
        if np.unique(x).size > 1:
            slopes.append(float(np.polyfit(x, y, 1)[0]))
    return (float(np.mean(slopes)) if slopes else float("nan")), sem(slopes), len(slopes)


@torch.no_grad()
def game_dependence(model, difficulties, lookaheads: list[float], step_s: float = 0.25) -> dict[float, dict[str, float]]:
    """How much ``z_game`` depends on the game: code probabilities at anchors every ``step_s`` s of
    each difficulty (history: the rest pose, so only the objects change), per lookahead.

    ``std_t``: std over anchor times of softmax(z_game), mean over channels x categories (0: the game
    encoder ignores the game); ``dz``: mean |z_game(lookahead) - z_game(first lookahead)|;
    ``code_change``: fraction of (anchor, channel) argmax codes that differ from the first lookahead.
    """
    from robosaber.generator.features import game_features, rest_pose
    from robosaber.generator.infer import map_end_s
    from robosaber.generator.model import GameBatch

    cfg = model.cfg
    keys = ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")
    z: dict[float, list[torch.Tensor]] = {la: [] for la in lookaheads}
    for d in difficulties:
        ts = np.arange(0.0, map_end_s(d), step_s)
        hist = torch.from_numpy(np.tile(rest_pose(cfg.player_height_m), (len(ts), cfg.history, 1)))
        for la in lookaheads:
            f = game_features(d, ts, n=cfg.n_objects, lookahead_s=la, floor_s=cfg.floor_s)
            z[la].append(model.game_logits(GameBatch(*(torch.from_numpy(getattr(f, k)) for k in keys), hist)))
    out = {}
    for la in lookaheads:
        zl, z0 = z[la], z[lookaheads[0]]
        out[la] = {
            "std_t": float(np.mean([zz.softmax(-1).std(0).mean() for zz in zl])),
            "dz": float(np.mean([(a - b).abs().mean() for a, b in zip(zl, z0)])),
            "code_change": float(np.mean([(a.argmax(-1) != b.argmax(-1)).float().mean() for a, b in zip(zl, z0)])),
        }
    return out


def plot_fig4(rows: list[dict], methods: list[str], lookahead: float, path: Path, title: str) -> Path:
    """Fig. 4: per held-out difficulty, argmax vs each candidate count (bars) and the expert (tick)."""
    from robosaber.psp.plots import new_figure, save_png

    maps = list(dict.fromkeys(r["map"] for r in rows))
    bars = [ARGMAX] + [m for m in methods if m not in (ARGMAX, EXPERT)]
    colours = ["tab:gray", "tab:blue", "tab:orange", "tab:green", "tab:purple"]
    fig = new_figure(max(6.0, 0.75 * len(maps) + 2.5), 6.0)
    axes = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(maps))
    w = 0.8 / len(bars)
    for ax, key, label in zip(axes, ("ts", "score_frac"), ("r_TS (torchsaber rules)", "game score / max score")):
        for j, method in enumerate(bars):
            vals, errs = [], []
            for m in maps:
                v = [r[key] for r in rows if r["method"] == method and r["map"] == m and r["lookahead"] == lookahead]
                vals.append(np.mean(v) if v else np.nan)
                errs.append(sem(v) if len(v) > 1 else 0.0)
            ax.bar(x + (j - (len(bars) - 1) / 2) * w, vals, w, yerr=np.nan_to_num(errs), capsize=2,
                   color=colours[j % len(colours)], label=method)
        ex = per_map_mean(rows, EXPERT, key)
        if ex:
            ax.plot(x, [ex.get(m, np.nan) for m in maps], "k_", markersize=18, markeredgewidth=2, label=EXPERT)
        ax.set_ylabel(label)
        ax.set_ylim(0, 1.05)
        ax.grid(axis="y", alpha=0.3)
    # above the panels, so it covers no bar whatever the scores
    axes[0].legend(fontsize=7, ncol=len(bars) + 1, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    axes[0].set_title(title, fontsize=9, pad=16)
    axes[1].set_xticks(x, [m.replace("/", "\n") for m in maps], fontsize=7)
    axes[1].set_xlabel("held-out map difficulty")
    return save_png(fig, path)


def plot_lookahead(rows: list[dict], methods: list[str], path: Path, title: str) -> Path:
    """r_TS and game score fraction against the lookahead (mean +- SE over difficulties x seeds)."""
    from robosaber.psp.plots import new_figure, save_png

    fig = new_figure(7.5, 3.2)
    axes = fig.subplots(1, 2)
    for ax, key, label in zip(axes, ("ts", "score_frac"), ("r_TS", "game score / max score")):
        for method in methods:
            if method == EXPERT:
                continue
            las = sorted({r["lookahead"] for r in rows if r["method"] == method})
            mu = [np.mean([r[key] for r in rows if r["method"] == method and r["lookahead"] == la]) for la in las]
            se = [sem([r[key] for r in rows if r["method"] == method and r["lookahead"] == la]) for la in las]
            ax.errorbar(las, mu, yerr=np.nan_to_num(se), marker="o", capsize=3, label=method)
        ex = [r[key] for r in rows if r["method"] == EXPERT]
        if ex:
            ax.axhline(float(np.mean(ex)), color="black", ls="--", lw=1, label=f"{EXPERT} (own lookahead)")
        ax.set_xlabel("lookahead (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    return save_png(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/generator", help="weights file or folder")
    ap.add_argument("--maps", nargs="*", default=[], help="map folders or zips (held out from training)")
    ap.add_argument("--procedural-seed", type=int, default=None,
                    help="also play the held-out procedural difficulties of this scripted-data seed (one per difficulty, 60 s)")
    ap.add_argument("--scorer", default="torchsaber", choices=("torchsaber", "player"), help="candidate scorer")
    ap.add_argument("--rescue", type=int, default=0, help="rescue rounds (Selection.rescue_rounds)")
    ap.add_argument("--crossover", type=int, default=0, help="hand-by-hand recombination of the N best (Selection.crossover_top)")
    ap.add_argument("--hand-rounds", type=int, default=0, help="per-hand search rounds over every drawn candidate (Selection.hand_rounds)")
    ap.add_argument("--warp-frames", type=int, default=0, help="per-hand time warp of the pick by up to N frames (Selection.warp_frames)")
    ap.add_argument("--aim-rounds", type=int, default=0, help="reach for uncut notes, one per round (Selection.aim_rounds)")
    ap.add_argument("--plan-top", type=int, default=0, help="two-chunk planning over this many candidates")
    ap.add_argument("--hardest", type=int, default=0, help="only the N hardest Standard difficulties per map (0: all)")
    ap.add_argument("--candidates", type=int, nargs="+", default=[64], help="candidate counts to compare")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--lookahead", type=float, default=2.0, help="purview s (when --lookaheads is not given)")
    ap.add_argument("--lookaheads", default=None, help="comma-separated purviews, e.g. 2.0,1.5,1.0,0.5")
    ap.add_argument("--no-expert", action="store_true", help="skip the scripted expert")
    ap.add_argument("--no-argmax", action="store_true", help="skip argmax (no Fig. 4 comparison)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--per-map", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--plot", type=Path, default=None, help="Fig. 4 PNG (per difficulty: candidates vs argmax)")
    ap.add_argument("--lookahead-plot", type=Path, default=None, help="PNG of the scores against the lookahead")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    lookaheads = [float(x) for x in args.lookaheads.split(",")] if args.lookaheads else [args.lookahead]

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
        # a map folder named "map" (one per song folder) is labelled by its song folder
        label = Path(m).parent.name if Path(m).name == "map" else Path(m).name
        diffs.extend((label, d) for d in ds)
    if args.procedural_seed is not None:
        from robosaber.generator.scripted_data import ScriptedDataSpec, held_out_difficulties

        diffs.extend(held_out_difficulties(ScriptedDataSpec(seed=args.procedural_seed)))
    from robosaber.generator.infer import Selection

    sel = Selection(rescue_rounds=args.rescue, plan_top=args.plan_top, crossover_top=args.crossover, hand_rounds=args.hand_rounds,
                    warp_frames=args.warp_frames, aim_rounds=args.aim_rounds)
    rows = []
    t_all = time.perf_counter()
    for name, d in diffs:
        label = f"{name}/{d.difficulty}"
        first = len(rows)
        for la in lookaheads:
            for n in args.candidates:
                for seed in args.seeds:
                    s, _, g = play_map(model, d, lookahead_s=la, n_candidates=n, seed=seed, device=args.device,
                                       scorer=args.scorer, selection=sel)
                    rows.append(_row(gen_method(n), label, s, seed, la, s["wall_time_s"], row_misses(d, g)))
            if not args.no_argmax:
                s, _, g = play_map(model, d, lookahead_s=la, argmax=True, device=args.device)
                rows.append(_row(ARGMAX, label, s, 0, la, s["wall_time_s"], row_misses(d, g)))
        if not args.no_expert:
            t0 = time.perf_counter()
            motion = scripted_play(d, Skill.expert(height_m=height), 0)
            wall = time.perf_counter() - t0
            s, g = score_play(motion, d, height)
            rows.append(_row(EXPERT, label, s, 0, float("nan"), wall, row_misses(d, g)))
        got = rows[first:]
        print(f"  {label}: " + "  ".join(
            f"{m} ts={np.mean([r['ts'] for r in got if r['method'] == m]):.3f}" for m in dict.fromkeys(r["method"] for r in got)
        ), flush=True)

    methods = list(dict.fromkeys(r["method"] for r in rows))
    print()
    for line in machine_lines(args.device, args.threads):
        print(line)
    print(f"model {version}; {len(diffs)} held-out difficulties; candidates {args.candidates}; seeds {args.seeds}; "
          f"lookaheads {lookaheads} s; {time.perf_counter() - t_all:.0f} s in all")
    print()
    cols = ("ts", "score_frac", "good", "bad", "miss", *(f"miss_{r}" for r in ROWS), "bombs_hit", "walls_hit", "wall_s")
    print("| player | lookahead s | " + " | ".join(cols[:1]) + " | ts SE | " + " | ".join(cols[1:]) + " | failed |")
    print("|---|---:|" + "---:|" * (len(cols) + 2))
    for method in methods:
        las = [float("nan")] if method == EXPERT else lookaheads
        for la in las:
            rs = [r for r in rows if r["method"] == method and (method == EXPERT or r["lookahead"] == la)]
            ts_se = sem(list(per_map_mean(rs, method, "ts").values()))
            vals = [f"{np.nanmean([r[c] for r in rs]):.3f}" for c in cols]
            la_s = "own" if method == EXPERT else f"{la:.1f}"
            print(f"| {method} | {la_s} | {vals[0]} | {ts_se:.3f} | " + " | ".join(vals[1:]) +
                  f" | {sum(bool(r['failed']) for r in rs)}/{len(rs)} |")

    gens = [m for m in methods if m not in (ARGMAX, EXPERT)]
    if EXPERT in methods:
        ex = per_map_mean(rows, EXPERT, "ts")
        ex_mean = float(np.mean(list(ex.values())))
        print()
        for m in gens + ([ARGMAX] if ARGMAX in methods else []):
            for la in lookaheads:
                g = per_map_mean(rows, m, "ts", la)
                ratio = float(np.mean(list(g.values()))) / ex_mean if ex_mean > 0 else float("nan")
                per = [g[k] / ex[k] for k in g if ex.get(k, 0) > 0]
                print(f"ratio r_TS {m} / {EXPERT} at lookahead {la:.1f} s: {ratio:.3f} "
                      f"(per difficulty {min(per):.3f} .. {max(per):.3f})")
    if ARGMAX in methods:
        print()
        for m in gens:
            for la in lookaheads:
                parts = []
                for key in ("ts", "score_frac"):
                    w, t, n = beats(rows, m, key, la)
                    parts.append(f"{key}: {w}/{n}" + (f" ({t} ties)" if t else ""))
                print(f"{m} beats argmax at lookahead {la:.1f} s on " + ", ".join(parts) + " held-out difficulties")
    if len(lookaheads) > 1:
        print()
        print("| player | slope d r_TS / d lookahead (per s) | SE | (difficulty, seed) pairs |")
        print("|---|---:|---:|---:|")
        for m in gens + ([ARGMAX] if ARGMAX in methods else []):
            s, se, n = lookahead_slope(rows, m)
            print(f"| {m} | {s:+.4f} | {se:.4f} | {n} |")
        dep = game_dependence(model, [d for _, d in diffs], lookaheads)
        print()
        print("z_game dependence on the game (anchors every 0.25 s, rest-pose history; see game_dependence):")
        print(f"| lookahead s | std over time of code probabilities | mean abs dz vs {lookaheads[0]:.1f} s | argmax codes changed |")
        print("|---:|---:|---:|---:|")
        for la, g in dep.items():
            print(f"| {la:.1f} | {g['std_t']:.2e} | {g['dz']:.2e} | {g['code_change']:.3f} |")
    if args.per_map:
        print()
        for r in rows:
            print(f"{r['method']:<24}{r['map']:<26}{r['seed']:>3}{r['lookahead']:>5.1f}" + "".join(f"{r[c]:>9.3f}" for c in cols))
    title = f"generator {version}, held-out demo maps"
    if args.plot and ARGMAX in methods:
        print(f"\nFig. 4 plot: {plot_fig4(rows, methods, lookaheads[0], args.plot, f'{title}, lookahead {lookaheads[0]:.1f} s, seeds {args.seeds}')}")
    if args.lookahead_plot:
        print(f"lookahead plot: {plot_lookahead(rows, methods, args.lookahead_plot, f'{title}, seeds {args.seeds}')}")
    if args.json:
        args.json.write_text(json.dumps({"model": version, "lookaheads": lookaheads, "rows": rows}, indent=1, default=str))


if __name__ == "__main__":
    main()
