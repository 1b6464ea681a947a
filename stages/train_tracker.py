"""Stage ``train_tracker``: train (by default fine-tune the shipped) 3p physics tracking policy.

Off by default (``train_tracker.enabled=false``): the demo and the ``playtest`` stage use the policy
shipped in ``models/tracker/``; PPO on a useful scale needs a GPU (``device: cuda``, which selects
the MuJoCo Warp backend; ``cpu`` uses C MuJoCo and is for smoke runs).

Data: the motion of every usable linked replay (``replay_links.usable``, read from ``replay_motion``
by :mod:`pipeline.motion_reader`) cut into ``chunk_s`` chunks scaled to the body's height
(``robosaber.tracker.data.motion_chunks``), plus ``scripted_plays`` scripted-player plays of all
three skills and ``swings`` synthetic swing motions (``robosaber.tracker``). ``holdout_recordings``
recordings (chosen by a seeded hash of their ids) are kept out of training and tracked afterwards
by the trained policy and by the IK baseline, with hands x1 and x``heavy_hand_mass_scale``.

Checkpoints and resume: ``<lake>/models/tracker/<model_id>/`` (``ckpt_latest.pt``, ``policy.pt``,
``config.json``, ``metrics.jsonl``; see ``robosaber.tracker.train``), where ``model_id`` hashes the
PPO config, the data selection and the input table versions, not ``iterations``/``max_seconds``: a
killed run, or a later run with more iterations, continues from the checkpoint. Every logged
iteration and every held-out metric lands in ``tracker_metrics``; the message names ``policy.pt``,
and ``export_to`` (a path) also copies it there (e.g. ``models/tracker/policy.pt``).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path
from typing import Literal

import pyarrow as pa

from pipeline import training
from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from schemas.tracker import TRACKER_METRICS

SHIPPED_POLICY = Path(__file__).resolve().parents[1] / "models" / "tracker" / "policy.pt"
#: Config fields that do not change the trained numbers of a given iteration: not in the model id.
CADENCE_FIELDS = ("iterations", "max_seconds", "save_every", "export_to", "enabled", "eval_chunks_per_recording",
                  "eval_chunk_s")


class TrainTrackerConfig(StrictModel):
    #: Train at all (off: the table is kept as it is and nothing is trained).
    enabled: bool = False
    #: ``shipped`` (models/tracker/policy.pt), a path to a policy.pt, or ``none`` (from scratch).
    init_from: str = "shipped"
    device: Literal["cpu", "cuda"] = "cpu"
    nworld: int = 4096
    #: PPO iterations in total (resumed iterations count).
    iterations: int = 200
    #: Stop (after a checkpoint) once this much wall time has passed; None = no limit.
    max_seconds: float | None = None
    save_every: int = 10
    lr: float = 1e-4
    seed: int = 0
    #: Hand-mass scales the training worlds cycle over. Default hands only, as the paper does: its
    #: heavy-hands player is PHC's policy run on a body with hand mass x20, so the policy has not
    #: learnt to compensate and fast swings really suffer (training on x20 too erases that effect).
    hand_mass_scales: list[float] = [1.0]
    heavy_hand_mass_scale: float = 20.0
    #: Seconds per training chunk of a lake recording (after the first ``skip_s``).
    chunk_s: float = 10.0
    skip_s: float = 5.0
    #: At most this many lake recordings train (None: all usable ones).
    max_recordings: int | None = None
    holdout_recordings: int = 1
    eval_chunk_s: float = 20.0
    eval_chunks_per_recording: int = 3
    scripted_plays: int = 32
    swings: int = 16
    play_duration_s: float = 8.0
    #: Also copy the trained policy.pt to this path.
    export_to: str | None = None


def checkpoint_root(lake) -> Path:
    """Where this stage's runs keep their checkpoints (:func:`pipeline.training.checkpoint_dir`)."""
    return training.checkpoint_dir(lake, "tracker")


def split_recordings(recording_ids: list[str], holdout: int, seed: int) -> tuple[list[str], list[str]]:
    """(training ids, held-out ids): the ``holdout`` ids first in a seeded hash order are held out."""
    order = sorted(set(recording_ids), key=lambda r: hashlib.sha1(f"{seed}:{r}".encode()).hexdigest())
    held = sorted(order[: max(holdout, 0)])
    return sorted(set(order) - set(held)), held


def _init_path(cfg: TrainTrackerConfig) -> Path | None:
    if cfg.init_from == "none":
        return None
    p = SHIPPED_POLICY if cfg.init_from == "shipped" else Path(cfg.init_from)
    if not p.exists():
        raise FileNotFoundError(f"train_tracker.init_from: no policy file at {p}")
    return p


def _flat_metrics(met) -> dict[str, float]:
    d = {f"pos_mean_{k}": v for k, v in met.pos_mean_m.items()}
    d |= {f"pos_p95_{k}": v for k, v in met.pos_p95_m.items()}
    d |= {f"rot_mean_{k}": v for k, v in met.rot_mean_deg.items()}
    return d | {"falls_per_min": met.falls_per_min, "resets_per_min": met.resets_per_min, "minutes": met.minutes}


class TrainTracker(Stage):
    name = "train_tracker"
    inputs = ("replay_links", "replay_motion")
    outputs = ("tracker_metrics",)
    Config = TrainTrackerConfig
    summary = "fine-tune the 3p physics tracking policy on lake recordings and scripted plays (PPO, resumable)"

    def run(self, ctx: StageContext) -> None:
        from pipeline.motion_reader import read_motions

        cfg: TrainTrackerConfig = ctx.config
        old = ctx.lake.read("tracker_metrics").to_pylist()
        keep = pa.Table.from_pylist(old, schema=TRACKER_METRICS.schema)
        if not cfg.enabled:
            ctx.write("tracker_metrics", keep, mode="overwrite")
            ctx.message = f"disabled (train_tracker.enabled=false): the shipped policy {SHIPPED_POLICY} is used"
            return
        init = _init_path(cfg)
        links = [r for r in ctx.lake.read("replay_links").to_pylist() if r["usable"]]
        ids = sorted({r["recording_id"] for r in links})
        train_ids, held_ids = split_recordings(ids, cfg.holdout_recordings, cfg.seed)
        if cfg.max_recordings is not None:
            train_ids = train_ids[: cfg.max_recordings]
        ctx.rows_in = len(train_ids) + len(held_ids)
        motions, skipped = read_motions(ctx.lake, train_ids + held_ids, fps=60.0)
        for rid, why in sorted(skipped.items()):
            ctx.quarantine(f"replay_motion:{rid}", f"not used for tracker training: {why}")
        chunks, heldout = self._chunks(ctx, cfg, motions, train_ids, held_ids)

        versions = {t: ctx.lake.table_version(t) for t in self.inputs}
        mid = training.model_id("tracker", cfg.model_dump(), CADENCE_FIELDS, data=versions, train=train_ids, init=str(init))
        out = checkpoint_root(ctx.lake) / mid
        res, n_train = self._train(cfg, chunks, out, init)
        earlier = training.earlier_runs(old, mid, "iteration", with_split=True)
        rows = [r for r in old if r["model_id"] != mid]
        history = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if line.strip()]
        rows += training.metric_rows(mid, history, ctx.run_id, earlier, "iteration", split="train")
        evals = self._evaluate(cfg, res.policy, heldout, res.iteration) if heldout else {}
        for split, rec in evals.items():
            rows += training.metric_rows(mid, [rec], ctx.run_id, {}, "iteration", split=split)
        ctx.write("tracker_metrics", pa.Table.from_pylist(rows, schema=TRACKER_METRICS.schema), mode="overwrite")
        ctx.rows_out = len(rows)
        policy = out / "policy.pt"
        parts = [f"model {mid} iteration {res.iteration} on {n_train} motions"]
        ppo = evals.get("heldout/ppo/hands_x1")
        if ppo:
            parts.append(f"held-out hand error {0.5 * (ppo['pos_mean_left'] + ppo['pos_mean_right']):.3f} m")
        if cfg.export_to:
            Path(cfg.export_to).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(policy, cfg.export_to)
            parts.append(f"exported to {cfg.export_to}")
        parts.append(f"weights {policy}")
        ctx.message = "; ".join(parts)

    @staticmethod
    def _chunks(ctx, cfg, motions, train_ids, held_ids):
        from robosaber.tracker.data import motion_chunks

        training, heldout = [], []
        for rid in train_ids + held_ids:
            if rid not in motions:
                continue
            held = rid in held_ids
            chunk = cfg.eval_chunk_s if held else cfg.chunk_s
            limit = cfg.eval_chunks_per_recording if held else None
            try:
                got = motion_chunks(motions[rid], chunk, cfg.skip_s, limit)
            except ValueError as exc:  # InputError included: a bad recording must not stop the run
                ctx.quarantine(f"replay_motion:{rid}", f"not usable for the tracker: {exc}")
                continue
            if not got:
                ctx.quarantine(f"replay_motion:{rid}", f"shorter than {cfg.skip_s} + {chunk} s: no chunk for the tracker")
            (heldout if held else training).extend(got)
        return training, heldout

    @staticmethod
    def _train(cfg, lake_chunks, out: Path, init):
        from robosaber.tracker.backends import backend_for
        from robosaber.tracker.data import player_motions
        from robosaber.tracker.env import EnvConfig
        from robosaber.tracker.motions import swing_motions
        from robosaber.tracker.policy import ActorCritic, PolicyConfig
        from robosaber.tracker.train import PPOConfig, train

        motions = list(lake_chunks)
        if cfg.scripted_plays:
            motions += player_motions(cfg.scripted_plays, duration_s=cfg.play_duration_s, seed=cfg.seed)
        if cfg.swings:
            motions += swing_motions(cfg.swings, duration_s=cfg.play_duration_s, seed=cfg.seed)
        if not motions:
            raise ValueError("train_tracker: no training motion (no usable lake recording, scripted_plays = swings = 0)")
        # a fine-tune acts in the environment its start was trained in (PD lead, online arm IK,
        # balance feedback: the shipped weights save them), a new policy in the default one
        env = (ActorCritic.load(init, device="cpu").env_cfg if init is not None else None) or EnvConfig()
        ppo = PPOConfig(nworld=cfg.nworld, iterations=cfg.iterations, backend=backend_for(cfg.device), device=cfg.device,
                        save_every=max(cfg.save_every, 1), lr=cfg.lr, seed=cfg.seed,
                        hand_mass_scales=tuple(cfg.hand_mass_scales), policy=PolicyConfig(), env=env)
        t0 = time.time()
        res = train(motions, ppo, out, max_seconds=cfg.max_seconds, log=lambda s: None, init_from=init)
        (out / "train_wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
        return res, len(motions)

    @staticmethod
    def _evaluate(cfg, policy, heldout, iteration: int) -> dict[str, dict]:
        from robosaber.tracker.backends import backend_for
        from robosaber.tracker.body import BodyParams
        from robosaber.tracker.evaluate import evaluate
        from robosaber.tracker.track import track

        out = {}
        for scale in dict.fromkeys((1.0, float(cfg.heavy_hand_mass_scale))):
            for name, pol in (("ik_baseline", None), ("ppo", policy.eval())):
                met = evaluate(track(heldout, BodyParams(hand_mass_scale=scale), policy=pol,
                                     backend=backend_for(cfg.device), device=cfg.device))
                out[f"heldout/{name}/hands_x{scale:g}"] = {"iteration": iteration, **_flat_metrics(met)}
        return out
