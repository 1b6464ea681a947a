"""DuckDB over the lake: the ``catalog.duckdb`` file writers leave, and read-only SQL for readers.

The catalog holds no data, only one view per table over its committed Parquet files.

* **Writers** (the runner, after each stage) rebuild ``catalog.duckdb`` for tools that open it
  directly: it is written under a temporary name and renamed over the old one, so a process that
  has the old file open (a ``duckdb`` shell) never blocks the rebuild and keeps a consistent view.
* **Readers** (``robosaber sql``, the shell) never open that file: :func:`connect_read_only` builds the
  same views in an in-memory DuckDB from the commit log, so a reader holds no file lock a writer
  could trip over, and always sees exactly the committed state when it connects. The connection is
  then locked down (no file access outside the lake's table files, no extensions, no settings
  changes), and :mod:`pipeline.sqlguard` lets only queries through.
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
from pipeline.sqlguard import read_only_statements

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


def _lock_down(con: duckdb.DuckDBPyConnection, lake: Lake) -> None:
    """No file access outside the lake's table files, no extension loading, no settings changes."""
    tables_dir = lake.abspath("tables").rstrip("/") + "/"
    con.sql(f"SET allowed_directories = [{_sql_str(tables_dir)}]")
    con.sql("SET autoinstall_known_extensions = false")
    con.sql("SET autoload_known_extensions = false")
    con.sql("SET allow_community_extensions = false")
    con.sql("SET enable_external_access = false")
    con.sql("SET lock_configuration = true")


def connect_read_only(lake: Lake) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB with one view per table over its committed files, locked down.

    Empty tables are typed in-memory Arrow tables, so a reader writes nothing into the lake.
    """
    con = duckdb.connect(":memory:")
    if not lake.local:
        _load_httpfs(con)
    for name, spec in schemas.all_tables().items():
        files = [lake.abspath(f) for f in lake.table_files(name)]
        if files:
            con.sql(f'CREATE VIEW "{name}" AS SELECT * FROM read_parquet({_file_list(files)})')
        else:
            con.register(name, spec.empty())
    _lock_down(con, lake)
    return con


def run_statements(con: duckdb.DuckDBPyConnection, sql: str) -> list[tuple[str, pa.Table]]:
    """Check every statement of ``sql`` (:func:`pipeline.sqlguard.read_only_statements`), then run
    them in order; returns ``(statement, result)`` per statement. Raises
    :class:`~pipeline.sqlguard.ReadOnlySQLError` (nothing run) or ``duckdb.Error``."""
    out = []
    for stmt in read_only_statements(sql):
        rel = con.sql(stmt)
        out.append((stmt, rel.to_arrow_table() if rel is not None else pa.table({})))
    return out


def query_all(lake: Lake, sql: str) -> list[tuple[str, pa.Table]]:
    """Run read-only ``sql`` (one or several statements) against the lake; one result per statement."""
    con = connect_read_only(lake)
    try:
        return run_statements(con, sql)
    finally:
        con.close()


def query(lake: Lake, sql: str) -> pa.Table:
    """Run one read-only query against the lake and return its result as an Arrow table."""
    results = query_all(lake, sql)
    if len(results) != 1:
        raise ValueError(f"query() runs one statement; got {len(results)} (use query_all)")
    return results[0][1]
