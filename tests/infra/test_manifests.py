"""The cluster, scheduling and container files parse and call the real CLI."""

from __future__ import annotations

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


def _robosaber_commands(obj) -> list[list[str]]:
    """Every robosaber command line found in a parsed YAML document."""
    found = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in ("entrypoint",) and isinstance(v, str):
                found.append(shlex.split(v))
            elif k == "command" and isinstance(v, list) and "robosaber" in v:
                found.append(v[v.index("robosaber") :])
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
    if name == "ray/cluster.yaml":
        assert docs[0]["head_node_type"] in docs[0]["available_node_types"]


def test_container_and_timers_call_the_cli():
    dockerfile = (INFRA / "docker/Dockerfile").read_text()
    assert 'ENTRYPOINT ["robosaber"]' in dockerfile
    for rel in ("pyproject.toml", "robosaber", "pipeline", "stages", "schemas"):
        assert f"COPY {rel}" in dockerfile
    service = (INFRA / "systemd/robosaber.service").read_text()
    exec_line = next(l for l in service.splitlines() if l.startswith("ExecStart="))
    argv = shlex.split(exec_line.split("=", 1)[1])
    assert argv[0].endswith("/robosaber")
    _cli_accepts(["robosaber", *argv[1:]])
    assert "OnCalendar=" in (INFRA / "systemd/robosaber.timer").read_text()
    cron = [l for l in (INFRA / "cron/robosaber.cron").read_text().splitlines() if l and not l.startswith("#")]
    assert len(cron) == 1 and len(cron[0].split()[:5]) == 5 and ".venv/bin/robosaber run" in cron[0]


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
