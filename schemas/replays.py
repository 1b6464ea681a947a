"""Replay tables: ``replays``, ``replay_events``, ``replay_motion``, ``boxrr_metadata``, ``replay_links``.

Row contents come from the replay reader (``robosaber.formats.recording``); the lake adds where each
recording came from (``source_path``) and, for motion, a hash bucket used as the hive partition so one
recording's frames are read from one small folder.
"""

from __future__ import annotations

import zlib

import pyarrow as pa

from robosaber.formats.recording import REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA, REPLAYS_SCHEMA
from schemas.registry import TableSchema, register

MOTION_BUCKETS = 64


def motion_bucket(recording_id: str) -> str:
    """Hive partition of a recording's motion rows (stable across runs and machines)."""
    return f"{zlib.crc32(recording_id.encode()) % MOTION_BUCKETS:02d}"


REPLAYS = register(
    TableSchema(
        name="replays",
        version=1,
        schema=REPLAYS_SCHEMA.append(pa.field("source_path", pa.string())),
        key=("recording_id",),
        description="One row per recording: ids, versions, device, map hash, difficulty, scores, QC flags.",
    )
)
REPLAY_EVENTS = register(
    TableSchema(
        name="replay_events",
        version=1,
        schema=REPLAY_EVENTS_SCHEMA,
        key=("recording_id", "event_index"),
        description="Every recorded note event (good, bad, miss, bomb) with its cut details.",
    )
)
REPLAY_MOTION = register(
    TableSchema(
        name="replay_motion",
        version=1,
        schema=REPLAY_MOTION_SCHEMA.append(pa.field("bucket", pa.string(), nullable=False)),
        partition_by=("bucket",),
        key=("recording_id", "frame"),
        description="60 fps 3p pose per recording (27 floats, TorchSaber frame), partitioned by bucket.",
    )
)
BOXRR_METADATA = register(
    TableSchema(
        name="boxrr_metadata",
        version=1,
        key=("recording_id",),
        description="BOXRR-23 metadata stream rows (replays.bson.gz): per-recording duration, frames, flags.",
        schema=pa.schema(
            [
                pa.field("recording_id", pa.string(), nullable=False),
                pa.field("user_id", pa.string()),
                pa.field("app_id", pa.string()),
                pa.field("song_hash", pa.string()),
                pa.field("difficulty", pa.string()),
                pa.field("duration_s", pa.float64()),
                pa.field("num_frames", pa.int64()),
                pa.field("corrupt_user", pa.bool_()),
                pa.field("source_path", pa.string(), nullable=False),
            ]
        ),
    )
)
REPLAY_LINKS = register(
    TableSchema(
        name="replay_links",
        version=1,
        key=("recording_id",),
        description="Each replay joined to its map difficulty when the map is in the lake, and whether it is usable.",
        schema=pa.schema(
            [
                pa.field("recording_id", pa.string(), nullable=False),
                pa.field("map_hash", pa.string()),
                pa.field("difficulty", pa.string()),
                pa.field("mode", pa.string()),
                pa.field("map_in_lake", pa.bool_(), nullable=False),
                pa.field("standard_unmodified", pa.bool_(), nullable=False),
                pa.field("has_score", pa.bool_(), nullable=False),
                pa.field("usable", pa.bool_(), nullable=False),
                pa.field("reason", pa.string()),
            ]
        ),
    )
)
