"""Provenance of fetched inputs: the ``inputs`` table (written by ``robosaber fetch``, not a stage).

One row per file that ``robosaber fetch`` put into the inbox: where it came from (service, id,
download URL, the API record that pointed at it), when, its content hash (joins
``inbox_files.path`` + ``sha256``) and the published checksum it was verified against. A re-fetch of
the same bytes to the same inbox path adds no row.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.core import TS
from schemas.registry import TableSchema, register

INPUTS = register(
    TableSchema(
        name="inputs",
        version=1,
        description="Where every fetched input came from: source, id, URL, time, checksums (robosaber fetch).",
        key=("inbox_path", "sha256"),
        schema=pa.schema(
            [
                pa.field("source", pa.string(), nullable=False),  # beatsaver | beatleader | boxrr
                pa.field("source_id", pa.string(), nullable=False),  # map key, score id, dataset path
                pa.field("kind", pa.string(), nullable=False),  # inbox kind: map | bsor | boxrr_tar | boxrr_metadata
                pa.field("inbox_path", pa.string(), nullable=False),  # relative to <lake>/raw
                pa.field("url", pa.string(), nullable=False),  # where the bytes were downloaded from
                pa.field("api_url", pa.string()),  # the API record that named the download (if any)
                pa.field("sha256", pa.string(), nullable=False),  # of the file's bytes, as inbox_files
                pa.field("size", pa.int64(), nullable=False),  # bytes
                # what the file was checked against: beatsaver_version_hash | hub_sha256 |
                # hub_git_sha1 | sha256sums (see pipeline.fetch.boxrr) | null: none published
                pa.field("verified_by", pa.string()),
                pa.field("checksum", pa.string()),  # the published value it matched
                pa.field("map_hash", pa.string()),  # BeatSaver hash (upper case) of the map, or a replay's map
                pa.field("fetched_at", TS, nullable=False),
                pa.field("from_cache", pa.bool_(), nullable=False),  # bytes came from the download cache
                pa.field("metadata_json", pa.string()),  # the API record (BeatSaver version, BeatLeader score)
                pa.field("fetch_id", pa.string(), nullable=False),  # one id per fetch command
                pa.field("robosaber_version", pa.string(), nullable=False),
            ]
        ),
    )
)
