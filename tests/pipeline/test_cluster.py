"""Cluster mode for real: a two-node Ray cluster on loopback runs `robosaber run` via `ray job submit`.

The head and the worker are started with ``ray start --block`` in their own process groups, so the
test stops exactly the processes it started (never a machine-wide ``ray stop``).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.lake import Lake

pytestmark = pytest.mark.cluster
BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [str(BIN / "ray"), "start", "--block", *args],
        env=env,
        stdout=open(log, "wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def _wait_nodes(address: str, n: int, env: dict, procs: list, timeout: float = 120) -> None:
    code = f"import ray; ray.init(address={address!r}, logging_level='ERROR'); print(sum(x['Alive'] for x in ray.nodes()))"
    deadline = time.time() + timeout
    while time.time() < deadline:
        for p in procs:
            assert p.poll() is None, f"ray start exited with {p.returncode} (see its log)"
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        if out.returncode == 0 and out.stdout.strip().splitlines()[-1:] == [str(n)]:
            return
        time.sleep(2)
    raise AssertionError(f"cluster did not reach {n} nodes: {out.stdout} {out.stderr}")


def test_two_node_cluster_runs_the_pipeline(tmp_path):
    import tempfile

    # Ray's socket paths must stay under 107 bytes: keep its temp dir short
    gcs, dash, tmp_head = _free_port(), _free_port(), tempfile.mkdtemp(prefix="rs-", dir="/tmp")
    env = dict(os.environ, PATH=f"{BIN}:{os.environ['PATH']}", RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=os.getcwd())
    env.pop("RAY_ADDRESS", None)
    # token auth stays on: every process of this cluster shares one throwaway token (never ~/.ray)
    env["RAY_AUTH_TOKEN"] = os.urandom(16).hex()
    env.pop("RAY_AUTH_TOKEN_PATH", None)
    lake_dir = tmp_path / "lake"
    # inputs: several files, so scan_inbox fans hashing tasks out over both nodes
    src = tmp_path / "inputs"
    src.mkdir()
    for i in range(12):
        (src / f"r{i}.bsor").write_bytes(b"\x69\x3d\x2d\x44" + os.urandom(200_000))
    subprocess.run([str(BIN / "robosaber"), "--lake", str(lake_dir), "add", str(src)], env=env, check=True, capture_output=True)

    head = _start(
        ["--head", "--node-ip-address=127.0.0.1", f"--port={gcs}", "--num-cpus=1", "--resources={\"head_node\": 1}",
         "--include-dashboard=true", "--dashboard-host=127.0.0.1", f"--dashboard-port={dash}",
         f"--temp-dir={tmp_head}", "--object-store-memory=200000000", "--disable-usage-stats"],
        env, tmp_path / "head.log",
    )
    worker = None
    try:
        _wait_nodes(f"127.0.0.1:{gcs}", 1, env, [head])
        worker = _start(
            [f"--address=127.0.0.1:{gcs}", "--node-ip-address=127.0.0.1", "--num-cpus=1",
             "--resources={\"worker_node\": 1}", "--object-store-memory=200000000", "--disable-usage-stats"],
            env, tmp_path / "worker.log",
        )
        _wait_nodes(f"127.0.0.1:{gcs}", 2, env, [head, worker])
        # the head's job agent starts after the node registers; on a loaded machine the first
        # submission can find none yet, and Ray's answer is to try again later
        deadline = time.monotonic() + 300
        while True:
            job = subprocess.run(
                [str(BIN / "ray"), "job", "submit", f"--address=http://127.0.0.1:{dash}", "--",
                 "robosaber", "--lake", str(lake_dir), "run", "--address", f"127.0.0.1:{gcs}"],
                env=env, capture_output=True, text=True, timeout=300,
            )
            if job.returncode == 0 or "No available agent" not in job.stdout + job.stderr or time.monotonic() > deadline:
                break
            time.sleep(3)
        assert job.returncode == 0, job.stdout[-3000:] + job.stderr[-3000:]
        lake = Lake(lake_dir)
        runs = lake.read("runs").to_pylist()
        assert runs and all(r["status"] == "succeeded" for r in runs), runs
        nodes = {n for r in runs for n in r["ray_nodes"]}
        assert len(nodes) == 2, f"tasks ran on {nodes}"
        assert lake.read("inbox_files").num_rows == 12
    finally:
        if worker is not None:
            _stop(worker)
        _stop(head)
        import shutil

        shutil.rmtree(tmp_head, ignore_errors=True)
