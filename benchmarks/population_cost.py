"""Benchmark: playtest throughput (runs per device-hour) of the kinematic, physics and heavy-hand
physics agents, and the projected cost of the paper's full population study.

One *run* is what the ``playtest`` stage does per (map difficulty, agent, seed) unit, through the
same library code (:mod:`robosaber.population`): the scripted player's 3p motion at the agent's
lookahead, for the physics variants tracked by the shipped policy (``models/tracker/policy.pt``)
with hand mass x1 (``physics``) or x20 (``physics_heavy``), then scored by TorchSaber with the
``torchsaber`` and ``game`` rules. Maps are
demo-like: alternating-hand difficulties (``robosaber.players.maps.alternating_map``) at the demo
corpus' notes per second and NJS (``robosaber.synthetic.corpus.NPS``/``NJS``, Easy..ExpertPlus)
and durations between its 40 and 60 s. Needs only torch, numpy, warp-lang, mujoco (and mujoco-warp
for ``--device cuda``): no lake, Ray, DuckDB or pyarrow.

* ``--device cpu``: runs one at a time in this process, one torch thread, C MuJoCo (backend
  ``mujoco``), as a Ray task of the stage does on one core. Throughput is per *core*-hour; the
  machine-hour figure multiplies by the core count (units are independent single-core tasks).
* ``--device cuda``: the kinematic runs as on CPU (the scripted player is CPU code) but scored on
  the GPU; the physics runs of a variant are batched into one ``track`` call on the backend
  ``mujoco_warp`` with one world per run (``--batch`` worlds at a time). The worlds share one body
  geometry (head height rounded to ``--height-bin-m``) because mujoco_warp batches only worlds of
  one geometry. Throughput is per GPU-hour.

The projection: ``--study-maps`` (400) maps x 20 runs per variant (4 lookaheads x 5 seeds), 60 runs
per map over the 3 variants, each map lasting ``--study-map-s`` seconds (default: the benchmark
maps' mean duration; the cost of a run is taken as proportional to the song length), in
device-hours = sum over variants of runs / (runs per device-hour).

    python -m benchmarks.population_cost --device cpu --maps 3 --seeds 1 --out /tmp/cost_cpu.json
    python -m benchmarks.population_cost --device cuda --maps 5 --lookaheads 2,1 --seeds 2 --batch 64 \\
        --study-map-s 180 --out population_cost_gpu.json

Prints one table with the machine, package versions and git commit; never part of the test run.

Results on the 2-core project VM (AMD EPYC, CPU, torch 2.13.0+cpu, mujoco 4.0.1, warp 1.19.0,
commit e8a4be6+dirty; ``--device cpu --maps 5 --lookaheads 1 --seeds 1``, one run at a time on one
core while another job held the other core; 5 demo-like maps of 50.7 s mean)::

    variant         runs   seconds   s/run  runs/core-h  falls  resets game score study core-h
    kinematic          5       0.3    0.06       58,619      0       0      0.962          0.1
    physics            5      36.5    7.31          493      0      31      0.881         16.2
    physics_heavy      5      35.4    7.08          509      0      66      0.888         15.7
    full study: 400 maps x 60 runs (20 per variant), 51 s songs: 32.1 core-hours = 16.1 hours on this 2-core machine

Since commit a1dc2c8 the tracker keeps IK references per process
(``robosaber.tracker.env.REFERENCE_CACHE``), so the heavy-hands run of a motion reuses the IK of its
x1 run (same machine and flags, commit a1dc2c8, idle machine)::

    variant         runs   seconds   s/run  runs/core-h  falls  resets game score study core-h
    kinematic          5       0.3    0.06       55,461      0       0      0.962          0.1
    physics            5      30.3    6.05          595      0      31      0.881         13.4
    physics_heavy      5      19.6    3.91          920      0      66      0.888          8.7
    full study: 400 maps x 60 runs (20 per variant), 51 s songs: 22.3 core-hours = 11.1 hours on this 2-core machine

With ``--study-map-s 180`` (3-minute songs) the same throughput projects to 3.55x that, about 79
core-hours (114 before the cache). About half of an uncached physics run is the tracker's IK retargeting of the motion (CPU, one
frame at a time), a seventh C MuJoCo and the rest the environment and policy steps; on CUDA the IK
still runs on the host CPU, so it bounds runs per GPU-hour unless the host has many cores. The
demo's playtest stage measured 11.4 s per physics run with two units on the 2 cores under Ray (each
map's hardest difficulty) and 0.13 s per kinematic run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import ResultFile, git_commit, machine_info

ROOT = Path(__file__).resolve().parents[1]
#: The paper's three variants (the registry may hold more: ``robosaber.population.BODY_VARIANTS``).
VARIANTS = ("kinematic", "physics", "physics_heavy")
DEMO_DIFFICULTIES = ("Easy", "Normal", "Hard", "Expert", "ExpertPlus")


def machine(device: str) -> dict:
    import mujoco
    import warp

    info = {"host": platform.node(), "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "warp": warp.__version__, "mujoco": mujoco.__version__,
            "commit": git_commit('robosaber', 'benchmarks/population_cost.py'), "cores": os.cpu_count()}
    try:
        import mujoco_warp

        info["mujoco_warp"] = getattr(mujoco_warp, "__version__", "?")
    except ImportError:
        info["mujoco_warp"] = None
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info["cpu"] = cpu
    if device.startswith("cuda"):
        info["gpu"] = torch.cuda.get_device_name(0)
        info["cuda"] = torch.version.cuda
    return info


def demo_maps(n: int, seed: int = 0) -> list:
    """``n`` demo-like difficulties (cycling Easy..ExpertPlus), 40-60 s long, times in seconds."""
    from robosaber.players.maps import alternating_map
    from robosaber.synthetic.corpus import NJS, NPS, CorpusSpec

    spec = CorpusSpec()
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        name = DEMO_DIFFICULTIES[i % len(DEMO_DIFFICULTIES)]
        dur = float(rng.uniform(spec.min_duration_s, spec.max_duration_s))
        out.append(replace(alternating_map(NPS[name], dur, seed=seed + i, njs=NJS[name]), difficulty=name))
    return out


def _units(variant: str, jobs: list[tuple], a) -> list:
    """The stage's units of ``variant`` for ``jobs`` ((difficulty, lookahead, seed)), scripted expert motion."""
    from robosaber.population import PopulationConfig, Unit, build_agents

    lookaheads = sorted({la for _, la, _ in jobs})
    seeds = sorted({s for _, _, s in jobs})
    cfg = PopulationConfig(variants=[variant], lookaheads=lookaheads, seeds=seeds, physics_lookaheads=None,
                           physics_seeds=None, generator_model=None, tracker_policy=a.policy, device=a.device)
    agents, skipped = build_agents(cfg)
    if skipped:
        raise SystemExit(skipped[0])
    by_la = {ag.lookahead_s: ag for ag in agents}
    return [Unit.of(by_la[float(la)], seed, f"bench{i}", d.characteristic, d.difficulty, beatmap=d, device=a.device)
            for i, (d, la, seed) in enumerate(jobs)]


def bench_variant(variant: str, jobs: list[tuple], a) -> dict:
    """Time every run of ``variant`` (``jobs``: (difficulty, lookahead, seed)) through the library's
    unit code (:func:`robosaber.population.play_units`, as the ``playtest`` stage runs it); one row.

    CPU: one unit per call (one Ray task per unit in the stage). MuJoCo Warp: ``--batch`` units per
    call, tracked as one batch of worlds per body geometry (heights binned to ``--height-bin-m``)."""
    from robosaber.population import play_units

    units = _units(variant, jobs, a)
    cuda = a.device.startswith("cuda")
    batch = a.batch if a.physics_backend == "mujoco_warp" else 1
    song_s = sum(float(d.notes.time_s[-1]) + 2.0 for d, _, _ in jobs)
    t0 = time.perf_counter()
    results = []
    for start in range(0, len(units), batch):
        results += play_units(units[start:start + batch], height_bin_m=a.height_bin_m if cuda else None,
                              score_device=a.device if cuda else "cpu")
    if cuda:
        torch.cuda.synchronize()
    wall = time.perf_counter() - t0
    bad = [r for r in results if isinstance(r, str)]
    if bad:
        raise SystemExit(f"{variant}: {bad[0]}")
    n = len(jobs)
    per_hour = 3600.0 * n / wall
    return {"variant": variant, "runs": n, "seconds": wall, "s_per_run": wall / n, "song_s_per_run": song_s / n,
            "runs_per_device_hour": per_hour,
            "mean_game_score": float(np.mean([r["game_score"] / max(r["max_score"], 1) for r in results])),
            "falls": int(sum(r["falls"] or 0 for r in results)), "resets": int(sum(r["resets"] or 0 for r in results))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:i]")
    ap.add_argument("--maps", type=int, default=5, help="demo-like difficulties (Easy..ExpertPlus, 40-60 s)")
    ap.add_argument("--lookaheads", default="2,1", help="comma-separated lookahead times (s)")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per (map, lookahead)")
    ap.add_argument("--variants", default="kinematic,physics,physics_heavy")
    ap.add_argument("--physics-backend", choices=["mujoco", "mujoco_warp"], default=None,
                    help="tracker backend (default: mujoco_warp on cuda, mujoco on cpu)")
    ap.add_argument("--batch", type=int, default=256, help="mujoco_warp: worlds per track() call")
    ap.add_argument("--height-bin-m", type=float, default=0.05, help="cuda: body heights rounded to this (m) to batch")
    ap.add_argument("--policy", default=str(ROOT / "models/tracker/policy.pt"))
    ap.add_argument("--study-maps", type=int, default=400)
    ap.add_argument("--study-runs-per-variant", type=int, default=20, help="4 lookaheads x 5 seeds")
    ap.add_argument("--study-map-s", type=float, default=None, help="song length of a study map (s); default: these maps'")
    ap.add_argument("--warmup", action=argparse.BooleanOptionalAction, default=True,
                    help="one untimed run per variant first (Warp kernel compilation, policy load)")
    ap.add_argument("--out", default="", help="write the result file here (rewritten after every variant), "
                    "e.g. benchmarks/results/population_cost_cuda.json")
    a = ap.parse_args()
    if a.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit("--device cuda: torch sees no CUDA device")
    if a.physics_backend is None:
        from robosaber.tracker.backends import backend_for

        a.physics_backend = backend_for(a.device)
    if a.device == "cpu":
        torch.set_num_threads(1)
    maps = demo_maps(a.maps)
    lookaheads = [float(x) for x in a.lookaheads.split(",") if x]
    jobs = [(d, la, s) for d in maps for la in lookaheads for s in range(a.seeds)]
    info = machine(a.device)
    print("machine:", json.dumps(info), flush=True)
    result = ResultFile(a.out, "population_cost", {**machine_info(a.device, "robosaber", "benchmarks/population_cost.py"), **info},
                        vars(a))
    rows = []
    for variant in [v for v in a.variants.split(",") if v]:
        from robosaber.population import BODY_VARIANTS

        if variant not in BODY_VARIANTS:
            raise SystemExit(f"unknown variant {variant!r} (known: {', '.join(BODY_VARIANTS)})")
        if a.warmup:
            bench_variant(variant, jobs[:1], a)
        rows.append(bench_variant(variant, jobs, a))
        result.add(rows[-1])
        print(json.dumps(rows[-1]), flush=True)
    study_s = a.study_map_s or float(np.mean([r["song_s_per_run"] for r in rows]))
    unit = "GPU" if a.device.startswith("cuda") else "core"
    cores = 1 if unit == "GPU" else (os.cpu_count() or 1)
    study_runs = a.study_maps * a.study_runs_per_variant
    total = 0.0
    for r in rows:
        scale = study_s / r["song_s_per_run"]
        r["study_runs"] = study_runs
        r["study_device_hours"] = study_runs / r["runs_per_device_hour"] * scale
        total += r["study_device_hours"]
    print(f"\nplaytest throughput on {info.get('gpu') or info['cpu']} ({a.device}, physics backend {a.physics_backend}); "
          f"{len(maps)} demo-like maps "
          f"x {len(lookaheads)} lookahead(s) x {a.seeds} seed(s); mean song {np.mean([r['song_s_per_run'] for r in rows]):.1f} s")
    hdr = (f"{'variant':<14} {'runs':>5} {'seconds':>9} {'s/run':>7} {'runs/' + unit + '-h':>12} {'falls':>6} {'resets':>7} "
           f"{'game score':>10} {'study ' + unit + '-h':>12}")
    print(hdr)
    for r in rows:
        print(f"{r['variant']:<14} {r['runs']:>5} {r['seconds']:>9.1f} {r['s_per_run']:>7.2f} {r['runs_per_device_hour']:>12,.0f} "
              f"{r['falls']:>6} {r['resets']:>7} {r['mean_game_score']:>10.3f} {r['study_device_hours']:>12,.1f}")
    print(f"full study: {a.study_maps} maps x {a.study_runs_per_variant * len(VARIANTS)} runs "
          f"({a.study_runs_per_variant} per variant), {study_s:.0f} s songs: {total:,.1f} {unit}-hours"
          + (f" = {total / cores:,.1f} hours on this {cores}-core machine" if unit == "core" else "")
          + ("" if len(rows) == len(VARIANTS) else f" (only the {len(rows)} variant(s) measured)"))
    print("machine:", json.dumps(info))
    result.data["rows"] = rows
    result.finish(study_map_s=study_s, study_maps=a.study_maps, study_runs_per_map=a.study_runs_per_variant * len(VARIANTS),
                  study_device_hours=total, study_unit=f"{unit}-hours")


if __name__ == "__main__":
    main()
