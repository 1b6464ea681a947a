"""Stage ``psp_eval``: personalised score prediction experiments on the lake's human and agent scores.

Training data come from DuckDB queries over the lake tables (:func:`pipeline.queries.psp_inputs`):
a human's score on a map difficulty is their best ``replays.stored_score / difficulties.max_score``;
an agent's score is ``game_score / max_score`` of its run (or its TorchSaber ``ts_score``). A map
difficulty is one "map" of the model (``<hash>|<characteristic>/<difficulty>``).
The map difficulties with the most human players are the *human maps* (their human scores train the
model); the others are *novel* and only their agent scores are seen -- the humans' true scores there
are the targets (paper Sec. 6).

It runs the diversity ablation (populations of :mod:`robosaber.psp.experiments`), embedding sweep,
baselines and scatter on the protocol's repeated splits (:mod:`robosaber.psp.protocol`), writes ``psp_metrics`` and the experiments page with its figures to ``<lake>/reports/psp/``. When the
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
from pydantic import Field

from pipeline.config import StrictModel
from pipeline.lake import Lake
from pipeline.queries import psp_inputs
from pipeline.stage import Stage, StageContext
from schemas.population import PSP_METRICS, PSP_PREDICTIONS

REPORT_DIR = "reports/psp"

Experiment = Literal["diversity_ablation", "embedding_sweep", "baselines", "scatter", "synthetic_truth"]


class PspEvalConfig(StrictModel):
    """Which experiments run and how hard each fits (defaults sized for the demo on 2 cores).

    The protocol (:mod:`robosaber.psp.protocol`): ``n_splits`` random map splits holding out
    ``held_out_fraction`` of the human-played songs, ``fit_seeds`` fits per split, paired bootstrap
    intervals (``n_boot`` draws) over players and maps; one truth scale per split (human training
    scores only) for every baseline and ablation step, agents on their own scale.
    """

    experiments: list[Experiment] = ["diversity_ablation", "embedding_sweep", "baselines", "scatter", "synthetic_truth"]
    #: Number of human maps of the single split ``psp_predictions`` uses; ``None`` =
    #: ``human_map_fraction`` of the map difficulties humans played.
    n_human_maps: int | None = None
    human_map_fraction: float = 0.5
    #: Agent score used for training: fraction of the game-rule maximum, or TorchSaber's r_TS (agents
    #: are normalised on their own scale, so either mixes safely with the humans' game fractions).
    agent_score: Literal["game", "torchsaber"] = "game"
    #: Only replays ``replay_links`` marks usable (Standard, unmodified, scored, map in the lake).
    usable_only: bool = True
    #: DeepFM embedding size. The paper's 16 is for 341 maps and thousands of players; on the demo's
    #: few dozen players and map difficulties the protocol (5 splits, one fit seed) measured 4 better
    #: (default demo, seed 7: held-out MSE 0.192 at 4, 0.198 at 8, 0.214 at 16, 0.247 at 2) -- a
    #: choice made on the demo's own data, so it is checked on demo worlds of other seeds and sizes.
    embed_dim: int = 4
    #: Full-batch RAdam steps (at most; early stopping on held-out human maps), learning rate (the
    #: paper's 1e-3), L2 weight decay, dropout (the paper's 0.5) and early-stopping patience (steps).
    epochs: int = 3000
    lr: float = 1e-3
    weight_decay: float = 1e-4
    dropout: float = 0.5
    patience: int = 200
    validation_fraction: float = 0.2
    #: Fit the DeepFM to deviations from each player's mean (the per-player-mean offset); with
    #: ``yardstick`` the offset also holds the linear yardstick (cross-validated slope x the agents'
    #: map effect) and ``blend`` keeps as much of the network's residual as inner validation maps
    #: support (:mod:`robosaber.psp.fit`).
    offset: bool = True
    yardstick: bool = True
    blend: bool = True
    fit_seeds: list[int] = [0, 1]
    #: Repeated map splits, their held-out share of the human-played songs and their random seed.
    n_splits: int = Field(default=5, ge=1)
    held_out_fraction: float = Field(default=0.3, gt=0.0, lt=1.0)
    split_seed: int = 0
    n_boot: int = Field(default=2000, ge=100)
    #: The negative control (agent scores shuffled across maps) and the headroom oracle row.
    shuffled_control: bool = True
    headroom: bool = True
    sweep_sizes: list[int] = [4, 16]
    #: Splits the embedding sweep runs on (the first ones of the protocol's).
    sweep_splits: int = Field(default=1, ge=1)
    device: str = "cpu"
    #: Torch CPU threads while fitting; tiny full-batch fits are fastest on one thread.
    torch_threads: int = 1
    #: Write ``psp_predictions`` (every human player on every map difficulty their scores did not train).
    predictions: bool = True
    #: Number of skill groups of ``psp_predictions.skill_decile`` (10: deciles).
    skill_groups: int = 10

    def fit_config(self):
        """The :class:`robosaber.psp.fit.FitConfig` of these settings."""
        from robosaber.psp.fit import FitConfig

        return FitConfig(embed_dim=self.embed_dim, epochs=self.epochs, lr=self.lr, weight_decay=self.weight_decay,
                         dropout=self.dropout, early_stopping_patience=self.patience,
                         validation_fraction=self.validation_fraction, offset=self.offset,
                         yardstick=self.yardstick, blend=self.blend, device=self.device,
                         threads=self.torch_threads)

    def protocol(self):
        """The :class:`robosaber.psp.protocol.ProtocolConfig` of these settings."""
        from robosaber.psp.protocol import ProtocolConfig

        return ProtocolConfig(n_splits=self.n_splits, held_out_fraction=self.held_out_fraction,
                              fit_seeds=tuple(self.fit_seeds), n_boot=self.n_boot, seed=self.split_seed)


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
                   "epochs": fc.epochs, "offset": fc.offset, "yardstick": fc.yardstick, "blend": fc.blend},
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


def agent_spread_rows(agent: pa.Table) -> list[dict]:
    """Each agent's score across maps (game-rule fraction, seeds averaged per map): the mean, the SD
    across maps and the range -- an agent at the ceiling (tiny SD) carries no map information."""
    by: dict[str, dict[str, list[float]]] = {}
    for a, m, sc in zip(agent.column("agent_id").to_pylist(), agent.column("map_id").to_pylist(),
                        agent.column("score").to_pylist()):
        by.setdefault(a, {}).setdefault(m, []).append(float(sc))
    rows = []
    for a in sorted(by):
        per_map = np.asarray([np.mean(v) for v in by[a].values()])
        for metric, v in (("mean_score", per_map.mean()), ("sd_across_maps", per_map.std(ddof=1) if per_map.size > 1 else 0.0),
                          ("min_score", per_map.min()), ("max_score", per_map.max())):
            rows.append({"experiment": "agent_spread", "configuration": a, "metric": metric, "value": float(v),
                         "standard_error": None, "n_fits": None, "n_pairs": int(per_map.size)})
    return rows


def _ablation_methods(runs: pa.Table, methods: list, notes: list[str]) -> dict[str, str]:
    """Add the Fig. 6 steps' DeepFMs to ``methods``; returns {step name: method name}. The step that
    selects every run, seeds averaged, is the baselines' ``DeepFM`` (fitted once)."""
    from robosaber.psp import experiments as X
    from robosaber.psp import protocol as P
    from robosaber.psp.data import select_agent_runs

    steps, skipped = _dedupe_steps(X.default_ablation_steps(runs), runs)
    notes += skipped
    every = set(zip(runs.column("agent_id").to_pylist(), runs.column("seed").to_pylist()))
    names: dict[str, str] = {}
    have = {m.name for m in methods}
    for step in steps:
        sel = select_agent_runs(runs, step.predicate)
        if step.seeds == "average" and "DeepFM" in have and set(zip(sel.column("agent_id").to_pylist(), sel.column("seed").to_pylist())) == every:
            names[step.name] = "DeepFM"
            continue
        methods.append(P.Method(f"ablation {step.name}", agent_runs=sel, seeds=step.seeds))
        names[step.name] = f"ablation {step.name}"
    return names


def study_tables(cfg: PspEvalConfig, human: pa.Table, agent: pa.Table, runs: pa.Table, notes: list[str]) -> dict[str, pa.Table]:
    """Baselines, controls, the Fig. 6 ablation, the scatter and the embedding sweep, all on the
    protocol's repeated splits (:mod:`robosaber.psp.protocol`)."""
    from dataclasses import replace

    from robosaber.psp import protocol as P
    from robosaber.psp.baselines import BASELINES, player_mean

    todo = set(cfg.experiments)
    fc, proto = cfg.fit_config(), cfg.protocol()
    splits = P.repeated_splits(human, sorted(set(agent.column("map_id").to_pylist())), proto)
    methods = P.baseline_methods(BASELINES, shuffled_control=cfg.shuffled_control, headroom=cfg.headroom)
    base_names = [m.name for m in methods]
    ablation = _ablation_methods(runs, methods, notes) if "diversity_ablation" in todo else {}
    res = P.run_study(human, agent, splits, methods, fc, fit_seeds=proto.fit_seeds, shuffle_seed=proto.seed)
    tables: dict[str, pa.Table] = {}
    if "baselines" in todo:
        tables["baselines"] = P.summarise(P.select_methods(res, {n: n for n in base_names}), "baselines", proto)
    if ablation:
        sub = P.select_methods(res, {P.REFERENCE: P.REFERENCE, **ablation})
        tables["ablation"] = P.summarise(sub, "diversity_ablation", proto)
    if "scatter" in todo or "synthetic_truth" in todo:
        tables["scatter"] = P.scatter_table(res, "DeepFM", 0)
    if "embedding_sweep" in todo:
        sweep = [P.Method(P.REFERENCE, player_mean, deterministic=True)]
        sweep += [P.Method(str(int(k)), config=replace(fc, embed_dim=int(k))) for k in cfg.sweep_sizes]
        sres = P.run_study(human, agent, splits[: cfg.sweep_splits], sweep, fc, fit_seeds=proto.fit_seeds)
        tables["sweep"] = P.summarise(P.select_methods(sres, {m.name: m.name for m in sweep[1:]}), "embedding_sweep",
                                      proto, reference=None)
    return tables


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
        from robosaber.psp.protocol import verdict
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
        fc = cfg.fit_config()
        h = human.select(["player_id", "map_id", "score"])
        tables: dict[str, pa.Table] = {}
        notes: list[str] = []
        try:
            tables = study_tables(cfg, h, agent, runs, notes)
        except InputError as exc:
            # e.g. no human score on a held-out map by a player seen in training: too little data to evaluate
            notes.append(f"stopped: {exc}")
        rows: list[dict] = agent_spread_rows(data["agent_game_scores"])
        for key in ("ablation", "sweep", "baselines"):
            if key in tables:
                rows += tables[key].to_pylist()
        if "scatter" in tables:
            sc = tables["scatter"]
            r = float(sc.schema.metadata[b"pearson_r"].decode()) if sc.schema.metadata else float("nan")
            rows.append({"experiment": "scatter", "configuration": "DeepFM", "metric": "pearson_r",
                         "value": None if math.isnan(r) else r, "standard_error": None,
                         "n_fits": len(cfg.fit_seeds), "n_pairs": sc.num_rows})
            truth = ctx.lake.read("synthetic_users", columns=["user_id", "ability"])
            if "synthetic_truth" in cfg.experiments and truth.num_rows:
                rows += truth_rows(sc, truth)
        for r in rows:
            r["run_id"] = ctx.run_id
            for k in ("value", "standard_error", "ci_low", "ci_high"):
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
        said = verdict(tables["baselines"]) if "baselines" in tables else None
        report = None
        if any(k in tables for k in ("ablation", "sweep", "scatter", "baselines")):
            with tempfile.TemporaryDirectory() as tmp:
                local = Path(ctx.lake.abspath(REPORT_DIR)) if ctx.lake.local else Path(tmp) / "psp"
                if ctx.lake.local:
                    shutil.rmtree(local, ignore_errors=True)
                spread = pa.Table.from_pylist([r for r in rows if r["experiment"] == "agent_spread"], schema=PSP_METRICS.schema)
                render_psp_report(local, ablation=tables.get("ablation"), sweep=tables.get("sweep"),
                                  scatter=tables.get("scatter") if "scatter" in cfg.experiments else None,
                                  baselines=tables.get("baselines"), synthetic=data["synthetic"],
                                  notes=[n for n in notes if n.startswith("ablation step")], verdict=said,
                                  agent_spread=spread)
                _publish(ctx.lake, local, REPORT_DIR)
            report = f"{ctx.lake.abspath(REPORT_DIR)}/index.html"
        summary = (f"{human.num_rows} human score(s) on {len(set(h.column('map_id').to_pylist()))} map difficulties, "
                   f"{agent.num_rows} agent run(s); {cfg.n_splits} map split(s) x {len(cfg.fit_seeds)} fit seed(s); "
                   f"{len(rows)} metric row(s)")
        if said:
            summary += f"; {said}"
        ctx.message = "; ".join([summary, *notes] + ([report] if report else []))
