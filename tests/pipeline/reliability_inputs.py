"""Shared by the reliability tests: small real recordings, and the CLI run in its own process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: Runs the CLI; with a first argument ``--go FILE`` it waits for FILE first (after the imports),
#: so processes started together reach their command at the same moment.
CLI = (
    "import os, sys, time\n"
    "from pipeline.cli import main\n"
    "if sys.argv[1:2] == ['--go']:\n"
    "    go = sys.argv[2]; del sys.argv[1:3]\n"
    "    while not os.path.exists(go): time.sleep(0.005)\n"
    "main()\n"
)
#: A cheap graph: register the inbox and ingest the recordings, in-process (no Ray).
CHEAP_RUN = ["run", "--until", "ingest_replays", "--set", "runtime.use_ray=false", "--set", "ingest_replays.min_frames=600"]


def write_bsors(folder: Path, n: int, frames: int = 3000, start: int = 0) -> list[Path]:
    """``n`` distinct synthetic BSOR recordings ``rec<i>.bsor`` in ``folder``."""
    from robosaber.formats.bsor import write_bsor
    from robosaber.synthetic.recording import make_synthetic_recording

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(start, start + n):
        p = folder / f"rec{i}.bsor"
        p.write_bytes(write_bsor(make_synthetic_recording(seed=i, n_frames=frames, recording_id=f"rec{i}")))
        out.append(p)
    return out


def cli_env(tmp_path: Path) -> dict:
    """Environment of a CLI subprocess: this checkout's code, its own Ray-session records."""
    env = dict(os.environ, PYTHONPATH=str(REPO), RAY_USAGE_STATS_ENABLED="0", COLUMNS="200")
    env["ROBOSABER_STATE_DIR"] = str(tmp_path / "state")
    env.pop("ROBOSABER_LAKE", None)
    env.pop("ROBOSABER_INBOX", None)
    return env


def run_cli(args: list[str], env: dict, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CLI, *args], env=env, cwd=REPO, capture_output=True, text=True, check=False,
                          timeout=timeout, **kw)


def start_cli(args: list[str], env: dict, go: Path | None = None, **kw) -> subprocess.Popen:
    pre = ["--go", str(go)] if go is not None else []
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.STDOUT)
    return subprocess.Popen([sys.executable, "-c", CLI, *pre, *args], env=env, cwd=REPO, text=True, **kw)


def row_counts(lake_dir: Path, tables: list[str]) -> dict[str, int]:
    """Committed rows per table, counted from the Parquet files themselves."""
    import pyarrow.parquet as pq

    from pipeline.lake import Lake

    lake = Lake(lake_dir)
    return {t: sum(pq.ParquetFile(lake.abspath(f)).metadata.num_rows for f in lake.table_files(t)) for t in tables}


def process_tree(pid: int) -> dict[int, tuple[str, str]]:
    """Live processes below ``pid``: pid -> (start time in ticks, command line), from ``/proc``."""
    info: dict[int, tuple[int, str, str]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        rest = stat[stat.rindex(")") + 2 :].split()
        if rest[0] not in ("Z", "X"):
            info[int(entry.name)] = (int(rest[1]), rest[19], cmd)
    out, todo = {}, [pid]
    while todo:
        parent = todo.pop()
        for child, (ppid, start, cmd) in info.items():
            if ppid == parent and child not in out:
                out[child] = (start, cmd)
                todo.append(child)
    return out


def still_alive(procs: dict[int, tuple[str, str]]) -> dict[int, str]:
    """Those of ``procs`` (from :func:`process_tree`) still running, same start time (no pid reuse)."""
    alive = {}
    for pid, (start, cmd) in procs.items():
        try:
            rest = (Path("/proc") / str(pid) / "stat").read_text()
        except OSError:
            continue
        rest = rest[rest.rindex(")") + 2 :].split()
        if rest[0] not in ("Z", "X") and rest[19] == start:
            alive[pid] = cmd
    return alive
