"""The lake's writer lock: concurrent runs, a second writer's clear failure, readers that never block."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import time

import pytest
from reliability_inputs import (
    CHEAP_RUN,
    cli_env,
    row_counts,
    run_cli,
    start_cli,
    write_bsors,
)

from pipeline.lake import Lake

TABLES = ["inbox_files", "ingested_inputs", "replays", "replay_events", "replay_motion", "quarantine"]


def test_two_concurrent_runs_leave_the_tables_of_one(tmp_path):
    """Two `robosaber run` started at the same moment on one lake: no traceback, no duplicated rows."""
    env = cli_env(tmp_path)
    inputs = write_bsors(tmp_path / "in", 8)
    for name in ("solo", "shared"):
        res = run_cli(["--lake", str(tmp_path / name), "add", *map(str, inputs)], env)
        assert res.returncode == 0, res.stdout + res.stderr
    res = run_cli(["--lake", str(tmp_path / "solo"), *CHEAP_RUN], env)
    assert res.returncode == 0, res.stdout + res.stderr
    go = tmp_path / "go"
    procs = [start_cli(["--lake", str(tmp_path / "shared"), *CHEAP_RUN], env, go=go) for _ in range(2)]
    time.sleep(3.0)  # both have imported everything and wait for the go file
    go.touch()
    outs = [p.communicate(timeout=300)[0] for p in procs]
    for p, text in zip(procs, outs):
        assert p.returncode == 0, text
        assert "Traceback" not in text, text
    assert row_counts(tmp_path / "shared", TABLES) == row_counts(tmp_path / "solo", TABLES)
    assert row_counts(tmp_path / "shared", ["replays"])["replays"] == 8
    assert any("nothing new" in text for text in outs)  # the second ran after the first, and found its work done


def test_a_second_writer_fails_clearly_naming_the_holder(tmp_path):
    from pipeline.lock import holds_lock, writer_lock

    env = cli_env(tmp_path)
    lake = Lake(tmp_path / "lk")
    with writer_lock(lake, "test"):
        with writer_lock(lake, "nested"):  # re-entrant within one process
            assert holds_lock(lake)
        assert holds_lock(lake)
        t0 = time.monotonic()
        res = run_cli(["--lake", str(tmp_path / "lk"), *CHEAP_RUN, "--set", "lock.timeout_s=1"], env)
        waited = time.monotonic() - t0
        add = run_cli(["--lake", str(tmp_path / "lk"), "add", str(write_bsors(tmp_path / "in", 1)[0])],
                      dict(env, ROBOSABER_LOCK_TIMEOUT_S="0"))
    assert not holds_lock(lake)
    text = res.stdout + res.stderr
    assert res.returncode == 3, text
    assert "Traceback" not in text
    assert f"pid {os.getpid()} on host {socket.gethostname()}" in text and "gave up after 1 s" in text
    assert "waiting up to 1 s" in text and waited >= 1.0
    assert add.returncode == 3 and "being written by" in add.stdout + add.stderr
    assert not list((tmp_path / "lk" / "raw").rglob("*.bsor"))  # the refused add copied nothing
    # the lock is free again: the same run now succeeds
    res = run_cli(["--lake", str(tmp_path / "lk"), *CHEAP_RUN, "--set", "lock.timeout_s=0"], env)
    assert res.returncode == 0, res.stdout + res.stderr


def test_an_open_sql_shell_and_catalog_readers_never_block_a_run(tmp_path):
    """Readers hold no lock a writer needs: a `robosaber sql` shell and a DuckDB client on the
    catalog file stay open while runs commit."""
    import duckdb

    env = cli_env(tmp_path)
    lk = str(tmp_path / "lk")
    assert run_cli(["--lake", lk, "add", *map(str, write_bsors(tmp_path / "a", 2))], env).returncode == 0
    res = run_cli(["--lake", lk, *CHEAP_RUN], env)
    assert res.returncode == 0, res.stdout + res.stderr
    shell = start_cli(["--lake", lk, "sql"], env, stdin=subprocess.PIPE)
    try:
        shell.stdin.write("SELECT count(*) AS before_n FROM replays;\n")
        shell.stdin.flush()
        assert "SQL shell" in shell.stdout.readline()
        external = duckdb.connect(str(tmp_path / "lk" / "catalog.duckdb"), read_only=True)
        assert run_cli(["--lake", lk, "add", *map(str, write_bsors(tmp_path / "b", 2, start=2))], env).returncode == 0
        res = run_cli(["--lake", lk, *CHEAP_RUN], env)
        text = res.stdout + res.stderr
        assert res.returncode == 0 and "Traceback" not in text, text
        assert external.sql("SELECT count(*) FROM replays").fetchall()[0][0] == 2  # its snapshot
        external.close()
        shell.stdin.write("SELECT count(*) AS after_n FROM replays;\n")
        out, _ = shell.communicate(timeout=60)
    finally:
        if shell.poll() is None:
            shell.kill()
    assert "before_n" in out and "after_n" in out
    res = run_cli(["--lake", lk, "sql", "SELECT count(*) AS n FROM replays", "--format", "json"], env)
    assert json.loads(res.stdout)[0]["n"] == 4
    assert duckdb.connect(str(tmp_path / "lk" / "catalog.duckdb"), read_only=True).sql(
        "SELECT count(*) FROM replays").fetchall()[0][0] == 4  # the rebuilt catalog


def test_object_store_lock_excludes_expires_and_names_its_holder():
    import pyarrow.fs as pafs

    from pipeline.lock import LOCK_NAME, LakeLockTimeout, _ObjectStoreLock, writer_lock

    fs = pafs._MockFileSystem()
    a = _ObjectStoreLock(fs, "bucket/lake/_writer.lock", stale_s=60, settle_s=0.05)
    b = _ObjectStoreLock(fs, "bucket/lake/_writer.lock", stale_s=60, settle_s=0.05)
    fs.create_dir("bucket/lake", recursive=True)
    assert a.try_acquire({"token": "a", "pid": 1, "host": "h1"})
    assert not b.try_acquire({"token": "b", "pid": 2, "host": "h2"})
    assert b.holder()["token"] == "a"
    a.release()
    assert fs.get_file_info("bucket/lake/_writer.lock").type == pafs.FileType.NotFound
    assert b.try_acquire({"token": "b", "pid": 2, "host": "h2"})
    b.release()
    # through the lake: a fresh lock object of another host refuses, a stale one is taken over
    lake = Lake("mock:///bucket/lake")
    other = {"token": "x", "pid": 7, "host": "elsewhere", "purpose": "run", "command": "robosaber run", "since": "then"}
    with lake.fs.open_output_stream(lake._p(LOCK_NAME)) as f:
        f.write(json.dumps({**other, "heartbeat": time.time()}).encode())
    with pytest.raises(LakeLockTimeout, match="pid 7 on host elsewhere"), writer_lock(lake, "test", timeout_s=0):
        pass
    with lake.fs.open_output_stream(lake._p(LOCK_NAME)) as f:
        f.write(json.dumps({**other, "heartbeat": time.time() - 3600}).encode())
    with writer_lock(lake, "test", timeout_s=0, stale_s=120), lake.fs.open_input_stream(lake._p(LOCK_NAME)) as f:
        assert json.loads(f.read())["pid"] == os.getpid()
    assert lake.fs.get_file_info(lake._p(LOCK_NAME)).type == pafs.FileType.NotFound
