"""TorchSaber speed: collision tests per second and candidate chunks per second, Warp vs reference.

Two workloads on random motions (hands wandering in front of the head, random rotations) against a
random map with NJS 18 and about 8 notes, 2 bombs and 1.5 walls per second:

* ``song``: B whole trajectories of F frames against every object of the map.
  "pair tests" = (trajectory, note, frame) triples inside each note's purview window; "segment-box
  tests" = pair tests x 2 sabers x keypoints x 2 colliders (nominal count: the kernel's bounding
  sphere test skips most of them).
* ``chunk``: the generator's candidate loop: 64 candidates x (1 carry + 16) frames against the
  objects of a 2 s lookahead window (``SimObjects.window``), one full ``simulate`` call (kernels and
  scoring) per chunk; reported as chunks per second.

Each workload runs on three backends: ``warp`` (the kernels), ``reference`` (the plain torch
implementation) and ``reference_compiled`` (``torch.compile`` of the reference's object and wall
tests; its first call, which compiles, is reported apart).

Usage: ``python -m benchmarks.torchsaber_speed [--device cpu|cuda] [--rules torchsaber|torchsaber_paper|game]
[--repeats 5] [--song-frames 6000] [--json benchmarks/results/torchsaber_speed_cuda.json]``. Prints a
table with machine, versions and commit. Kernel compile time is excluded (``warm_up``) and reported
separately.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

os.environ.setdefault("WARP_CACHE_PATH", str(Path(__file__).resolve().parents[1] / ".warp_cache"))

from benchmarks._common import ResultFile, machine_info
from robosaber.game.objects import Bombs, Difficulty, Notes, Walls, note_id
from robosaber.torchsaber import prepare_objects, simulate, warm_up
from robosaber.torchsaber.config import RULE_SETS, rule_set
from robosaber.torchsaber.simulate import window_start


def random_map(seconds: float, seed: int = 0) -> Difficulty:
    rng = np.random.default_rng(seed)
    n, nb, nw = int(8 * seconds), int(2 * seconds), max(int(1.5 * seconds), 1)
    t = np.sort(rng.uniform(1, seconds, n))
    lane, layer, col, d = (rng.integers(0, k, n).astype(np.int32) for k in (4, 3, 2, 9))
    notes = Notes(time_s=t, beat=t, lane=lane, layer=layer, colour=col, direction=d, angle=np.zeros(n),
                  scoring_type=np.full(n, 3, np.int32), kind=np.zeros(n, np.int32),
                  note_id=np.array([note_id(3, *map(int, x)) for x in zip(lane, layer, col, d)], dtype=np.int64))
    tb = np.sort(rng.uniform(1, seconds, nb))
    bombs = Bombs(time_s=tb, beat=tb, lane=rng.integers(0, 4, nb).astype(np.int32), layer=rng.integers(0, 3, nb).astype(np.int32))
    tw = np.sort(rng.uniform(1, seconds, nw))
    walls = Walls(time_s=tw, beat=tw, duration_s=rng.uniform(0.2, 2, nw), duration_beats=np.ones(nw),
                  lane=rng.integers(0, 3, nw).astype(np.int32), layer=np.zeros(nw, np.int32),
                  width=rng.integers(1, 3, nw).astype(np.int32), height=np.full(nw, 5, np.int32))
    return Difficulty("Standard", "Expert", 7, "bench.dat", "2.0.0", 18.0, 0.0, 150.0, notes, bombs, walls)


def random_motion(B: int, F: int, device: str, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    base = torch.tensor([[0.0, 0.0, 1.5], [0.35, 0.3, 1.1], [0.35, -0.3, 1.1]])
    pos = base + torch.cumsum(torch.randn(B, F, 3, 3, generator=g) * 0.03, 1).clamp(-0.6, 0.6)
    quat = torch.randn(B, F, 3, 4, generator=g)
    return pos.to(device), quat.to(device)


def timed(fn, repeats: int, device: str) -> float:
    """Median seconds of ``fn()`` over ``repeats`` runs (CUDA synchronised)."""
    fn()
    out = []
    for _ in range(repeats):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t = time.perf_counter()
        fn()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        out.append(time.perf_counter() - t)
    return float(np.median(out))


def copy_bandwidth(device: str, mib: int = 256) -> float:
    """Measured device memory bandwidth (bytes/s) of a large tensor copy: read + write."""
    n = mib * 2**20 // 4
    x = torch.empty(n, dtype=torch.float32, device=device)
    y = torch.empty_like(x)
    t = timed(lambda: y.copy_(x), 10, device)
    return 2 * x.numel() * 4 / t


def min_bytes(pos: torch.Tensor, quat: torch.Tensor, objs, n_traj: int) -> int:
    """The fewest bytes one simulate call must move: poses in, objects in, per-note results out.

    Per-note outputs are counted as 12 four-byte fields per (trajectory, note); everything else the
    kernels touch (keypoints, collision bit sets) is extra traffic, so the fraction is a lower bound.
    """
    tensors = [pos, quat, objs.note_f, objs.note_i, objs.bomb_f, objs.bomb_i, objs.wall_f]
    return sum(t.numel() * t.element_size() for t in tensors) + n_traj * objs.n_notes * 12 * 4


class CompiledReference:
    """``torch.compile`` of the reference's two heavy functions (object and wall tests), swapped into
    the module ``simulate`` calls while active, so a ``backend="reference"`` call runs compiled."""

    def __init__(self) -> None:
        from robosaber.torchsaber import reference as R

        self.R = R
        self.orig = (R.object_hits, R.wall_tests)
        self.compiled = (torch.compile(R.object_hits, dynamic=False), torch.compile(R.wall_tests, dynamic=False))

    def __enter__(self) -> "CompiledReference":
        self.R.object_hits, self.R.wall_tests = self.compiled
        return self

    def __exit__(self, *exc) -> None:
        self.R.object_hits, self.R.wall_tests = self.orig


def _measure(label: str, fn, repeats: int, dev: str, compiled: CompiledReference | None = None) -> tuple[float | None, float, str | None]:
    """(median seconds per call, seconds of the first call incl. compilation, error)."""
    try:
        t = time.perf_counter()
        if compiled is None:
            fn()
        else:
            with compiled:
                fn()
        if dev.startswith("cuda"):
            torch.cuda.synchronize()
        first = time.perf_counter() - t
        if compiled is None:
            return timed(fn, repeats, dev), first, None
        with compiled:
            return timed(fn, repeats, dev), first, None
    except Exception as e:  # noqa: BLE001 - a backend that cannot run this workload is a row with its error
        print(f"# {label}: {type(e).__name__}: {e}", file=sys.stderr)
        return None, 0.0, f"{type(e).__name__}: {str(e)[:400]}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--rules", default="torchsaber", choices=list(RULE_SETS))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--song-frames", type=int, default=6000)
    ap.add_argument("--song-batch", type=int, default=1)
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--chunk-frames", type=int, default=16)
    ap.add_argument("--skip-reference-song", action="store_true", help="the reference needs GBs for long songs")
    ap.add_argument("--compile", action=argparse.BooleanOptionalAction, default=True,
                    help="also time torch.compile of the reference")
    ap.add_argument("--check", action="store_true", help="also check warp == reference bit for bit on this device")
    ap.add_argument("--json", default="", help="write the result file here (rewritten after every row), "
                    "e.g. benchmarks/results/torchsaber_speed_cuda.json")
    args = ap.parse_args()

    dev = args.device
    cfg = rule_set(args.rules, device=dev)
    compile_s = warm_up(dev)
    info = machine_info(dev, "robosaber/torchsaber")
    out = ResultFile(args.json, "torchsaber_speed", info, vars(args))
    secs = args.song_frames / cfg.fps
    diff = random_map(secs + 2)
    objs = prepare_objects(diff, cfg)
    compiled = CompiledReference() if args.compile else None
    peak = copy_bandwidth(dev)
    out.set(copy_bandwidth_bytes_per_s=peak, warp_kernel_load_s=compile_s)

    # whole song
    pos, quat = random_motion(args.song_batch, args.song_frames, dev)
    kst, width = window_start(objs.note_f[:, 0], torch.zeros(args.song_batch, device=dev), cfg, args.song_frames)
    k = kst.long()[..., None] + torch.arange(width, device=dev)
    pairs = int(((k >= 1) & (k < args.song_frames)).sum())
    # candidate chunks
    C, Fc = args.candidates, args.chunk_frames + 1
    cpos, cquat = random_motion(C, Fc, dev, seed=2)
    t0 = secs / 2
    win = objs.window(t0, t0 + Fc / cfg.fps)
    dead = torch.zeros(C, win.n_notes, dtype=torch.bool, device=dev)
    kst, width = window_start(win.note_f[:, 0], torch.full((C,), t0 - objs.t_ref, device=dev), cfg, Fc)
    k = kst.long()[..., None] + torch.arange(width, device=dev)
    cpairs = int(((k >= 1) & (k < Fc)).sum())

    workloads = {
        "song": dict(fn=lambda be: simulate(pos, quat, 0.0, objs, cfg, backend=be), pairs=pairs, reps=args.repeats,
                     bytes=min_bytes(pos, quat, objs, args.song_batch),
                     desc=f"{args.song_batch} x {args.song_frames} frames vs {objs.n_notes} notes, {objs.n_bombs} bombs, {objs.n_walls} walls",
                     reference=not args.skip_reference_song and args.song_frames * objs.n_notes <= 4_000_000),
        "chunk": dict(fn=lambda be: simulate(cpos, cquat, t0, win, cfg, dead=dead, backend=be), pairs=cpairs,
                      reps=max(args.repeats * 10, 20), bytes=min_bytes(cpos, cquat, win, C),
                      desc=f"{C} candidates x {Fc} frames vs {win.n_notes} notes, {win.n_bombs} bombs, {win.n_walls} walls (2 s lookahead window)",
                      reference=True),
    }
    for name, w in workloads.items():
        times: dict[str, float | None] = {}
        backends = [("warp", "warp", None)]
        if w["reference"]:
            backends.append(("reference", "reference", None))
            if compiled is not None:
                backends.append(("reference_compiled", "reference", compiled))
        for label, be, comp in backends:
            t, first, err = _measure(f"{name}/{label}", lambda be=be, w=w: w["fn"](be), w["reps"] if label == "warp" else max(1, w["reps"] // 2), dev, comp)
            times[label] = t
            row = {"workload": name, "backend": label, "description": w["desc"], "seconds_per_call": t,
                   "first_call_s": first, "error": err}
            if t:
                row.update(pair_tests_per_s=w["pairs"] / t,
                           segment_box_tests_per_s=w["pairs"] * 2 * cfg.n_keypoints * 2 / t,
                           min_bytes_per_s=w["bytes"] / t, bandwidth_fraction=w["bytes"] / t / peak)
                if name == "chunk":
                    row["chunks_per_s"] = 1.0 / t
            out.add(row)
        summary = {"workload": name, "summary": True,
                   "warp_vs_reference": (times["reference"] / times["warp"]) if times.get("reference") and times.get("warp") else None,
                   "warp_vs_compiled": (times["reference_compiled"] / times["warp"]) if times.get("reference_compiled") and times.get("warp") else None}
        out.add(summary)

    checks = []
    if args.check:
        for label, (p_, q_, t_, o_, dd) in {
            "chunk": (cpos, cquat, t0, win, dead),
            "song (first 1200 frames)": (pos[:, :1200], quat[:, :1200], 0.0, objs.window(0.0, 20.0), None),
        }.items():
            a = simulate(p_, q_, t_, o_, cfg, dead=dd)
            b = simulate(p_, q_, t_, o_, cfg, dead=dd, backend="reference")
            same = bool(torch.equal(a.codes, b.codes) and torch.equal(a.outcome, b.outcome))
            same = same and bool(torch.allclose(a.reward, b.reward, atol=1e-5, equal_nan=True))
            contacts = int(((a.codes >> 9) != 0).sum())
            checks.append({"check": label, "warp_equals_reference": same, "contact_frames": contacts})
    out.finish(checks=checks)
    print("# TorchSaber speed")
    print(f"machine: {info['device']} | {info['cores']} cpus | torch threads {torch.get_num_threads()}")
    print(f"versions: {info['versions']} | commit {info['commit']}")
    print(f"device {dev} | rules {args.rules} | keypoints {cfg.n_keypoints} | warp kernel load/compile {compile_s:.2f} s")
    print()
    print("| workload | backend | seconds/call | first call s | pair tests/s | segment-box tests/s | chunks/s | bandwidth % |")
    print("|---|---|---|---|---|---|---|---|")
    for r in out.data["rows"]:
        if r.get("summary"):
            continue
        t = r["seconds_per_call"]
        if t is None:
            print(f"| {r['workload']} | {r['backend']} | error: {r['error'][:60]} | | | | | |")
            continue
        print(f"| {r['workload']} | {r['backend']} | {t:.5f} | {r['first_call_s']:.1f} | {r['pair_tests_per_s']:,.0f} | "
              f"{r['segment_box_tests_per_s']:,.0f} | {format(r['chunks_per_s'], ',.1f') if 'chunks_per_s' in r else ''} | "
              f"{100 * r['bandwidth_fraction']:.2f} |")
    for r in out.data["rows"]:
        if r.get("summary"):
            print(f"{r['workload']}: warp vs reference {r['warp_vs_reference'] or float('nan'):.1f}x, "
                  f"vs torch.compile {r['warp_vs_compiled'] or float('nan'):.1f}x")
    for c in checks:
        print(f"check {c['check']}: warp == reference on {dev}: {c['warp_equals_reference']} ({c['contact_frames']} contact frames)")
    print(f"memory bandwidth of {dev} (measured tensor copy): {peak / 1e9:,.1f} GB/s")


if __name__ == "__main__":
    main()
