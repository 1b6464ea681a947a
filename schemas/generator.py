"""Generator tables: ``generator_metrics`` (training log of the kinematic 3p generator)."""

from __future__ import annotations

import pyarrow as pa

from schemas.registry import TableSchema, register

GENERATOR_METRICS = register(
    TableSchema(
        name="generator_metrics",
        version=1,
        key=("model_id", "step", "metric"),
        description=(
            "Generator training log, long format: loss, recon, match, ss_prob, windows, wall_s and held-out "
            "val_* (val_ts = whole-play TorchSaber score) per logged step of the model model_id."
        ),
        schema=pa.schema(
            [
                #: Hash of the training run (generator config + training data); also its checkpoint folder.
                pa.field("model_id", pa.string(), nullable=False),
                pa.field("step", pa.int64(), nullable=False),
                pa.field("metric", pa.string(), nullable=False),
                pa.field("value", pa.float64(), nullable=False),
                #: The pipeline run that trained this step (a resumed model keeps its earlier runs' ids).
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)
