"""The DuckDB catalog: one view per lake table over its committed Parquet files, and read-only SQL.

The catalog holds no data, only views; :func:`refresh_catalog` rebuilds them after every stage, so a
query always sees exactly the committed state. Queries run on a read-only connection.
"""

from __future__ import annotations

import os

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq

import schemas
from pipeline.lake import Lake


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


def refresh_catalog(lake: Lake) -> str:
    """Recreate every table's view in ``catalog.duckdb``; returns the catalog path."""
    path = lake.catalog_path()
    con = duckdb.connect(path)
    try:
        if not lake.local:
            con.sql("INSTALL httpfs; LOAD httpfs;")
        for name in schemas.all_tables():
            files = [lake.abspath(f) for f in lake.table_files(name)] or [_empty_file(lake, name)]
            file_list = "[" + ", ".join(_sql_str(f) for f in files) + "]"
            con.sql(f'CREATE OR REPLACE VIEW "{name}" AS SELECT * FROM read_parquet({file_list})')
    finally:
        con.close()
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
