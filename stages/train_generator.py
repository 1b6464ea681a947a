"""Stage ``train_generator``: train the kinematic 3p generator on the usable replays of the lake.

Data: every usable linked replay (``replay_links.usable``) whose map is not held out. Its motion is
read from ``replay_motion`` one hive bucket at a time (never the whole table) and turned into a
:class:`~robosaber.motion.types.Motion3p`; its difficulty is re-read from the map in the inbox
(``maps.source``). The pairs feed :class:`robosaber.generator.WindowStream`, which holds only a
bounded shuffle buffer of windows. Decoded recordings are kept in a size-capped cache
(``cache_mb``), so a small corpus is read once and a large one is streamed again every epoch.

Held out: the ``holdout_maps`` maps chosen first among maps nobody played (no training data is lost),
then by a seeded hash of the map hash. Their difficulties (at most ``val_difficulties``) are played
every ``val_every`` steps with ``val_candidates`` candidates scored by TorchSaber; the log gets
``val_reward``, ``val_cut`` (fraction of notes cut) and ``val_ts`` (whole-play TorchSaber score).

Checkpoints and resume: the run lives in ``<lake>/models/generator/<model_id>/`` where ``model_id``
hashes the resolved generator config and the versions of the input tables (not ``max_steps`` nor the
logging/validation cadence). A killed run, or a later run with a larger ``max_steps``, continues from
the latest checkpoint there; ``resume: false`` starts over. ``--force`` alone does not discard
checkpoints. The run ends with ``generator.pt`` (weights and config only, the format
``robosaber.generator.load_generator`` reads) and ``generator.json`` (provenance) in that folder;
the stage message names the weights file. Every logged step lands in ``generator_metrics``.

Launch: ``launcher: task`` (default) runs the training as one Ray task (``num_gpus=1`` on
``device: cuda``), in-process when Ray is off. ``launcher: ray_train`` uses
``ray.train.torch.TorchTrainer`` with ``ScalingConfig(num_workers=1, use_gpu=device == "cuda")``.
Why the task is the default: on the 2-core development machine a TorchTrainer ``fit`` costs
20-25 s of fixed start-up (controller and worker-group actors, storage sync) against about 2 s for a
Ray task, which would more than double the demo's default training (200 tiny steps); the training
loop itself is the same function either way, and one worker gains nothing from Ray Train's
data-parallel machinery. Use ``ray_train`` on a GPU cluster, where its fault handling pays off.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Iterator, Literal

import pyarrow as pa

from pipeline import training
from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from schemas.generator import GENERATOR_METRICS

#: Generator-config fields that only set logging/validation cadence: not part of the model id.
CADENCE_FIELDS = ("log_every", "val_every", "checkpoint_every", "keep_checkpoints")
WEIGHTS_NAME = "generator.pt"
META_NAME = "generator.json"
RESULT_NAME = "result.json"
#: Below this map dependence (``robosaber.generator.evaluate.map_dependence`` of the final model)
#: the game encoder does not follow the map: early in training (the demo's 200 tiny steps: 4e-4 to
#: 1.4e-3) or collapsed onto the pose history for good (4e-6 at 3000 steps); healthy models reach
#: 0.1-0.2 (the shipped one: see its model card). Such a model is not shipped (issue 18).
MIN_MAP_DEPENDENCE = 1e-2
REFUSED_NAME = "refused.json"


class TrainGeneratorConfig(StrictModel):
    #: Train at all (the stage writes an empty metrics table and no weights when off).
    enabled: bool = True
    #: ``tiny``: ``robosaber.generator.tiny()`` (CPU-sized); ``paper``: Table-1 ``GeneratorConfig()``.
    preset: Literal["tiny", "paper"] = "tiny"
    #: Generator-config fields replacing the preset's, e.g. ``{"d_model": 64, "channels": 32}``.
    overrides: dict[str, int | float | bool | str] = {}
    #: Optimiser steps in total (resumed steps count). 600 tiny steps (the demo's default) reach a map
    #: dependence of 0.09-0.10 on scripted plays; 200 left it at 4e-4-2e-3, a model the stage now
    #: refuses to ship (``experiments/generator_collapse.py``, models/generator/MODEL_CARD.md).
    max_steps: int = 600
    device: Literal["cpu", "cuda"] = "cpu"
    seed: int = 0
    #: Maps kept out of training, used for validation.
    holdout_maps: int = 2
    #: Held-out difficulties played per validation (hardest first within a map).
    val_difficulties: int = 2
    val_candidates: int = 8
    #: Validate every this many steps; ``None`` = once at ``max_steps``; ``0`` = never.
    val_every: int | None = None
    log_every: int = 10
    checkpoint_every: int = 50
    #: Continue from the latest checkpoint of the same model id.
    resume: bool = True
    #: Cap of decoded recordings kept in memory between epochs (MiB).
    cache_mb: int = 256
    #: CPU threads (and Ray CPUs) of the training.
    num_cpus: int = 1
    #: Scripted plays on procedural maps of every difficulty (``robosaber.generator.scripted_data``,
    #: up to real Expert+ densities) streamed into training beside the lake's recordings; their
    #: description (spec, seed, count, id) enters the model id and ``generator.json``.
    scripted_plays: int = 0
    scripted_seed: int = 0
    scripted_duration_s: float = 40.0
    #: The final model's map dependence must reach this for its weights to be written
    #: (``generator.pt``); below it the run warns, keeps any earlier weights and records why (the
    #: stage's quarantine table, and ``map_dependence`` / ``shipped`` rows in ``generator_metrics``).
    #: 0 ships whatever was trained.
    min_map_dependence: float = MIN_MAP_DEPENDENCE
    launcher: Literal["task", "ray_train"] = "task"


# ---------------------------------------------------------------------------- configuration
def generator_config(cfg: TrainGeneratorConfig):
    """The resolved :class:`~robosaber.generator.GeneratorConfig` of a stage config."""
    from robosaber.generator import GeneratorConfig, tiny

    base = tiny() if cfg.preset == "tiny" else GeneratorConfig()
    fields = {f.name: f.type for f in dataclasses.fields(GeneratorConfig)}
    changes: dict[str, Any] = {}
    for k, v in cfg.overrides.items():
        if k not in fields:
            raise ValueError(f"train_generator.overrides: {k!r} is not a generator config field")
        if k == "seed" or k in CADENCE_FIELDS:
            raise ValueError(f"train_generator.overrides: set {k!r} through the stage option of that name")
        current = getattr(base, k)
        if isinstance(current, bool) or not isinstance(current, (int, float)):
            changes[k] = v
        elif isinstance(current, int) and not float(v).is_integer():
            raise ValueError(f"train_generator.overrides: {k!r} takes an integer, got {v!r}")
        else:
            changes[k] = type(current)(v)
    val_every = cfg.val_every if cfg.val_every else max(cfg.max_steps, 1)
    if cfg.val_every == 0:
        val_every = 1 << 62  # train() validates on step % val_every == 0; with no val_fn it never runs
    return base.replace(
        **changes,
        seed=cfg.seed,
        log_every=max(cfg.log_every, 1),
        val_every=val_every,
        checkpoint_every=max(cfg.checkpoint_every, 1),
    )


def model_id(gen_cfg, input_versions: dict[str, str | None], holdout_maps: int) -> str:
    """Hash of what determines the trained numbers: config (minus cadence) and the training data."""
    return training.model_id("generator", gen_cfg.to_dict(), CADENCE_FIELDS, data=input_versions, holdout_maps=holdout_maps)


def checkpoint_root(lake) -> Path:
    """Where this stage's runs keep their checkpoints (:func:`pipeline.training.checkpoint_dir`)."""
    return training.checkpoint_dir(lake, "generator")


# ---------------------------------------------------------------------------- data selection
def _rank(seed: int, map_hash: str) -> str:
    return hashlib.sha1(f"{seed}:{map_hash}".encode()).hexdigest()


def select_data(lake, holdout_maps: int, seed: int) -> tuple[list[tuple], list[tuple], list[str]]:
    """Training recordings, held-out difficulties and the held-out map hashes.

    Training items are ``(recording_id, bucket, map_source, mode, difficulty)`` sorted by bucket
    then id (the stream order, which resume relies on). Held-out items are ``(map_source,
    characteristic, difficulty)``, hardest first per map.
    """
    from schemas.replays import motion_bucket

    links = [r for r in lake.read("replay_links").to_pylist() if r["usable"]]
    maps = {r["map_hash"]: r["source"] for r in lake.read("maps", columns=["map_hash", "source"]).to_pylist()}
    played = {r["map_hash"] for r in links}
    order = sorted(maps, key=lambda h: (h in played, _rank(seed, h)))
    held = set(order[: max(holdout_maps, 0)])
    train_items = sorted(
        (
            (r["recording_id"], motion_bucket(r["recording_id"]), maps[r["map_hash"]], r["mode"] or "Standard", r["difficulty"])
            for r in links
            if r["map_hash"] in maps and r["map_hash"] not in held
        ),
        key=lambda x: (x[1], x[0]),
    )
    diffs = lake.read("difficulties", columns=["map_hash", "characteristic", "difficulty", "rank", "is_standard"]).to_pylist()
    val_items = []
    for h in [h for h in order if h in held]:
        ds = sorted((d for d in diffs if d["map_hash"] == h and d["is_standard"]), key=lambda d: -d["rank"])
        val_items.extend((maps[h], d["characteristic"], d["difficulty"]) for d in ds)
    return train_items, val_items, sorted(held)


# ---------------------------------------------------------------------------- streaming pairs
class _LRU(OrderedDict):
    def __init__(self, cap: int = 32) -> None:
        super().__init__()
        self.cap = cap

    def lookup(self, key):
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def put(self, key, value) -> None:
        self[key] = value
        self.move_to_end(key)
        while len(self) > self.cap:
            self.popitem(last=False)


class LakeRecordingPairs:
    """Re-iterable ``(Motion3p, Difficulty)`` pairs of training items, streamed from the lake.

    Motion is read one ``replay_motion`` bucket at a time; decoded pose arrays are cached up to
    ``cache_mb`` MiB; parsed maps are cached (32 most recent). Picklable (opens the lake lazily), so it
    can travel to a Ray worker. Recordings at a frame rate other than ``fps`` are skipped (counted in
    ``skipped``).
    """

    def __init__(self, lake_root: str, items: list[tuple], fps: float = 60.0, cache_mb: int = 256) -> None:
        self.lake_root = lake_root
        self.items = list(items)
        self.fps = fps
        self.cache_bytes = cache_mb * 1024 * 1024
        self._lake = None
        self._poses: dict[str, tuple] = {}
        self._cached_bytes = 0
        self._maps: _LRU = _LRU(32)
        self.skipped: dict[str, str] = {}

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        d["_lake"], d["_poses"], d["_cached_bytes"], d["_maps"] = None, {}, 0, _LRU(32)
        return d

    def _open(self):
        if self._lake is None:
            from pipeline.lake import Lake

            self._lake = Lake(self.lake_root)
        return self._lake

    def _difficulty(self, source: str, mode: str, difficulty: str):
        from robosaber.formats.maps import read_map

        bm = self._maps.lookup(source)
        if bm is None:
            bm = read_map(Path(self._open().raw_dir) / source)
            self._maps.put(source, bm)
        return bm.difficulty(difficulty, mode)

    def _read_bucket(self, bucket: str, ids: list[str]) -> dict[str, tuple]:
        import numpy as np
        import pyarrow.compute as pc

        t = self._open().read("replay_motion", columns=["recording_id", "frame", "t", "pose"], partitions={"bucket": [bucket]})
        t = t.filter(pc.is_in(t.column("recording_id"), value_set=pa.array(ids, pa.string())))
        out = {}
        for rid in ids:
            r = t.filter(pc.equal(t.column("recording_id"), rid)).sort_by("frame")
            if r.num_rows < 2:
                self.skipped[rid] = "fewer than 2 motion frames in replay_motion"
                continue
            times = r.column("t").to_numpy()
            fps = 1.0 / float(np.median(np.diff(times)))
            if abs(fps - self.fps) > 0.01:
                self.skipped[rid] = f"motion at {fps:.3f} fps, generator trains at {self.fps}"
                continue
            pose = r.column("pose").combine_chunks().flatten().to_numpy().reshape(-1, 27)
            out[rid] = (pose, float(times[0]))
        return out

    def __iter__(self) -> Iterator[tuple]:
        from robosaber.motion.types import Motion3p

        i = 0
        while i < len(self.items):
            bucket = self.items[i][1]
            j = i
            while j < len(self.items) and self.items[j][1] == bucket:
                j += 1
            group = self.items[i:j]
            i = j
            missing = [it[0] for it in group if it[0] not in self._poses and it[0] not in self.skipped]
            fresh = self._read_bucket(bucket, missing) if missing else {}
            for rid, mode_src_diff in ((it[0], it) for it in group):
                got = self._poses.get(rid) or fresh.get(rid)
                if got is None:
                    continue
                if rid in fresh and self._cached_bytes + got[0].nbytes <= self.cache_bytes:
                    self._poses[rid] = got
                    self._cached_bytes += got[0].nbytes
                pose, t0 = got
                _, _, source, mode, diff = mode_src_diff
                yield Motion3p.from_pose27(pose, t0=t0, fps=self.fps), self._difficulty(source, mode, diff)


# ---------------------------------------------------------------------------- the training job
#: The tables a training run reads (the stage's inputs; their versions enter the model id).
INPUT_TABLES = ("replay_links", "replay_motion", "maps")


def make_job(lake, cfg: TrainGeneratorConfig) -> dict:
    """The plain-value job :func:`train_job` runs for ``cfg`` on ``lake``: the data selection
    (:func:`select_data`), the resolved generator config, the model id and its checkpoint folder
    (``checkpoint_root(lake) / model_id``; a caller may point ``checkpoint_dir`` elsewhere)."""
    from robosaber.run_support import git_commit

    gen_cfg = generator_config(cfg)
    train_items, val_items, held = select_data(lake, cfg.holdout_maps, cfg.seed)
    versions = {t: lake.table_version(t) for t in INPUT_TABLES}
    scripted = scripted_description(cfg)
    mid = model_id(gen_cfg, {**versions, **({"scripted": scripted["id"]} if scripted else {})}, cfg.holdout_maps)
    return {
        "lake_root": lake.uri,
        "raw_dir": lake.raw_dir,
        "train_items": train_items,
        "val_items": val_items,
        "holdout_map_hashes": held,
        "generator": gen_cfg.to_dict(),
        "model_id": mid,
        "data_versions": versions,
        "checkpoint_dir": str(checkpoint_root(lake) / mid),
        "max_steps": cfg.max_steps,
        "device": cfg.device,
        "resume": cfg.resume,
        "cache_mb": cfg.cache_mb,
        "num_cpus": cfg.num_cpus,
        "val_every": cfg.val_every,
        "val_difficulties": cfg.val_difficulties,
        "val_candidates": cfg.val_candidates,
        "min_map_dependence": cfg.min_map_dependence,
        "scripted": scripted,
        "git_commit": git_commit(),
    }


def scripted_description(cfg: TrainGeneratorConfig) -> dict | None:
    """What ``scripted_plays`` adds to the training data (``None`` when nothing): the stream's spec,
    its id and the count."""
    if cfg.scripted_plays <= 0:
        return None
    from robosaber.generator.scripted_data import ScriptedDataSpec, describe

    spec = ScriptedDataSpec(seed=cfg.scripted_seed, duration_s=cfg.scripted_duration_s)
    d = {**describe(spec), "count": cfg.scripted_plays}
    d["id"] = f"{d['id']}x{cfg.scripted_plays}"
    return d


def scripted_spec(scripted: dict):
    """The :class:`~robosaber.generator.scripted_data.ScriptedDataSpec` of a :func:`scripted_description`."""
    from robosaber.generator.scripted_data import ScriptedDataSpec

    return ScriptedDataSpec(seed=scripted["seed"], duration_s=scripted["duration_s"])


class TrainingPairs:
    """The lake's recordings interleaved with the scripted plays (picklable, re-iterable)."""

    def __init__(self, lake_pairs: "LakeRecordingPairs", scripted: dict | None) -> None:
        from robosaber.generator.scripted_data import ScriptedPairs

        self.lake_pairs = lake_pairs
        self.scripted = ScriptedPairs(scripted_spec(scripted), scripted["count"]) if scripted else None

    @property
    def skipped(self) -> dict[str, str]:
        return self.lake_pairs.skipped

    def __iter__(self):
        from robosaber.generator.scripted_data import interleave

        if self.scripted is None:
            return iter(self.lake_pairs)
        return interleave(self.lake_pairs, len(self.lake_pairs.items), self.scripted, len(self.scripted))


def export_weights(checkpoint: Path, dest: Path, meta: dict) -> Path:
    """Write the weights and config of a training checkpoint (no optimiser state) to ``dest``, and
    ``meta`` plus the file's content hash (``version``) to ``generator.json`` beside it."""
    import torch

    from robosaber.weights import load_weights

    state = load_weights(checkpoint, map_location="cpu")
    slim = {k: state[k] for k in ("model", "config", "step", "metrics")}
    tmp = dest.with_suffix(".tmp")
    torch.save(slim, tmp)
    os.replace(tmp, dest)
    digest = hashlib.sha256(dest.read_bytes()).hexdigest()[:12]
    meta = {**meta, "version": f"{meta.get('model_id', 'generator')}-s{slim['step']}-{digest}", "step": int(slim["step"])}
    (dest.parent / META_NAME).write_text(json.dumps(meta, indent=1, sort_keys=True, default=str) + "\n")
    return dest


def _val_fn(job: dict, gen_cfg):
    if not job["val_items"] or job["val_every"] == 0:
        return None
    from robosaber.formats.maps import read_map
    from robosaber.generator import make_val_fn
    from robosaber.generator.ts_scorer import TorchSaberScorer
    from robosaber.torchsaber import TorchSaberConfig

    raw = Path(job["raw_dir"])
    diffs = [read_map(raw / src).difficulty(d, c) for src, c, d in job["val_items"][: job["val_difficulties"]]]
    ts = dataclasses.replace(TorchSaberConfig.torchsaber(), fps=gen_cfg.fps, player_height=gen_cfg.player_height_m)
    return make_val_fn(
        diffs,
        scorer_factory=lambda: TorchSaberScorer.from_generator_config(gen_cfg),
        n_candidates=job["val_candidates"],
        ts_config=ts,
        device=job["device"],
    )


def final_map_dependence(job: dict, gen_cfg, checkpoint: Path) -> float:
    """Map dependence of a checkpoint on the held-out difficulties (else the first training maps)."""
    from robosaber.formats.maps import read_map
    from robosaber.generator import Generator
    from robosaber.generator.evaluate import map_dependence
    from robosaber.weights import load_weights

    raw = Path(job["raw_dir"])
    items = list(job["val_items"][: max(job["val_difficulties"], 1)])
    if not items:
        items = list(dict.fromkeys((src, mode, d) for _, _, src, mode, d in job["train_items"]))[:2]
    diffs = [read_map(raw / src).difficulty(d, c) for src, c, d in items]
    if not diffs and job.get("scripted"):
        from robosaber.generator.scripted_data import held_out_difficulties

        diffs = [d for _, d in held_out_difficulties(scripted_spec(job["scripted"]), duration_s=30.0)[:2]]
    model = Generator(gen_cfg)
    model.load_state_dict(load_weights(checkpoint, map_location="cpu")["model"])
    return map_dependence(model.eval(), diffs)


def train_job(job: dict, on_log=None) -> dict:
    """Train in this process (a Ray worker or the driver); see the module docstring.

    ``job`` holds plain values (lake root, items, configs) so it pickles to any worker. Returns the
    metric log, the final step, the step it resumed from, weights and checkpoint paths.
    """
    import torch

    from robosaber.generator import GeneratorConfig, WindowStream, train
    from robosaber.run_support import torch_threads

    if job["device"] == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("train_generator.device is cuda but this worker has no CUDA device")
    gen_cfg = GeneratorConfig.from_dict(job["generator"], source="train_generator")
    ckdir = Path(job["checkpoint_dir"])
    ckdir.mkdir(parents=True, exist_ok=True)
    if not job["resume"]:
        for old in ckdir.glob("step_*.pt"):
            old.unlink()
    resumed = 0
    existing = sorted(ckdir.glob("step_*.pt"))
    if existing:
        resumed = int(existing[-1].stem.split("_")[1])
    pairs = TrainingPairs(LakeRecordingPairs(job["lake_root"], job["train_items"], fps=gen_cfg.fps, cache_mb=job["cache_mb"]),
                          job.get("scripted"))
    t0 = time.perf_counter()
    with torch_threads(job["num_cpus"]):
        result = train(
            gen_cfg,
            WindowStream(pairs, gen_cfg, seed=gen_cfg.seed),
            val_fn=_val_fn(job, gen_cfg),
            checkpoint_dir=ckdir,
            resume=True,
            max_steps=job["max_steps"],
            device=job["device"],
            on_log=on_log,
        )
    if result.checkpoint is None:
        raise RuntimeError(f"training ended without a checkpoint in {ckdir}")
    dep = final_map_dependence(job, gen_cfg, result.checkpoint)
    floor = float(job.get("min_map_dependence", MIN_MAP_DEPENDENCE))
    out = {
        "step": result.step,
        "resumed_from": resumed,
        "metrics": result.metrics + [{"step": result.step, "map_dependence": dep, "shipped": float(dep >= floor)}],
        "checkpoint": str(result.checkpoint),
        "skipped": pairs.skipped,
        "train_wall_s": time.perf_counter() - t0,
        "map_dependence": dep,
    }
    if dep < floor:
        out["weights"] = None
        out["refused"] = (f"map dependence {dep:.3g} < {floor:g}: the game encoder ignores the map (collapsed or "
                          f"undertrained); generator.pt not written, earlier weights kept")
        (ckdir / REFUSED_NAME).write_text(json.dumps({"step": result.step, "reason": out["refused"]}) + "\n")
        (ckdir / RESULT_NAME).write_text(json.dumps(out, default=str))
        return out
    (ckdir / REFUSED_NAME).unlink(missing_ok=True)
    weights = export_weights(
        result.checkpoint,
        ckdir / WEIGHTS_NAME,
        {
            "model_id": job["model_id"],
            "generator_config": gen_cfg.to_dict(),
            "data_versions": job["data_versions"],
            "train_recordings": len(job["train_items"]),
            "scripted_data": job.get("scripted"),
            "holdout_map_hashes": job["holdout_map_hashes"],
            "git_commit": job.get("git_commit"),
            "device": job["device"],
            "map_dependence": dep,
        },
    )
    out["weights"] = str(weights)
    (ckdir / RESULT_NAME).write_text(json.dumps(out, default=str))
    return out


def _train_task(job: dict) -> tuple[str, dict]:
    import ray

    return ray.get_runtime_context().get_node_id(), train_job(job)


def _ray_train_loop(job: dict) -> None:
    import ray.train

    train_job(job, on_log=lambda row: ray.train.report({k: float(v) for k, v in row.items()}))


def _launch(ctx: StageContext, job: dict) -> dict:
    cfg: TrainGeneratorConfig = ctx.config
    if not ctx.runtime.uses_ray:
        return train_job(job)
    import ray

    if cfg.device == "cuda" and ray.cluster_resources().get("GPU", 0) < 1:
        raise RuntimeError("train_generator.device is cuda but the Ray cluster has no GPU")
    if cfg.launcher == "task":
        task = ray.remote(num_cpus=cfg.num_cpus, num_gpus=1 if cfg.device == "cuda" else 0)(_train_task)
        node, out = ray.get(task.remote(job))
        ctx.runtime.nodes_used.add(node)
        return out
    from ray.train import RunConfig, ScalingConfig
    from ray.train.torch import TorchTrainer

    trainer = TorchTrainer(
        _ray_train_loop,
        train_loop_config=job,
        scaling_config=ScalingConfig(
            num_workers=1, use_gpu=cfg.device == "cuda", resources_per_worker={"CPU": cfg.num_cpus}
        ),
        run_config=RunConfig(storage_path=str(Path(job["checkpoint_dir"]) / "ray_train"), name=ctx.run_id),
    )
    res = trainer.fit()
    if getattr(res, "error", None):
        raise RuntimeError(f"Ray Train run failed: {res.error}")
    return json.loads((Path(job["checkpoint_dir"]) / RESULT_NAME).read_text())


# ---------------------------------------------------------------------------- the stage
class TrainGenerator(Stage):
    name = "train_generator"
    inputs = INPUT_TABLES
    outputs = ("generator_metrics",)
    Config = TrainGeneratorConfig
    summary = "train the kinematic 3p generator on usable replays (checkpoints, resume, held-out TorchSaber score)"

    def run(self, ctx: StageContext) -> None:
        cfg: TrainGeneratorConfig = ctx.config
        old = ctx.lake.read("generator_metrics").to_pylist()
        if not cfg.enabled:
            ctx.write("generator_metrics", pa.Table.from_pylist(old, schema=GENERATOR_METRICS.schema), mode="overwrite")
            ctx.message = "disabled (train_generator.enabled=false)"
            return
        job = make_job(ctx.lake, cfg)
        mid = job["model_id"]
        ctx.rows_in = len(job["train_items"])
        if not job["train_items"] and not job.get("scripted"):
            ctx.write("generator_metrics", pa.Table.from_pylist(old, schema=GENERATOR_METRICS.schema), mode="overwrite")
            ctx.message = "no usable replays outside the held-out maps: nothing trained"
            return
        res = _launch(ctx, job)
        for rid, why in sorted(res["skipped"].items()):
            ctx.quarantine(f"replay_motion:{rid}", f"not used for generator training: {why}")
        earlier = training.earlier_runs(old, mid)
        rows = [r for r in old if r["model_id"] != mid] + training.metric_rows(mid, res["metrics"], ctx.run_id, earlier)
        ctx.write("generator_metrics", pa.Table.from_pylist(rows, schema=GENERATOR_METRICS.schema), mode="overwrite")
        last = {k: v for m in res["metrics"] for k, v in m.items()}
        parts = [f"model {mid} step {res['step']}"]
        if job.get("scripted"):
            parts.append(f"{len(job['train_items'])} lake recordings + {job['scripted']['count']} scripted plays "
                         f"(data {job['scripted']['id']})")
        if res["resumed_from"]:
            parts.append(f"resumed from step {res['resumed_from']}")
        if "loss" in last:
            parts.append(f"loss {last['loss']:.4f}")
        if "val_ts" in last:
            parts.append(f"held-out ts {last['val_ts']:.4f}")
        dep = res.get("map_dependence", last.get("val_map_dependence"))
        if dep is not None:
            parts.append(f"map dependence {dep:.3g}")
        if res.get("refused"):
            ctx.quarantine(f"generator:{mid}", res["refused"])
            parts.append(f"WARNING: not shipped: {res['refused']} (train longer, or with another seed or preset)")
        else:
            parts.append(f"weights {res['weights']}")
        ctx.message = "; ".join(parts)
