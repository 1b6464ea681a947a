"""What a killed run leaves is cleaned up: unreferenced lake files (vacuum) and its local Ray's processes."""

from __future__ import annotations

import json
import os
import signal
import time
from datetime import UTC
from pathlib import Path

import pyarrow as pa
import pytest
from cli_helpers import invoke as _invoke
from reliability_inputs import (
    CHEAP_RUN,
    cli_env,
    process_tree,
    run_cli,
    start_cli,
    still_alive,
    write_bsors,
)

from pipeline.lake import Lake


def _orphans(lake: Lake) -> list[str]:
    """Leave what a run killed before its commit leaves: data files, a commit never renamed."""
    from datetime import datetime

    from schemas.core import QUARANTINE

    txn = lake.transaction("killed", "s")
    row = {"source": "x", "stage": "s", "reason": "r", "run_id": "killed",
           "quarantined_at": datetime.now(UTC), "content_hash": None}
    files = txn.write("quarantine", pa.Table.from_pylist([row], schema=QUARANTINE.schema))
    Path(lake._p("_log", ".00000000000000000001-killed.tmp")).write_text("{")
    Path(lake.catalog_path() + ".123-abcd.tmp").write_bytes(b"")
    return files


def test_vacuum_removes_what_killed_writers_left_and_keeps_commits(tmp_path):
    lk = tmp_path / "lk"
    assert _invoke("--lake", str(lk), "add", *map(str, write_bsors(tmp_path / "in", 2))).exit_code == 0
    assert _invoke("--lake", str(lk), *CHEAP_RUN).exit_code == 0
    lake = Lake(lk)
    kept = {f: Path(lake.abspath(f)).stat().st_size for t in ("replays", "replay_motion") for f in lake.table_files(t)}
    orphans = _orphans(lake)
    res = _invoke("--lake", str(lk), "vacuum", "--older-than", "3600")
    assert res.exit_code == 0 and "nothing to remove" in res.output  # too young
    res = _invoke("--lake", str(lk), "vacuum")
    assert res.exit_code == 0, res.output
    assert "1 unreferenced Parquet file" in res.output and "1 unfinished commit" in res.output
    assert not any(Path(lake.abspath(f)).exists() for f in orphans)
    assert not list(Path(lake._p("_log")).glob(".*.tmp")) and not list(lk.glob("catalog.duckdb.*.tmp"))
    assert {f: Path(lake.abspath(f)).stat().st_size for f in kept} == kept
    assert Lake(lk).read("replays").num_rows == 2


def test_a_run_first_cleans_up_after_a_killed_one(tmp_path):
    lk = tmp_path / "lk"
    lake = Lake(lk)
    orphans = _orphans(lake)
    assert _invoke("--lake", str(lk), "add", *map(str, write_bsors(tmp_path / "in", 1))).exit_code == 0
    res = _invoke("--lake", str(lk), *CHEAP_RUN)
    assert res.exit_code == 0, res.output
    assert "cleaned up after an earlier run" in res.output
    assert not any(Path(lake.abspath(f)).exists() for f in orphans)
    assert Lake(lk).read("quarantine").num_rows == 0  # the killed run's rows never became visible


def _wait_for_ray(proc, timeout: float = 180) -> dict:
    """The driver's process tree once Ray's agents run (they are what outlives a killed driver)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read()
        tree = process_tree(proc.pid)
        if sum("Agent" in cmd for _, cmd in tree.values()) >= 2:
            return tree
        time.sleep(0.05)
    raise AssertionError("Ray's agents did not start")


@pytest.mark.slow
def test_a_killed_runs_ray_is_stopped_by_the_next_run_and_sigterm_stops_its_own(tmp_path):
    env = cli_env(tmp_path)
    lk = str(tmp_path / "lk")
    assert run_cli(["--lake", lk, "add", *map(str, write_bsors(tmp_path / "in", 6))], env).returncode == 0
    ray_run = ["--lake", lk, "run", "--until", "ingest_replays", "--set", "runtime.num_cpus=1",
               "--set", "runtime.object_store_mb=128", "--set", "ingest_replays.min_frames=600"]
    started: list[dict] = []  # every process tree seen, so a failing test still stops what it started
    drivers = []
    try:
        first = start_cli(ray_run, env)
        drivers.append(first)
        tree = _wait_for_ray(first)
        started.append(tree)
        time.sleep(1.0)
        tree.update(process_tree(first.pid))
        first.send_signal(signal.SIGKILL)  # no cleanup possible: Ray's agents outlive it
        first.wait(30)
        second = start_cli(ray_run, env)
        drivers.append(second)
        tree2 = _wait_for_ray(second)  # it cleaned up before starting its own Ray
        started.append(tree2)
        assert still_alive(tree) == {}, "the killed run's Ray processes are still running"
        time.sleep(0.5)
        tree2.update(process_tree(second.pid))
        second.send_signal(signal.SIGTERM)  # an interrupted run stops what it started before it exits
        out, _ = second.communicate(timeout=120)
        assert second.returncode != 0 and "Traceback" not in out, out
        deadline = time.monotonic() + 30
        while still_alive(tree2) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert still_alive(tree2) == {}, "the SIGTERM'd run left Ray processes running"
        assert not [p for p in (tmp_path / "state").glob("*.json")]  # no session records left
    finally:
        for proc in drivers:
            if proc.poll() is None:
                proc.kill()
                proc.wait(30)
        for tree_seen in started:
            for pid in still_alive(tree_seen):
                os.kill(pid, signal.SIGKILL)
    # the lock was released and the lake is whole: a run (no Ray) finishes the work
    res = run_cli(["--lake", lk, *CHEAP_RUN, "--set", "lock.timeout_s=0"], env)
    assert res.returncode == 0, res.stdout + res.stderr
    out = run_cli(["--lake", lk, "sql", "SELECT count(*) AS n FROM replays", "--format", "json"], env)
    assert json.loads(out.stdout)[0]["n"] == 6
