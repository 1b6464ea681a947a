"""Benchmark: Beat Saber maps parsed per second on one core (``robosaber.formats.maps.read_map``).

Inputs: the real v2 maps of ``../shared/data/real/metaguard-simsaber/*/map`` (when present) and
procedurally generated maps (``robosaber.formats.mapgen``) in v2, v3 and v4, 3 minutes long with
all five difficulties, read both as folders and as zips. Each row: map set, maps per CPU second (one
process, one thread: the per-core rate), CPU ms per map, notes (colour notes + chain links) per
second, maps per wall second, and maps per CPU second including ``map_tables``.

    python -m benchmarks.maps_parse [--seconds 3] [--real-data PATH]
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
import pyarrow

from benchmarks._common import git_commit
from robosaber.formats import mapgen
from robosaber.formats.maps import map_tables, read_map

REPO = Path(__file__).resolve().parents[1]


def _rate(paths: list[Path], seconds: float, tables: bool) -> tuple[float, float, float, int]:
    """(maps per CPU second, maps per wall second, CPU ms per map, notes per map) over ``seconds`` of CPU.

    CPU time of this process is the per-core figure; wall time also counts waiting for a shared core.
    """
    notes = sum(sum(len(d.notes) for d in read_map(p).difficulties) for p in paths) / len(paths)
    n, c0, w0 = 0, time.process_time(), time.perf_counter()
    while True:
        for p in paths:
            m = read_map(p)
            if tables:
                map_tables(m)
            n += 1
        cpu = time.process_time() - c0
        if cpu >= seconds:
            wall = time.perf_counter() - w0
            return n / cpu, n / wall, 1000 * cpu / n, int(notes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    ap.add_argument("--real-data", type=Path, default=REPO.parent / "shared" / "data" / "real")
    args = ap.parse_args()

    sets: dict[str, list[Path]] = {}
    real = sorted((args.real_data / "metaguard-simsaber").glob("*/map"))
    if real:
        sets["real v2 (SimSaber, folders)"] = real
    tmp = tempfile.TemporaryDirectory()
    for v in mapgen.VERSIONS:
        files = [
            mapgen.generate_map(s, difficulties=("Easy", "Normal", "Hard", "Expert", "ExpertPlus"), version=v, duration_s=180)
            for s in range(3)
        ]
        sets[f"generated v{v} (folders)"] = [mapgen.write_map_folder(f, Path(tmp.name) / f"v{v}_{i}") for i, f in enumerate(files)]
        sets[f"generated v{v} (zips)"] = [mapgen.write_map_zip(f, Path(tmp.name) / f"v{v}_{i}.zip") for i, f in enumerate(files)]

    print(f"machine: {platform.node()} {platform.machine()} {platform.processor() or ''} cores={os.cpu_count()}")
    print(f"python {sys.version.split()[0]}  numpy {np.__version__}  pyarrow {pyarrow.__version__}  commit {git_commit('robosaber/formats/maps', 'robosaber/game')}")
    print("one process, one thread; maps/s per core = maps per CPU second of this process\n")
    head = (
        f"{'map set':30s} {'maps':>4s} {'notes/map':>9s} {'maps/s/core':>11s} {'ms/map':>7s} {'notes/s':>9s}"
        f" {'wall maps/s':>11s} {'+tables maps/s/core':>19s}"
    )
    print(head)
    print("-" * len(head))
    for name, paths in sets.items():
        rate, wall_rate, ms, notes = _rate(paths, args.seconds, tables=False)
        rate_t, _, _, _ = _rate(paths, args.seconds, tables=True)
        print(
            f"{name:30s} {len(paths):4d} {notes:9d} {rate:11.1f} {ms:7.2f} {rate * notes:9.0f}"
            f" {wall_rate:11.1f} {rate_t:19.1f}"
        )
    tmp.cleanup()


if __name__ == "__main__":
    main()
