"""``robosaber doctor``: on a machine without CUDA the GPU checks warn and the command exits 0; a
failing check exits 1 and shows in ``--json``; every check stays within its time budget."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import UTC, datetime

import pytest
from typer.testing import CliRunner

import pipeline.commands_doctor  # noqa: F401  (registers the command)
import schemas
from pipeline import doctor
from pipeline.cli import app
from pipeline.lake import Commit, Lake, TableCommit

runner = CliRunner()


def _doctor(lake, *args: str):
    return runner.invoke(app, ["--lake", str(lake), "doctor", *args], catch_exceptions=False)


def _checks(res) -> dict[str, dict]:
    return {c["name"]: c for c in json.loads(res.stdout)["checks"]}


def _only(monkeypatch, *names: str) -> None:
    """Run only the named checks (keeps a test about the lake from importing torch again)."""
    monkeypatch.setattr(doctor, "CHECKS", [s for s in doctor.CHECKS if s.name in names])


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """The whole doctor (stepping and rendering included) once, pointed at a lake that does not exist."""
    lake = tmp_path_factory.mktemp("doctor") / "no-lake-here"
    res = _doctor(lake, "--json")
    return res, lake


def test_healthy_machine_without_a_lake_exits_0(full_run):
    res, lake = full_run
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert [c["name"] for c in out["checks"]] == [s.name for s in doctor.CHECKS]
    assert out["summary"]["fail"] == 0 and out["summary"]["status"] in ("ok", "warn")
    checks = _checks(res)
    for name in ("system", "torch", "warp", "warp_cache", "mujoco", "duckdb", "pyarrow", "ray", "disk", "schemas", "lock"):
        assert checks[name]["status"] == "ok", checks[name]
    assert checks["mujoco"]["detail"].startswith("mujoco ") and "rests at z=0.1" in checks["mujoco"]["detail"]
    assert checks["lake"]["status"] == "warn" and "robosaber demo" in checks["lake"]["fix"]
    assert not lake.exists()  # the doctor looks; it never creates a lake


def test_no_gpu_is_a_warning_not_a_failure(full_run):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    checks = _checks(full_run[0])
    for name in ("torch_gpu", "warp_gpu", "mujoco_warp"):
        assert checks[name]["status"] == "warn" and "no GPU" in checks[name]["detail"], checks[name]
    assert "--mujoco-warp-cpu" in checks["mujoco_warp"]["fix"]


def test_json_has_every_field_and_one_line_texts(full_run):
    out = json.loads(full_run[0].stdout)
    assert set(out["summary"]) >= {"ok", "warn", "fail", "status", "seconds", "lake"}
    assert sum(out["summary"][s] for s in doctor.STATUSES) == len(out["checks"])
    for c in out["checks"]:
        assert set(c) == {"name", "status", "detail", "fix", "seconds", "budget_s"}
        assert c["status"] in doctor.STATUSES and c["detail"]
        assert "\n" not in c["detail"] and "\n" not in c["fix"]
        assert bool(c["fix"]) == (c["status"] != "ok"), c  # a fix exactly where something is off


def test_each_check_within_its_time_budget(full_run):
    for c in json.loads(full_run[0].stdout)["checks"]:
        assert 0 <= c["seconds"] <= c["budget_s"], c


def test_a_check_that_raises_fails_and_exits_1(monkeypatch, tmp_path):
    def broken(opts):
        raise RuntimeError("driver [exploded]")

    monkeypatch.setattr(doctor, "CHECKS", [replace(s, fn=broken) if s.name == "duckdb" else s for s in doctor.CHECKS])
    res = _doctor(tmp_path / "lake", "--json", "--quick")
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert len(out["checks"]) == len(doctor.CHECKS)  # the other checks still ran
    duck = _checks(res)["duckdb"]
    assert duck["status"] == "fail" and duck["detail"] == "RuntimeError: driver [exploded]"
    assert duck["fix"] == doctor.REINSTALL and out["summary"]["status"] == "fail"
    # the table escapes the message's brackets instead of reading them as markup
    res = _doctor(tmp_path / "lake", "--quick")
    assert res.exit_code == 1 and "driver [exploded]" in res.stdout and "1 fail" in res.stdout


def _quarantine_row(lake: Lake) -> None:
    """Commit one real row (a quarantined input) to ``lake``."""
    import pyarrow as pa

    row = {"source": "maps/x.zip", "stage": "ingest_maps", "reason": "bad", "run_id": "r1",
           "quarantined_at": datetime(2026, 1, 1, tzinfo=UTC), "content_hash": None}
    txn = lake.transaction("r1", "ingest_maps")
    txn.write("quarantine", pa.Table.from_pylist([row], schema=schemas.get("quarantine").schema))
    txn.commit()


def test_a_written_lake_at_the_code_versions_is_ok(monkeypatch, tmp_path):
    lake = Lake(tmp_path / "lake")
    _quarantine_row(lake)
    _only(monkeypatch, "lake", "disk", "schemas", "lock")
    res = _doctor(lake.uri, "--json")
    assert res.exit_code == 0, res.output
    checks = _checks(res)
    assert all(c["status"] == "ok" for c in checks.values()), checks
    assert "last ingest_maps at 20" in checks["lake"]["detail"]
    assert checks["schemas"]["detail"].startswith(f"1 of {len(schemas.all_tables())} tables hold data")


def test_wrong_schema_version_in_the_lake_fails_with_the_rebuild(monkeypatch, tmp_path):
    lake = Lake(tmp_path / "lake")
    stale = schemas.get("maps").version + 1
    commit = Commit("00000000000000000001-r1", "r1", "ingest_maps", "2026-01-01T00:00:00+00:00",
                    {"maps": TableCommit("append", [f"tables/maps/v{stale}/part-r1.parquet"], 3)})
    (tmp_path / "lake" / "_log" / f"{commit.commit_id}.json").write_text(commit.to_json())
    _only(monkeypatch, "lake", "schemas", "lock")
    res = _doctor(lake.uri, "--json")
    assert res.exit_code == 1
    checks = _checks(res)
    assert checks["lake"]["status"] == "ok" and "1 commits" in checks["lake"]["detail"]
    sch = checks["schemas"]
    assert sch["status"] == "fail" and f"maps: lake v{stale}, code v{stale - 1}" in sch["detail"]
    assert sch["fix"] == "rebuild them: robosaber run --force --only ingest_maps"
    assert checks["lock"] == {**checks["lock"], "status": "ok", "detail": "no writer holds the lake's lock"}


def test_lake_that_is_a_file_or_has_a_damaged_commit_fails(monkeypatch, tmp_path):
    _only(monkeypatch, "lake")
    f = tmp_path / "lake.txt"
    f.write_text("not a lake")
    res = _doctor(f, "--json")
    assert res.exit_code == 1 and _checks(res)["lake"]["status"] == "fail"
    Lake(tmp_path / "lake")
    (tmp_path / "lake" / "_log" / "0001-bad.json").write_text("{half a commit")
    res = _doctor(tmp_path / "lake", "--json")
    assert res.exit_code == 1 and "0001-bad.json" in _checks(res)["lake"]["detail"]


def test_a_held_lock_warns_and_exits_0(monkeypatch, tmp_path):
    """A writer holding the lake's lock (another process) is a warning naming it; a lock file left
    by a finished writer is no lock."""
    import subprocess
    import sys
    import time

    _only(monkeypatch, "lake", "lock")
    Lake(tmp_path / "lake")
    ready = tmp_path / "ready"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time, pathlib\n"
        "from pipeline.lake import Lake\n"
        "from pipeline.lock import writer_lock\n"
        "with writer_lock(Lake(sys.argv[1]), 'run'):\n"
        "    pathlib.Path(sys.argv[2]).write_text('x')\n"
        "    time.sleep(60)\n"), str(tmp_path / "lake"), str(ready)])
    try:
        for _ in range(600):
            if ready.exists():
                break
            time.sleep(0.05)
        res = _doctor(tmp_path / "lake", "--json")
        assert res.exit_code == 0
        lock = _checks(res)["lock"]
        assert lock["status"] == "warn" and f"pid {holder.pid}" in lock["detail"] and "(run:" in lock["detail"]
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / "lake" / doctor.LOCK_FILE).exists()  # the file stays; nobody holds it now
    assert _checks(_doctor(tmp_path / "lake", "--json"))["lock"]["status"] == "ok"


def test_little_free_disk_warns(tmp_path):
    c = doctor.check_disk(doctor.DoctorOptions(lake=str(tmp_path / "lake"), min_free_gb=1e12))
    assert c.status == "warn" and "GiB free" in c.detail


def test_render_falls_back_and_never_fails(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(doctor, "try_render", lambda gl, timeout_s=0: None if gl == "osmesa" else "no EGL display")
    c = doctor.check_render(doctor.DoctorOptions())
    assert c.status == "warn" and "egl failed: no EGL display" in c.detail
    assert c.fix == "export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa"
    monkeypatch.setattr(doctor, "try_render", lambda gl, timeout_s=0: "crashed")
    c = doctor.check_render(doctor.DoctorOptions())
    assert c.status == "warn" and c.detail.startswith("no offscreen rendering")
    assert doctor.check_render(doctor.DoctorOptions(quick=True)).status == "ok"


def test_run_check_turns_an_exception_into_a_failure():
    def boom(opts):
        raise ImportError("no module named 'warp'\nsecond line")

    spec = doctor.CheckSpec("warp", boom, 1.0, "pip install warp-lang")
    c = doctor.run_check(spec, doctor.DoctorOptions())
    assert (c.status, c.fix, c.budget_s) == ("fail", "pip install warp-lang", 1.0)
    assert c.detail == "ImportError: no module named 'warp' second line" and c.seconds >= 0
