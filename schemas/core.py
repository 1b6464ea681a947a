"""Tables the pipeline itself keeps: stage runs, quarantined inputs, the inbox ledger."""

from __future__ import annotations

import pyarrow as pa

from schemas.registry import TableSchema, register

TS = pa.timestamp("us", tz="UTC")

RUNS = register(
    TableSchema(
        name="runs",
        version=1,
        description="One row per stage run: what ran, with which config and inputs, and what came out.",
        key=("run_id", "stage"),
        schema=pa.schema(
            [
                pa.field("run_id", pa.string(), nullable=False),
                pa.field("stage", pa.string(), nullable=False),
                pa.field("status", pa.string(), nullable=False),  # succeeded | failed | skipped
                pa.field("started_at", TS, nullable=False),
                pa.field("wall_time_s", pa.float64(), nullable=False),
                pa.field("config_json", pa.string(), nullable=False),
                pa.field("config_hash", pa.string(), nullable=False),
                pa.field("fingerprint", pa.string(), nullable=False),
                pa.field("input_versions_json", pa.string(), nullable=False),
                pa.field("output_files", pa.list_(pa.string()), nullable=False),
                pa.field("rows_in", pa.int64(), nullable=False),
                pa.field("rows_out", pa.int64(), nullable=False),
                pa.field("rows_quarantined", pa.int64(), nullable=False),
                pa.field("message", pa.string()),
                pa.field("error", pa.string()),
                pa.field("ray_nodes", pa.list_(pa.string()), nullable=False),
                pa.field("robosaber_version", pa.string(), nullable=False),
                pa.field("git_commit", pa.string()),
            ]
        ),
    )
)

QUARANTINE = register(
    TableSchema(
        name="quarantine",
        version=1,
        description="Every rejected input, with the stage that rejected it and why.",
        key=("source", "stage", "run_id"),
        schema=pa.schema(
            [
                pa.field("source", pa.string(), nullable=False),
                pa.field("stage", pa.string(), nullable=False),
                pa.field("reason", pa.string(), nullable=False),
                pa.field("run_id", pa.string(), nullable=False),
                pa.field("quarantined_at", TS, nullable=False),
                pa.field("content_hash", pa.string()),
            ]
        ),
    )
)

INBOX_FILES = register(
    TableSchema(
        name="inbox_files",
        version=1,
        description="Raw inputs found in <lake>/raw, by kind, with size and content hash.",
        key=("path", "sha256"),
        schema=pa.schema(
            [
                pa.field("path", pa.string(), nullable=False),  # relative to <lake>/raw
                pa.field("kind", pa.string(), nullable=False),  # map | xror | bsor | boxrr_tar | boxrr_metadata
                pa.field("size", pa.int64(), nullable=False),
                pa.field("sha256", pa.string(), nullable=False),
                pa.field("found_at", TS, nullable=False),
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)

INGESTED_INPUTS = register(
    TableSchema(
        name="ingested_inputs",
        version=1,
        description="Which stage has consumed which raw input (path + size + hash), and how it ended.",
        key=("stage", "path", "sha256"),
        schema=pa.schema(
            [
                pa.field("stage", pa.string(), nullable=False),
                pa.field("path", pa.string(), nullable=False),
                pa.field("size", pa.int64(), nullable=False),
                pa.field("sha256", pa.string(), nullable=False),
                pa.field("status", pa.string(), nullable=False),  # ingested | quarantined | duplicate
                pa.field("items_ok", pa.int64(), nullable=False),
                pa.field("items_quarantined", pa.int64(), nullable=False),
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)
