"""``robosaber demo``: write the embedded demo corpus into the lake's inbox (then the CLI runs the graph).

The corpus (``robosaber.synthetic.corpus``) is written exactly as real inputs arrive: map folders and
zips under ``raw/maps/``, a BOXRR-23 shard (``users/<c>/<user>.tar`` of XROR files plus
``metadata/replays.bson.gz``) under ``raw/boxrr/demo/``, and the truth (synthetic users' skills)
under ``raw/truth/``. Writing is idempotent: the same config writes nothing new the second time.
Plays run in parallel processes (one per core), each showing in the progress bar.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import tempfile
import typing
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from pydantic import create_model
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pipeline.config import StrictModel
from robosaber.synthetic.corpus import CorpusSpec

TRUTH_MARKER = "robosaber_synthetic_truth"


def _demo_config_model() -> type[StrictModel]:
    """``DemoConfig``: every field of ``CorpusSpec`` (same names and defaults) plus ``workers``."""
    hints = typing.get_type_hints(CorpusSpec)
    fields = {f.name: (hints[f.name], f.default) for f in dataclasses.fields(CorpusSpec)}
    return create_model(
        "DemoConfig",
        __base__=StrictModel,
        __doc__="Size of the demo corpus; ``robosaber demo --set demo.n_users=40`` scales it.",
        workers=(int | None, None),
        **fields,
    )


DemoConfig = _demo_config_model()


def _spec(cfg) -> CorpusSpec:
    return CorpusSpec(**cfg.model_dump(exclude={"workers"}))


def _play(args: tuple[str, str, object, str, int]) -> tuple[str, str, bytes, dict]:
    map_dir, difficulty, user, rec_id, seed = args
    from robosaber.synthetic.corpus import judged_play

    data, doc = judged_play(Path(map_dir), difficulty, user, rec_id, seed)
    return user.user_id, rec_id, data, doc


def _run_plays(jobs: list, workers: int):
    """Yield play results, in-process for one worker, else from a pool of spawned processes.

    Spawned, not forked: a fork of a process that already runs threads (Ray, torch) can deadlock.
    """
    if workers <= 1:
        for job in jobs:
            yield _play(job)
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        for fut in as_completed([pool.submit(_play, j) for j in jobs]):
            yield fut.result()


def write_demo_corpus(raw_dir: str, cfg: DemoConfig, console: Console | None = None) -> str:
    """Write the corpus into ``raw_dir``; returns a one-line summary."""
    from robosaber.formats.boxrr import write_metadata, write_user_tar
    from robosaber.formats.mapgen import write_map_folder, write_map_zip
    from robosaber.synthetic.corpus import build_maps, sample_users

    raw = Path(raw_dir)
    key = hashlib.sha1(json.dumps(cfg.model_dump(exclude={"workers"}), sort_keys=True).encode()).hexdigest()[:12]
    marker = raw / "truth" / f"demo-{key}.done"
    if marker.exists():
        return f"already in the inbox ({marker.name}); nothing new to write"
    spec = _spec(cfg)
    maps = build_maps(spec)
    users = sample_users(spec, maps)
    map_paths = []
    (raw / "maps").mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for m in maps:
            folder = write_map_folder(m.files, Path(tmp) / m.name)
            map_paths.append(folder)
            if m.as_zip:
                write_map_zip(m.files, raw / "maps" / f"{m.name}.zip")
            else:
                write_map_folder(m.files, raw / "maps" / m.name)
        jobs = []
        for u_i, user in enumerate(users):
            for p_i, (mi, diff) in enumerate(user.plays):
                rec_id = hashlib.sha1(f"{user.user_id}-{mi}-{diff}-{p_i}".encode()).hexdigest()[:20]
                jobs.append((str(map_paths[mi]), diff, user, rec_id, spec.seed * 100000 + u_i * 100 + p_i))
        per_user: dict[str, dict[str, bytes]] = {u.user_id: {} for u in users}
        docs_by_id: dict[str, dict] = {}
        workers = cfg.workers or max(1, min(len(jobs), os.cpu_count() or 1))
        progress = Progress(
            TextColumn("  {task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            console=console, transient=True, disable=console is None,
        )
        with progress:
            task = progress.add_task("synthetic users playing", total=len(jobs))
            for uid, rid, data, doc in _run_plays(jobs, workers):
                per_user[uid][rid] = data
                docs_by_id[rid] = doc
                progress.advance(task)
    shard = raw / "boxrr" / "demo"
    docs = []
    for uid, recs in per_user.items():
        if not recs:
            continue
        write_user_tar(shard, uid, recs)
        docs.extend(docs_by_id[rid] for rid in sorted(recs))
    write_metadata(shard, docs)
    truth = raw / "truth"
    truth.mkdir(parents=True, exist_ok=True)
    with open(truth / "synthetic_users.jsonl", "w") as f:
        f.write(json.dumps({TRUTH_MARKER: 1, "seed": spec.seed, "note": "demo corpus truth: never read by predicting stages"}) + "\n")
        for u in users:
            f.write(json.dumps(u.truth_row()) + "\n")
    marker.write_text(json.dumps(cfg.model_dump(), sort_keys=True))
    return f"{len(maps)} maps, {len(users)} users, {len(jobs)} recordings written to {raw}"
