"""``robosaber playtest MAP``: playtest a new map with the Robo-Saber population and write the report.

The population is the ``playtest`` stage's (same grid, same unit code, run in-process). When the lake
holds human and agent scores, a DeepFM is trained on all of them plus the new map's agent scores and
predicts the score of each skill group of the lake's players (deciles by default). The report
(:func:`robosaber.reports.render_playtest_report`) shows the agents' scores, the miss rate along the
song with the hardest sections, and those predictions.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any, Optional

import pyarrow as pa
import typer

from pipeline.cli import _config, _lake, app, console, out
from pipeline.richtext import esc


def pick_difficulty(bm, name: Optional[str], characteristic: str):
    """The named difficulty, or the highest-ranked one of ``characteristic`` that has notes."""
    if name is not None:
        return bm.difficulty(name, characteristic)
    cands = [d for d in bm.difficulties if d.characteristic.lower() == characteristic.lower() and len(d.notes)]
    if not cands:
        raise KeyError(f"map has no {characteristic} difficulty with notes")
    return max(cands, key=lambda d: d.rank)


def run_population(map_path: Path, bm, diff, cfg, desc: str = "playtesting") -> tuple[list[dict], list, list[str]]:
    """Run the population of ``cfg`` (a :class:`robosaber.population.PopulationConfig`) on one
    difficulty in-process; (results, agents, skip messages)."""
    from pipeline.config import RuntimeConfig
    from pipeline.runtime import Runtime
    from robosaber.population import Unit, build_agents, play_unit

    agents, skipped = build_agents(cfg)
    items = [
        Unit.of(a, s, bm.hash, diff.characteristic, diff.difficulty, map_path=str(map_path), device=cfg.device,
                torch_threads=cfg.torch_threads)
        for a in agents
        for s in a.seeds
    ]
    results = []
    with Runtime(RuntimeConfig(use_ray=False)) as rt:
        for _, res in rt.imap_unordered(play_unit, items, desc=desc):
            if isinstance(res, str):
                raise typer.BadParameter(res)
            results.append(res)
    return results, agents, skipped


def lake_verdict(lake) -> str:
    """What the lake's last ``psp_eval`` measured: whether the DeepFM beats the per-player mean on
    held-out maps, with the interval (:func:`robosaber.psp.protocol.verdict`), or why it is unknown."""
    from robosaber.psp.protocol import verdict

    if not lake.has_table("psp_metrics"):
        return "accuracy unknown: run psp_eval to measure the DeepFM against the per-player mean"
    rows = lake.read("psp_metrics")
    base = [r for r in rows.to_pylist() if r["experiment"] == "baselines"]
    if not base or "ci_low" not in rows.column_names:
        return "accuracy unknown: the lake's psp_metrics has no baselines with intervals (rerun psp_eval)"
    return "psp_eval on this lake: " + verdict(pa.Table.from_pylist(base))


def predict_for_map(lake, map_id: str, new_scores: pa.Table, psp_cfg, n_profiles: int) -> tuple[pa.Table | None, str, bool]:
    """Profile predictions on ``map_id`` from the lake's scores plus the new map's agent runs.

    Returns (predictions or None, a note for the report, whether the training data were synthetic).
    ``new_scores``: ``agent_id, map_id, seed, score``. Never reads ``synthetic_users``.
    """
    import pyarrow.compute as pc

    from pipeline.queries import psp_inputs
    from robosaber.errors import InputError
    from robosaber.psp.data import MapSplit, training_rows
    from robosaber.psp.fit import fit
    from robosaber.psp.profiles import predict_profiles, skill_profiles
    from robosaber.run_support import torch_threads

    data = psp_inputs(lake, psp_cfg.usable_only, psp_cfg.agent_score)
    human, agent = data["human_scores"], data["agent_scores"]
    if human.num_rows == 0:
        return None, f"no predictions: the lake {lake.uri} holds no human scores", data["synthetic"]
    known_agents = set(agent.column("agent_id").to_pylist())
    new_agents = set(new_scores.column("agent_id").to_pylist())
    if not known_agents & new_agents:
        return None, ("no predictions: none of this population's agents has scores in the lake "
                      "(run the playtest stage with the same config first)"), data["synthetic"]
    # this map's runs come from this playtest, not from the lake
    agent = agent.filter(pc.not_equal(agent.column("map_id"), map_id))
    agent = pa.concat_tables([agent.select(["agent_id", "map_id", "seed", "score"]),
                              new_scores.select(["agent_id", "map_id", "seed", "score"]).cast(agent.select(["agent_id", "map_id", "seed", "score"]).schema)])
    human_maps = frozenset(human.column("map_id").to_pylist())
    split = MapSplit(human_maps=human_maps, novel_maps=frozenset(set(agent.column("map_id").to_pylist()) - human_maps))
    train = training_rows(human.select(["player_id", "map_id", "score"]), agent, split)
    with torch_threads(psp_cfg.torch_threads):
        model = fit(train, psp_cfg.fit_config(), seed=0)
    n_players = len(set(human.column("player_id").to_pylist()))
    groups = max(1, min(n_profiles, n_players))
    try:
        profiles = skill_profiles(model, groups)
    except InputError as exc:
        return None, f"no predictions: {exc}", data["synthetic"]
    pred = predict_profiles(model, map_id, profiles)
    note = (f"DeepFM trained on {human.num_rows} human and {agent.num_rows} agent score(s) of {lake.uri}; "
            f"{groups} skill group(s) of {n_players} player(s); {lake_verdict(lake)}")
    return pred, note, data["synthetic"]


def locate_map(arg: str, cfg) -> Path:
    """A map path: ``arg`` itself when it exists, else the inbox source of the lake map with that hash."""
    p = Path(arg)
    if p.exists():
        return p
    lake = _lake(cfg)
    maps = lake.read("maps", columns=["map_hash", "source"]).to_pylist()
    src = next((m["source"] for m in maps if m["map_hash"].lower() == arg.lower()), None)
    if src is None:
        console.print(f"[red]error:[/red] {esc(arg)}: no such map folder or zip, and no map with that hash in {esc(lake.uri)}")
        raise typer.Exit(2)
    return Path(lake.raw_dir) / src


def physics_clip(diff, agents: list[dict], section_start_s: float | None, seconds: float, dest: Path,
                 device: str) -> tuple[Path | None, str]:
    """A rendered clip of the physics agent (hands x1 if there is one) playing the map's hardest
    section (from 1 s before ``section_start_s``, else from the first note), or ``(None, reason)``:
    the GIF's path (an MP4 of the same frames lies beside it, ``physics_clip.mp4``).

    The agent's kinematic motion (seed 0) is tracked by its policy from the retargeted pose of the
    clip's first frame; a failure to track or render never fails the playtest, it is reported."""
    import numpy as np

    from robosaber.motion.types import Motion3p
    from robosaber.population import body_for, kinematic_motion
    from robosaber.tracker.backends import backend_for
    from robosaber.tracker.render import ClipNotes, render_clip
    from robosaber.tracker.track import track

    phys = sorted((a for a in agents if a.physics), key=lambda a: (a.hand_mass_scale != 1.0, a.agent_id))
    if not phys:
        return None, "no physics agent in the population"
    agent = phys[0]
    motion, height = kinematic_motion(agent.definition, diff, 0, device)
    times = np.asarray(diff.notes.time_s, dtype=np.float64)
    start = (section_start_s if section_start_s is not None else (float(times[0]) if len(times) else motion.t0)) - 1.0
    i0 = int(np.clip(round((start - motion.t0) * motion.fps), 0, max(len(motion) - 2, 0)))
    i1 = min(len(motion), i0 + int(round((seconds + 1.0) * motion.fps)))
    seg = Motion3p(pos=motion.pos[i0:i1], quat=motion.quat[i0:i1], t0=motion.t0 + i0 / motion.fps, fps=motion.fps)
    body = body_for(agent.definition, motion)
    try:
        res = track(seg, body, policy=agent.definition["tracker"]["path"], backend=backend_for(device), device=device)
        dest.mkdir(parents=True, exist_ok=True)
        # one set of frames: a 640x480 MP4 to watch, and the GIF the report page shows inline
        path = render_clip(res.qpos[0], res.fps, dest / "physics_clip.gif", body=body, t0=res.motion[0].t0,
                           notes=ClipNotes.from_difficulty(diff, height), start_s=seg.t0, seconds=seconds,
                           also=(dest / "physics_clip.mp4",))
    except (RuntimeError, ValueError, OSError) as exc:
        return None, f"could not render the physics clip: {exc}"
    return path, f"{agent.agent_id} (seed 0), {seg.t0:.1f}-{seg.t0 + seconds:.1f} s"


def measured_profiles(scores: pa.Table) -> pa.Table:
    """``profile, n_players, predicted_score`` rows holding each agent's *measured* mean score."""
    by: dict[str, list[float]] = {}
    for a, v in zip(scores.column("agent_id").to_pylist(), scores.column("score").to_pylist()):
        by.setdefault(a, []).append(v)
    return pa.table({
        "profile": [f"measured: {a}" for a in sorted(by)],
        "n_players": pa.array([len(by[a]) for a in sorted(by)], pa.int64()),
        "predicted_score": pa.array([sum(by[a]) / len(by[a]) for a in sorted(by)], pa.float64()),
    })


@app.command()
def playtest(
    map_arg: str = typer.Argument(..., metavar="MAP", help="map folder or zip, or the hash of a map in the lake"),
    difficulty: Optional[str] = typer.Option(None, "--difficulty", help="difficulty name (default: the hardest with notes)"),
    characteristic: str = typer.Option("Standard", "--characteristic", help="characteristic (Standard, OneSaber, ...)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="report folder (default: ./playtest-<hash>-<difficulty>)"),
    profiles: int = typer.Option(10, "--profiles", help="skill groups of the lake's players to predict for"),
    window_s: float = typer.Option(5.0, "--window", help="section length (s) for the miss-rate plot"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML config file (playtest.* and psp_eval.* options)"),
    set_: list[str] = typer.Option([], "--set", help="dotted override, e.g. playtest.seeds=[0,1,2]"),
    as_json: bool = typer.Option(False, "--json", help="print a JSON summary instead of a table"),
    clip_seconds: float = typer.Option(6.0, "--clip-seconds", help="length of the rendered physics clip (0: none)"),
) -> None:
    """Playtest a map with the Robo-Saber population; predict scores per player skill group; write the HTML report."""
    from rich.table import Table

    from pipeline.graph import stage_config
    from robosaber.errors import InputError
    from robosaber.formats.maps import read_map
    from robosaber.reports import render_playtest_report
    from robosaber.reports.agents import agent_entries

    cfg = _config(config, set_)
    map_path = locate_map(map_arg, cfg)
    try:
        pt_cfg = stage_config("playtest", cfg.stages)
        psp_cfg = stage_config("psp_eval", cfg.stages)
    except ValueError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    try:
        bm = read_map(map_path)
        diff = pick_difficulty(bm, difficulty, characteristic)
    except InputError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    except KeyError as exc:
        console.print(f"[red]error:[/red] {esc(exc.args[0])}")
        raise typer.Exit(2) from None
    results, agents, skipped = run_population(map_path, bm, diff, pt_cfg)
    for msg in skipped:
        console.print(f"[yellow]{esc(msg)}[/yellow]")
    if not results:
        console.print("[red]error:[/red] the population is empty (every variant was skipped)")
        raise typer.Exit(1)
    map_id = f"{bm.hash}|{diff.characteristic}/{diff.difficulty}"
    use_ts = psp_cfg.agent_score == "torchsaber"
    scores = pa.table({
        "agent_id": [r["agent_id"] for r in results],
        "seed": pa.array([r["seed"] for r in results], pa.int64()),
        "map_id": [map_id] * len(results),
        "score": pa.array([r["ts_score"] if use_ts else r["game_score"] / max(r["max_score"], 1) for r in results], pa.float64()),
    })
    notes = pa.table({
        "time_s": pa.array([t for r in results for _, t, _ in r["notes"]], pa.float64()),
        "outcome": [o for r in results for _, _, o in r["notes"]],
    })
    lake = _lake(cfg)
    pred, pred_note, lake_synthetic = predict_for_map(lake, map_id, scores, psp_cfg, profiles) if lake.has_table("agent_scores") else (
        None, f"no predictions: the lake {lake.uri} has no agent scores (run the pipeline first)", False)
    predicted = pred is not None
    if pred is None:
        console.print(f"[yellow]{esc(pred_note)}[/yellow]")
        # The report needs at least one profile row: without player data, show what was measured (each
        # agent variant's mean score over its seeds), labelled as measured, never as a prediction.
        pred = measured_profiles(scores)
        pred_note += "; the profile plot shows the agents' measured scores instead"
    n_notes = len(diff.notes)
    meta: dict[str, Any] = {
        "title": f"{bm.song_name} ({diff.characteristic} {diff.difficulty})",
        "artist": bm.song_author,
        "mapper": bm.mapper,
        "map hash": bm.hash,
        "difficulty": f"{diff.characteristic}/{diff.difficulty}",
        "NJS": diff.njs,
        "notes": n_notes,
        "notes per second": round(n_notes / bm.duration_s, 3) if bm.duration_s else None,
        "duration_s": bm.duration_s,
        "agents": ", ".join(sorted({a.kind for a in agents})) + f" ({len(agents)} variant(s), {len(results)} run(s))",
        "predictions": pred_note,
    }
    for i, msg in enumerate(skipped):
        meta[f"skipped {i + 1}"] = msg
    dest = out_dir or Path(f"playtest-{bm.hash[:8]}-{diff.difficulty}")
    entries = agent_entries(results)
    from robosaber.reports import hardest_sections

    hard = hardest_sections(notes, window_s, 3).to_pylist()
    with tempfile.TemporaryDirectory(prefix="robosaber-clip-") as work:
        clip, clip_note = (None, "off (--clip-seconds 0)") if clip_seconds <= 0 else physics_clip(
            diff, agents, hard[0]["start_s"] if hard else None, clip_seconds, Path(work), pt_cfg.device)
        meta["clip"] = clip_note
        if clip is None:
            console.print(f"[yellow]no clip: {esc(clip_note)}[/yellow]")
        try:  # the report copies the clip next to its page
            index = render_playtest_report(dest, map_meta=meta, agent_scores=scores, per_note_outcomes=notes,
                                           predictions=pred, clip_path=clip, agents=entries,
                                           clip_video=clip.with_suffix(".mp4") if clip is not None else None,
                                           synthetic=bool(bm.synthetic or lake_synthetic), window_s=window_s,
                                           score_label="score (fraction of max)" if not use_ts else "TorchSaber score")
        except InputError as exc:
            console.print(f"[red]error:[/red] {esc(exc)}")
            raise typer.Exit(1) from None
    summary = {
        "report": str(index),
        "map_id": map_id,
        "runs": len(results),
        "mean_score": float(sum(scores.column("score").to_pylist()) / len(results)),
        "agents": entries,
        "hardest_sections": [{"start_s": h["start_s"], "end_s": h["end_s"], "miss_rate": h["miss_rate"]} for h in hard],
        "predictions": pred.select(["profile", "predicted_score"]).to_pylist() if predicted else [],
        "predictions_note": pred_note,
        "clip": str(Path(index).parent / "clip.gif") if clip is not None else None,
        "clip_mp4": str(Path(index).parent / "clip.mp4") if clip is not None else None,
    }
    if as_json:
        print(json.dumps(summary, default=str))
        return
    t = Table(title=esc(f"playtest: {meta['title']}"))
    t.add_column("quantity")
    t.add_column("value")
    t.add_row("runs", str(summary["runs"]))
    t.add_row("mean score", f"{summary['mean_score']:.4f}")
    for e in entries:
        state = "passed" if not e["failed"] else f"FAILED at {e['failed_at_s']:.1f} s ({e['fail_reason']})"
        extra = "" if e["kind"] == "kinematic" else (f", hands {e['mean_hand_error_m']:.3f} m off, {e['resets']} reset(s), "
                                                      f"{e['hand_excursions']} saber excursion(s), {e['falls']} fall(s)")
        t.add_row(f"{e['agent_id']} seed {e['seed']}", f"{e['score']:.4f} {state}{extra}")
    for h in summary["hardest_sections"]:
        t.add_row("hard section", f"{h['start_s']:.0f}-{h['end_s']:.0f} s: miss rate {h['miss_rate']:.3f}")
    for p in summary["predictions"]:
        t.add_row(esc(f"predicted ({p['profile']})"), f"{p['predicted_score']:.4f}")
    if not predicted:
        t.add_row("predictions", esc(pred_note))
    else:
        t.add_row("prediction accuracy", esc(lake_verdict(lake)))
    t.add_row("report", esc(index))
    out.print(t)
