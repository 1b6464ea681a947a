"""``robosaber play``: play a whole map with the kinematic generator and score the motion.

The generator (``robosaber.generator.infer.play``) picks, every chunk, the best of ``--candidates``
sampled chunks by TorchSaber's reward (or the argmax code with ``--argmax``). The executed motion is
then scored twice over the whole map: ``ts_score`` (TorchSaber ``r_TS``, ``torchsaber`` rules) and
the game rules (``simulated_score``, good/bad/miss/bombs/walls). ``--out`` writes it as an XROR
replay judged by the game rules, so its note events and stored score are in the file.

The default model is the one shipped in ``models/generator/`` (see its MODEL_CARD.md); ``--model``
takes a folder (``generator.pt`` there, else its latest ``step_*.pt`` checkpoint) or a ``.pt`` file,
e.g. the weights a ``train_generator`` run names in its message.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Optional

import typer

from pipeline.cli import app, console, out
from pipeline.richtext import esc

#: Candidate selection of ``robosaber play`` (issue 18: measured in models/generator/MODEL_CARD.md).
DEFAULT_SCORER = "player"
DEFAULT_RESCUE = 3
DEFAULT_HAND_ROUNDS = 2
DEFAULT_AIM_ROUNDS = 2
#: The model shipped with the repository.
SHIPPED_MODEL = Path(__file__).resolve().parents[1] / "models" / "generator"
WEIGHTS_NAME = "generator.pt"
META_NAME = "generator.json"


def load_model(path: str | Path, device: str = "cpu"):
    """``(Generator, version)`` from a weights file or folder; ``version`` from ``generator.json``
    beside the weights when present, else ``<file stem>-<content hash>``.

    Raises :class:`robosaber.errors.InputError` when there is no loadable checkpoint.
    """
    from robosaber.generator import load_generator

    p = Path(path)
    if p.is_dir() and (p / WEIGHTS_NAME).is_file():
        p = p / WEIGHTS_NAME
    model = load_generator(p, device=device)
    if p.is_dir():
        p = sorted(p.glob("step_*.pt"))[-1]
    meta = p.parent / META_NAME
    version = None
    if p.name == WEIGHTS_NAME and meta.is_file():
        try:
            version = json.loads(meta.read_text()).get("version")
        except json.JSONDecodeError:
            version = None
    if not version:
        version = f"{p.stem}-{hashlib.sha256(p.read_bytes()).hexdigest()[:12]}"
    return model, version


def pick_difficulty(bm, name: Optional[str], characteristic: str = "Standard"):
    """The named difficulty, or the hardest one of ``characteristic`` (KeyError when absent)."""
    if name is not None:
        return bm.difficulty(name, characteristic)
    ds = [d for d in bm.difficulties if d.characteristic.lower() == characteristic.lower()]
    if not ds:
        raise KeyError(f"map {bm.source} has no {characteristic} difficulty")
    return max(ds, key=lambda d: d.rank)


def score_play(motion, difficulty, player_height_m: float) -> tuple[dict, dict]:
    """Whole-motion scores: (summary dict, the game-rule ``SimResult`` as numpy for judging)."""
    import numpy as np

    from robosaber.torchsaber import TorchSaberConfig, score_motion

    ts = score_motion(motion, difficulty, dataclasses.replace(TorchSaberConfig.torchsaber(), player_height=player_height_m))
    game = score_motion(motion, difficulty, dataclasses.replace(TorchSaberConfig.game(), player_height=player_height_m))
    g = game.to_numpy()

    def first(x) -> float:
        return float(np.asarray(x).reshape(-1)[0])

    summary = {
        "ts_score": first(ts.r_ts),
        "simulated_score": int(first(g["score"])),
        "max_score": None if g.get("max_score") is None else int(g["max_score"]),
        "good": int(first(g["n_good"])),
        "bad": int(first(g["n_bad"])),
        "miss": int(first(g["n_miss"])),
        "bombs_hit": int(np.asarray(g["bomb_hit"])[0].sum()),
        "walls_hit": int(np.asarray(g["wall_head_inside"])[0].sum()),
        "n_notes": int(len(difficulty.notes)),
        "failed": bool(first(g["failed"])) if g.get("failed") is not None else None,
    }
    from robosaber.generator.evaluate import mistake_report

    summary["mistakes"] = mistake_report(difficulty, g)
    return summary, g


def play_map(
    model,
    difficulty,
    *,
    lookahead_s: float = 2.0,
    n_candidates: int = 64,
    seed: int = 0,
    argmax: bool = False,
    device: str = "cpu",
    scorer: str = DEFAULT_SCORER,
    selection=None,
    start_s: float = 0.0,
    end_s: float | None = None,
    scorer_options: dict | None = None,
):
    """Play one difficulty and score it: ``(summary dict, PlayResult, game-rule result)``.

    ``scorer``: ``torchsaber`` (candidates ranked by TorchSaber's eq. 8 reward, the paper's loop),
    ``player`` (:class:`~robosaber.generator.ts_scorer.PlayerScorer`: TorchSaber's reward plus the
    game's hit rules, penalising due notes left uncut, bad cuts, bombs and walls) or ``proximity`` (the
    library's geometric stand-in); ``selection`` (:class:`robosaber.generator.infer.Selection`):
    two-chunk planning and rescue draws (default: the paper's best-of-N). A single candidate is never scored by TorchSaber (see the comment
    below); the whole-motion scores always are. ``start_s``/``end_s`` play a part of the map only
    (the scores then count only the notes in it).
    """
    from robosaber.generator import play
    from robosaber.generator.ts_scorer import PlayerScorer, TorchSaberScorer

    # With a single candidate (argmax, or --candidates 1) nothing is selected, so the scorer cannot
    # change the motion; the proximity scorer then stands in (cheaper, and TorchSaber's simulate
    # currently fails on one candidate against a chunk without notes).
    single = argmax or n_candidates == 1
    sc = None
    if scorer == "torchsaber" and not single:
        sc = TorchSaberScorer.from_generator_config(model.cfg)
    elif scorer == "player" and not single:
        sc = PlayerScorer.from_generator_config(model.cfg, **(scorer_options or {}))
    if start_s or end_s is not None:
        from robosaber.generator.evaluate import slice_difficulty

        difficulty = slice_difficulty(difficulty, start_s, end_s)
    t0 = time.perf_counter()
    res = play(model, difficulty, lookahead_s=lookahead_s, n_candidates=n_candidates, seed=seed, argmax=argmax, scorer=sc,
               device=device, selection=selection, start_s=max(start_s - 1.0, 0.0))
    wall = time.perf_counter() - t0
    summary, game = score_play(res.motion, difficulty, model.cfg.player_height_m)
    summary["rescue_draws"] = int(res.rescue_draws.sum())
    summary.update(
        wall_time_s=wall,
        motion_s=(len(res.motion) - 1) / res.motion.fps,
        candidates=res.n_candidates,
        argmax=argmax,
        seed=seed,
        lookahead_s=lookahead_s,
        device=str(device),
    )
    return summary, res, game


def _resolve_map(spec: str):
    """A map folder/zip path, or a map hash in the lake."""
    from pipeline.commands import resolve_map

    p = Path(spec)
    if p.exists():
        return resolve_map(p, "")
    if len(spec) == 40 and all(c in "0123456789abcdefABCDEF" for c in spec):
        return resolve_map(None, spec.upper())
    console.print(f"[red]error:[/red] {esc(spec)}: no such map folder or zip (nor a 40-hex map hash)")
    raise typer.Exit(2)


@app.command()
def play(
    map_spec: str = typer.Argument(..., metavar="MAP", help="map folder or zip, or a map hash in the lake"),
    difficulty: Optional[str] = typer.Option(None, "--difficulty", help="difficulty name (default: the hardest Standard)"),
    characteristic: str = typer.Option("Standard", "--characteristic", help="beatmap characteristic"),
    lookahead: float = typer.Option(2.0, "--lookahead", help="purview s: seconds of upcoming objects the player sees"),
    candidates: int = typer.Option(64, "--candidates", help="candidate chunks sampled per step"),
    seed: int = typer.Option(0, "--seed", help="sampling seed"),
    argmax: bool = typer.Option(False, "--argmax", help="execute the most likely code (no sampling, no selection)"),
    model_path: Optional[Path] = typer.Option(None, "--model", help="weights file or folder (default: models/generator/)"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    out_path: Optional[Path] = typer.Option(None, "--out", help="write the play as a judged XROR replay"),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
    scorer: str = typer.Option(DEFAULT_SCORER, "--scorer", help="candidate scorer: player | torchsaber | proximity"),
    rescue: int = typer.Option(DEFAULT_RESCUE, "--rescue", help="rescue rounds: redraw while the best candidate makes a mistake"),
    plan_top: int = typer.Option(0, "--plan-top", help="two-chunk planning over this many best candidates (0: off)"),
    crossover: int = typer.Option(0, "--crossover", help="recombine the hands of this many best candidates while the pick makes a mistake (0: off)"),
    hand_rounds: int = typer.Option(DEFAULT_HAND_ROUNDS, "--hand-rounds", help="per-hand search over every drawn candidate while the pick makes a mistake (rounds; 0: off)"),
    warp_frames: int = typer.Option(0, "--warp-frames", help="replay each hand of the pick up to this many frames faster or slower while it makes a mistake (0: off)"),
    aim_rounds: int = typer.Option(DEFAULT_AIM_ROUNDS, "--aim-rounds", help="reach for notes the pick leaves uncut, one note per round, within a player's hand speed (0: off)"),
) -> None:
    """Play a whole map with the kinematic generator; print TorchSaber and game-rule scores."""
    from rich.table import Table

    from robosaber.errors import InputError

    if device not in ("cpu", "cuda"):
        console.print(f"[red]error:[/red] --device must be cpu or cuda, not {esc(repr(device))}")
        raise typer.Exit(2)
    if scorer not in ("player", "torchsaber", "proximity"):
        console.print(f"[red]error:[/red] --scorer must be player, torchsaber or proximity, not {esc(repr(scorer))}")
        raise typer.Exit(2)
    if min(rescue, plan_top, hand_rounds, warp_frames, aim_rounds) < 0 or crossover < 0 or crossover == 1:
        console.print("[red]error:[/red] --rescue, --plan-top, --hand-rounds, --warp-frames and --aim-rounds must be >= 0, --crossover 0 (off) or >= 2")
        raise typer.Exit(2)
    if candidates < 1:
        console.print("[red]error:[/red] --candidates must be >= 1")
        raise typer.Exit(2)
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            console.print("[red]error:[/red] --device cuda but torch sees no CUDA device")
            raise typer.Exit(2)
    bm = _resolve_map(map_spec)
    try:
        diff = pick_difficulty(bm, difficulty, characteristic)
    except KeyError as exc:
        console.print(f"[red]error:[/red] {esc(exc.args[0])}")
        raise typer.Exit(2) from None
    try:
        model, version = load_model(model_path or SHIPPED_MODEL, device=device)
    except InputError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    from robosaber.generator.infer import Selection

    summary, res, game = play_map(
        model, diff, lookahead_s=lookahead, n_candidates=candidates, seed=seed, argmax=argmax, device=device, scorer=scorer,
        selection=Selection(rescue_rounds=rescue, plan_top=plan_top, crossover_top=crossover, hand_rounds=hand_rounds,
                            warp_frames=warp_frames, aim_rounds=aim_rounds),
    )
    summary = {
        "map": bm.song_name,
        "map_hash": bm.hash,
        "difficulty": diff.difficulty,
        "characteristic": diff.characteristic,
        "model_version": version,
        "scorer": scorer,
        "rescue_rounds": rescue,
        "plan_top": plan_top,
        "crossover_top": crossover,
        "hand_rounds": hand_rounds,
        "warp_frames": warp_frames,
        "aim_rounds": aim_rounds,
        **summary,
    }
    if out_path is not None:
        from robosaber.formats.xror import write_xror
        from robosaber.synthetic.judge import judged_recording

        rid = hashlib.sha1(json.dumps([version, bm.hash, diff.difficulty, seed, candidates, argmax, lookahead, scorer, rescue, plan_top, crossover, hand_rounds, warp_frames, aim_rounds]).encode()).hexdigest()[:20]
        rec = judged_recording(
            res.motion, diff, game,
            map_hash=bm.hash, song_name=bm.song_name, mapper=bm.mapper,
            recording_id=rid, user_id=f"robo-saber-generator-{version}", height=model.cfg.player_height_m,
        )  # fmt: skip
        out_path.write_bytes(write_xror(rec))
        summary["out"] = str(out_path)
        summary["stored_score"] = rec.stored_score
    if as_json:
        print(json.dumps(summary, default=str))
        return
    t = Table(title=esc(f"{bm.song_name} ({diff.difficulty}) played by the generator {version}"))
    t.add_column("quantity")
    t.add_column("value")
    for k, v in summary.items():
        if k == "mistakes":
            for row, r in v["rows"].items():
                t.add_row(f"misses {row} row", f"{r['miss']} of {r['notes']} (bad cuts {r['bad']})")
            t.add_row("first misses at (s)", esc(", ".join(f"{x:.2f}" for x in v["miss_times_s"][:12]) or "-"))
            t.add_row("energy ran out at (s)", "-" if v["fail_time_s"] is None else f"{v['fail_time_s']:.2f}")
            continue
        t.add_row(k, f"{v:.4f}" if isinstance(v, float) else esc(v))
    out.print(t)
