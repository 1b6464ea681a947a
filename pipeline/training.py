"""What the training stages (``train_generator``, ``train_tracker``) share: a model's id, where its
checkpoints live in the lake, and its metric log as long-format lake rows.

* A model id hashes what determines the trained numbers (the config without its cadence fields,
  the input tables' versions, the data split), so a changed config or new data trains a new model
  and a rerun resumes the same one.
* Checkpoints live in ``Lake.model_dir(<kind>)/<model id>/`` (a local lake's ``models/`` folder, or
  a per-lake cache for object-store lakes).
* Metric rows: one row per (model, step, metric[, split]); rows a previous run logged keep that
  run's id, so a resumed model's history says which run measured what.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from pipeline.config import config_hash


def model_id(kind: str, identity: dict[str, Any], cadence_fields: Iterable[str] = (), **data: Any) -> str:
    """The hash of ``identity`` without ``cadence_fields`` plus the data description ``data``
    (input table versions, the split), under the key ``kind``."""
    skip = set(cadence_fields)
    return config_hash({kind: {k: v for k, v in identity.items() if k not in skip}, **data})


def checkpoint_dir(lake, kind: str, mid: str | None = None) -> Path:
    """Where ``kind`` models keep their checkpoints (:meth:`pipeline.lake.Lake.model_dir`), or the
    folder of model ``mid``."""
    root = Path(lake.model_dir(kind))
    return root / mid if mid else root


def metric_rows(mid: str, log: Iterable[dict[str, Any]], run_id: str, earlier: dict[tuple, str], step_key: str = "step",
                split: str | None = None) -> list[dict[str, Any]]:
    """Long-format rows of a metric log (records of ``step_key`` plus numeric metrics; non-numeric
    values are skipped). ``earlier`` maps ``(step, metric)`` (or ``(split, step, metric)`` when
    ``split`` is given) to the run that logged it first; new rows get ``run_id``."""
    rows = []
    for rec in log:
        step = int(rec[step_key])
        for k, v in rec.items():
            if k == step_key or not isinstance(v, (int, float)):
                continue
            key = (step, k) if split is None else (split, step, k)
            row = {"model_id": mid, step_key: step, "metric": k, "value": float(v), "run_id": earlier.get(key, run_id)}
            if split is not None:
                row["split"] = split
            rows.append(row)
    return rows


def earlier_runs(old_rows: Iterable[dict[str, Any]], mid: str, step_key: str = "step", with_split: bool = False) -> dict[tuple, str]:
    """``(step, metric)`` (or ``(split, step, metric)``) -> run id of model ``mid``'s existing rows."""
    out = {}
    for r in old_rows:
        if r["model_id"] != mid:
            continue
        key = (r[step_key], r["metric"]) if not with_split else (r["split"], r[step_key], r["metric"])
        out[key] = r["run_id"]
    return out
