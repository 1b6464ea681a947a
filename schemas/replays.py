"""Replay tables: ``replays``, ``replay_events``, ``replay_motion``, ``boxrr_metadata``, ``replay_links``.

Row contents come from the ``ingest_replays`` stage (``recording_tables``: one recording of the
replay readers, ``robosaber.formats.recording``, as rows); the lake adds where each recording came
from (``source_path``) and, for motion, a hash bucket used as the hive partition so one recording's
frames are read from one small folder.
"""

from __future__ import annotations

import zlib

import pyarrow as pa

from schemas.registry import TableSchema, register

MOTION_BUCKETS = 64


def _schemas() -> tuple[pa.Schema, pa.Schema, pa.Schema]:
    replays = pa.schema(
        [
            ("recording_id", pa.string()), ("user_id", pa.string()), ("source", pa.string()),
            ("app_version", pa.string()), ("game_version", pa.string()), ("mod_version", pa.string()),
            ("platform", pa.string()), ("tracking_system", pa.string()), ("headset", pa.string()),
            ("controller", pa.string()), ("map_hash", pa.string()), ("difficulty", pa.string()),
            ("difficulty_rank", pa.int8()), ("mode", pa.string()), ("modifiers", pa.list_(pa.string())),
            ("left_handed", pa.bool_()), ("height", pa.float32()), ("stored_score", pa.int64()),
            ("recomputed_score", pa.int64()), ("frame_count", pa.int32()), ("duration_s", pa.float64()),
            ("fps", pa.float32()), ("n_good", pa.int32()), ("n_bad", pa.int32()), ("n_miss", pa.int32()),
            ("n_bombs", pa.int32()), ("n_wall_hits", pa.int32()), ("qc_flags", pa.list_(pa.string())),
            ("synthetic", pa.bool_()),
        ]  # fmt: skip
    )
    f32 = pa.float32()
    events = pa.schema(
        [
            ("recording_id", pa.string()), ("event_index", pa.int32()), ("order", pa.int32()),
            ("note_id", pa.int32()), ("event_time", f32), ("spawn_time", f32), ("event_type", pa.int8()),
            ("speed_ok", pa.bool_()), ("direction_ok", pa.bool_()), ("saber_type_ok", pa.bool_()),
            ("was_cut_too_soon", pa.bool_()), ("saber_speed", f32), ("saber_dir_x", f32),
            ("saber_dir_y", f32), ("saber_dir_z", f32), ("saber_type", pa.int32()),
            ("time_deviation", f32), ("cut_dir_deviation", f32), ("cut_point_x", f32),
            ("cut_point_y", f32), ("cut_point_z", f32), ("cut_normal_x", f32), ("cut_normal_y", f32),
            ("cut_normal_z", f32), ("cut_distance_to_center", f32), ("cut_angle", f32),
            ("before_cut_rating", f32), ("after_cut_rating", f32), ("cut_score", pa.int32()),
            ("garbage", pa.bool_()), ("saber_speed_repaired", pa.bool_()),
        ]  # fmt: skip
    )
    motion = pa.schema(
        [
            ("recording_id", pa.string()),
            ("frame", pa.int32()),
            ("t", pa.float64()),
            ("pose", pa.list_(pa.float32(), 27)),
        ]
    )
    return replays, events, motion


#: ``replays``: one row per recording. ``replay_events``: one row per note event.
#: ``replay_motion``: one row per resampled frame (see :func:`recording_tables`).
REPLAYS_SCHEMA, REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA = _schemas()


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
