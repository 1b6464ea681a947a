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

A run holds the lake's writer lock (:mod:`pipeline.lock`) from start to end and, under it, first
removes what killed runs left behind (:func:`pipeline.maintenance.vacuum_lake`).

Inputs are identified by content: an inbox entry whose sha256 equals that of an entry the stage has
already consumed (or of an earlier entry of the same batch) is a *duplicate*. It is not given to the
stage; it gets a ``quarantine`` row ("duplicate: same content as ...") and an ``ingested_inputs`` row
with status ``duplicate``, and is counted in the outcome's ``rows_duplicate`` (and, being
quarantined, in ``rows_quarantined`` and ``rows_in``), so rows in = rows kept + rows quarantined.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import pyarrow as pa

import robosaber
from pipeline.catalog import refresh_catalog
from pipeline.config import PipelineConfig, config_hash
from pipeline.graph import Graph
from pipeline.lake import Lake, new_run_id
from pipeline.lock import writer_lock
from pipeline.maintenance import vacuum_lake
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
    #: Inputs not given to the stage because their content was already consumed (see module docstring).
    rows_duplicate: int = 0


class Runner:
    """Runs stages of a :class:`Graph` against one lake."""

    def __init__(
        self,
        config: PipelineConfig,
        graph: Graph,
        lake: Lake,
        runtime: Runtime,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        self.config = config
        self.graph = graph
        self.lake = lake
        self.runtime = runtime
        self.run_id = new_run_id()
        #: Told what the run is waiting for or cleaned up (the CLI prints it).
        self.notify = notify or (lambda _msg: None)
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

    def _new_inputs(self, stage: type[Stage], everything: bool) -> tuple[list[InboxEntry], list[tuple[InboxEntry, str]]]:
        """The inbox entries ``stage`` has to consume, and the duplicates among the new ones.

        Returns ``(entries, duplicates)``: ``duplicates`` pairs each entry whose content was consumed
        already (by an earlier run of this stage, or by an earlier entry of this batch in inbox order)
        with the path of that first copy. ``everything`` (a full rebuild) ignores earlier runs.
        """
        if not stage.raw_kinds:
            return [], []
        latest: dict[str, dict] = {}
        for r in self.lake.read("inbox_files").to_pylist():
            latest[r["path"]] = r  # later rows win: a changed file is a new input
        ledger = [r for r in self.lake.read("ingested_inputs").to_pylist() if r["stage"] == stage.name]
        done = {(r["path"], r["sha256"]) for r in ledger}
        # content already consumed, by the path of its first copy (duplicates point at it)
        first_copy: dict[str, str] = {} if everything else {
            r["sha256"]: r["path"] for r in ledger if r["status"] != "duplicate"
        }
        rows = sorted(latest.values(), key=lambda r: (r["found_at"], r["path"]))
        entries, duplicates = [], []
        for r in rows:
            if r["kind"] not in stage.raw_kinds:
                continue
            if not everything and (r["path"], r["sha256"]) in done:
                continue
            entry = InboxEntry(r["path"], r["kind"], r["size"], r["sha256"], Path(self.lake.raw_dir) / r["path"])
            original = first_copy.setdefault(r["sha256"], r["path"])
            if original != r["path"]:
                duplicates.append((entry, original))
            else:
                entries.append(entry)
        return sorted(entries, key=lambda e: e.path), duplicates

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
        new_inputs, duplicates = self._new_inputs(stage_cls, everything=full)
        outputs_exist = all(self.lake.has_table(t) for t in stage_cls.outputs if t not in BOOKKEEPING)
        always = getattr(stage_cls, "always_run", False)
        if not always and not full and not new_inputs and not duplicates and (outputs_exist or stage_cls.raw_kinds):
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
            for entry, original in duplicates:
                ctx.duplicate(entry, original)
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
        message = ctx.message or ("full rebuild" if full and last is not None else "")
        if ctx.rows_duplicate:
            message += f"{'; ' if message else ''}{ctx.rows_duplicate} duplicate input(s) not ingested again"
        outcome = StageOutcome(
            stage_cls.name,
            "succeeded",
            ctx.rows_in,
            ctx.rows_out,
            ctx.rows_quarantined,
            time.perf_counter() - t0,
            message,
            rows_duplicate=ctx.rows_duplicate,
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
        """Run the selected stages in graph order; a failed stage stops the stages that depend on it.

        Holds the lake's writer lock throughout (re-entrant: the CLI may hold it already) and, when
        ``vacuum.on_run`` is set, first removes files killed runs left behind.
        """
        lock = self.config.lock
        with writer_lock(self.lake, "run", timeout_s=lock.timeout_s, stale_s=lock.stale_s, on_wait=self.notify):
            if self.config.vacuum.on_run:
                report = vacuum_lake(self.lake, older_than_s=self.config.vacuum.older_than_s)
                if report.total:
                    self.notify(f"cleaned up after an earlier run: {report.summary()}")
            return self._run_stages(only, until, force)

    def _run_stages(self, only: list[str] | None, until: str | None, force: bool) -> list[StageOutcome]:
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
