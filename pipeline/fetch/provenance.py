"""The ``inputs`` table: where every fetched file came from (schema in :mod:`schemas.inputs`).

Rows are written through the lake's own transactions, one commit per fetch command (stage name
``fetch``), so they are atomic like a stage's output and ``robosaber sql`` sees them once the
catalog is refreshed. A file already recorded (same inbox path and sha256) gets no second row, so a
scheduled re-fetch that finds nothing new leaves the table as it was.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from datetime import UTC, datetime

import pyarrow as pa

import robosaber
from pipeline.catalog import refresh_catalog
from pipeline.fetch.session import FetchedInput
from pipeline.lake import Lake
from schemas.inputs import INPUTS

STAGE = "fetch"


def _when(iso: str) -> datetime:
    try:
        t = datetime.fromisoformat(iso)
    except ValueError:
        return datetime.now(UTC)
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def input_rows(items: Iterable[FetchedInput], fetch_id: str) -> list[dict]:
    """``inputs`` rows (schema order does not matter; validation normalises it)."""
    return [
        {
            "source": i.source,
            "source_id": i.source_id,
            "kind": i.kind,
            "inbox_path": i.inbox_path,
            "url": i.url,
            "api_url": i.api_url,
            "sha256": i.sha256,
            "size": int(i.size),
            "verified_by": i.verified_by,
            "checksum": i.checksum,
            "map_hash": i.map_hash,
            "fetched_at": _when(i.fetched_at),
            "from_cache": bool(i.from_cache),
            "metadata_json": None if i.metadata is None else json.dumps(i.metadata, sort_keys=True, default=str),
            "fetch_id": fetch_id,
            "robosaber_version": robosaber.__version__,
        }
        for i in items
    ]


def commit_inputs(lake: Lake, items: list[FetchedInput], fetch_id: str) -> int:
    """Append the rows of ``items`` the lake does not hold yet, in one commit; returns rows written."""
    have = {(r["inbox_path"], r["sha256"]) for r in lake.read("inputs", columns=["inbox_path", "sha256"]).to_pylist()}
    new: list[FetchedInput] = []
    for item in items:
        key = (item.inbox_path, item.sha256)
        if key not in have:
            have.add(key)
            new.append(item)
    if not new:
        return 0
    txn = lake.transaction(fetch_id, STAGE)
    txn.write("inputs", pa.Table.from_pylist(input_rows(new, fetch_id), schema=INPUTS.schema), mode="append")
    txn.commit()
    refresh_catalog(lake)
    return len(new)
