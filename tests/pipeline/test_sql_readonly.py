"""`robosaber sql` is read-only: refused statements write nothing, batches run whole or not at all."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from cli_helpers import invoke as _invoke
from reliability_inputs import CHEAP_RUN, write_bsors


@pytest.fixture(scope="module")
def lake(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sqllake")
    inputs = write_bsors(root / "in", 2)
    assert _invoke("--lake", str(root / "lk"), "add", *map(str, inputs)).exit_code == 0
    res = _invoke("--lake", str(root / "lk"), *CHEAP_RUN)
    assert res.exit_code == 0, res.output
    return root


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time (ns)."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            st = os.stat(os.path.join(dirpath, f))
            out[os.path.relpath(os.path.join(dirpath, f), root)] = (st.st_size, st.st_mtime_ns)
    return out


def _count(lake_dir: Path) -> int:
    res = _invoke("--lake", str(lake_dir), "sql", "SELECT count(*) AS n FROM replays", "--format", "json")
    return json.loads(res.output)[0]["n"]


def test_statements_that_write_or_load_are_refused_and_write_nothing(lake):
    lk = lake / "lk"
    committed = next((lk / "tables" / "replays").rglob("part-*.parquet"))
    statements = {
        "COPY": f"COPY (SELECT * FROM replays LIMIT 0) TO '{committed}' (FORMAT parquet)",
        "COPY ": f"COPY (SELECT * FROM replays) TO '{lake / 'out.csv'}'",
        "EXPORT": f"EXPORT DATABASE '{lake / 'exported'}'",
        "ATTACH": f"ATTACH '{lake / 'other.db'}' AS other (READ_WRITE)",
        "INSTALL": "INSTALL httpfs",
        "LOAD": "LOAD httpfs",
        "CREATE": "CREATE TABLE t AS SELECT 1 AS a",
        "SET": "SET enable_external_access = true",
        "EXPLAIN ANALYZE": f"EXPLAIN ANALYZE COPY (SELECT 1) TO '{lake / 'x.csv'}'",
        "batch": f"SELECT count(*) FROM replays; COPY (SELECT 1) TO '{lake / 'y.csv'}'",
    }
    before = _snapshot(lake)
    n = _count(lk)
    for what, sql in statements.items():
        res = _invoke("--lake", str(lk), "sql", sql)
        assert res.exit_code == 2, (what, res.output)
        assert "refused" in res.output and "read-only" in res.output, (what, res.output)
        assert "Traceback" not in res.output
    assert _snapshot(lake) == before  # not one file written, changed or created
    assert _count(lk) == n == 2
    res = _invoke("--lake", str(lk), "sql", "SELECT 1; COPY (SELECT 1) TO 'z.csv'")
    assert "statement 2 of 2" in res.output and "COPY" in res.output and "nothing was run" in res.output


def test_the_connection_itself_refuses_files_outside_the_lake(lake):
    """Second wall: even past the statement check, DuckDB may touch no file but the lake's tables."""
    import duckdb

    from pipeline.catalog import connect_read_only
    from pipeline.lake import Lake

    secret = lake / "secret.csv"
    secret.write_text("a\n1\n")
    con = connect_read_only(Lake(lake / "lk"))
    with pytest.raises(duckdb.Error, match="disabled by configuration"):
        con.sql(f"SELECT * FROM read_csv('{secret}')").fetchall()
    with pytest.raises(duckdb.Error, match="disabled by configuration"):
        con.sql(f"COPY (SELECT 1) TO '{lake / 'w.csv'}'")
    with pytest.raises(duckdb.Error, match="locked"):
        con.sql("SET enable_external_access = true")
    assert con.sql("SELECT count(*) FROM replay_motion").fetchall()[0][0] > 0
    con.close()
    assert not (lake / "w.csv").exists()
    res = _invoke("--lake", str(lake / "lk"), "sql", f"SELECT * FROM read_csv('{secret}')")
    assert res.exit_code == 2 and "reads the lake's own tables only" in res.output


def test_several_statements_give_every_result(lake):
    lk = str(lake / "lk")
    res = _invoke("--lake", lk, "sql", "SELECT 1 AS first_col; SELECT count(*) AS n FROM replays")
    assert res.exit_code == 0, res.output
    assert "first_col" in res.output and "SELECT count(*) AS n FROM replays" in res.output
    res = _invoke("--lake", lk, "sql", "SELECT 1 AS a; SELECT 2 AS b", "--format", "json")
    assert [r["rows"] for r in json.loads(res.output)] == [[{"a": 1}], [{"b": 2}]]
    res = _invoke("--lake", lk, "sql", "SELECT 1 AS a; SELECT 2 AS b", "--format", "csv")
    assert res.exit_code == 2 and "2 statements" in res.output
    for ok in ("SHOW TABLES", "DESCRIBE replays", "SUMMARIZE SELECT 1 AS a", "EXPLAIN SELECT * FROM replays",
               "PRAGMA table_info('replays')", "WITH x AS (SELECT 1 AS a) SELECT * FROM x"):
        assert _invoke("--lake", lk, "sql", ok).exit_code == 0, ok


def test_the_shell_refuses_writes_and_answers_queries(lake):
    before = _snapshot(lake)
    res = _invoke("--lake", str(lake / "lk"), "sql",
                  input=f"COPY (SELECT 1) TO '{lake / 'shell.csv'}';\nSELECT 41 + 1 AS answer;\n")
    assert res.exit_code == 0, res.output
    assert "SQL refused" in res.output and "42" in res.output
    assert _snapshot(lake) == before
