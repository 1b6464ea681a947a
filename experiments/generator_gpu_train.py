"""Time-boxed generator training on a bare GPU machine, from a corpus exported from the lake.

The GPU machine has torch, numpy, warp-lang and mujoco but no pyarrow, DuckDB or Ray, so the
``train_generator`` stage cannot read the lake there. Two steps instead:

1. Here (any machine with the project installed), export the stage's training pairs and held-out
   difficulties of a lake to one gzipped pickle (the same selection ``train_generator`` makes)::

       python -m experiments.generator_gpu_train export --lake ./lake --out .gpu/gen/corpus.pkl.gz

2. On the GPU machine (a CUDA torch plus warp-lang; the README's "GPU machines"), with the corpus copied there::

       python3 -m experiments.generator_gpu_train train --corpus .gpu/gen/corpus.pkl.gz \\
           --out runs/gen --preset paper --seconds 420 --eval-candidates 64

   Or, without a lake: ``export-scripted --count 150 --seeds 0,1,2,3 --workers 4 --out corpus.pkl.gz``
   writes scripted players' plays on procedural maps of every difficulty (``robosaber.generator.scripted_data``, up to
   real Expert+ densities) with held-out procedural difficulties. ``train --init-from W.pt``
   fine-tunes those weights (their config, ``--set`` fields on top) instead of starting fresh.

   ``merge --out C.pkl.gz A.pkl.gz B.pkl.gz`` concatenates corpora (their data descriptions kept under
   ``parts``); ``ship --run DIR --model-id ID --trained-by TEXT`` writes a run's ``generator.pt`` to
   ``models/generator/`` with its provenance (the corpus's data, the model it fine-tuned, the commit).

   Training resumes from the newest ``step_*.pt`` in ``--out`` (carry the fetched folder back as
   ``--out``'s source with ``--resume-from``); every ``--chunk-steps`` steps it checks the clock.
   At the end it writes ``generator.pt`` (weights and config, what ``robosaber play --model``
   reads), ``metrics.json`` and ``eval.json``: the held-out difficulties played with
   ``--eval-candidates`` candidates and with argmax selection, scored by TorchSaber (r_TS) and
   the game rules (score fraction), per difficulty, plus the wall time per play.
"""

from __future__ import annotations

import argparse
import gzip
import json
import pickle
import shutil
import time
from pathlib import Path

import numpy as np
import torch


def export(lake_root: str, out: str, holdout_maps: int, seed: int) -> None:
    from pipeline.lake import Lake
    from robosaber.formats.maps import read_map
    from stages.train_generator import INPUT_TABLES, LakeRecordingPairs, select_data

    lake = Lake(lake_root)
    train_items, val_items, held = select_data(lake, holdout_maps, seed)
    pairs = list(LakeRecordingPairs(lake.uri, train_items, fps=60.0))
    raw = Path(lake.raw_dir)
    val = [(f"{src}/{c}/{d}", read_map(raw / src).difficulty(d, c)) for src, c, d in val_items]
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(out, "wb", compresslevel=6) as f:
        pickle.dump({"pairs": pairs, "val": val, "held_out_maps": held, "lake": lake.uri,
                     "versions": {t: lake.table_version(t) for t in INPUT_TABLES}}, f)
    frames = sum(len(m) for m, _ in pairs)
    print(f"exported {len(pairs)} recordings ({frames / 3600:.1f} min at 60 fps) and {len(val)} held-out "
          f"difficulties to {out} ({Path(out).stat().st_size / 1e6:.1f} MB)")


def _scripted_part(args: tuple[int, int, float, float]) -> list:
    from robosaber.generator.scripted_data import ScriptedDataSpec, scripted_pairs

    seed, count, duration_s, styled_share = args
    return list(scripted_pairs(ScriptedDataSpec(seed=seed, duration_s=duration_s, styled_share=styled_share), 0, count))


def export_scripted(out: str, count: int, seeds: list[int], duration_s: float, workers: int = 1,
                    styled_share: float | None = None) -> None:
    """A corpus of ``count`` scripted plays per seed on procedural maps
    (``robosaber.generator.scripted_data``; one stream per seed, ``workers`` processes) and one
    held-out procedural difficulty per difficulty name (the first seed's held-out maps, which no
    stream yields), same layout as :func:`export`."""
    from concurrent.futures import ProcessPoolExecutor

    from robosaber.generator.scripted_data import ScriptedDataSpec, describe, held_out_difficulties

    share = ScriptedDataSpec().styled_share if styled_share is None else styled_share
    spec = ScriptedDataSpec(seed=seeds[0], duration_s=duration_s, styled_share=share)
    t0 = time.time()
    jobs = [(s, count, duration_s, share) for s in seeds]
    if workers > 1:
        with ProcessPoolExecutor(min(workers, len(jobs))) as pool:
            parts = list(pool.map(_scripted_part, jobs))
    else:
        parts = [_scripted_part(j) for j in jobs]
    pairs = [p for part in parts for p in part]
    val = held_out_difficulties(spec)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(out, "wb", compresslevel=6) as f:
        pickle.dump({"pairs": pairs, "val": val, "held_out_maps": [v[0] for v in val], "lake": None,
                     "scripted_data": {**describe(spec), "count": len(pairs), "seeds": list(seeds)}}, f)
    frames = sum(len(m) for m, _ in pairs)
    print(f"exported {len(pairs)} scripted plays ({frames / 3600:.1f} min at 60 fps, {time.time() - t0:.0f} s) and "
          f"{len(val)} held-out procedural difficulties to {out} ({Path(out).stat().st_size / 1e6:.1f} MB); "
          f"data {describe(spec)['id']}")


def _config(preset: str, overrides: list[str], seed: int, base=None):
    """The preset's config (or ``base``) with ``field=value`` overrides and the seed."""
    from robosaber.generator import GeneratorConfig, tiny

    cfg = base if base is not None else tiny() if preset == "tiny" else GeneratorConfig()
    changes = {}
    for o in overrides:
        k, v = o.split("=", 1)
        cur = getattr(cfg, k)
        changes[k] = (v.lower() in ("1", "true", "yes")) if isinstance(cur, bool) else type(cur)(v) if isinstance(cur, (int, float)) else v
    return cfg.replace(**changes, seed=seed)


def train_cmd(a) -> None:
    from robosaber.generator import GeneratorConfig, WindowStream, load_generator, train
    from robosaber.generator.infer import play
    from robosaber.generator.ts_scorer import TorchSaberScorer
    from robosaber.torchsaber.simulate import play_scores
    from robosaber.weights import load_weights

    t_start = time.time()
    with gzip.open(a.corpus, "rb") as f:
        corpus = pickle.load(f)
    cfg = _config(a.preset, a.set or [], a.seed)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.resume_from and not any(out.glob("step_*.pt")):
        for p in Path(a.resume_from).glob("*"):
            shutil.copy(p, out / p.name)
    stream = WindowStream(corpus["pairs"], cfg, seed=cfg.seed)
    init = None
    if a.init_from:
        init_state = load_weights(a.init_from, map_location="cpu")
        init = init_state["model"]
        cfg = _config(a.preset, a.set or [], a.seed, base=GeneratorConfig.from_dict(init_state["config"], source=a.init_from))
        stream = WindowStream(corpus["pairs"], cfg, seed=cfg.seed)
    done = max([int(p.stem.split("_")[1]) for p in out.glob("step_*.pt")], default=0)
    print(f"{len(corpus['pairs'])} recordings, {len(corpus['val'])} held-out difficulties; resuming at step {done}; "
          f"device {a.device}", flush=True)
    metrics: list = []
    res = None
    while time.time() - t_start < a.seconds and done < a.max_steps:
        target = min(done + a.chunk_steps, a.max_steps)
        res = train(cfg.replace(checkpoint_every=a.chunk_steps, log_every=max(a.chunk_steps // 5, 1)), stream,
                    checkpoint_dir=out, resume=True, max_steps=target, device=a.device, init_weights=init)
        done = res.step
        metrics = res.metrics
        last = {k: v for m in metrics for k, v in m.items()}
        print(f"step {done} loss {last.get('loss', float('nan')):.4f} recon {last.get('recon', float('nan')):.4f} "
              f"({time.time() - t_start:.0f} s)", flush=True)
    ckpts = sorted(out.glob("step_*.pt"))
    if not ckpts:
        raise SystemExit("no checkpoint: nothing trained")
    state = load_weights(ckpts[-1], map_location="cpu")
    torch.save({k: state[k] for k in ("model", "config", "step", "metrics")}, out / "generator.pt")
    for old in ckpts[:-1]:  # keep the fetch-back small: the newest checkpoint resumes
        old.unlink()
    (out / "metrics.json").write_text(json.dumps(state.get("metrics", metrics), default=float))
    model = load_generator(out / "generator.pt", device=a.device)
    train_s = time.time() - t_start
    rows = []
    for name, diff in corpus["val"][: a.eval_difficulties]:
        row = {"difficulty": name, "notes": int(len(diff.notes.time_s))}
        for label, kw in (("candidates", {"n_candidates": a.eval_candidates}), ("argmax", {"argmax": True, "n_candidates": 1})):
            t1 = time.time()
            r = play(model, diff, lookahead_s=a.lookahead, seed=0, scorer=TorchSaberScorer.from_generator_config(cfg),
                     device=a.device, **kw)
            row[f"{label}_wall_s"] = time.time() - t1
            row[f"{label}_ts"], row[f"{label}_score"] = play_scores(r.motion, diff, cfg.player_height_m)
        rows.append(row)
        print(json.dumps(row), flush=True)
    report = {"step": int(state["step"]), "train_s": train_s, "preset": a.preset, "overrides": a.set,
              "device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu", "eval": rows,
              "mean": {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k not in ("difficulty", "notes")} if rows else {}}
    (out / "eval.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report["mean"], indent=1))
    if a.eval_maps:
        seeds = [int(v) for v in a.eval_seeds.split(",")]
        report["maps"] = eval_maps(model, a.eval_maps.split(","), seeds, a.eval_candidates, a.eval_rescue,
                                   a.eval_hand_rounds, a.lookahead, a.device, a.eval_aim_rounds)
        (out / "eval.json").write_text(json.dumps(report, indent=1))


def eval_maps(model, maps: list[str], seeds: list[int], candidates: int, rescue: int, hand_rounds: int,
              lookahead_s: float, device: str, aim_rounds: int = 2) -> list[dict]:
    """Play the hardest Standard difficulty of each map folder as ``robosaber play`` does (the
    player scorer, ``rescue`` draws, ``hand_rounds`` of hand search and ``aim_rounds``) with every seed; one row per
    play: misses, bad cuts, whether and when the energy bar ran out (the game rules), the game score
    as a fraction of the maximum, r_TS and the wall time. (Not ``pipeline.commands_generator.play_map``:
    the pipeline's CLI module needs typer and rich, which a bare GPU machine lacks.)"""
    from dataclasses import replace

    from robosaber.formats.maps import read_map
    from robosaber.generator.infer import Selection, play
    from robosaber.generator.ts_scorer import PlayerScorer
    from robosaber.torchsaber import TorchSaberConfig, score_motion
    from robosaber.torchsaber import score as judged

    rows = []
    sel = Selection(rescue_rounds=rescue, hand_rounds=hand_rounds, aim_rounds=aim_rounds)
    for folder in maps:
        bm = read_map(folder)
        d = max((x for x in bm.difficulties if x.characteristic == "Standard"), key=lambda x: x.rank)
        for seed in seeds:
            t1 = time.time()
            r = play(model, d, lookahead_s=lookahead_s, n_candidates=candidates, seed=seed, device=device,
                     scorer=PlayerScorer.from_generator_config(model.cfg), selection=sel)
            wall = time.time() - t1
            h = model.cfg.player_height_m
            ts = score_motion(r.motion, d, replace(TorchSaberConfig.torchsaber(), player_height=h)).to_numpy()
            g = score_motion(r.motion, d, replace(TorchSaberConfig.game(), player_height=h)).to_numpy()
            outcome = np.asarray(g["outcome"])[0]
            fail_t = float(np.asarray(g["fail_time"]).ravel()[0])
            rows.append({"map": Path(folder).parent.name if Path(folder).name == "map" else Path(folder).name,
                         "difficulty": d.difficulty, "notes": int(len(d.notes)), "seed": seed, "wall_s": wall,
                         "ts": float(np.asarray(ts["r_ts"])[0]), "misses": int(judged.missed(outcome).sum()),
                         "bad_cuts": int((outcome == 2).sum()), "failed": bool(np.isfinite(fail_t)),
                         "failed_at_s": fail_t if np.isfinite(fail_t) else None,
                         "score_fraction": float(np.asarray(g["score"])[0]) / max(int(g["max_score"] or 0), 1)})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def merge(out: str, parts: list[str]) -> None:
    """Concatenate corpora: the pairs of all, the held-out difficulties of the first."""
    loaded = []
    for p in parts:
        with gzip.open(p, "rb") as f:
            loaded.append(pickle.load(f))
    merged = dict(loaded[0])
    merged["pairs"] = [pair for c in loaded for pair in c["pairs"]]
    merged["parts"] = [c.get("scripted_data") or {"lake": c.get("lake")} for c in loaded]
    merged["scripted_data"] = {"merged": merged["parts"], "count": len(merged["pairs"])}
    with gzip.open(out, "wb", compresslevel=1) as f:
        pickle.dump(merged, f)
    print(f"merged {len(parts)} corpora: {len(merged['pairs'])} recordings -> {out}")


def ship(run: str, dest: str, model_id: str, trained_by: str, corpus: str | None, device: str,
         intermediate_steps: int = 0) -> None:
    """Write ``run``'s ``generator.pt`` to ``dest`` with ``generator.json`` (what it fine-tuned, the
    training data of the corpus, the commit, the device); ``intermediate_steps``: steps of unshipped
    fine-tunes between the shipped model and ``run`` (they count in ``total_steps``)."""
    from benchmarks._common import git_commit
    from stages.train_generator import META_NAME, export_weights

    dest_dir = Path(dest)
    prev = json.loads((dest_dir / META_NAME).read_text()) if (dest_dir / META_NAME).is_file() else {}
    state = torch.load(Path(run) / "generator.pt", map_location="cpu", weights_only=False)
    data = None
    if corpus:
        with gzip.open(corpus, "rb") as f:
            c = pickle.load(f)
        data = {"scripted_data": c.get("scripted_data"), "recordings": len(c["pairs"])}
    meta = {
        "model_id": model_id,
        "fine_tune_of": prev.get("version"),
        "generator_config": str(state["config"]),
        "git_commit": git_commit(),
        "device": device,
        "trained_by": trained_by,
        "training_data": data,
        "total_steps": int(prev.get("total_steps", prev.get("step", 0))) + intermediate_steps + int(state["step"]),
    }
    w = export_weights(Path(run) / "generator.pt", dest_dir / "generator.pt", meta)
    print(f"shipped {json.loads((dest_dir / META_NAME).read_text())['version']} -> {w}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("export")
    e.add_argument("--lake", required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--holdout-maps", type=int, default=2)
    e.add_argument("--seed", type=int, default=0)
    x = sub.add_parser("export-scripted", help="a corpus of scripted plays on procedural maps")
    x.add_argument("--out", required=True)
    x.add_argument("--count", type=int, default=300, help="plays per seed")
    x.add_argument("--seed", type=int, default=0)
    x.add_argument("--seeds", default=None, help="comma-separated stream seeds (instead of --seed), e.g. 0,1,2,3")
    x.add_argument("--workers", type=int, default=1, help="processes generating the streams")
    x.add_argument("--styled-share", type=float, default=None,
                   help="share of items in a drawn map style (default: ScriptedDataSpec's; 0 = the demo style only)")
    x.add_argument("--duration", type=float, default=40.0)
    t = sub.add_parser("train")
    t.add_argument("--corpus", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--resume-from", default=None, help="folder with an earlier run's step_*.pt")
    t.add_argument("--preset", choices=("tiny", "paper"), default="paper")
    t.add_argument("--init-from", default=None, help="fine-tune: start from these weights (their config; --set lr/segments_per_batch apply)")
    t.add_argument("--set", action="append", help="generator config field=value (repeatable)")
    t.add_argument("--seconds", type=float, default=420.0)
    t.add_argument("--max-steps", type=int, default=1_000_000)
    t.add_argument("--chunk-steps", type=int, default=500)
    t.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--eval-difficulties", type=int, default=8)
    t.add_argument("--eval-candidates", type=int, default=64)
    t.add_argument("--lookahead", type=float, default=2.0)
    t.add_argument("--eval-maps", default=None, help="comma-separated map folders: their hardest Standard difficulty played after training")
    t.add_argument("--eval-seeds", default="0", help="comma-separated seeds for --eval-maps")
    t.add_argument("--eval-rescue", type=int, default=3, help="rescue draws for --eval-maps (robosaber play's default)")
    t.add_argument("--eval-hand-rounds", type=int, default=2, help="hand-search rounds for --eval-maps (robosaber play's default)")
    t.add_argument("--eval-aim-rounds", type=int, default=2, help="aim rounds for --eval-maps (robosaber play's default)")
    m = sub.add_parser("merge", help="concatenate corpora")
    m.add_argument("--out", required=True)
    m.add_argument("parts", nargs="+")
    sh = sub.add_parser("ship", help="write a run's weights to models/generator with provenance")
    sh.add_argument("--run", required=True, help="a train --out folder (its generator.pt)")
    sh.add_argument("--dest", default="models/generator")
    sh.add_argument("--model-id", required=True)
    sh.add_argument("--trained-by", required=True, help="the commands that trained it, for generator.json")
    sh.add_argument("--corpus", default=None, help="the corpus it was trained on (its data description is recorded)")
    sh.add_argument("--device", default="cpu")
    sh.add_argument("--intermediate-steps", type=int, default=0, help="steps of unshipped fine-tunes in between")
    a = ap.parse_args()
    if a.cmd == "merge":
        merge(a.out, a.parts)
    elif a.cmd == "ship":
        ship(a.run, a.dest, a.model_id, a.trained_by, a.corpus, a.device, a.intermediate_steps)
    elif a.cmd == "export":
        export(a.lake, a.out, a.holdout_maps, a.seed)
    elif a.cmd == "export-scripted":
        seeds = [int(v) for v in a.seeds.split(",")] if a.seeds else [a.seed]
        export_scripted(a.out, a.count, seeds, a.duration, a.workers, a.styled_share)
    else:
        train_cmd(a)


if __name__ == "__main__":
    main()
