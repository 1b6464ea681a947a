"""Which SQL the ``robosaber sql`` command runs: queries only, checked with DuckDB's own parser.

Every statement of the text is parsed (``duckdb.extract_statements``) and checked before any of them
runs; one refused statement refuses the whole text, so a batch runs completely or not at all.
Allowed: ``SELECT`` (with ``WITH``, ``VALUES``, ``FROM ...``, set operations), the query forms DuckDB
parses as ``SELECT`` (``SHOW``, ``DESCRIBE``, ``SUMMARIZE``), ``EXPLAIN [ANALYZE]`` of a query and the
read-only pragmas in :data:`READ_PRAGMAS`. Everything else (``COPY``, ``EXPORT``, ``ATTACH``,
``INSTALL``/``LOAD``, ``CREATE``, ``INSERT``, ``SET``, ``CALL``, ``PREPARE``...) is refused with the
statement's kind. This check is the first of two walls: the connection itself is locked down too
(``pipeline.catalog.connect_read_only``).
"""

from __future__ import annotations

import re

import duckdb

#: Pragmas that only describe the catalog.
READ_PRAGMAS = frozenset({"table_info", "show", "show_tables", "show_tables_expanded", "version", "database_list", "functions", "platform"})

_EXPLAIN = re.compile(r"^\s*EXPLAIN\s+(?:\((?P<opts>[^)]*)\)\s*)?(?:ANALYZE\s+)?", re.IGNORECASE)
_PRAGMA = re.compile(r"^\s*PRAGMA\s+(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*(?:\(|;|$)", re.IGNORECASE)


#: Why a kind of statement is refused (DuckDB parses INSTALL as LOAD, USE and RESET as SET).
_WHY = {
    "COPY": "COPY writes (or reads) files",
    "EXPORT": "EXPORT DATABASE writes files",
    "ATTACH": "ATTACH opens (and may write) other databases",
    "DETACH": "DETACH changes the attached databases",
    "LOAD": "INSTALL and LOAD fetch and run native extensions",
    "SET": "SET, RESET and USE change settings",
    "CREATE": "CREATE defines new objects",
    "INSERT": "INSERT writes rows",
    "UPDATE": "UPDATE writes rows",
    "DELETE": "DELETE removes rows",
    "DROP": "DROP removes objects",
    "ALTER": "ALTER changes objects",
    "CALL": "CALL runs a procedure (use SELECT * FROM function(...) for table functions)",
    "PREPARE": "prepared statements are not supported",
    "EXECUTE": "prepared statements are not supported",
    "TRANSACTION": "there is nothing to commit: the shell is read-only",
    "VACUUM": "VACUUM maintains storage",
}


class ReadOnlySQLError(ValueError):
    """SQL that is not a read-only query (or does not parse)."""


def _one_line(text: str, limit: int = 60) -> str:
    s = " ".join(text.split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _kind(stmt) -> str:
    return str(stmt.type).rsplit(".", 1)[-1]


def _refusal(i: int, n: int, stmt_text: str, why: str) -> ReadOnlySQLError:
    where = f"statement {i} of {n}" if n > 1 else "the statement"
    return ReadOnlySQLError(
        f"refused {where} ({_one_line(stmt_text)!r}): {why}. `robosaber sql` is read-only: it runs queries "
        "(SELECT, WITH, SHOW, DESCRIBE, SUMMARIZE, EXPLAIN) and nothing that writes files, changes settings "
        "or loads extensions" + ("; nothing was run" if n > 1 else "")
    )


def _check_one(stmt, i: int, n: int) -> None:
    kind = _kind(stmt)
    text = stmt.query
    if kind == "SELECT":
        return
    if kind == "EXPLAIN":
        m = _EXPLAIN.match(text)
        inner = text[m.end():] if m else ""
        try:
            parts = duckdb.extract_statements(inner) if inner.strip() else []
        except duckdb.Error:
            parts = []
        if len(parts) == 1 and _kind(parts[0]) == "SELECT":
            return
        raise _refusal(i, n, text, "EXPLAIN is allowed of a query only (EXPLAIN ANALYZE runs its statement)")
    if kind == "PRAGMA":
        m = _PRAGMA.match(text)
        if m and m.group("name").lower() in READ_PRAGMAS:
            return
        raise _refusal(i, n, text, f"only the read-only pragmas {', '.join(sorted(READ_PRAGMAS))} are allowed")
    if kind == "MULTI":
        raise _refusal(i, n, text, ("a PIVOT without a list of values creates a type before querying; list them: "
                                      "FROM t PIVOT (sum(x) FOR col IN ('a', 'b'))"))
    raise _refusal(i, n, text, _WHY.get(kind, f"a {kind} statement is not a query"))


def read_only_statements(sql: str) -> list[str]:
    """The statements of ``sql``, each a read-only query; raises :class:`ReadOnlySQLError` otherwise."""
    try:
        stmts = duckdb.extract_statements(sql)
    except duckdb.Error as exc:
        raise ReadOnlySQLError(f"SQL does not parse: {exc}") from None
    if not stmts:
        raise ReadOnlySQLError("no SQL statement given")
    for i, stmt in enumerate(stmts, 1):
        _check_one(stmt, i, len(stmts))
    return [s.query.strip() for s in stmts]
