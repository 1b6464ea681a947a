"""Score tables: ``replay_scores`` (TorchSaber run on recorded motion) and ``synthetic_users``."""

from __future__ import annotations

import pyarrow as pa

from schemas.registry import TableSchema, register

REPLAY_SCORES = register(
    TableSchema(
        name="replay_scores",
        version=1,
        key=("recording_id", "rules"),
        description="Each linked replay's own motion scored by TorchSaber (both rule sets) vs its recorded events.",
        schema=pa.schema(
            [
                pa.field("recording_id", pa.string(), nullable=False),
                pa.field("map_hash", pa.string(), nullable=False),
                pa.field("difficulty", pa.string(), nullable=False),
                pa.field("rules", pa.string(), nullable=False),
                pa.field("ts_score", pa.float64(), nullable=False),
                pa.field("r_bomb", pa.float64()),
                pa.field("r_obstacle", pa.float64()),
                pa.field("simulated_score", pa.int64()),
                pa.field("simulated_max_score", pa.int64()),
                pa.field("stored_score", pa.int64()),
                pa.field("recomputed_score", pa.int64()),
                pa.field("n_notes", pa.int64(), nullable=False),
                pa.field("note_agreement", pa.float64()),
                pa.field("mistakes", pa.int64()),
                pa.field("mistakes_caught", pa.int64()),
                pa.field("good_flagged", pa.int64()),
                pa.field("points_exact", pa.float64()),
                pa.field("sim_seconds", pa.float64()),
            ]
        ),
    )
)

SYNTHETIC_USERS = register(
    TableSchema(
        name="synthetic_users",
        version=1,
        key=("user_id",),
        description="TRUTH of the demo corpus: each synthetic user's skill vector. Never read by predicting stages.",
        schema=pa.schema(
            [
                pa.field("user_id", pa.string(), nullable=False),
                pa.field("ability", pa.float64(), nullable=False),
                pa.field("skill_json", pa.string(), nullable=False),
                pa.field("n_plays", pa.int64(), nullable=False),
                pa.field("source_path", pa.string(), nullable=False),
            ]
        ),
    )
)
