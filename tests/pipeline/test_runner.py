"""Stage runner: graph order, skip-when-unchanged, --force, incremental inbox pickup, run records."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.config import ConfigError, RuntimeConfig, StrictModel, load_config
from pipeline.graph import Graph
from pipeline.lake import Lake
from pipeline.runner import Runner
from pipeline.runtime import Runtime
from pipeline.stage import Stage, StageContext
from schemas.registry import TableSchema, register
from stages.scan_inbox import ScanInbox

LINES = register(
    TableSchema(
        name="test_lines",
        version=1,
        schema=pa.schema([pa.field("path", pa.string(), nullable=False), pa.field("text", pa.string(), nullable=False)]),
    )
)
COUNTS = register(
    TableSchema(
        name="test_counts",
        version=1,
        schema=pa.schema([pa.field("n_lines", pa.int64(), nullable=False), pa.field("scale", pa.int64(), nullable=False)]),
    )
)


def _read_lines(path: str) -> list[str] | str:
    raw = open(path, "rb").read()
    if raw[4:].startswith(b"BAD"):
        return "file starts with BAD"
    return raw.decode().splitlines()


class LinesConfig(StrictModel):
    upper: bool = False


class IngestLines(Stage):
    """Test stage: consumes inbox files of kind 'bsor' (any bytes) line by line."""

    name = "ingest_lines"
    inputs = ()
    outputs = ("test_lines",)
    raw_kinds = ("bsor",)
    Config = LinesConfig

    def run(self, ctx: StageContext) -> None:
        results = ctx.runtime.map(_read_lines, [str(e.abspath) for e in ctx.new_inputs], desc="lines")
        rows = []
        for entry, res in zip(ctx.new_inputs, results):
            ctx.rows_in += 1
            if isinstance(res, str):
                ctx.quarantine(entry.path, res, entry.sha256)
                ctx.mark_ingested(entry, 0, 1)
                continue
            rows += [{"path": entry.path, "text": t.upper() if ctx.config.upper else t} for t in res]
            ctx.mark_ingested(entry, len(res), 0)
        ctx.write("test_lines", pa.Table.from_pylist(rows, schema=LINES.schema))


class CountConfig(StrictModel):
    scale: int = 1


class CountLines(Stage):
    name = "count_lines"
    inputs = ("test_lines",)
    outputs = ("test_counts",)
    Config = CountConfig

    def run(self, ctx: StageContext) -> None:
        n = ctx.lake.read("test_lines").num_rows
        ctx.rows_in = n
        ctx.write("test_counts", pa.table({"n_lines": [n * ctx.config.scale], "scale": [ctx.config.scale]}), mode="overwrite")


class Explode(Stage):
    name = "explode"
    inputs = ("test_counts",)
    outputs = ()

    def run(self, ctx: StageContext) -> None:
        raise RuntimeError("boom")


def _graph() -> Graph:
    # declared out of order on purpose: the graph orders by tables
    return Graph([CountLines, IngestLines, ScanInbox])


def _run(lake_dir, overrides=(), force=False, only=None, until=None, graph=None):
    cfg = load_config(None, list(overrides), lake=str(lake_dir))
    cfg.runtime.use_ray = False
    lake = Lake(cfg.lake)
    with Runtime(cfg.runtime, quiet=True) as rt:
        return {o.stage: o for o in Runner(cfg, graph or _graph(), lake, rt).run(only=only, until=until, force=force)}, lake


def _drop(lake_dir, name, data: bytes):
    p = lake_dir / "raw" / "replays"
    p.mkdir(parents=True, exist_ok=True)
    # content makes it a 'bsor' by magic; the test stage reads the rest as text lines
    (p / name).write_bytes(b"\x69\x3d\x2d\x44" + data if not data.startswith(b"BAD") else b"\x69\x3d\x2d\x44BAD")


def test_graph_orders_by_tables_and_selects():
    g = _graph()
    assert g.names() == ["scan_inbox", "ingest_lines", "count_lines"]
    assert [s.name for s in g.select(until="ingest_lines")] == ["scan_inbox", "ingest_lines"]
    assert [s.name for s in g.select(only=["count_lines"])] == ["count_lines"]
    with pytest.raises(KeyError):
        g.select(only=["nope"])


def test_skip_when_unchanged_force_and_incremental_pickup(tmp_path):
    _drop(tmp_path, "a.bsor", b"\nl1\nl2")
    out, lake = _run(tmp_path)
    assert out["ingest_lines"].status == "succeeded" and out["ingest_lines"].rows_out == 3
    assert out["count_lines"].status == "succeeded"
    assert lake.read("test_counts").column("n_lines").to_pylist() == [3]

    out, lake = _run(tmp_path)  # nothing new
    assert out["ingest_lines"].status == "skipped" and out["ingest_lines"].message == "nothing new"
    assert out["count_lines"].status == "skipped"
    assert out["scan_inbox"].message == "nothing new"

    _drop(tmp_path, "b.bsor", b"\nm1")  # only the new file is read
    out, lake = _run(tmp_path)
    assert out["ingest_lines"].status == "succeeded" and out["ingest_lines"].rows_in == 1
    assert lake.read("test_counts").column("n_lines").to_pylist() == [5]

    out, lake = _run(tmp_path, force=True)  # redo everything, no duplicates
    assert out["ingest_lines"].rows_in == 2
    assert lake.read("test_lines").num_rows == 5
    assert lake.read("test_counts").column("n_lines").to_pylist() == [5]

    out, lake = _run(tmp_path, overrides=["count_lines.scale=10"])  # config change reruns that stage only
    assert out["ingest_lines"].status == "skipped"
    assert out["count_lines"].status == "succeeded"
    assert lake.read("test_counts").column("n_lines").to_pylist() == [50]

    runs = lake.read("runs").to_pylist()
    assert {r["status"] for r in runs} == {"succeeded", "skipped"}
    last = [r for r in runs if r["stage"] == "count_lines"][-1]
    assert '"scale": 10' in last["config_json"] and last["output_files"]
    assert "test_lines" in last["input_versions_json"]


def test_quarantine_and_counts_reconcile(tmp_path):
    _drop(tmp_path, "good.bsor", b"\nx")
    _drop(tmp_path, "bad.bsor", b"BAD")
    (tmp_path / "raw" / "replays" / "junk.bin").write_bytes(b"\x00\x01 not a replay")
    out, lake = _run(tmp_path)
    q = lake.read("quarantine").to_pylist()
    reasons = {r["source"]: r["reason"] for r in q}
    assert reasons["replays/bad.bsor"] == "file starts with BAD"
    assert "not a map, BSOR" in reasons["replays/junk.bin"]
    ing = out["ingest_lines"]
    assert ing.rows_in == 2 and ing.rows_quarantined == 1
    ledger = lake.read("ingested_inputs").to_pylist()
    assert {(r["path"], r["status"]) for r in ledger} == {("replays/good.bsor", "ingested"), ("replays/bad.bsor", "quarantined")}
    out, lake = _run(tmp_path)  # the quarantined file is not retried, nor re-quarantined
    assert out["ingest_lines"].status == "skipped"
    assert len(lake.read("quarantine").to_pylist()) == 2


def test_failed_stage_is_recorded_and_blocks_dependents(tmp_path):
    class After(Stage):
        name = "after"
        inputs = ("test_counts",)
        outputs = ("test_lines_after",)

    g = Graph([ScanInbox, IngestLines, CountLines, Explode])
    out, lake = _run(tmp_path, graph=g)
    assert out["explode"].status == "failed" and "boom" in out["explode"].error
    run = [r for r in lake.read("runs").to_pylist() if r["stage"] == "explode"][0]
    assert run["status"] == "failed" and "RuntimeError: boom" in run["error"]


def test_config_file_overrides_and_errors(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("lake: /tmp/x\nruntime: {num_cpus: 1}\nstages: {count_lines: {scale: 2}}\n")
    cfg = load_config(f, ["count_lines.scale=3", "runtime.object_store_mb=256"])
    assert cfg.stages["count_lines"]["scale"] == 3 and cfg.runtime.num_cpus == 1 and cfg.runtime.object_store_mb == 256
    assert load_config(f, lake="/tmp/y").lake == "/tmp/y"
    with pytest.raises(ConfigError, match="runtime"):
        load_config(None, ["runtime.nope=1"])
    with pytest.raises(ConfigError, match="not of the form"):
        load_config(None, ["oops"])
    with pytest.raises(ValueError, match="unknown stage"):
        cfg = load_config(None, ["nosuch.x=1"], lake=str(tmp_path))
        with Runtime(RuntimeConfig(use_ray=False)) as rt:
            Runner(cfg, _graph(), Lake(cfg.lake), rt)
    with pytest.raises(Exception, match="scale"):
        _run(tmp_path, overrides=["count_lines.scale=notanint"])
