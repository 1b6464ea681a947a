"""The cluster, scheduling and container files parse and call the real CLI."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.cli import app

INFRA = Path(__file__).resolve().parents[2] / "infra"


def _cli_accepts(argv: list[str]) -> None:
    assert argv[0] == "robosaber", argv
    res = CliRunner().invoke(app, argv[1:] + ["--help"])
    assert res.exit_code == 0, f"{argv}: {res.output}"


def _shell_robosaber_commands(script: str) -> list[list[str]]:
    """The robosaber invocations of a shell line (``a; b && c >> log``), as argv lists."""
    found = []
    for part in re.split(r";|&&|\|\|", script):
        argv = shlex.split(part)
        at = next((i for i, a in enumerate(argv) if a == "robosaber" or a.endswith("/bin/robosaber")), None)
        if at is None:
            continue
        argv = argv[at:]
        end = next((i for i, a in enumerate(argv) if a.startswith((">", "2>"))), len(argv))
        found.append(["robosaber", *argv[1:end]])
    return found


def _robosaber_commands(obj) -> list[list[str]]:
    """Every robosaber command line found in a parsed YAML document (``sh -c`` scripts included)."""
    found = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in ("entrypoint",) and isinstance(v, str):
                found.append(shlex.split(v))
            elif k == "command" and isinstance(v, list) and "robosaber" in v:
                found.append(v[v.index("robosaber") :])
            elif k == "command" and isinstance(v, list) and v[-2:-1] == ["-c"]:
                found += _shell_robosaber_commands(v[-1])
            else:
                found += _robosaber_commands(v)
    elif isinstance(obj, list):
        for v in obj:
            found += _robosaber_commands(v)
    return found


@pytest.mark.parametrize("name", ["kuberay/rayjob.yaml", "kuberay/cronjob.yaml", "kuberay/raycluster.yaml", "ray/cluster.yaml"])
def test_yaml_parses_and_entrypoints_are_real(name):
    docs = list(yaml.safe_load_all((INFRA / name).read_text()))
    assert docs and all(isinstance(d, dict) for d in docs)
    for argv in _robosaber_commands(docs):
        _cli_accepts(argv)
    if name == "kuberay/rayjob.yaml":
        assert docs[0]["kind"] == "RayJob" and _robosaber_commands(docs)
    if name == "kuberay/cronjob.yaml":
        assert docs[0]["kind"] == "CronJob" and _robosaber_commands(docs)
        # the nightly job fetches new inputs before it runs the stage graph
        assert [argv[3:4] for argv in _robosaber_commands(docs)] == [["fetch"], ["run"]]
    if name == "ray/cluster.yaml":
        assert docs[0]["head_node_type"] in docs[0]["available_node_types"]


def test_container_and_timers_call_the_cli():
    dockerfile = (INFRA / "docker/Dockerfile").read_text()
    assert 'ENTRYPOINT ["robosaber"]' in dockerfile
    for rel in ("pyproject.toml", "robosaber", "pipeline", "stages", "schemas"):
        assert f"COPY {rel}" in dockerfile
    service = (INFRA / "systemd/robosaber.service").read_text()
    exec_line = next(line for line in service.splitlines() if line.startswith("ExecStart="))
    argv = shlex.split(exec_line.split("=", 1)[1])
    assert argv[0].endswith("/robosaber")
    _cli_accepts(["robosaber", *argv[1:]])
    pre = [shlex.split(line.split("=", 1)[1].lstrip("-")) for line in service.splitlines() if line.startswith("ExecStartPre=")]
    assert pre and all(a[0].endswith("/robosaber") and a[1] == "fetch" for a in pre)  # fetch before the run
    for a in pre:
        _cli_accepts(["robosaber", *a[1:]])
    assert "OnCalendar=" in (INFRA / "systemd/robosaber.timer").read_text()
    cron = [line for line in (INFRA / "cron/robosaber.cron").read_text().splitlines() if line and not line.startswith("#")]
    assert len(cron) == 1 and len(cron[0].split()[:5]) == 5 and ".venv/bin/robosaber run" in cron[0]
    cron_cmds = _shell_robosaber_commands(" ".join(cron[0].split()[5:]))
    assert [c[1] for c in cron_cmds] == ["fetch", "run"]
    for argv in cron_cmds:
        _cli_accepts(argv)


@pytest.mark.parametrize("name", ["kuberay/rayjob.yaml", "kuberay/raycluster.yaml"])
def test_every_ray_pod_mounts_the_inbox_an_s3_lake_needs(name):
    """An object-store lake reads raw inputs from a local or mounted inbox (pipeline.lake.Lake)."""
    doc = yaml.safe_load((INFRA / name).read_text())
    spec = doc["spec"].get("rayClusterSpec", doc["spec"])
    pods = [spec["headGroupSpec"]["template"]["spec"]] + [g["template"]["spec"] for g in spec["workerGroupSpecs"]]
    for pod in pods:
        claims = {v["name"]: v["persistentVolumeClaim"]["claimName"] for v in pod["volumes"]}
        for c in pod["containers"]:
            env = {e["name"]: e["value"] for e in c["env"]}
            mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
            assert env["ROBOSABER_INBOX"] == mounts["inbox"] and claims["inbox"] == "robosaber-inbox"
