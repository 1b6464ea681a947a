"""What a stage is: declared inputs, outputs and config, and the context it runs in.

A stage is a class with ``name``, the lake tables it reads (``inputs``), the tables it writes
(``outputs``), the inbox kinds it consumes incrementally (``raw_kinds``), a pydantic ``Config`` and a
``run(ctx)`` method. It reads tables through ``ctx.lake``, calls the ``robosaber`` library, and writes
through ``ctx.write`` (validated, invisible until the runner commits the run). Bad items go to
``ctx.quarantine``; nothing is dropped silently.

Incremental stages see only the inbox entries they have not consumed yet (``ctx.new_inputs``) and
append; with ``--force`` they see every entry and overwrite their outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, ClassVar, Literal

import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.lake import Lake, Transaction
from pipeline.runtime import Runtime
from schemas.core import INGESTED_INPUTS, QUARANTINE


class NoConfig(StrictModel):
    """A stage without options."""


@dataclass
class InboxEntry:
    """One raw input: lake-relative path, kind, size, content hash and absolute path."""

    path: str
    kind: str
    size: int
    sha256: str
    abspath: Path


@dataclass
class StageContext:
    """Everything one stage run may touch."""

    lake: Lake
    runtime: Runtime
    run_id: str
    stage: str
    config: Any
    txn: Transaction
    force: bool
    new_inputs: list[InboxEntry] = field(default_factory=list)
    rows_in: int = 0
    rows_out: int = 0
    rows_quarantined: int = 0
    #: Inputs recorded as duplicates of content already consumed (also counted as quarantined).
    rows_duplicate: int = 0
    message: str = ""
    _quarantine: list[dict] = field(default_factory=list)
    _ingested: list[dict] = field(default_factory=list)
    _buffers: dict[str, list[pa.Table]] = field(default_factory=dict)
    #: Rows a buffered table collects before it is written as one Parquet file.
    flush_rows: int = 250_000

    @property
    def write_mode(self) -> Literal["append", "overwrite"]:
        return "overwrite" if self.force else "append"

    def write(self, table_name: str, table: pa.Table, mode: Literal["append", "overwrite"] | None = None) -> None:
        """Validate and stage rows for ``table_name`` (counted in ``rows_out``)."""
        self.txn.write(table_name, table, mode or self.write_mode)
        self.rows_out += table.num_rows

    def buffer(self, table_name: str, table: pa.Table) -> None:
        """Like :meth:`write`, but small pieces (one recording's rows) are gathered into large files."""
        parts = self._buffers.setdefault(table_name, [])
        parts.append(table)
        if sum(t.num_rows for t in parts) >= self.flush_rows:
            self.write(table_name, pa.concat_tables(parts))
            parts.clear()

    def flush_buffers(self) -> None:
        for name, parts in self._buffers.items():
            if parts:
                self.write(name, pa.concat_tables(parts))
                parts.clear()

    def quarantine(self, source: str, reason: str, content_hash: str | None = None) -> None:
        """Record a rejected input (file, archive member or recording) with a precise reason."""
        self._quarantine.append(
            {
                "source": source,
                "stage": self.stage,
                "reason": reason,
                "run_id": self.run_id,
                "quarantined_at": datetime.now(timezone.utc),
                "content_hash": content_hash,
            }
        )
        self.rows_quarantined += 1

    def mark_ingested(self, entry: InboxEntry, items_ok: int, items_quarantined: int, status: str | None = None) -> None:
        """Record that this stage consumed ``entry`` (so later runs skip it); ``status`` defaults to
        ``ingested`` or, when every item was quarantined, ``quarantined``."""
        if status is None:
            status = "ingested" if items_ok or not items_quarantined else "quarantined"
        self._ingested.append(
            {
                "stage": self.stage,
                "path": entry.path,
                "size": entry.size,
                "sha256": entry.sha256,
                "status": status,
                "items_ok": items_ok,
                "items_quarantined": items_quarantined,
                "run_id": self.run_id,
            }
        )

    def duplicate(self, entry: InboxEntry, original: str) -> None:
        """Record ``entry`` as a copy of the already consumed input ``original`` (same sha256): a
        quarantine row and a ledger row with status ``duplicate``; its content is not ingested again."""
        self.quarantine(entry.path, f"duplicate: same content (sha256 {entry.sha256[:16]}) as {original}; not ingested again",
                        entry.sha256)
        self.mark_ingested(entry, 0, 1, status="duplicate")
        self.rows_duplicate += 1
        self.rows_in += 1

    def flush_bookkeeping(self) -> None:
        self.flush_buffers()
        if self._quarantine:
            self.txn.write("quarantine", pa.Table.from_pylist(self._quarantine, schema=QUARANTINE.schema), "append")
        if self._ingested:
            self.txn.write(
                "ingested_inputs", pa.Table.from_pylist(self._ingested, schema=INGESTED_INPUTS.schema), "append"
            )


class Stage:
    """Base class of every pipeline stage (see module docstring)."""

    name: ClassVar[str]
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ()
    raw_kinds: ClassVar[tuple[str, ...]] = ()
    Config: ClassVar[type[StrictModel]] = NoConfig
    #: One-line description shown by ``robosaber stages``.
    summary: ClassVar[str] = ""

    def run(self, ctx: StageContext) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
