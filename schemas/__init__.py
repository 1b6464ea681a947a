"""Arrow schemas of every lake table, versioned (see ``schemas.registry``).

Importing this package registers every table. Table modules that mirror a library reader's output
import the reader's schema constants, so the reader and the lake cannot drift apart.
"""

from schemas import (  # noqa: F401,E402
    core,  # noqa: F401  (registers runs, quarantine, inbox_files, ingested_inputs)
    generator,
    inputs,
    maps,
    population,
    replays,
    scores,
    tracker,
)
from schemas.registry import SchemaMismatch, TableSchema, all_tables, get, register, validate

__all__ = ["SchemaMismatch", "TableSchema", "all_tables", "get", "register", "validate"]
