"""Benchmark: replay reading throughput per core (recordings/s and MB/s) against plain file reading.

Reads the public sample replays in ../shared/data/real (or ``--data``; synthetic recordings when the
folder is absent) in one process, one thread, and times each stage on the same bytes:

* ``file read``: ``Path.read_bytes`` only (the files are in the page cache after a warm-up pass),
* ``read_bsor`` / ``read_xror``: parse into a :class:`Recording` (XROR: fpzip decoded in a forked
  child by default, and once more in-process to show what the isolation costs),
* ``+ motion``: parse and resample to 60 fps TorchSaber motion,
* ``+ tables``: parse and build the three arrow tables (score recomputation included),
* ``boxrr tar``: stream the XROR files out of a user tar (``iter_tar_recordings``) and parse them.

MB/s counts input file bytes. Prints one table; not part of the test run.

    python -m benchmarks.replays_read [--repeat 5] [--data PATH]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from benchmarks._common import git_commit
from robosaber.formats.boxrr import iter_tar_recordings, read_member, write_user_tar
from robosaber.formats.bsor import read_bsor, write_bsor
from robosaber.formats.xror import read_xror, write_xror
from robosaber.motion.convert import recording_to_motion
from robosaber.synthetic.recording import make_synthetic_recording
from stages.ingest_replays import recording_tables

REPO = Path(__file__).resolve().parents[1]


def _inputs(data_dir: Path, tmp: Path) -> tuple[list[Path], list[Path], str]:
    bsor = sorted(data_dir.glob("**/*.bsor"))
    xror = [p for p in sorted(data_dir.glob("**/*.xror")) if "tiltbrush" not in p.name]
    if bsor and xror:
        return bsor, xror, f"real samples in {data_dir}"
    bsor, xror = [], []
    for seed in range(6):
        rec = make_synthetic_recording(seed=seed, n_frames=27000, n_notes=1500)
        (tmp / f"s{seed}.bsor").write_bytes(write_bsor(rec))
        (tmp / f"s{seed}.xror").write_bytes(write_xror(rec))
        bsor.append(tmp / f"s{seed}.bsor")
        xror.append(tmp / f"s{seed}.xror")
    return bsor, xror, "synthetic (27000 frames, 1500 notes each)"


def _time(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timing repeats (best is reported)")
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "real")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        bsor, xror, what = _inputs(args.data, tmp)
        members = {p.stem + str(i): p.read_bytes() for i, p in enumerate(xror)}
        tar = write_user_tar(tmp / "shard", "0bench-user", members)
        for p in bsor + xror + [tar]:
            p.read_bytes()  # warm the page cache
        rows = []

        def add(label: str, files: list[Path], fn: Callable[[], object]) -> None:
            mb = sum(p.stat().st_size for p in files) / 1e6
            dt = _time(fn, args.repeat)
            rows.append((label, len(files), mb, dt))

        def each(files, parse):
            return lambda: [parse(p) for p in files]

        add("file read (.bsor)", bsor, each(bsor, lambda p: p.read_bytes()))
        add("read_bsor", bsor, each(bsor, lambda p: read_bsor(p.read_bytes(), str(p))))
        add("read_bsor + motion", bsor, each(bsor, lambda p: recording_to_motion(read_bsor(p.read_bytes(), str(p)))))
        add("read_bsor + tables", bsor, each(bsor, lambda p: recording_tables(read_bsor(p.read_bytes(), str(p)))))
        add("file read (.xror)", xror, each(xror, lambda p: p.read_bytes()))
        add("read_xror", xror, each(xror, lambda p: read_xror(p.read_bytes(), str(p))))
        add(
            "read_xror (fpzip in-process)",
            xror,
            each(xror, lambda p: read_xror(p.read_bytes(), str(p), isolate_fpzip=False)),
        )
        add("read_xror + motion", xror, each(xror, lambda p: recording_to_motion(read_xror(p.read_bytes(), str(p)))))
        add("read_xror + tables", xror, each(xror, lambda p: recording_tables(read_xror(p.read_bytes(), str(p)))))
        add("boxrr tar: stream only", xror, lambda: [m for m in iter_tar_recordings(tar)])
        add("boxrr tar: stream + read_xror", xror, lambda: [read_member(m) for m in iter_tar_recordings(tar)])

    import fpzip
    import pyarrow

    print("Replay reading throughput, one process, one thread (best of", args.repeat, "runs)")
    print(f"machine   : {platform.node()} {platform.machine()} {platform.processor() or ''} "
          f"({os.cpu_count()} logical CPUs, load avg {os.getloadavg()[0]:.2f})")
    print(f"python    : {sys.version.split()[0]}  numpy {np.__version__}  pyarrow {pyarrow.__version__}  "
          f"fpzip {getattr(fpzip, '__version__', '?')}")
    print(f"git commit: {git_commit('robosaber/formats', 'robosaber/motion')}")
    print(f"inputs    : {what}")
    print()
    print(f"{'stage':32s} {'files':>5s} {'MB':>7s} {'seconds':>8s} {'rec/s':>8s} {'MB/s':>8s} {'x file read':>11s}")
    base = {}
    for label, n, mb, dt in rows:
        kind = "bsor" if "bsor" in label else "xror"
        if label.startswith("file read"):
            base[kind] = dt
        slow = dt / base[kind] if kind in base else float("nan")
        print(f"{label:32s} {n:5d} {mb:7.2f} {dt:8.4f} {n / dt:8.1f} {mb / dt:8.1f} {slow:11.1f}")


if __name__ == "__main__":
    main()
