"""Stage ``psp_eval``: personalised score prediction experiments on the lake's human and agent scores.

Training data come from DuckDB queries over the lake tables (:func:`pipeline.queries.psp_inputs`):
a human's score on a map difficulty is their best ``replays.stored_score / difficulties.max_score``;
an agent's score is ``game_score / max_score`` of its run (or its TorchSaber ``ts_score``). A map
difficulty is one "map" of the model (``<hash>|<characteristic>/<difficulty>``).
The map difficulties with the most human players are the *human maps* (their human scores train the
model); the others are *novel* and only their agent scores are seen -- the humans' true scores there
are the targets (paper Sec. 6).

It runs :mod:`robosaber.psp.experiments` (diversity ablation, embedding sweep, baselines, scatter),
writes ``psp_metrics`` and the experiments page with its figures to ``<lake>/reports/psp/``. When the
lake holds the demo truth (``synthetic_users``), it also reports how well each player's mean predicted
score on novel maps ranks their true ability; the truth is read only for that comparison.

An ablation step that adds nothing on this lake (e.g. ``+ physics`` when the playtest grid has no
physics variant) is not fitted; the run's message and the report say which step was skipped and why.

``psp_predictions`` (:func:`robosaber.psp.predictions.predict_unseen`): the full-diversity
population (every agent run, seeds averaged) plus the human scores of the human maps train the
DeepFM (``fit_seeds`` fits, predictions averaged); every human player seen in training gets a
predicted score on every map difficulty with agent scores where none of their own scores was a
training row, with their skill decile (1 = weakest) from their observed scores. The agent scores of
this model are always the game-rule fractions of the maximum score, so every training score -- and
the de-normalised prediction -- is a fraction of the difficulty's maximum score.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.config import StrictModel
from pipeline.lake import Lake
from pipeline.queries import psp_inputs
from pipeline.stage import Stage, StageContext
from schemas.population import PSP_METRICS, PSP_PREDICTIONS

REPORT_DIR = "reports/psp"

Experiment = Literal["diversity_ablation", "embedding_sweep", "baselines", "scatter", "synthetic_truth"]


class PspEvalConfig(StrictModel):
    """Which experiments run and how hard each fits (defaults sized for the demo on 2 cores)."""

    experiments: list[Experiment] = ["diversity_ablation", "embedding_sweep", "baselines", "scatter", "synthetic_truth"]
    #: Number of human maps; ``None`` = ``human_map_fraction`` of the map difficulties humans played.
    n_human_maps: int | None = None
    human_map_fraction: float = 0.5
    #: Agent score used for training: fraction of the game-rule maximum, or TorchSaber's r_TS.
    agent_score: Literal["game", "torchsaber"] = "game"
    #: Only replays ``replay_links`` marks usable (Standard, unmodified, scored, map in the lake).
    usable_only: bool = True
    embed_dim: int = 16
    #: Full-batch steps and RAdam learning rate (the paper: 1e-3; the small demo needs larger steps).
    epochs: int = 300
    lr: float = 1e-2
    fit_seeds: list[int] = [0, 1, 2]
    sweep_sizes: list[int] = [4, 8, 16]
    device: str = "cpu"
    #: Torch CPU threads while fitting; tiny full-batch fits are fastest on one thread.
    torch_threads: int = 1
    #: Write ``psp_predictions`` (every human player on every map difficulty their scores did not train).
    predictions: bool = True
    #: Number of skill groups of ``psp_predictions.skill_decile`` (10: deciles).
    skill_groups: int = 10


def make_split(human: pa.Table, agent: pa.Table, n_human_maps: int | None, fraction: float):
    """(split, human scores restricted to maps the model can know).

    Human maps: the most-played map difficulties; novel maps: every other map difficulty with agent
    scores. Human scores on a map neither human nor played by agents cannot be predicted and are dropped.
    """
    from robosaber.psp.data import split_maps

    n_maps = len(set(human.column("map_id").to_pylist()))
    n = n_human_maps if n_human_maps is not None else max(1, int(round(fraction * n_maps)))
    agent_maps = set(agent.column("map_id").to_pylist())
    split = split_maps(human, n_human_maps=n, all_maps=agent_maps)
    known = pa.array(sorted(split.human_maps | agent_maps), pa.string())
    return split, human.filter(pc.is_in(human.column("map_id"), known))


#: Why an ablation step can add nothing: the grid axis it adds is missing from the playtest runs.
_STEP_NEEDS = {
    "+ lookahead": "one kinematic lookahead only (playtest.lookaheads)",
    "+ physics": "no physics runs with hand mass 1 (playtest.variants lacks 'physics', or no tracker policy)",
    "+ hand mass": "no heavy-hand physics runs (playtest.variants lacks 'physics_heavy', or no tracker policy)",
    "+ seeds": "one seed per variant only (playtest.seeds / playtest.physics_seeds)",
}


def _dedupe_steps(steps, runs: pa.Table) -> tuple[list, list[str]]:
    """(ablation steps whose run selection differs from the step before, a message per skipped step).

    A step that selects the same runs as the one before (an axis the grid lacks) is not fitted again:
    it would only repeat the previous bar; the message says which step and why.
    """
    from robosaber.psp.data import select_agent_runs

    out, skipped, last = [], [], None
    for step in steps:
        sel = select_agent_runs(runs, step.predicate)
        key = tuple(sorted(zip(sel.column("agent_id").to_pylist(), sel.column("seed").to_pylist())))
        if key and key != last:
            out.append(step)
            last = key
        else:
            why = _STEP_NEEDS.get(step.name, "it selects the same agent runs as the step before")
            skipped.append(f"ablation step {step.name!r} skipped: {why}")
    return out, skipped


def _split_map_id(map_id: str) -> tuple[str, str, str]:
    """``<hash>|<characteristic>/<difficulty>`` -> (hash, characteristic, difficulty)."""
    h, rest = map_id.split("|", 1)
    characteristic, difficulty = rest.split("/", 1)
    return h, characteristic, difficulty


def prediction_rows(cfg: PspEvalConfig, split, human: pa.Table, agent: pa.Table, runs: pa.Table, fc,
                    run_id: str) -> tuple[pa.Table, str]:
    """The ``psp_predictions`` table of the full population and a one-line summary.

    ``human``: ``player_id, map_id, score`` (every human score; those outside the human maps are
    kept as ``observed_score``); ``agent``: the game-rule agent scores; ``runs``: ``agent_runs``.
    """
    import json

    from robosaber.psp.predictions import predict_unseen, skill_deciles

    pred = predict_unseen(human, agent, split, fc, fit_seeds=tuple(cfg.fit_seeds))
    players = pred.column("player_id").to_pylist()
    # deciles among the players the table covers, so every decile has predictions
    ranked = skill_deciles(human, cfg.skill_groups, players=sorted(set(players)))
    deciles = dict(zip(ranked.column("player_id").to_pylist(), ranked.column("skill_decile").to_pylist()))
    configuration = json.dumps({
        "population": "full: every agent run, seeds averaged per map",
        "agents": sorted(set(runs.column("agent_id").to_pylist())),
        "n_runs": int(agent.num_rows),
        "agent_score": "game",
        "deepfm": {"embed_dim": fc.embed_dim, "mlp_dims": list(fc.mlp_dims), "dropout": fc.dropout, "lr": fc.lr,
                   "epochs": fc.epochs},
        "fit_seeds": list(cfg.fit_seeds),
        "human_maps": len(split.human_maps),
        "skill_groups": cfg.skill_groups,
    }, sort_keys=True)
    keys = [_split_map_id(m) for m in pred.column("map_id").to_pylist()]
    table = pa.table({
        "player_id": pa.array(players, pa.string()),
        "map_hash": pa.array([k[0] for k in keys], pa.string()),
        "characteristic": pa.array([k[1] for k in keys], pa.string()),
        "difficulty": pa.array([k[2] for k in keys], pa.string()),
        "map_split": pred.column("map_split"),
        "predicted_score": pred.column("predicted_score"),
        "predicted_z": pred.column("predicted_z"),
        "observed_score": pred.column("observed_score"),
        "skill_decile": pa.array([deciles[p] for p in players], pa.int64()),
        "configuration": pa.array([configuration] * pred.num_rows, pa.string()),
        "run_id": pa.array([run_id] * pred.num_rows, pa.string()),
    }, schema=PSP_PREDICTIONS.schema)
    n_players = len(set(players))
    n_all = len(set(human.column("player_id").to_pylist()))
    summary = (f"psp_predictions: {pred.num_rows} prediction(s) for {n_players} player(s) on "
               f"{len(set(pred.column('map_id').to_pylist()))} map difficulties")
    if n_players < n_all:
        summary += f" ({n_all - n_players} player(s) without a score on a human map cannot be predicted)"
    return table, summary


def truth_rows(scatter: pa.Table, truth: pa.Table) -> list[dict]:
    """Pearson r between each player's mean predicted (and observed) novel-map score and true ability."""
    from robosaber.psp.data import HUMAN
    from robosaber.psp.evaluate import pearson_r

    ability = {r["user_id"]: r["ability"] for r in truth.to_pylist()}
    per: dict[str, list[tuple[float, float]]] = {}
    for r in scatter.to_pylist():
        uid = r["player"][len(HUMAN):]
        if uid in ability:
            per.setdefault(uid, []).append((r["predicted"], r["truth"]))
    players = sorted(per)
    if len(players) < 3:
        return []
    a = np.asarray([ability[p] for p in players])
    pred = np.asarray([np.mean([x for x, _ in per[p]]) for p in players])
    obs = np.asarray([np.mean([y for _, y in per[p]]) for p in players])
    rows = []
    for conf, v in (("DeepFM mean prediction on novel maps", pearson_r(pred, a)),
                    ("observed mean score on novel maps", pearson_r(obs, a))):
        rows.append({"experiment": "synthetic_truth", "configuration": conf, "metric": "ability_pearson_r",
                     "value": None if math.isnan(v) else float(v), "standard_error": None,
                     "n_fits": None, "n_pairs": len(players)})
    return rows


def _publish(lake: Lake, local_dir: Path, rel: str) -> None:
    if lake.local:
        return
    for root, _, files in os.walk(local_dir):
        for name in files:
            src = Path(root) / name
            target = lake._p(rel, *src.relative_to(local_dir).parts)
            lake.fs.create_dir(os.path.dirname(target), recursive=True)
            with open(src, "rb") as f, lake.fs.open_output_stream(target) as out:
                out.write(f.read())


class PspEval(Stage):
    name = "psp_eval"
    inputs = ("replays", "difficulties", "replay_links", "agents", "agent_scores", "synthetic_users")
    outputs = ("psp_metrics", "psp_predictions")
    Config = PspEvalConfig
    summary = "personalised score prediction experiments (ablation, embedding sweep, baselines) -> psp_metrics + report"

    def run(self, ctx: StageContext) -> None:
        from robosaber.run_support import torch_threads

        with torch_threads(ctx.config.torch_threads):
            self._run(ctx)

    def _run(self, ctx: StageContext) -> None:
        from robosaber.errors import InputError
        from robosaber.psp import experiments as X
        from robosaber.psp.fit import FitConfig
        from robosaber.reports import render_psp_report

        cfg: PspEvalConfig = ctx.config
        data = psp_inputs(ctx.lake, cfg.usable_only, cfg.agent_score)
        human, agent, runs = data["human_scores"], data["agent_scores"], data["agent_runs"]
        ctx.rows_in = human.num_rows + agent.num_rows
        if human.num_rows == 0 or agent.num_rows == 0:
            ctx.message = f"nothing to evaluate: {human.num_rows} human score(s), {agent.num_rows} agent score(s)"
            ctx.write("psp_metrics", PSP_METRICS.empty(), mode="overwrite")
            ctx.write("psp_predictions", PSP_PREDICTIONS.empty(), mode="overwrite")
            return
        split, human = make_split(human, agent, cfg.n_human_maps, cfg.human_map_fraction)
        fc = FitConfig(embed_dim=cfg.embed_dim, epochs=cfg.epochs, lr=cfg.lr, device=cfg.device)
        seeds = tuple(cfg.fit_seeds)
        h = human.select(["player_id", "map_id", "score"])
        tables: dict[str, pa.Table] = {}
        rows: list[dict] = []
        notes: list[str] = []
        todo = list(dict.fromkeys(cfg.experiments))
        try:
            if "diversity_ablation" in todo:
                steps, skipped_steps = _dedupe_steps(X.default_ablation_steps(runs), runs)
                notes += skipped_steps
                tables["ablation"] = X.diversity_ablation(h, agent, runs, split, fc, fit_seeds=seeds, steps=steps)
            if "embedding_sweep" in todo:
                tables["sweep"] = X.embedding_sweep(h, agent, split, fc, sizes=tuple(cfg.sweep_sizes), fit_seeds=seeds)
            if "baselines" in todo:
                tables["baselines"] = X.baseline_comparison(h, agent, split, fc, fit_seeds=seeds)
            if "scatter" in todo or "synthetic_truth" in todo:
                tables["scatter"] = X.scatter_data(h, agent, split, fc, fit_seeds=seeds)
        except InputError as exc:
            # e.g. no human score on a novel map by a player seen in training: too little data to evaluate
            notes.append(f"stopped: {exc}")
        for key in ("ablation", "sweep", "baselines"):
            if key in tables:
                rows += tables[key].to_pylist()
        if "scatter" in tables:
            sc = tables["scatter"]
            r = float(sc.schema.metadata[b"pearson_r"].decode()) if sc.schema.metadata else float("nan")
            rows.append({"experiment": "scatter", "configuration": "DeepFM", "metric": "pearson_r",
                         "value": None if math.isnan(r) else r, "standard_error": None,
                         "n_fits": len(seeds), "n_pairs": sc.num_rows})
            truth = ctx.lake.read("synthetic_users", columns=["user_id", "ability"])
            if "synthetic_truth" in todo and truth.num_rows:
                rows += truth_rows(sc, truth)
        for r in rows:
            r["run_id"] = ctx.run_id
            for k in ("value", "standard_error"):
                if r.get(k) is not None and not math.isfinite(r[k]):
                    r[k] = None
        ctx.write("psp_metrics", pa.Table.from_pylist(rows, schema=PSP_METRICS.schema), mode="overwrite")
        predictions = PSP_PREDICTIONS.empty()
        if cfg.predictions:
            try:
                predictions, line = prediction_rows(cfg, split, h, data["agent_game_scores"], runs, fc, ctx.run_id)
            except InputError as exc:
                line = f"no psp_predictions: {exc}"
            notes.append(line)
        ctx.write("psp_predictions", predictions, mode="overwrite")
        report = None
        if any(k in tables for k in ("ablation", "sweep", "scatter", "baselines")):
            with tempfile.TemporaryDirectory() as tmp:
                local = Path(ctx.lake.abspath(REPORT_DIR)) if ctx.lake.local else Path(tmp) / "psp"
                if ctx.lake.local:
                    shutil.rmtree(local, ignore_errors=True)
                render_psp_report(local, ablation=tables.get("ablation"), sweep=tables.get("sweep"),
                                  scatter=tables.get("scatter") if "scatter" in todo else None,
                                  baselines=tables.get("baselines"), synthetic=data["synthetic"],
                                  notes=[n for n in notes if n.startswith("ablation step")])
                _publish(ctx.lake, local, REPORT_DIR)
            report = f"{ctx.lake.abspath(REPORT_DIR)}/index.html"
        summary = (f"{human.num_rows} human score(s) on {len(set(h.column('map_id').to_pylist()))} map difficulties "
                   f"({len(split.human_maps)} human maps), {agent.num_rows} agent run(s); {len(rows)} metric row(s)")
        best = [r for r in rows if r["experiment"] == "baselines" and r["configuration"] == "DeepFM" and r["metric"] == "mse"]
        if best and best[0]["value"] is not None:
            summary += f"; DeepFM novel-map MSE {best[0]['value']:.3f}"
        ctx.message = "; ".join([summary, *notes] + ([report] if report else []))
