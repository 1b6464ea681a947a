"""The DuckDB catalog: one view per lake table over its committed Parquet files, and read-only SQL.

The catalog holds no data, only views; :func:`refresh_catalog` rebuilds them after every stage, so a
query always sees exactly the committed state. Queries run on a read-only connection.

A rebuild writes a new file under a temporary name and renames it over the old one, so a process that
has the old file open (a ``robosaber sql`` shell, a ``duckdb`` client) never blocks the rebuild and
keeps its consistent view.
"""

from __future__ import annotations

import logging
import os
import uuid

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq

import schemas
from pipeline.lake import Lake

log = logging.getLogger(__name__)


def _sql_str(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def _empty_file(lake: Lake, name: str) -> str:
    """A zero-row Parquet file with the table's schema, so empty tables still have typed views."""
    spec = schemas.get(name)
    rel = f"tables/{name}/v{spec.version}/_empty.parquet"
    path = lake._p(rel)
    info = lake.fs.get_file_info(path)
    if info.type.name != "File":
        lake.fs.create_dir(lake._p(f"tables/{name}/v{spec.version}"), recursive=True)
        with lake.fs.open_output_stream(path) as f:
            pq.write_table(spec.empty(), f)
    return lake.abspath(rel)


def _file_list(files: list[str]) -> str:
    return "[" + ", ".join(_sql_str(f) for f in files) + "]"


def _load_httpfs(con: duckdb.DuckDBPyConnection) -> None:
    try:
        con.sql("LOAD httpfs")
    except duckdb.Error:
        con.sql("INSTALL httpfs")
        con.sql("LOAD httpfs")


def refresh_catalog(lake: Lake) -> str | None:
    """Rebuild ``catalog.duckdb`` (temporary file, then rename); returns its path.

    The catalog is a convenience derived from the commit log, so a rebuild that fails (e.g. a full
    disk) is logged and returns None instead of failing the stage that just committed.
    """
    path = lake.catalog_path()
    tmp = f"{path}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp"
    try:
        con = duckdb.connect(tmp)
        try:
            if not lake.local:
                _load_httpfs(con)
            for name in schemas.all_tables():
                files = [lake.abspath(f) for f in lake.table_files(name)] or [_empty_file(lake, name)]
                con.sql(f'CREATE OR REPLACE VIEW "{name}" AS SELECT * FROM read_parquet({_file_list(files)})')
        finally:
            con.close()
        os.replace(tmp, path)
    except (duckdb.Error, OSError) as exc:
        log.warning("could not rebuild the DuckDB catalog %s: %s", path, exc)
        for leftover in (tmp, tmp + ".wal"):
            if os.path.exists(leftover):
                os.remove(leftover)
        return None
    return path


def connect_read_only(lake: Lake) -> duckdb.DuckDBPyConnection:
    path = lake.catalog_path()
    if not os.path.exists(path):
        refresh_catalog(lake)
    con = duckdb.connect(path, read_only=True)
    if not lake.local:
        con.sql("LOAD httpfs;")
    return con


def query(lake: Lake, sql: str) -> pa.Table:
    """Run ``sql`` read-only against the catalog and return the result as an Arrow table."""
    con = connect_read_only(lake)
    try:
        rel = con.sql(sql)
        if rel is None:
            return pa.table({})
        return rel.to_arrow_table()
    finally:
        con.close()
