"""Lake: schema validation, atomic commits, reads, vacuum."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from datetime import datetime, timezone

import pyarrow as pa
import pytest

import schemas
from pipeline.lake import Lake
from schemas.core import QUARANTINE
from schemas.registry import SchemaMismatch, TableSchema, register

NOW = datetime(2026, 1, 1, tzinfo=timezone.utc)

TEST_TABLE = register(
    TableSchema(
        name="test_points",
        version=3,
        partition_by=("bucket",),
        schema=pa.schema(
            [
                pa.field("bucket", pa.string(), nullable=False),
                pa.field("x", pa.float64(), nullable=False),
                pa.field("label", pa.string()),
            ]
        ),
    )
)


def _q(source: str) -> pa.Table:
    return pa.Table.from_pylist(
        [{"source": source, "stage": "s", "reason": "bad", "run_id": "r", "quarantined_at": NOW, "content_hash": None}],
        schema=QUARANTINE.schema,
    )


def test_schema_refuses_missing_extra_wrong_type_and_nulls(tmp_path):
    lake = Lake(tmp_path)
    txn = lake.transaction("r1", "s")
    with pytest.raises(SchemaMismatch, match="missing columns"):
        txn.write("test_points", pa.table({"bucket": ["a"], "x": [1.0]}))
    with pytest.raises(SchemaMismatch, match="unexpected columns"):
        txn.write("test_points", pa.table({"bucket": ["a"], "x": [1.0], "label": ["l"], "y": [2]}))
    with pytest.raises(SchemaMismatch, match="column 'x' has type int64, expected double"):
        txn.write("test_points", pa.table({"bucket": ["a"], "x": [1], "label": ["l"]}))
    with pytest.raises(SchemaMismatch, match="'bucket' holds 1 null"):
        txn.write("test_points", pa.table({"bucket": [None, "b"], "x": [1.0, 2.0], "label": ["l", None]}))
    with pytest.raises(KeyError, match="no schema registered"):
        txn.write("no_such_table", pa.table({"a": [1]}))


def test_write_is_invisible_until_commit_and_partitions_are_hive(tmp_path):
    lake = Lake(tmp_path)
    txn = lake.transaction("r1", "s")
    files = txn.write("test_points", pa.table({"x": [1.0, 2.0, 3.0], "label": ["a", None, "c"], "bucket": ["p", "q", "p"]}))
    assert len(files) == 2 and all("/bucket=" in f for f in files)
    assert lake.read("test_points").num_rows == 0  # files exist but are not committed
    txn.commit()
    t = lake.read("test_points")
    assert sorted(t.column("x").to_pylist()) == [1.0, 2.0, 3.0]
    assert t.column_names == ["bucket", "x", "label"]
    assert lake.read("test_points", partitions={"bucket": ["q"]}).column("x").to_pylist() == [2.0]
    assert "v3/bucket=p" in lake.table_files("test_points")[0] or "v3/bucket=p" in lake.table_files("test_points")[1]


def test_overwrite_replaces_and_append_adds(tmp_path):
    lake = Lake(tmp_path)
    for i, mode in enumerate(["append", "append", "overwrite", "append"]):
        txn = lake.transaction(f"r{i}", "s")
        txn.write("quarantine", _q(f"f{i}"), mode)
        txn.commit()
    assert sorted(lake.read("quarantine").column("source").to_pylist()) == ["f2", "f3"]
    assert lake.table_rows("quarantine") == 2


def test_crash_mid_write_leaves_nothing_visible(tmp_path):
    """A process killed after writing data files but before its commit leaves no partial table."""
    script = textwrap.dedent(
        f"""
        import os, pyarrow as pa
        import tests.pipeline.test_lake as t
        from pipeline.lake import Lake
        lake = Lake({str(tmp_path)!r})
        txn = lake.transaction("crash", "s")
        txn.write("quarantine", t._q("a"))
        txn.write("test_points", pa.table({{"bucket": ["b"], "x": [1.0], "label": ["l"]}}))
        os._exit(9)  # killed before commit
        """
    )
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    proc = subprocess.run([sys.executable, "-c", script], env=env, cwd=os.getcwd())
    assert proc.returncode == 9
    lake = Lake(tmp_path)
    assert lake.read("quarantine").num_rows == 0
    assert lake.read("test_points").num_rows == 0
    assert lake.commits() == []
    orphans = lake.vacuum(older_than_s=0)
    assert len(orphans) == 2
    # the next run redoes the work and it becomes visible
    txn = lake.transaction("redo", "s")
    txn.write("quarantine", _q("a"))
    txn.commit()
    assert lake.read("quarantine").column("source").to_pylist() == ["a"]


def test_uri_root(tmp_path):
    lake = Lake(f"file://{tmp_path}/lk")
    txn = lake.transaction("r", "s")
    txn.write("quarantine", _q("x"))
    txn.commit()
    assert Lake(f"file://{tmp_path}/lk").read("quarantine").num_rows == 1
    assert lake.local and os.path.isabs(lake.abspath("tables"))  # file:// maps to the local filesystem


def test_every_registered_schema_is_consistent():
    tables = schemas.all_tables()
    assert {"runs", "quarantine", "inbox_files", "ingested_inputs"} <= set(tables)
    for spec in tables.values():
        assert spec.version >= 1
        assert spec.empty().schema.equals(spec.schema)


def test_object_store_lake_needs_a_local_inbox(tmp_path, monkeypatch):
    """Tables go to the lake's filesystem; raw inputs need a local or mounted folder, never a
    silently empty local 'bucket/prefix/raw'."""
    from pipeline.cli import _lake
    from pipeline.config import load_config
    from pipeline.lake import LakeError

    monkeypatch.setenv("ROBOSABER_INBOX", "")  # empty = unset; records the original so teardown restores it
    monkeypatch.chdir(tmp_path)
    lake = Lake("mock:///bucket/lake")
    assert not lake.local
    with pytest.raises(LakeError, match="inbox"):
        _ = lake.raw_dir
    assert not (tmp_path / "bucket").exists()
    inbox = tmp_path / "inbox"
    assert Lake("mock:///bucket/lake", inbox=inbox).raw_dir == str(inbox) and inbox.is_dir()
    # from the config: the workers' environment carries it too
    cfg = load_config(None, [f"inbox={inbox}"], lake="mock:///bucket/lake")
    assert _lake(cfg).raw_dir == str(inbox) and os.environ["ROBOSABER_INBOX"] == str(inbox)
    assert Lake("mock:///bucket/lake").raw_dir == str(inbox)
    # a local lake keeps its own raw/ unless an inbox is configured
    monkeypatch.setenv("ROBOSABER_INBOX", "")
    assert Lake(tmp_path / "local").raw_dir == str(tmp_path / "local" / "raw")
