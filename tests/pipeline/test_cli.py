"""CLI smoke tests: add, run, sql (formats), tables, stages, score, and demo in a temporary lake."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest
from cli_helpers import invoke as _invoke

import pipeline.commands  # noqa: F401
from pipeline.cli import app, main  # noqa: F401  (main registers the domain commands)


@pytest.fixture(scope="module")
def demo_lake(tmp_path_factory):
    """A tiny demo corpus run end to end through `robosaber demo` (local Ray, in a temp lake)."""
    lake = tmp_path_factory.mktemp("lake")
    res = _invoke(
        "--lake", str(lake), "demo",
        "--set", "demo.n_maps=4", "--set", "demo.n_users=3", "--set", "demo.plays_per_user=2",
        "--set", "demo.min_duration_s=25", "--set", "demo.max_duration_s=30", "--set", "demo.workers=1",
        "--set", "runtime.num_cpus=2", "--set", "ingest_replays.min_frames=600",
    )
    assert res.exit_code == 0, res.output
    return lake


def test_demo_fills_every_table_and_sql_answers(demo_lake, tmp_path):
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT count(*) AS n FROM maps", "--format", "json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)[0]["n"] == 4
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT count(*) AS n, min(stored_score = recomputed_score) AS same FROM replays", "--format", "json")
    row = json.loads(res.output)[0]
    assert row["n"] == 6 and row["same"] is True
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT stage, status FROM runs", "--format", "csv")
    assert '"ingest_replays","succeeded"' in res.output
    out = tmp_path / "q.parquet"
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT * FROM difficulties", "--format", "parquet", "--output", str(out))
    assert res.exit_code == 0 and pq.read_table(out).num_rows >= 8
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT * FROM no_such_table")
    assert res.exit_code == 2 and "SQL error" in res.output
    res = _invoke("--lake", str(demo_lake), "sql", "CREATE TABLE x (a INT)")
    assert res.exit_code == 2  # the catalog is read-only
    res = _invoke("--lake", str(demo_lake), "tables")
    assert res.exit_code == 0 and "replay_motion" in res.output and "v1" in res.output
    assert json.loads(_invoke("--lake", str(demo_lake), "sql", "SELECT count(*) AS n FROM synthetic_users", "--format", "json").output)[0]["n"] == 3


def test_demo_twice_writes_nothing_new(demo_lake):
    res = _invoke(
        "--lake", str(demo_lake), "demo",
        "--set", "demo.n_maps=4", "--set", "demo.n_users=3", "--set", "demo.plays_per_user=2",
        "--set", "demo.min_duration_s=25", "--set", "demo.max_duration_s=30", "--set", "demo.workers=1",
        "--set", "runtime.num_cpus=2", "--set", "ingest_replays.min_frames=600",
    )
    assert res.exit_code == 0, res.output
    assert "nothing new" in res.output
    runs = json.loads(_invoke("--lake", str(demo_lake), "sql", "SELECT stage, status, message FROM runs ORDER BY started_at DESC LIMIT 10", "--format", "json").output)
    assert all(r["status"] == "skipped" or (r["message"] or "").startswith("nothing new") for r in runs), runs


def test_add_rejects_unknown_and_stages_lists(tmp_path):
    junk = tmp_path / "junk.txt"
    junk.write_text("hello")
    res = _invoke("--lake", str(tmp_path / "lk"), "add", str(junk))
    assert res.exit_code == 1 and "rejected" in res.output
    res = _invoke("stages")
    assert res.exit_code == 0 and "ingest_maps" in res.output and "score_replays" in res.output


def test_score_command_on_a_real_replay(real_data):
    d = real_data / "metaguard-simsaber" / "naughty-little-demon"
    res = _invoke("score", str(d / "replay.bsor"), "--map", str(d / "map"), "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for key in ("rules", "ts_score", "simulated_score", "stored_score", "recomputed_score", "note_agreement"):
        assert key in out
    assert out["stored_score"] == out["recomputed_score"] == 11766
    assert out["note_agreement"] == 1.0 and "notes" not in out  # per-note rows only with --notes
    res = _invoke("score", str(d / "replay.bsor"), "--map", str(d / "map"), "--json", "--notes")
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.output)["notes"]) == 21


def test_real_inputs_ingest_end_to_end(real_data, tmp_path):
    lake = tmp_path / "lake"
    sims = real_data / "metaguard-simsaber"
    args = [str(p) for p in sorted(sims.glob("*/map"))] + [str(p) for p in sorted(sims.glob("*/replay.bsor"))]
    res = _invoke("--lake", str(lake), "add", *args, str(real_data / "metaguard-xror"))
    assert res.exit_code == 0, res.output
    res = _invoke("--lake", str(lake), "run", "--until", "link_replays", "--set", "runtime.num_cpus=2")
    assert res.exit_code == 0, res.output
    def q(s):
        return json.loads(_invoke("--lake", str(lake), "sql", s, "--format", "json").output)
    reps = {r["recording_id"]: r for r in q("SELECT * FROM replays")}
    assert {"king-for-a-day-replay", "bang-replay", "sample1", "sample2"} <= set(reps)
    assert all(r["stored_score"] == r["recomputed_score"] for r in reps.values())
    quarantine = {r["source"]: r["reason"] for r in q("SELECT source, reason FROM quarantine")}
    assert "Tilt Brush" in quarantine["replays/tiltbrush-sample.xror"]
    assert "duplicate" in quarantine["replays/sample1.xror"]
    # every input recording is in replays or in quarantine
    assert len(reps) + len([s for s in quarantine if s.startswith("replays/")]) == 9
    links = {r["recording_id"]: r for r in q("SELECT * FROM replay_links")}
    assert links["king-for-a-day-replay"]["usable"] and not links["sample1"]["map_in_lake"]


def test_reading_commands_refuse_a_missing_lake_or_a_file(tmp_path):
    """A mistyped lake path is an error for sql and tables (no new empty lake appears); a file given
    as the lake is an error for every command, without a traceback."""
    missing = tmp_path / "no-such-lake"
    for args in (("sql", "SELECT 1"), ("tables",)):
        res = _invoke("--lake", str(missing), *args)
        assert res.exit_code == 2 and "no lake at" in res.output, res.output
    assert not missing.exists()
    f = tmp_path / "notes.txt"
    f.write_text("not a lake")
    for args in (("sql", "SELECT 1"), ("tables",), ("run", "--only", "scan_inbox")):
        res = _invoke("--lake", str(f), *args)
        assert res.exit_code == 2 and "is a file, not a lake folder" in res.output, res.output


def test_sql_csv_writes_list_columns_as_json(demo_lake):
    res = _invoke("--lake", str(demo_lake), "sql", "SELECT recording_id, modifiers, qc_flags FROM replays LIMIT 3",
                  "--format", "csv")
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert lines[0] == '"recording_id","modifiers","qc_flags"' and len(lines) == 4
    assert all("[" in line for line in lines[1:])  # the lists, as JSON text


def test_only_an_ingest_stage_after_add_registers_the_inbox_first(real_data, tmp_path):
    lake = tmp_path / "lake"
    m = real_data / "metaguard-simsaber" / "naughty-little-demon" / "map"
    assert _invoke("--lake", str(lake), "add", str(m)).exit_code == 0
    res = _invoke("--lake", str(lake), "run", "--only", "ingest_maps", "--set", "runtime.use_ray=false")
    assert res.exit_code == 0, res.output
    got = json.loads(_invoke("--lake", str(lake), "sql", "SELECT count(*) AS n FROM maps", "--format", "json").output)
    assert got == [{"n": 1}]
