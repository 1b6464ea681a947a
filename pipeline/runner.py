"""Runs the stage graph: ordering, skip-when-unchanged, incremental inbox pickup, run records.

For every stage the runner resolves its config, finds the inbox entries it has not consumed, and
computes a fingerprint of (stage config, versions of its input tables). Then:

* nothing new and the fingerprint equals the last successful run's -> ``skipped`` ("nothing new");
* an incremental stage with new inbox entries and an unchanged fingerprint -> processes only those and
  appends;
* a changed fingerprint, or ``--force`` -> processes everything and overwrites its outputs.

Each run, whatever its end, leaves one row in ``runs``; a successful run's outputs, quarantine rows and
run row are committed together in one atomic lake commit. The DuckDB catalog is refreshed after
each stage.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import pyarrow as pa

import robosaber
from pipeline.catalog import refresh_catalog
from pipeline.config import PipelineConfig, config_hash
from pipeline.graph import Graph
from pipeline.lake import Lake, new_run_id
from pipeline.runtime import Runtime
from pipeline.stage import InboxEntry, Stage, StageContext
from robosaber.run_support import git_commit
from schemas.core import RUNS

BOOKKEEPING = {"runs", "quarantine", "ingested_inputs"}


@dataclass
class StageOutcome:
    stage: str
    status: str
    rows_in: int
    rows_out: int
    rows_quarantined: int
    wall_time_s: float
    message: str
    error: str | None = None


class Runner:
    """Runs stages of a :class:`Graph` against one lake."""

    def __init__(self, config: PipelineConfig, graph: Graph, lake: Lake, runtime: Runtime) -> None:
        self.config = config
        self.graph = graph
        self.lake = lake
        self.runtime = runtime
        self.run_id = new_run_id()
        unknown = set(config.stages) - set(graph.names())
        if unknown:
            raise ValueError(f"configuration names unknown stage(s) {sorted(unknown)}; known: {graph.names()}")

    # ------------------------------------------------------------------ helpers
    def stage_config(self, stage: type[Stage]):
        return stage.Config.model_validate(self.config.stages.get(stage.name, {}))

    def _last_success(self, stage: str) -> dict | None:
        runs = self.lake.read("runs", columns=["stage", "status", "fingerprint", "started_at"])
        rows = [r for r in runs.to_pylist() if r["stage"] == stage and r["status"] == "succeeded"]
        return max(rows, key=lambda r: r["started_at"]) if rows else None

    def _new_inputs(self, stage: type[Stage], everything: bool) -> list[InboxEntry]:
        if not stage.raw_kinds:
            return []
        inbox = self.lake.read("inbox_files").to_pylist()
        latest: dict[str, dict] = {}
        for r in inbox:
            latest[r["path"]] = r  # later rows win: a changed file is a new input
        done = {
            (r["path"], r["sha256"])
            for r in self.lake.read("ingested_inputs").to_pylist()
            if r["stage"] == stage.name
        }
        out = []
        for r in latest.values():
            if r["kind"] not in stage.raw_kinds:
                continue
            if not everything and (r["path"], r["sha256"]) in done:
                continue
            out.append(InboxEntry(r["path"], r["kind"], r["size"], r["sha256"], Path(self.lake.raw_dir) / r["path"]))
        return sorted(out, key=lambda e: e.path)

    def _input_versions(self, stage: type[Stage]) -> dict[str, str | None]:
        own = set(stage.outputs)
        return {t: self.lake.table_version(t) for t in stage.inputs if t not in own and t not in BOOKKEEPING}

    # ------------------------------------------------------------------ run
    def run_stage(self, stage_cls: type[Stage], force: bool = False) -> StageOutcome:
        started = datetime.now(timezone.utc)
        t0 = time.perf_counter()
        cfg = self.stage_config(stage_cls)
        cfg_json = cfg.model_dump(mode="json")
        versions = self._input_versions(stage_cls)
        rebuild_inputs = versions if getattr(stage_cls, "rebuild_on_input_change", True) else {}
        fingerprint = config_hash({"config": cfg_json, "inputs": rebuild_inputs, "stage": stage_cls.name})
        last = self._last_success(stage_cls.name)
        unchanged = last is not None and last["fingerprint"] == fingerprint
        # a schema bump of an output leaves its old rows unreadable: rebuild the stage in full
        stale = [t for t in stage_cls.outputs if t not in BOOKKEEPING and self.lake.stale_files(t)]
        full = force or not unchanged or bool(stale)
        new_inputs = self._new_inputs(stage_cls, everything=full)
        outputs_exist = all(self.lake.has_table(t) for t in stage_cls.outputs if t not in BOOKKEEPING)
        always = getattr(stage_cls, "always_run", False)
        if not always and not full and not new_inputs and (outputs_exist or stage_cls.raw_kinds):
            outcome = StageOutcome(stage_cls.name, "skipped", 0, 0, 0, time.perf_counter() - t0, "nothing new")
            self._record(stage_cls, outcome, started, cfg_json, fingerprint, versions, [])
            return outcome
        txn = self.lake.transaction(self.run_id, stage_cls.name)
        ctx = StageContext(
            lake=self.lake,
            runtime=self.runtime,
            run_id=self.run_id,
            stage=stage_cls.name,
            config=cfg,
            txn=txn,
            force=full,
            new_inputs=new_inputs,
        )
        try:
            stage_cls().run(ctx)
            ctx.flush_bookkeeping()
        except Exception as exc:  # a failed stage is recorded, never half-committed
            outcome = StageOutcome(
                stage_cls.name,
                "failed",
                ctx.rows_in,
                0,
                ctx.rows_quarantined,
                time.perf_counter() - t0,
                ctx.message,
                f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}",
            )
            self._record(stage_cls, outcome, started, cfg_json, fingerprint, versions, [])
            return outcome
        outcome = StageOutcome(
            stage_cls.name,
            "succeeded",
            ctx.rows_in,
            ctx.rows_out,
            ctx.rows_quarantined,
            time.perf_counter() - t0,
            ctx.message or ("full rebuild" if full and last is not None else ""),
        )
        self._record(stage_cls, outcome, started, cfg_json, fingerprint, versions, txn.files, txn=txn)
        return outcome

    def _record(self, stage_cls, outcome, started, cfg_json, fingerprint, versions, files, txn=None) -> None:
        row = {
            "run_id": self.run_id,
            "stage": stage_cls.name,
            "status": outcome.status,
            "started_at": started,
            "wall_time_s": float(outcome.wall_time_s),
            "config_json": json.dumps(cfg_json, sort_keys=True),
            "config_hash": config_hash(cfg_json),
            "fingerprint": fingerprint,
            "input_versions_json": json.dumps(versions, sort_keys=True),
            "output_files": list(files),
            "rows_in": int(outcome.rows_in),
            "rows_out": int(outcome.rows_out),
            "rows_quarantined": int(outcome.rows_quarantined),
            "message": outcome.message or None,
            "error": outcome.error,
            "ray_nodes": sorted(self.runtime.nodes_used),
            "robosaber_version": robosaber.__version__,
            "git_commit": git_commit(),
        }
        self.runtime.nodes_used.clear()
        if txn is None:
            txn = self.lake.transaction(self.run_id, stage_cls.name)
        txn.write("runs", pa.Table.from_pylist([row], schema=RUNS.schema), "append")
        txn.commit()
        refresh_catalog(self.lake)

    def run(
        self,
        only: list[str] | None = None,
        until: str | None = None,
        force: bool = False,
    ) -> list[StageOutcome]:
        """Run the selected stages in graph order; a failed stage stops the stages that depend on it."""
        outcomes: list[StageOutcome] = []
        failed_tables: set[str] = set()
        for stage_cls in self.graph.select(only=only, until=until):
            if failed_tables & set(stage_cls.inputs):
                outcome = StageOutcome(stage_cls.name, "skipped", 0, 0, 0, 0.0, "an upstream stage failed")
                outcomes.append(outcome)
                continue
            outcome = self.run_stage(stage_cls, force=force)
            outcomes.append(outcome)
            if outcome.status == "failed":
                failed_tables |= set(stage_cls.outputs)
        return outcomes
