"""Versioned Arrow schemas for every lake table, and validation of rows against them.

Each table is registered once with a name, a schema version, an Arrow schema and optional partition
columns. A write whose columns, types or nullability differ from the registered schema is refused with
:class:`SchemaMismatch`, naming the table, the column and what differs. Bumping a schema means raising
its version: the lake keeps each version's files apart (``tables/<name>/v<version>/``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pyarrow as pa
import pyarrow.compute as pc


class SchemaMismatch(ValueError):
    """Rows offered to a table do not match its registered schema."""


@dataclass(frozen=True)
class TableSchema:
    """A lake table's contract: name, version, Arrow schema, hive partition columns, description."""

    name: str
    version: int
    schema: pa.Schema
    partition_by: tuple[str, ...] = ()
    description: str = ""
    #: Columns that identify a row; used for de-duplication checks and documentation.
    key: tuple[str, ...] = field(default=())

    def empty(self) -> pa.Table:
        return self.schema.empty_table()


_REGISTRY: dict[str, TableSchema] = {}


def register(table: TableSchema) -> TableSchema:
    """Register a table schema; registering the same name twice with a different schema is an error."""
    have = _REGISTRY.get(table.name)
    if have is not None and (have.version != table.version or not have.schema.equals(table.schema)):
        raise ValueError(f"table {table.name!r} registered twice with different schemas")
    for col in table.partition_by:
        if col not in table.schema.names:
            raise ValueError(f"table {table.name!r}: partition column {col!r} is not in the schema")
    _REGISTRY[table.name] = table
    return table


def get(name: str) -> TableSchema:
    """The registered schema of table ``name``."""
    _load_all()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"no schema registered for table {name!r} (known: {', '.join(sorted(_REGISTRY))})") from None


def all_tables() -> dict[str, TableSchema]:
    _load_all()
    return dict(sorted(_REGISTRY.items()))


def _load_all() -> None:
    # Importing the package registers every table module (see schemas/__init__.py).
    import schemas  # noqa: F401


def validate(table: pa.Table, spec: TableSchema) -> pa.Table:
    """Check ``table`` against ``spec`` and return it with the registered column order and metadata.

    Refused: a missing or extra column, a type that differs (no silent casts), nulls in a non-nullable
    column. Column order may differ; it is normalised.
    """
    expected = spec.schema
    got_names = set(table.column_names)
    missing = [n for n in expected.names if n not in got_names]
    extra = [n for n in table.column_names if n not in expected.names]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing columns {missing}")
        if extra:
            parts.append(f"unexpected columns {extra}")
        raise SchemaMismatch(f"table {spec.name!r} (schema v{spec.version}): " + "; ".join(parts))
    for f in expected:
        col = table.column(f.name)
        if not col.type.equals(f.type):
            raise SchemaMismatch(
                f"table {spec.name!r} (schema v{spec.version}): column {f.name!r} has type {col.type}, "
                f"expected {f.type}"
            )
        if not f.nullable and col.null_count:
            raise SchemaMismatch(
                f"table {spec.name!r} (schema v{spec.version}): column {f.name!r} holds {col.null_count} "
                "null(s) but is not nullable"
            )
        if pa.types.is_floating(f.type) and f.metadata and f.metadata.get(b"finite") == b"true":
            bad = pc.sum(pc.invert(pc.is_finite(col))).as_py() or 0
            if bad:
                raise SchemaMismatch(f"table {spec.name!r}: column {f.name!r} holds {bad} non-finite value(s)")
    return table.select(expected.names).cast(expected)
