"""TorchSaber against the real game: every MetaGuard/SimSaber replay through both rule sets.

For each replay with a map under ``<real>/metaguard-simsaber/*`` (``replay.bsor`` + ``map/``), run the
replay's own motion through TorchSaber (``robosaber.torchsaber.validate.compare_with_recording``) and
print per replay and rule set: three-way note agreement (good/bad/miss), real mistakes caught, real
good cuts wrongly flagged, median / p95 cut-time error, Pearson r of simulated vs recorded pre and
post ratings, fraction of recorded good cuts with exact pre / post / accuracy points (``game``),
simulated vs stored score and the simulation's wall time. The MetaGuard/xror samples have no maps
and are skipped (listed).

Frames: the ``game`` rule set simulates the replay's cleaned raw frames at their recorded times
(as the game did); ``torchsaber`` resamples to 60 fps and normalises the player like the paper.

Tuning procedure (``--tune``), the only way the ``game`` rule set's free geometry was chosen: a grid
search over the forward note offset ``x_offset`` in {0.80, 0.85, ..., 1.00} m and the vertical grid
offset ``z_offset`` in {-0.04, -0.02, 0, 0.02, 0.04} m, scoring each pair by the number of recorded
notes whose outcome agrees plus the number of recorded good cuts with exact accuracy points, summed
over all replays; ties keep the value closest to the documented geometry (0.9 m, 0). The winner is
printed; the defaults in ``TorchSaberConfig.game`` come from this search (x_offset 0.9, z_offset 0;
re-run after the MoveTowardsHead note placement, the recorded jump distance, the frozen note turn
and the note-plane swing ratings: the winner is unchanged and far ahead, 3914 vs 3416 for the next).

Bad-cut box (``--tune-bad-box``): the ``game`` rule set's bad-cut cube edge is chosen the same way,
over {0.30, 0.325, 0.35, 0.375, 0.40} m, maximising agreeing notes (ties: mistakes caught, then
the edge closest to 0.40). 0.35 m reproduces every recorded outcome; 0.40 m (SimSaber's README)
turns three touches the game never registered into bad cuts, 0.30 m loses recorded bad cuts.

Per-replay table (``game`` rules, printed after the summary): what each BSOR records that the
simulation depends on (platform, mod and game version, median frame rate, height setting or
automatic height, jump distance, saber offsets, left-handed, modifiers), then the fraction of recorded good
cuts with exact pre / post / accuracy points and all three, note agreement, mistakes caught and the
simulated vs stored score (difference in %), against the issue's bars (every component exact on at
least 95 % of good cuts, score within 0.05 %, agreement at least 99.7 %, mistakes caught at least
95 %).

Threads: ``--threads 1`` (default) times each replay on one torch thread. The validation's tensors
are small, and on a shared 2-core machine torch's intra-op thread pool costs far more than it
gives (king-for-a-day: 0.07 s on one thread, 1.8-2.1 s on two while other jobs run).
Usage: ``python -m benchmarks.torchsaber_validation [--real PATH] [--tune] [--json out.json] [--results benchmarks/results/torchsaber_validation_cpu.json] [--threads N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".warp_cache"))

import torch  # noqa: E402  (after WARP_CACHE_PATH)

from benchmarks._common import ResultFile, git_commit, machine_info  # noqa: E402  (after WARP_CACHE_PATH)
from robosaber.formats.maps import read_map  # noqa: E402  (after WARP_CACHE_PATH)
from robosaber.formats.recording import read_recording  # noqa: E402  (after WARP_CACHE_PATH)
from robosaber.torchsaber import TorchSaberConfig, warm_up  # noqa: E402  (after WARP_CACHE_PATH)
from robosaber.torchsaber.validate import compare_with_recording  # noqa: E402  (after WARP_CACHE_PATH)


def load(real: Path) -> list[tuple[str, object, object]]:
    out = []
    for folder in sorted((real / "metaguard-simsaber").iterdir()):
        if (folder / "replay.bsor").is_file() and (folder / "map").is_dir():
            rec = read_recording(folder / "replay.bsor")
            diff = read_map(folder / "map").difficulty(rec.difficulty, rec.mode)
            out.append((folder.name, rec, diff))
    return out


def summary_row(name: str, r: dict) -> str:
    pe = r["points_exact"] or {}
    ce = r["cut_time_error_s"]

    def f(x, fmt="{:.3f}"):
        return "-" if x is None else fmt.format(x)

    return (
        f"| {name} | {r['rules']} | {r['frames']} | {r['n_notes']} | {f(r['note_agreement'], '{:.4f}')} | "
        f"{r['mistakes_caught']}/{r['mistakes']} | {r['good_flagged']}/{r['good_recorded']} | "
        f"{f(ce['median'], '{:.4f}')} / {f(ce['p95'], '{:.4f}')} | {f(r['rating_corr_pre'])} | {f(r['rating_corr_post'])} | "
        f"{f(pe.get('all'))} ({f(pe.get('pre'), '{:.2f}')}/{f(pe.get('post'), '{:.2f}')}/{f(pe.get('acc'), '{:.2f}')}) | "
        f"{f(r['ts_score'])} | {r['simulated_score'] if r['simulated_score'] is not None else '-'} | {r['stored_score']} | "
        f"{r['sim_seconds']:.3f} |"
    )


def recorded_setup(rec) -> str:
    """What the replay records that the simulation depends on, as table cells."""
    import numpy as np

    fps = f"{np.median(rec.frame_fps):.0f}" if rec.frame_fps is not None and len(rec.frame_fps) else "-"
    height = f"{rec.height:.2f}" if rec.height and rec.height > 0 else f"auto ({len(rec.heights)} events)"
    offsets = "yes" if rec.saber_offsets is not None else "no"
    jd = f"{rec.jump_distance:.2f}" if rec.jump_distance else "-"
    mods = ",".join(rec.modifiers) or "-"
    return (
        f"{rec.platform} | {rec.mod_version} / {rec.game_version} | {fps} | {height} | {jd} | {offsets} | "
        f"{'yes' if rec.left_handed else 'no'} | {mods}"
    )


def replay_row(name: str, rec, r: dict) -> str:
    """One per-replay row (``game`` rules): recorded setup, exact points, agreement, mistakes, score."""
    pe = r["points_exact"]
    ss, st = r["simulated_score"], r["stored_score"]
    dev = score_diff_pct(r)
    dev = float("nan") if dev is None else dev
    return (
        f"| {name} | {recorded_setup(rec)} | {r['good_recorded']} | {pe['pre']:.3f} | {pe['post']:.3f} | {pe['acc']:.3f} | "
        f"{pe['all']:.3f} | {r['note_agreement']:.4f} | {r['mistakes_caught']}/{r['mistakes']} | {ss} | {st} | {dev:+.3f} |"
    )


REPLAY_HEADER = (
    "| replay | platform | mod / game | fps | height | JD (m) | saber offsets | left-handed | modifiers | good cuts | pre exact | "
    "post exact | acc exact | all exact | agreement | mistakes caught | sim score | stored | diff % |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def tune_bad_box(items: list) -> float:
    """The bad-cut cube edge (m) that reproduces the most recorded outcomes (module docstring)."""
    best = None
    print("\n## bad-cut box (game rule set): agreeing notes and mistakes caught, summed over replays")
    print("| edge (m) | agreeing notes | mistakes caught |")
    print("|---|---|---|")
    for edge in (0.30, 0.325, 0.35, 0.375, 0.40):
        cfg = TorchSaberConfig.game(bad_box=(edge, edge, edge))
        agree = caught = 0
        for _, rec, diff in items:
            r = compare_with_recording(rec, diff, cfg)
            agree += round(r["note_agreement"] * r["n_notes"])
            caught += r["mistakes_caught"]
        print(f"| {edge:.3f} | {agree} | {caught} |")
        key = (agree, caught, -abs(edge - 0.40))
        if best is None or key > best[0]:
            best = (key, edge)
    print(f"\nbest: bad-cut box {best[1]:.3f} m")
    return best[1]


def tune(items: list) -> tuple[float, float]:
    best = None
    print("\n## tuning (game rule set): agreeing notes + exact accuracy points, summed over replays")
    print("| x_offset | z_offset | agreeing notes | exact acc | objective |")
    print("|---|---|---|---|---|")
    for x in (0.80, 0.85, 0.90, 0.95, 1.00):
        for z in (-0.04, -0.02, 0.0, 0.02, 0.04):
            cfg = TorchSaberConfig.game(x_offset=x, z_offset=z)
            agree = acc = 0
            for _, rec, diff in items:
                r = compare_with_recording(rec, diff, cfg)
                agree += round(r["note_agreement"] * r["n_notes"])
                acc += round(r["points_exact"]["acc"] * r["good_recorded"])
            obj = agree + acc
            print(f"| {x:.2f} | {z:+.2f} | {agree} | {acc} | {obj} |")
            key = (obj, -abs(x - 0.9) - abs(z))
            if best is None or key > best[0]:
                best = (key, x, z)
    print(f"\nbest: x_offset {best[1]:.2f}, z_offset {best[2]:+.2f}")
    return best[1], best[2]


def score_diff_pct(r: dict) -> float | None:
    """Simulated minus stored score, in % of the stored one (None without both)."""
    ss, st = r["simulated_score"], r["stored_score"]
    return None if not st or ss is None else 100.0 * (ss - st) / st


def result_row(name: str, r: dict) -> dict:
    """One replay's game-rule numbers for the results file."""
    pe = r["points_exact"] or {}
    keys = ("n_notes", "good_recorded", "note_agreement", "mistakes", "mistakes_caught", "good_flagged",
            "simulated_score", "stored_score", "recomputed_score")
    return {"replay": name, **{k: r[k] for k in keys}, **{f"{k}_exact": pe.get(k) for k in ("pre", "post", "acc", "all")},
            "score_diff_pct": score_diff_pct(r)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", type=Path, default=Path(os.environ.get("ROBOSABER_REAL_DATA", ROOT.parent / "shared" / "data" / "real")))
    ap.add_argument("--tune", action="store_true")
    ap.add_argument("--tune-bad-box", action="store_true", help="re-run the bad-cut box measurement")
    ap.add_argument("--json", type=Path, default=None, help="write the full per-note reports here")
    ap.add_argument("--results", type=Path, default=None,
                    help="write the per-replay game-rule results (benchmarks/results format: machine, rows) here")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (see the module docstring)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    import warp as wp

    warm_up("cpu")
    items = load(args.real)
    commit = git_commit('robosaber/torchsaber')
    print("# TorchSaber validation against recorded replays")
    print(f"machine: {platform.node()} | {platform.machine()} | {os.cpu_count()} cpus | torch threads {torch.get_num_threads()}")
    print(f"versions: python {platform.python_version()} | torch {torch.__version__} | warp {wp.__version__} | commit {commit}")
    skipped = sorted(p.name for p in (args.real / "metaguard-xror").glob("*.bsor"))
    print(f"replays with maps: {', '.join(n for n, _, _ in items)}; skipped (no map): {', '.join(skipped)}")
    print()
    print("| replay | rules | frames | notes | agreement | mistakes caught | good flagged | cut time err med/p95 (s) | r pre | r post | points exact all (pre/post/acc) | r_TS | sim score | stored | sim s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    reports = []
    game_rows = []
    results = ResultFile(args.results, "benchmarks/torchsaber_validation.py (game rules, raw frames)",
                         machine_info("cpu", "robosaber/torchsaber"), {"threads": args.threads}) if args.results else None
    totals: dict[str, dict[str, float]] = {}
    for name, rec, diff in items:
        for cfg in (TorchSaberConfig.torchsaber(), TorchSaberConfig.game()):
            t = time.perf_counter()
            r = compare_with_recording(rec, diff, cfg)
            r["wall_s"] = time.perf_counter() - t
            print(summary_row(name, r))
            reports.append({"replay": name, **r})
            if cfg.is_game:
                game_rows.append(replay_row(name, rec, r))
                if results is not None:
                    results.add(result_row(name, r))
            tt = totals.setdefault(cfg.rules, {"notes": 0, "agree": 0, "mistakes": 0, "caught": 0, "good": 0, "flagged": 0, "exact": 0, "max_s": 0.0})
            tt["notes"] += r["n_notes"]
            tt["agree"] += round(r["note_agreement"] * r["n_notes"])
            tt["mistakes"] += r["mistakes"]
            tt["caught"] += r["mistakes_caught"]
            tt["good"] += r["good_recorded"]
            tt["flagged"] += r["good_flagged"]
            tt["exact"] += round((r["points_exact"] or {}).get("all", 0.0) * r["good_recorded"])
            tt["max_s"] = max(tt["max_s"], r["total_seconds"])
    print()
    print("| rules | notes | agreement | mistakes caught | good cuts flagged | points exact | slowest replay (s, total) |")
    print("|---|---|---|---|---|---|---|")
    for rules, tt in totals.items():
        print(
            f"| {rules} | {tt['notes']} | {tt['agree'] / tt['notes']:.4f} | {tt['caught']}/{tt['mistakes']} "
            f"({tt['caught'] / max(tt['mistakes'], 1):.0%}) | {tt['flagged']}/{tt['good']} ({tt['flagged'] / max(tt['good'], 1):.2%}) | "
            f"{tt['exact'] / max(tt['good'], 1):.3f} | {tt['max_s']:.3f} |"
        )
    print("\ntargets (game): agreement >= 0.99, mistakes caught >= 85%, good cuts flagged <= 0.5%, points exact >= 0.90, < 1 s per replay")
    print("\n## per replay (game rules)\n")
    print(REPLAY_HEADER)
    print("\n".join(game_rows))
    print("\nbars (issue 15): pre, post and acc each exact on >= 0.95 of good cuts; |diff| <= 0.05 %; agreement >= 0.997; mistakes caught >= 95 %")
    if args.json:
        args.json.write_text(json.dumps(reports, indent=1))
    if results is not None:
        results.finish()
    if args.tune:
        tune(items)
    if args.tune_bad_box:
        tune_bad_box(items)


if __name__ == "__main__":
    main()
