"""Stage ``playtest``: the Robo-Saber population plays every map difficulty of the lake.

The population (agents, their motion and body variants, the unit code that plays and scores a
(map difficulty, agent, seed) run) is the library's :mod:`robosaber.population`; this stage picks the
grid of units from the lake, skips those already done, runs the rest as Ray tasks and writes them.
The physics variants may run on a smaller sub-grid of their own (lookaheads, seeds, and the hardest
difficulties of each map; see :class:`PlaytestConfig`). Physics variants without a tracker policy
are skipped and the run's message says so -- never replaced by something else.

Units already in ``agent_scores`` are not redone, so a scheduled run only plays new maps; completed
units are committed every ``checkpoint_every`` units (their own lake commits), so a killed run
resumes where it stopped and rows never duplicate. ``--force`` redoes everything; a changed config
keeps the units still in its grid (agent, seed, difficulty) and drops the others in the same commit
as its first new results.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
from pydantic import Field

from pipeline.config import config_hash
from pipeline.stage import Stage, StageContext
from robosaber.population import Agent, PopulationConfig, Unit, batch_order, build_agents, play_units, unit_id
from schemas.population import AGENT_NOTE_OUTCOMES, AGENT_SCORES, AGENTS


class PlaytestConfig(PopulationConfig):
    """The population (:class:`robosaber.population.PopulationConfig`) plus which units the stage
    plays and how they run.

    The grid is ``variants x lookaheads x seeds`` on every difficulty, except that the physics
    variants (``physics``, ``physics_heavy``) may have their own lookaheads, seeds and difficulties
    (``physics_lookaheads``, ``physics_seeds``, ``physics_difficulties_per_map``; ``None`` = the same
    as the kinematic ones: the paper's full product). A physics run costs 30-60 kinematic runs (C
    MuJoCo on CPU: ~7 s for a 40-60 s map on one free core, ~10 s with two units per 2 cores), so the
    defaults keep the demo within minutes on 2 cores (README "Demo sizes"): kinematic agents at 4 lookaheads x 2
    seeds on every difficulty (8 runs each), the two physics agents at one lookahead and one seed on
    each map's hardest difficulty -- enough for every step of the psp_eval diversity ablation
    (lookahead, physics, hand mass, seeds) to have runs to measure.
    """

    #: The physics variants play only this many of each map's hardest difficulties (highest rank with
    #: notes, per characteristic); ``None``: every difficulty the kinematic agents play.
    physics_difficulties_per_map: int | None = Field(default=1, ge=1)
    #: Difficulties to play (names such as ``Expert``); ``None`` plays every one.
    difficulties: list[str] | None = None
    characteristics: list[str] = ["Standard"]
    #: Store every note's outcome in ``agent_note_outcomes`` (for hardest sections).
    note_outcomes: bool = True
    #: Commit completed units every this many units (resume granularity).
    checkpoint_every: int = 50
    #: Units per Ray task; the physics units of a task are tracked in one batch (many MuJoCo Warp
    #: worlds on CUDA), so on a GPU use many (e.g. 64).
    units_per_task: int = Field(default=1, ge=1)
    #: GPU share of each task when ``device`` is ``cuda`` (0.25: four tasks share a card).
    gpus_per_task: float = Field(default=0.25, gt=0.0)


def agents_table(agents: list[Agent]) -> pa.Table:
    return pa.Table.from_pylist([a.row() for a in agents], schema=AGENTS.schema)


def unit_tables(results: list[dict[str, Any]]) -> tuple[pa.Table, pa.Table]:
    """``agent_scores`` and ``agent_note_outcomes`` rows of finished units."""
    scores = pa.Table.from_pylist([{k: r[k] for k in AGENT_SCORES.schema.names} for r in results], schema=AGENT_SCORES.schema)
    notes = {k: [] for k in AGENT_NOTE_OUTCOMES.schema.names}
    for r in results:
        for idx, t, outcome in r["notes"]:
            for k in ("map_hash", "characteristic", "difficulty", "agent_id", "seed"):
                notes[k].append(r[k])
            notes["note_index"].append(idx)
            notes["time_s"].append(t)
            notes["outcome"].append(outcome)
    return scores, pa.table(notes, schema=AGENT_NOTE_OUTCOMES.schema)


# ---------------------------------------------------------------------------------------- stage
class _Sink:
    """Buffers finished units and commits them every ``every`` units in their own lake commit.

    The first write of a run overwrites when the run rebuilds; later ones append, so rows committed
    before a crash are kept and the next run skips their units.
    """

    def __init__(self, ctx: StageContext, every: int, mode: str, agents: pa.Table, keep_notes: bool,
                 carry: dict[str, pa.Table] | None = None) -> None:
        self.ctx, self.every, self.mode, self.keep_notes = ctx, max(1, every), mode, keep_notes
        self.agents: pa.Table | None = agents if agents.num_rows or mode == "overwrite" else None
        #: rows kept from before (a changed config), rewritten with the first overwrite commit
        self.carry = carry or {}
        self.buf: list[dict[str, Any]] = []
        self.committed_units = 0
        self.n_checkpoints = 0

    def add(self, result: dict[str, Any]) -> None:
        self.buf.append(result)
        if len(self.buf) >= self.every:
            self._commit(final=False)

    def _tables(self) -> dict[str, pa.Table]:
        scores, notes = unit_tables(self.buf)
        out: dict[str, pa.Table] = {"agent_scores": scores}
        if self.keep_notes:
            out["agent_note_outcomes"] = notes
        elif self.mode == "overwrite":  # a rebuild without outcomes must not leave old ones behind
            out["agent_note_outcomes"] = AGENT_NOTE_OUTCOMES.empty()
        for name, kept in self.carry.items():
            if name in out:
                out[name] = pa.concat_tables([kept, out[name]])
        if self.agents is not None:
            out["agents"] = self.agents
        return out

    def _commit(self, final: bool) -> None:
        tables = self._tables()
        if final:
            for name, t in tables.items():
                if t.num_rows or self.mode == "overwrite":
                    self.ctx.write(name, t, mode=self.mode)
        else:
            # a distinct tag per checkpoint: data file names are unique only within one transaction
            self.n_checkpoints += 1
            txn = self.ctx.lake.transaction(self.ctx.run_id, f"{self.ctx.stage}-ckpt{self.n_checkpoints:05d}")
            for name, t in tables.items():
                txn.write(name, t, self.mode)
                self.ctx.rows_out += t.num_rows
            txn.commit()
        self.committed_units += len(self.buf)
        self.buf, self.agents, self.mode, self.carry = [], None, "append", {}

    def close(self) -> None:
        if self.buf or self.agents is not None or self.mode == "overwrite":
            self._commit(final=True)


def grid_difficulties(cfg: PlaytestConfig, diffs: list[dict[str, Any]], maps: set[str]) -> tuple[list[dict[str, Any]], set[str]]:
    """(difficulty rows the kinematic agents play, sorted; ``<hash>|<characteristic>/<difficulty>`` keys
    the physics agents play).

    ``diffs``: rows of ``difficulties`` (``map_hash, characteristic, difficulty, n_notes, rank``);
    ``maps``: hashes of the maps whose files are in the lake.
    """
    rows = [d for d in sorted(diffs, key=lambda r: (r["map_hash"], r["characteristic"], r["difficulty"]))
            if d["map_hash"] in maps and d["characteristic"] in cfg.characteristics and d["n_notes"]
            and (cfg.difficulties is None or d["difficulty"] in cfg.difficulties)]
    by_map: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in rows:
        by_map.setdefault((d["map_hash"], d["characteristic"]), []).append(d)
    n = cfg.physics_difficulties_per_map
    physics = {
        f"{d['map_hash']}|{d['characteristic']}/{d['difficulty']}"
        for group in by_map.values()
        for d in sorted(group, key=lambda r: (-(r.get("rank") or 0), r["difficulty"]))[:n]
    }
    return rows, physics


def _in_grid(t: pa.Table, cfg: PlaytestConfig, agents: list[Agent], physics_diffs: set[str]) -> pa.ChunkedArray:
    """Mask of the rows of ``t`` whose unit belongs to the configured grid (agent and its seeds,
    difficulty; a physics agent's difficulty among ``physics_diffs``)."""
    runs = sorted(f"{a.agent_id}|{s}" for a in agents for s in a.seeds)
    key = pc.binary_join_element_wise(t.column("agent_id"), pc.cast(t.column("seed"), pa.string()), "|")
    mask = pc.is_in(key, pa.array(runs, pa.string()))
    physics_ids = pa.array(sorted(a.agent_id for a in agents if a.physics), pa.string())
    diff_key = pc.binary_join_element_wise(t.column("map_hash"), pc.binary_join_element_wise(
        t.column("characteristic"), t.column("difficulty"), "/"), "|")
    mask = pc.and_(mask, pc.or_(pc.invert(pc.is_in(t.column("agent_id"), physics_ids)),
                                pc.is_in(diff_key, pa.array(sorted(physics_diffs), pa.string()))))
    mask = pc.and_(mask, pc.is_in(t.column("characteristic"), pa.array(cfg.characteristics, pa.string())))
    if cfg.difficulties is not None:
        mask = pc.and_(mask, pc.is_in(t.column("difficulty"), pa.array(cfg.difficulties, pa.string())))
    return mask


def _user_forced(ctx: StageContext) -> bool:
    """True when this rebuild was asked for with ``--force`` (not caused by a new config or a first run)."""
    if not ctx.force:
        return False
    runs = [r for r in ctx.lake.read("runs", columns=["stage", "status", "config_hash", "started_at"]).to_pylist()
            if r["stage"] == ctx.stage and r["status"] == "succeeded"]
    if not runs:
        return False
    last = max(runs, key=lambda r: r["started_at"])
    return last["config_hash"] == config_hash(ctx.config.model_dump(mode="json"))


class Playtest(Stage):
    name = "playtest"
    inputs = ("maps", "difficulties")
    outputs = ("agents", "agent_scores", "agent_note_outcomes")
    Config = PlaytestConfig
    summary = "the Robo-Saber population (lookaheads x kinematic/physics x seeds) plays every map difficulty"
    # Runs every time and decides itself what is new (units not yet in agent_scores); new maps do
    # not force a rebuild, only a changed config or --force does.
    always_run = True
    rebuild_on_input_change = False

    def run(self, ctx: StageContext) -> None:
        cfg: PlaytestConfig = ctx.config
        agents, skipped = build_agents(cfg)
        agent_ids = {a.agent_id for a in agents}
        # rows of an older agent_scores schema are unreadable (robosaber.pipeline.lake.stale_files):
        # replay everything and overwrite, so they never linger
        forced = _user_forced(ctx) or any(ctx.lake.stale_files(t) for t in self.outputs)
        maps = {r["map_hash"]: r["source"] for r in ctx.lake.read("maps", columns=["map_hash", "source"]).to_pylist()}
        diffs = ctx.lake.read("difficulties", columns=["map_hash", "characteristic", "difficulty", "n_notes", "rank"]).to_pylist()
        rows, physics_diffs = grid_difficulties(cfg, diffs, set(maps))
        scores = ctx.lake.read("agent_scores", columns=["unit_id", "map_hash", "agent_id", "seed", "characteristic", "difficulty"])
        prev_agents = set(ctx.lake.read("agents", columns=["agent_id"]).column("agent_id").to_pylist())
        carry: dict[str, pa.Table] = {}
        if forced:
            done: set[str] = set()
            mode = "overwrite"
        else:
            done = set(scores.filter(_in_grid(scores, cfg, agents, physics_diffs)).column("unit_id").to_pylist())
            mode = "append"
            if scores.num_rows > len(done) or prev_agents - agent_ids:
                # a changed config: drop the rows of units no longer in the grid, in the same commit
                # as the first new results (a failed run changes nothing)
                mode = "overwrite"
                for name in ("agent_scores", "agent_note_outcomes"):
                    t = ctx.lake.read(name)
                    carry[name] = t.filter(_in_grid(t, cfg, agents, physics_diffs))
        new_agents = agents_table([a for a in agents if mode == "overwrite" or a.agent_id not in prev_agents])

        items = []
        for d in rows:
            key = f"{d['characteristic']}/{d['difficulty']}"
            for a in agents:
                if a.physics and f"{d['map_hash']}|{key}" not in physics_diffs:
                    continue
                for seed in a.seeds:
                    if unit_id(d["map_hash"], key, a.agent_id, seed) in done:
                        continue
                    items.append(Unit.of(a, seed, d["map_hash"], d["characteristic"], d["difficulty"],
                                         map_path=str(Path(ctx.lake.raw_dir) / maps[d["map_hash"]]),
                                         device=cfg.device, torch_threads=cfg.torch_threads))
        ctx.rows_in = len(items)
        sink = _Sink(ctx, cfg.checkpoint_every, mode, new_agents, cfg.note_outcomes, carry)
        failed = 0
        if cfg.units_per_task > 1:
            items.sort(key=batch_order)
        gpus = cfg.gpus_per_task if str(cfg.device).startswith("cuda") else 0.0
        for i, res in ctx.runtime.imap_unordered(play_units, items, desc="playtesting", chunk_size=cfg.units_per_task,
                                                 batched=True, num_gpus=gpus):
            if isinstance(res, str):
                failed += 1
                ctx.quarantine(f"{items[i].map_path}:{items[i].characteristic}/{items[i].difficulty}", res)
            else:
                sink.add(res)
        sink.close()
        parts = [f"{sink.committed_units} new unit(s), {len(done)} already done, {len(agents)} agent(s)"]
        if sink.committed_units == 0 and not failed:
            parts.insert(0, "nothing new")
        if agents:
            parts.append("kinds: " + ", ".join(sorted({a.kind for a in agents})))
        if failed:
            parts.append(f"{failed} unit(s) quarantined")
        ctx.message = "; ".join(parts + skipped)
