"""Tracker tables: ``tracker_metrics`` (training log and held-out evaluation of the 3p tracking policy)."""

from __future__ import annotations

import pyarrow as pa

from schemas.registry import TableSchema, register

TRACKER_METRICS = register(
    TableSchema(
        name="tracker_metrics",
        version=1,
        key=("model_id", "split", "iteration", "metric"),
        description=(
            "Tracker training log and evaluation, long format. split 'train': PPO iteration metrics "
            "(reward, pos_err_* in m, terminations, kl, steps_per_s); split 'heldout/<policy>/hands_x<k>': "
            "tracking of held-out lake recordings (pos_mean_*/pos_p95_* in m, rot_mean_* in degrees, "
            "falls_per_min, resets_per_min) by the trained policy or the IK baseline."
        ),
        schema=pa.schema(
            [
                #: Hash of the training run (PPO config + training data); also its checkpoint folder.
                pa.field("model_id", pa.string(), nullable=False),
                pa.field("split", pa.string(), nullable=False),
                pa.field("iteration", pa.int64(), nullable=False),
                pa.field("metric", pa.string(), nullable=False),
                pa.field("value", pa.float64(), nullable=False),
                #: The pipeline run that logged this row (a resumed model keeps its earlier runs' ids).
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)
